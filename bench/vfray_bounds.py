"""How low VF-Ray-GPU's frame can go on this GL (docs/benchmarks.md, VF-Ray: "lower bounds"): the
same renderer with parts of its cast compiled out, interleaved view by view in one process, and
the bare cost of the walk's memory reads.

Probes (``VFRayRenderer.extra_defines``; the images are wrong on purpose, only the time counts):

* ``full``: the renderer as shipped;
* ``walk``: ``WALK_FLOOR``, the cell walk (exit face, crossing, conTet) without the integration;
* ``no_walk``: ``CAST_EMPTY``, every ray read from the list and its colour written, none walked:
  the frame's fixed part (transform, visible faces, tiles, visible sets, resolve, readback) plus
  the cast kernel's per-ray cost;
* ``gathers``: a kernel of its own doing, per cell segment, only the three dependent reads a step
  of the walk makes (the fourth vertex's id from tetList, its view-space vec4, the conTet entry),
  of the mesh as the renderer holds it, each lane walking from a tetrahedron of an external face
  to the neighbour across a face its last read picks (real connectivity, so real locality), the
  frame's rays and cell segments (the ``full`` probe's counts), 8-lane workgroups as the cast:
  what the walk's data access alone costs, with no arithmetic;
* ``dispatch``: one empty 1-workgroup compute dispatch and glFinish (a frame makes 9-10);
* ``vtk_pt``: VTK's projected tetrahedra (``SetMultiSamples(0)``, ``bench/vtk_scene.py``, the
  protocol of ``bench/vfray_vs_vtk.py``: each view once untimed, then timed) in the same loop,
  so that every probe's frame-rate ratio to it is taken under the same load (``--no-vtk``: not).

Views as ``bench/vfray_vs_vtk.py`` (512 x 512 orthographic, elevation 20, azimuth 30 + 36 k, HAPT's
default TF); every view rendered once untimed, then timed; medians of wall and process CPU ms and
of the profiled cast kernel (``render(profile=True)``, its own frame).

    python bench/vfray_bounds.py [--datasets spx,blunt] [--frames 10] [--no-vtk]

Prints one JSON line.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))
sys.path.insert(0, str(HERE))

import numpy as np  # noqa: E402
from bench_common import LoadMonitor  # noqa: E402

PROBES = {"full": {}, "walk": {"WALK_FLOOR": 1}, "no_walk": {"CAST_EMPTY": 1}}

GATHERS = """#version 430
layout(local_size_x = 8) in;
layout(std430, binding = 0) readonly buffer T { int tet_list[]; };
layout(std430, binding = 1) readonly buffer V { vec4 view_vertices[]; };
layout(std430, binding = 2) readonly buffer C { uint con_tet[]; };
layout(std430, binding = 3) buffer O { vec4 sink[]; };
uniform int n_rays;
uniform int steps;
layout(std430, binding = 4) readonly buffer E { int ext_faces[]; };
uniform int n_ext;
void main() {
    int ray = int(gl_GlobalInvocationID.x);
    if (ray >= n_rays) return;
    int t = ext_faces[int((uint(ray) * 2654435761u) % uint(n_ext))] >> 2;
    vec4 acc = vec4(0.0);
    for (int k = 0; k < steps; ++k) {
        int d = tet_list[4 * t + (k & 3)];
        vec4 v = view_vertices[d];
        acc += v;
        t = int(con_tet[4 * t + ((k + (floatBitsToInt(v.x) & 1)) & 3)] & 0x3FFFFFFu);
    }
    sink[ray] = acc;
}
"""
EMPTY = "#version 430\nlayout(local_size_x = 1) in;\nvoid main() {}\n"


def timed(fn):
    c0, w0 = time.process_time(), time.perf_counter()
    out = fn()
    return out, (time.perf_counter() - w0) * 1e3, (time.process_time() - c0) * 1e3


def gathers_ms(ctx, mesh, rays: int, segments: int, reps: int = 7):
    """Wall and CPU ms of the ``gathers`` kernel on ``mesh`` (:class:`core.render.vfray_mesh.GpuMesh`):
    ``rays`` lanes, ``segments`` steps in all."""
    vertices = np.concatenate([mesh.positions, np.zeros((len(mesh.positions), 1), np.float32)], axis=1)
    bufs = [ctx.buffer(mesh.tets.tobytes()), ctx.buffer(vertices.astype(np.float32).tobytes()),
            ctx.buffer(mesh.con_tet.tobytes()), ctx.buffer(reserve=16 * rays),
            ctx.buffer(mesh.ext_faces.tobytes())]
    prog = ctx.compute_shader(GATHERS)
    prog["n_rays"], prog["steps"], prog["n_ext"] = rays, max(1, round(segments / rays)), len(mesh.ext_faces)
    for i, b in enumerate(bufs):
        b.bind_to_storage_buffer(i)
    groups = -(-rays // 8)

    def run():
        prog.run(group_x=groups)
        ctx.finish()

    run()
    samples = [timed(run)[1:] for _ in range(reps)]
    for b in bufs:
        b.release()
    prog.release()
    return [float(np.median([s[i] for s in samples])) for i in (0, 1)]


def dispatch_ms(ctx, reps: int = 50) -> float:
    prog = ctx.compute_shader(EMPTY)

    def run():
        prog.run(group_x=1)
        ctx.finish()

    run()
    out = float(np.median([timed(run)[1] for _ in range(reps)]))
    prog.release()
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--datasets", default="spx,blunt")
    ap.add_argument("--frames", type=int, default=10)
    ap.add_argument("--size", type=int, default=512)
    ap.add_argument("--no-vtk", action="store_true")
    args = ap.parse_args(argv)

    from core.gpu import get_context
    from core.render.vfray import VFRayRenderer
    import vtk_scene
    from vfray_vs_vtk import load, rotation

    tf, cams = rotation(args.frames, args.size)
    ctx = get_context()
    monitor = LoadMonitor()
    out = {"bench": "vfray_bounds", "size": args.size, "frames": args.frames,
           "gl_renderer": ctx.info.get("GL_RENDERER"), "dispatch_ms": round(dispatch_ms(ctx), 3)}
    for name in args.datasets.split(","):
        vol = load(name)
        renderers = {}
        for probe, defines in PROBES.items():
            r = VFRayRenderer(vol, max_image_pixels=args.size ** 2, ctx=ctx)
            r.extra_defines.update(defines)
            r.render(cams[0], tf)
            renderers[probe] = r
        mesh = renderers["full"].mesh
        vtk = None if args.no_vtk else vtk_scene.VtkProcess(vol, tf, "pt", (args.size, args.size))
        rows = {p: {"wall": [], "cpu": [], "cast": []} for p in renderers}
        vtk_rows = {"wall": [], "cpu": []}
        counts = {}
        try:
            for k, cam in enumerate(cams):
                monitor.sample()
                order = list(renderers.items())
                for probe, r in (order if k % 2 == 0 else order[::-1]):
                    r.render(cam, tf)
                    (_, t), wall, cpu = timed(lambda: r.render(cam, tf))
                    rows[probe]["wall"].append(wall)
                    rows[probe]["cpu"].append(cpu)
                    rows[probe]["cast"].append(r.render(cam, tf, profile=True)[1]["cast_ms"])
                    if probe == "full":
                        counts.setdefault("cells", []).append(t["cells_visited"])
                        counts.setdefault("rays", []).append(t["rays"])
                if vtk is not None:
                    vtk.frame(cam)
                    t, _ = vtk.frame(cam)
                    vtk_rows["wall"].append(t["frame_ms"])
                    vtk_rows["cpu"].append(t["cpu_ms"])
        finally:
            for r in renderers.values():
                r.release()
            if vtk is not None:
                res_vtk = {"multisamples": vtk.multisamples, "version": vtk.version}
                vtk.close()
        cells, rays = int(np.median(counts["cells"])), int(np.median(counts["rays"]))
        res = {"cell_segments": cells, "rays": rays}
        for probe, row in rows.items():
            med = {key: round(float(np.median(v)), 1) for key, v in row.items()}
            res[probe] = {"ms": med["wall"], "cpu_ms": med["cpu"], "cast_ms": med["cast"],
                          "cast_ns_per_segment": round(med["cast"] * 1e6 / max(cells, 1), 1)}
        gw, gc = gathers_ms(ctx, mesh, rays, cells)
        res["gathers"] = {"ms": round(gw, 1), "cpu_ms": round(gc, 1),
                          "ns_per_segment": round(gw * 1e6 / max(cells, 1), 1)}
        if vtk is not None:
            vw, vc = (float(np.median(vtk_rows[k])) for k in ("wall", "cpu"))
            res["vtk_pt"] = {"ms": round(vw, 1), "cpu_ms": round(vc, 1), **res_vtk}
            for probe in rows:  # frame rate over VTK PT's, wall and CPU
                res[probe]["frame_rate_over_vtk_pt"] = round(vw / res[probe]["ms"], 3)
                res[probe]["cpu_ratio_vtk_pt_over"] = round(vc / res[probe]["cpu_ms"], 3)
        out[name] = res
    out.update(monitor.summary())
    print(json.dumps(out))


if __name__ == "__main__":
    main()
