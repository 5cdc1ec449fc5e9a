"""The renders that must come out the same on a GL 4.1 context as on 4.5 (issue 12, section 3):
HAPT on its 'attributes' path (resident and streamed; DVR psi/average, iso, DVR + iso;
orthographic and perspective) and PT / PTINT / IPTINT (volume, iso-surfaces alone, both), on
sample_data/spx.vtk at 48 x 48; RPTINT (volume, iso-surfaces, both, clipped) on a block of
sample_data/neghip.nhdr.

Run in-process (``render_matrix()``) or as a script in a subprocess whose environment limits
Mesa to 4.1 (``python tests/core/gl_matrix.py OUT.npz``): the script also writes the context's
capabilities and what the 4.3 paths say there (``OUT.json``).
"""
from __future__ import annotations

import json
import sys
import warnings
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

#: Mesa's environment for a context that looks like macOS's core profile: GL / GLSL 4.1 and none
#: of the 4.2+ extensions that a #version 410 shader could otherwise enable
GL41_ENV = {
    "MESA_GL_VERSION_OVERRIDE": "4.1",
    "MESA_GLSL_VERSION_OVERRIDE": "410",
    "MESA_EXTENSION_OVERRIDE": " ".join(
        "-" + e for e in ("GL_ARB_shader_storage_buffer_object", "GL_ARB_compute_shader",
                          "GL_ARB_shading_language_420pack", "GL_ARB_shader_image_load_store",
                          "GL_ARB_explicit_uniform_location", "GL_ARB_shader_atomic_counters")),
}


def render_matrix() -> dict:
    from core.render.hapt import HaptRenderer
    from core.render.ptint import PtintRenderer
    from core.volume.camera import Camera
    from core.volume.io import load_tet_volume
    from core.volume.transfer_function import TransferFunction

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        vol = load_tet_volume(ROOT / "sample_data" / "spx.vtk").normalized()
    tf = TransferFunction.preset("hapt")
    lo, hi = vol.scalar_range
    iso = [(lo + 0.3 * (hi - lo), (1.0, 0.85, 0.4, 0.8)), (lo + 0.6 * (hi - lo), (0.3, 0.6, 1.0, 0.5))]
    cams = {"ortho": Camera.orbit(30, 20, size=48), "persp": Camera.orbit(30, 20, fov=40.0, size=48)}
    out = {}
    hapt = HaptRenderer(vol)
    streamed = HaptRenderer(vol, resident=False, chunk_cells=5000)
    ptint = PtintRenderer(vol)
    try:
        for cname, cam in cams.items():
            for integration in ("psi", "average"):
                out[f"hapt_dvr_{integration}_{cname}"] = hapt.render(cam, tf, integration=integration)[0]
            out[f"hapt_iso_{cname}"] = hapt.render(cam, tf, mode="iso", iso=iso)[0]
            out[f"hapt_dvr+iso_{cname}"] = hapt.render(cam, tf, mode="dvr+iso", iso=iso)[0]
            out[f"hapt_streamed_{cname}"] = streamed.render(cam, tf)[0]
            for variant in ("pt", "ptint"):
                out[f"{variant}_{cname}"] = ptint.render(cam, tf, variant=variant)[0]
            out[f"iptint_{cname}"] = ptint.render(cam, tf, variant="iptint", iso=iso, iso_units="data")[0]
            out[f"iptint_iso_only_{cname}"] = ptint.render(cam, tf, variant="iptint", iso=iso,
                                                           iso_units="data", iso_only=True)[0]
    finally:
        for r in (hapt, streamed, ptint):
            r.release()
    out.update(_rptint_matrix(cams, tf))
    return out


def _rptint_matrix(cams, tf) -> dict:
    from core.render.rptint import RptintRenderer
    from core.volume.io import load_volume
    from core.volume.model import RegularVolume

    full = load_volume(ROOT / "sample_data" / "neghip.nhdr")
    v = full.values[24:36, 20:32, 26:38]
    grid = RegularVolume(dims=v.shape[::-1], spacing=full.spacing, origin=(0, 0, 0), scalars=v.ravel(),
                         scalar_range=full.scalar_range).normalized()
    iso = [(90.0, (1.0, 0.85, 0.4, 0.8)), (160.0, (0.3, 0.6, 1.0, 0.5))]
    r = RptintRenderer(grid)
    out = {}
    try:
        for cname, cam in cams.items():
            out[f"rptint_dvr_{cname}"] = r.render(cam, tf)[0]
            out[f"rptint_iso_{cname}"] = r.render(cam, tf, mode="iso", iso=iso)[0]
            out[f"rptint_dvr+iso_{cname}"] = r.render(cam, tf, mode="dvr+iso", iso=iso)[0]
            out[f"rptint_clipped_{cname}"] = r.render(cam, tf, clip_box=((0.1, 0, 0), (1, 0.7, 1)),
                                                      clip_plane=((1, 1, 0), 0.3))[0]
    finally:
        r.release()
    return out


def context_report() -> dict:
    from core.gpu import capabilities, requires
    from core.render.hapt import HaptError, HaptRenderer
    from core.volume.io import load_tet_volume

    caps = capabilities()
    report = {"version": caps.version, "glsl_version": caps.glsl_version, "backend": caps.backend,
              "compute_unmet": requires(430, "compute_shaders", "storage_buffers").unmet(caps)}
    vol = load_tet_volume(ROOT / "sample_data" / "tetraMesh.vtk").normalized()
    try:
        HaptRenderer(vol, fetch="ssbo").release()
        report["ssbo_error"] = None
    except HaptError as exc:
        report["ssbo_error"] = str(exc)
    from core.render.vfray import VFRayError, VFRayRenderer, capability_problem

    report["vfray_problem"] = capability_problem()
    try:
        VFRayRenderer(vol).release()
        report["vfray_error"] = None
    except VFRayError as exc:
        report["vfray_error"] = str(exc)
    return report


if __name__ == "__main__":
    import numpy as np

    target = Path(sys.argv[1])
    np.savez(target, **render_matrix())
    target.with_suffix(".json").write_text(json.dumps(context_report()))
