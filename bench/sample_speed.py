"""SAMPLE dual-space build speed (thesis 4.1 / 5.2 timings): one JSON line.

Builds the dual space of the Armadillo (43K vertices, ../shared/data/meshes) and of a 100K-vertex
mesh made from it (midpoint subdivision, then pymeshlab quadric decimation to 200K faces; the
making is not timed), each in its own process so peak memory is per mesh.  Per stage: wall-clock
seconds and process CPU seconds (all threads): on a shared machine the CPU seconds are the
steadier number; the load average is reported with each run.

    python bench/sample_speed.py [--threads 2] [--mesh PATH_OR_NAME]
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import subprocess
import sys
import tempfile

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)
sys.path.insert(0, os.path.join(ROOT, "bench"))
from bench_common import SHARED_DATA  # noqa: E402

MESHES = os.environ.get("VOLSAMPLE_MESHES", str(SHARED_DATA / "meshes"))  # the Armadillo is not in sample_data/


def make_100k(path):
    import numpy as np
    import pymeshlab
    import trimesh

    from core.sample.mesh import load_mesh

    v, f = load_mesh(os.path.join(MESHES, "armadillo.obj"))
    v, f = trimesh.remesh.subdivide(v, f)
    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(v, f))
    ms.meshing_decimation_quadric_edge_collapse(targetfacenum=200000, preservetopology=True)
    m = ms.current_mesh()
    np.savez(path, vertices=m.vertex_matrix(), faces=m.face_matrix())


def run_one(mesh, threads):
    import numpy as np

    from core.sample.dual_space import DualSpace
    from core.sample.mesh import load_mesh

    if mesh.endswith(".npz"):
        data = np.load(mesh)
        v, f = data["vertices"], data["faces"]
    else:
        v, f = load_mesh(mesh)
    space = DualSpace.build(v, f, threads=threads)
    t = space.timings
    out = {"mesh": os.path.basename(mesh), "vertices": space.n_vertices,
           "faces": int(len(space.faces))}
    out.update({k: round(x, 3) for k, x in t.items()})
    out["peak_memory_mb"] = round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1)
    out["load_avg_1min"] = round(os.getloadavg()[0], 2)
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--mesh", help="run one mesh in this process")
    args = ap.parse_args()
    if args.mesh:
        print(json.dumps(run_one(args.mesh, args.threads)))
        return
    runs = []
    with tempfile.TemporaryDirectory() as tmp:
        big = os.path.join(tmp, "armadillo_100k.npz")
        make_100k(big)
        for mesh in (os.path.join(MESHES, "armadillo.obj"), big):
            res = subprocess.run([sys.executable, __file__, "--mesh", mesh, "--threads",
                                  str(args.threads)], capture_output=True, text=True, check=True)
            runs.append(json.loads(res.stdout.strip().splitlines()[-1]))
    machine = platform.processor() or platform.machine()
    print(json.dumps({"bench": "sample_speed", "machine": machine, "cpus": os.cpu_count(),
                      "threads": args.threads, "runs": runs}))


if __name__ == "__main__":
    main()
