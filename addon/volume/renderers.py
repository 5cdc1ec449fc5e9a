"""The preview algorithms that exist in ``core`` (one dispatch point for the add-on).

:data:`ALGORITHMS` lists the renderers of ``core`` with the modes each can show, so the panel
offers only what an algorithm renders. Each entry renders a normalised
:class:`core.volume.model.TetVolume` with a :class:`core.volume.camera.Camera` and a
:class:`core.volume.transfer_function.TransferFunction` and returns ``(image, timings)``: float32
(H, W, 4) premultiplied RGBA, row 0 bottom (the house image convention).

* HAPT -- ``core.render.hapt.render_hapt`` (thesis 3.4): DVR, iso-surfaces, DVR + iso.
* PTINT / IPTINT / PT -- ``core.render.ptint.render_ptint`` variants 'ptint', 'iptint', 'pt'
  (thesis 3.3, appendices C, D): volume; IPTINT iso-surfaces alone or in the volume.
* Reference -- ``core.volume.reference.render_reference``: the exact CPU ray caster (thesis 3.1,
  appendix B), DVR only.
* VF-Ray -- ``core.render.vfray`` (thesis 3.1): exact ray casting in GL compute shaders, DVR; needs
  OpenGL 4.3 compute and storage buffers (``vfray.capability_problem`` says what is missing).
"""
from __future__ import annotations

import importlib
import time
from dataclasses import dataclass
from typing import Callable



@dataclass(frozen=True)
class Algorithm:
    id: str
    label: str
    description: str
    render: Callable  # (volume, camera, tf, *, mode, iso, integration, sort) -> (image, timings)
    modes: tuple  # the modes it renders: 'dvr', 'iso', 'dvr+iso'
    integrations: tuple  # integration modes it honours (empty: fixed by the algorithm)


def _core(module: str):
    return importlib.import_module(f"...core.{module}", __package__)  # addon/volume -> root


def _hapt_adapter(hapt):
    def render(volume, camera, tf, *, mode, iso, integration, sort, session=None):
        iso = list(iso) if mode != "dvr" else ()
        if session is None:
            return hapt.render_hapt(volume, camera, tf, mode=mode, iso=iso,
                                    integration=integration, sort=sort)
        # keep one HaptRenderer per loaded volume (programs, psi table, buffers): a time step of
        # a series on one mesh only replaces the scalars (thesis 3.4, time-varying rendering)
        r = session.get("hapt")
        pixels = hapt.image_reserve(camera)
        if r is not None and (r.volume.positions is not volume.positions or r.volume.tets is not volume.tets
                              or tuple(r.volume.scalar_range) != tuple(volume.scalar_range)
                              or session.get("hapt_pixels", 0) < pixels):
            release_session(session)
            r = None
        if r is None:
            r = session["hapt"] = hapt.HaptRenderer(volume, max_image_pixels=pixels)
            session["hapt_pixels"] = pixels
            session["hapt_scalars"] = volume.scalars
        elif session.get("hapt_scalars") is not volume.scalars:
            r.set_scalars(volume.normalized_scalars)
            session["hapt_scalars"] = volume.scalars
        return r.render(camera, tf, mode=mode, iso=iso, integration=integration, sort=sort)

    return render


def release_session(session: dict) -> None:
    """Release the GPU resources kept in a session (see :func:`render`)."""
    r = session.pop("hapt", None)
    session.pop("hapt_scalars", None)
    session.pop("hapt_pixels", None)
    if r is not None:
        r.release()
    _vfray_release(session)


def _ptint_adapter(render_ptint, variant):
    def render(volume, camera, tf, *, mode, iso, integration, sort, session=None):
        kw = {}
        if variant == "iptint":
            kw = {"iso": list(iso), "iso_units": "data", "iso_only": mode == "iso"}
        return render_ptint(volume, camera, tf, variant=variant, sort=sort, **kw)

    return render


def _vfray_adapter(vfray):
    def render(volume, camera, tf, *, mode, iso, integration, sort, session=None):
        problem = vfray.capability_problem()
        if problem:
            raise ValueError(problem)
        if session is None:
            return vfray.render_vfray(volume, camera, tf)
        # one renderer per loaded volume: a time step on the same mesh replaces only the scalars
        session["vfray"] = vfray.reuse_renderer(session.get("vfray"), volume, camera)
        return session["vfray"].render(camera, tf)

    return render


