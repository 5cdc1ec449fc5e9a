"""What a compute shader's reads and branches cost on this GL (docs/benchmarks.md, VF-Ray on SPX:
"How llvmpipe runs these kernels"): the facts behind VF-Ray's cast on a CPU rasteriser.

Reads: each invocation makes a dependent chain of ``--steps`` reads (the index of the next read
comes from this one), 8-lane workgroups as VF-Ray's cast, ``--invocations`` invocations, from a
permutation of 4096 entries: an ``int`` or a ``vec4`` from a storage buffer, a 2-D texture
(``texelFetch``) and a uniform block; ``alu``: the same chain by a multiply-add-and. Result: wall
ns per lane and step (all threads of the GL, min of 5 runs).

Branches: 20 ``exp`` per step run always, under an ``if`` no lane takes (a divergent and a
uniform condition, and ``anyInvocationARB`` where ARB_shader_group_vote exists), and as the body
of a ``while`` no lane enters. On a GL that skips code no lane runs, the last four cost about
nothing; llvmpipe (Mesa 22.3) pays them in full.

    python bench/gl_compute_costs.py [--steps 200] [--invocations 16384]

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

N = 4096
NEXT = "i = (i * 1103515245 + 12345) & 4095;"
READS = {
    "alu": NEXT,
    "ssbo_int": "i = si[i];",
    "ssbo_vec4": "vec4 v = sv[i]; i = floatBitsToInt(v.x) ^ int(v.y + v.z + v.w);",
    "texture_int": "i = texelFetch(ti, ivec2(i & 63, i >> 6), 0).r;",
    "texture_vec4": "vec4 v = texelFetch(tv, ivec2(i & 63, i >> 6), 0); i = floatBitsToInt(v.x) ^ int(v.y + v.z + v.w);",
    "uniform_block_int": "i = ui[i].x;",
    "uniform_block_vec4": "vec4 v = uv[i]; i = floatBitsToInt(v.x) ^ int(v.y + v.z + v.w);",
}
HEAVY = " ".join(f"acc = exp(acc * 0.001 + {j}.0) * 1e-9;" for j in range(20))
BRANCHES = {
    "always": HEAVY + " " + NEXT,
    "if_never_divergent": "if (acc < -1.0) {" + HEAVY + "} acc += float(i); " + NEXT,
    "if_never_uniform": "if (u < -1.0) {" + HEAVY + "} acc += float(i); " + NEXT,
    "if_never_any_invocation": "if (anyInvocationARB(acc < -1.0)) {" + HEAVY + "} acc += float(i); " + NEXT,
    "while_never": "while (acc < -1.0) {" + HEAVY + "} acc += float(i); " + NEXT,
}
SOURCE = """#version 430
EXTENSION
layout(local_size_x = 8) in;
layout(std430, binding = 0) readonly buffer A { int si[]; };
layout(std430, binding = 1) readonly buffer B { vec4 sv[]; };
layout(std430, binding = 2) buffer C { int sink[]; };
layout(std140, binding = 0) uniform UA { ivec4 ui[4096]; };
layout(std140, binding = 1) uniform UB { vec4 uv[4096]; };
uniform isampler2D ti;
uniform sampler2D tv;
uniform float u;
uniform int steps;
void main() {
    int i = int(gl_GlobalInvocationID.x) & 4095;
    float acc = 0.0;
    for (int k = 0; k < steps; ++k) { BODY }
    sink[gl_GlobalInvocationID.x] = i + int(acc);
}
"""


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--invocations", type=int, default=16384)
    args = ap.parse_args(argv)

    import moderngl

    from core.gpu import get_context

    ctx = get_context()
    vote = "GL_ARB_shader_group_vote" in ctx.extensions
    perm = np.random.default_rng(0).permutation(N).astype(np.int32)
    vec = np.zeros((N, 4), np.float32)
    vec[:, 0] = perm.view(np.float32)
    ivec = np.zeros((N, 4), np.int32)
    ivec[:, 0] = perm
    buffers = [ctx.buffer(perm.tobytes()), ctx.buffer(vec.tobytes()), ctx.buffer(reserve=4 * args.invocations)]
    blocks = [ctx.buffer(ivec.tobytes()), ctx.buffer(vec.tobytes())]
    textures = [ctx.texture((64, N // 64), 1, perm.tobytes(), dtype="i4"),
                ctx.texture((64, N // 64), 4, vec.tobytes(), dtype="f4")]
    for t in textures:
        t.filter = (moderngl.NEAREST, moderngl.NEAREST)
    monitor = LoadMonitor()

    def run(body, needs_vote=False):
        src = SOURCE.replace("EXTENSION", "#extension GL_ARB_shader_group_vote : require" if needs_vote else "")
        prog = ctx.compute_shader(src.replace("BODY", body))
        for name, value in (("ti", 0), ("tv", 1), ("u", 0.0), ("steps", args.steps)):
            if name in prog:
                prog[name].value = value
        for i, b in enumerate(buffers):
            b.bind_to_storage_buffer(i)
        for i, b in enumerate(blocks):
            b.bind_to_uniform_block(i)
        for i, t in enumerate(textures):
            t.use(i)
        groups = args.invocations // 8
        prog.run(group_x=groups)
        ctx.finish()
        times = []
        for _ in range(5):
            t0 = time.perf_counter()
            prog.run(group_x=groups)
            ctx.finish()
            times.append(time.perf_counter() - t0)
        prog.release()
        monitor.sample()
        return min(times)

    lane_steps = args.invocations * args.steps
    out = {"bench": "gl_compute_costs", "gl_renderer": ctx.info.get("GL_RENDERER"),
           "gl_version": ctx.info.get("GL_VERSION"), "steps": args.steps, "invocations": args.invocations,
           "reads_ns_per_lane_step": {k: round(run(body) / lane_steps * 1e9, 2) for k, body in READS.items()},
           "branches_ms": {k: round(run(body, k.endswith("any_invocation")) * 1e3, 1)
                           for k, body in BRANCHES.items() if vote or not k.endswith("any_invocation")}}
    out.update(monitor.summary())
    print(json.dumps(out))


if __name__ == "__main__":
    main()