def _vfray_release(session: dict) -> None:
    r = session.pop("vfray", None)
    if r is not None:
        r.release()


def _reference_adapter(render_reference):
    def render(volume, camera, tf, *, mode, iso, integration, sort, session=None):
        t0 = time.perf_counter()
        image = render_reference(volume, camera, tf)
        return image, {"frame_ms": (time.perf_counter() - t0) * 1e3}

    return render


def _algorithms() -> list[Algorithm]:
    hapt = _core("render.hapt")
    render_ptint = _core("render.ptint").render_ptint
    render_reference = _core("volume.reference").render_reference
    return [
        Algorithm("HAPT", "HAPT", "Hardware-Assisted Projected Tetrahedra (thesis 3.4): "
                  "volume, iso-surfaces or both", _hapt_adapter(hapt),
                  ("dvr", "iso", "dvr+iso"), ("psi", "average")),
        Algorithm("PTINT", "PTINT", "Projected Tetrahedra with partial pre-integration in two "
                  "fragment steps (thesis 3.3, appendix D)", _ptint_adapter(render_ptint, "ptint"),
                  ("dvr",), ()),
        Algorithm("IPTINT", "IPTINT", "PTINT with per-fragment lit iso-surfaces (thesis 3.3): "
                  "iso-surfaces, alone or in the volume", _ptint_adapter(render_ptint, "iptint"),
                  ("iso", "dvr+iso"), ()),
        Algorithm("PT", "PT", "Projected Tetrahedra with averaged colours (appendix C, the "
                  "thesis's Basic)", _ptint_adapter(render_ptint, "pt"), ("dvr",), ()),
        Algorithm("REFERENCE", "Reference", "Exact CPU ray caster (thesis 3.1, appendix B); slow, "
                  "volume only", _reference_adapter(render_reference), ("dvr",), ()),
        Algorithm("VFRAY", "VF-Ray", "Visible-Face Driven Ray Casting on the GPU (thesis 3.1): exact, "
                  "volume only; needs OpenGL 4.3 compute shaders", _vfray_adapter(_core("render.vfray")),
                  ("dvr",), ()),
    ]


ALGORITHMS: list[Algorithm] = _algorithms()
BY_ID = {a.id: a for a in ALGORITHMS}
#: EnumProperty items (kept alive here: Blender needs the strings to outlive the callback).
ENUM_ITEMS = [(a.id, a.label, a.description) for a in ALGORITHMS]

_MODE_NAMES = {"dvr": "Volume", "iso": "Iso-Surfaces", "dvr+iso": "Volume + Iso"}


def render(algorithm_id: str, volume, camera, tf, *, mode="dvr", iso=(), integration="psi",
           sort="centroid", session: dict | None = None):
    """Render with the named algorithm; ``iso`` = ``[(value in data units, (r, g, b, a)), ...]``.

    ``session``: a dict owned by the caller (one per loaded volume) in which a renderer may keep
    its GPU resources between frames; free them with :func:`release_session`.
    Returns ``(image, timings)``. Raises ValueError for an algorithm that does not exist or a
    mode it does not render (the message says what to choose instead).
    """
    algo = BY_ID.get(algorithm_id)
    if algo is None:
        raise ValueError(f"renderer {algorithm_id!r} is not available; available: "
                         f"{', '.join(BY_ID) or 'none'}")
    if mode not in algo.modes:
        can = ", ".join(_MODE_NAMES[m] for m in algo.modes)
        others = [a.label for a in ALGORITHMS if mode in a.modes]
        raise ValueError(f"{algo.label} cannot show {_MODE_NAMES.get(mode, mode)} (it shows: {can})"
                         + (f"; use {' or '.join(others)}" if others else ""))
    if algo.integrations and integration not in algo.integrations:
        raise ValueError(f"{algo.label} has no {integration!r} integration")
    return algo.render(volume, camera, tf, mode=mode, iso=iso, integration=integration, sort=sort,
                       session=session)
