"""The preview algorithms that exist in ``core`` (one dispatch point for the add-on).

:data:`ALGORITHMS` lists the renderers of ``core`` with the modes each can show and the OpenGL it
needs (``requires``: the renderer module's ``GL_REQUIRES``, a ``core.gpu.GLRequirement``; None
for the CPU reference), so the panel offers only what an algorithm renders on this machine's
context and says why the others are missing (:func:`availability`). Each entry renders a
normalised :class:`core.volume.model.TetVolume` with a :class:`core.volume.camera.Camera` and a
:class:`core.volume.transfer_function.TransferFunction` and returns ``(image, timings)``: float32
(H, W, 4) premultiplied RGBA, row 0 bottom (the house image convention).

* HAPT -- ``core.render.hapt.render_hapt`` (thesis 3.4): DVR, iso-surfaces, DVR + iso; GL 4.1 +
  geometry shaders (its 'attributes' path, the one the add-on uses).
* PTINT / IPTINT / PT -- ``core.render.ptint.render_ptint`` variants 'ptint', 'iptint', 'pt'
  (thesis 3.3, appendices C, D): volume; IPTINT iso-surfaces alone or in the volume; GL 4.1.
* Reference -- ``core.volume.reference.render_reference``: the exact CPU ray caster (thesis 3.1,
  appendix B), DVR only; no GL.
* VF-Ray -- ``core.render.vfray`` (thesis 3.1, appendix B): exact ray casting in GL compute
  shaders, DVR; GL 4.3 compute shaders + storage buffers (``vfray.GL_REQUIRES``).
* RPTINT -- ``core.render.rptint`` (thesis 3.2): regular grids only (``grids=True``: it is given
  the normalised RegularVolume, never tetrahedra); DVR, iso, DVR + iso; clipping box and plane
  (``options``); GL 4.1, no geometry shader.

A new renderer is one entry in :func:`_algorithms`, appended at the end (the position is the
number saved in .blend files), e.g.
``Algorithm("VFRAY", "VF-Ray", "...", adapter, ("dvr",), (), vfray.GL_REQUIRES)`` with
``GL_REQUIRES = core.gpu.requires(430, "compute_shaders", "storage_buffers")`` in its module.
GL work runs inside ``core.gpu.gl_scope`` (Blender's own GL context is current again after it).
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
    requires: object = None  # core.gpu.GLRequirement; None: runs without OpenGL
    early_termination: bool = False  # it takes max_opacity (a ray stops at that opacity)
    grids: bool = False  # renders a normalised RegularVolume as it is (not tetrahedra)
    options: tuple = ()  # further keyword options its render takes (e.g. "clip_box")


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


def release_session(session: dict, names=("hapt", "rptint", "vfray")) -> None:
    """Release the GPU resources kept in a session (see :func:`render`)."""
    for name in names:
        r = session.pop(name, None)
        session.pop(f"{name}_scalars", None)
        session.pop(f"{name}_pixels", None)
        if r is not None:
            with _core("gpu").gl_scope():
                r.release()


def _rptint_adapter(rptint):
    def render(volume, camera, tf, *, mode, iso, integration, sort, session=None, clip_box=None,
               clip_plane=None):
        kw = dict(mode=mode, iso=list(iso) if mode != "dvr" else (), integration=integration,
                  clip_box=clip_box, clip_plane=clip_plane)
        if session is None:
            return rptint.render_rptint(volume, camera, tf, **kw)
        # one RptintRenderer per loaded grid (the scalar texture stays on the GPU); a time step of
        # a series on the grid only replaces the scalars (thesis 3.2; 3.4, time-varying data)
        r = session.get("rptint")
        pixels = rptint.image_reserve(camera)
        if r is not None and (not r.volume.same_grid(volume) or session.get("rptint_pixels", 0) < pixels):
            release_session(session, ("rptint",))
            r = None
        if r is None:
            r = session["rptint"] = rptint.RptintRenderer(volume, max_image_pixels=pixels)
            session["rptint_pixels"] = pixels
            session["rptint_scalars"] = volume.scalars
        elif session.get("rptint_scalars") is not volume.scalars or r.scalar_range != tuple(volume.scalar_range):
            r.set_scalars(volume.scalars, volume.scalar_range)
            session["rptint_scalars"] = volume.scalars
        return r.render(camera, tf, **kw)

    return render


def _ptint_adapter(render_ptint, variant):
    def render(volume, camera, tf, *, mode, iso, integration, sort, session=None):
        kw = {}
        if variant == "iptint":
            kw = {"iso": list(iso), "iso_units": "data", "iso_only": mode == "iso"}
        return render_ptint(volume, camera, tf, variant=variant, sort=sort, **kw)

    return render


def _vfray_adapter(vfray):
    def render(volume, camera, tf, *, mode, iso, integration, sort, session=None,
               max_opacity=vfray.DEFAULT_MAX_OPACITY):
        if session is None:
            return vfray.render_vfray(volume, camera, tf, max_opacity=max_opacity)
        # one renderer per loaded volume: a time step on the same mesh replaces only the scalars
        session["vfray"] = vfray.reuse_renderer(session.get("vfray"), volume, camera)
        return session["vfray"].render(camera, tf, max_opacity=max_opacity)

    return render


def _reference_adapter(render_reference):
    def render(volume, camera, tf, *, mode, iso, integration, sort, session=None):
        t0 = time.perf_counter()
        image = render_reference(volume, camera, tf)
        return image, {"frame_ms": (time.perf_counter() - t0) * 1e3}

    return render


def _algorithms() -> list[Algorithm]:
    hapt = _core("render.hapt")
    ptint = _core("render.ptint")
    rptint = _core("render.rptint")
    render_reference = _core("volume.reference").render_reference
    vfray = _core("render.vfray")
    return [  # append new renderers at the end: the position is the enum number saved in files
        Algorithm("HAPT", "HAPT", "Hardware-Assisted Projected Tetrahedra (thesis 3.4): "
                  "volume, iso-surfaces or both", _hapt_adapter(hapt),
                  ("dvr", "iso", "dvr+iso"), ("psi", "average"), hapt.GL_REQUIRES["attributes"]),
        Algorithm("PTINT", "PTINT", "Projected Tetrahedra with partial pre-integration in two "
                  "fragment steps (thesis 3.3, appendix D)", _ptint_adapter(ptint.render_ptint, "ptint"),
                  ("dvr",), (), ptint.GL_REQUIRES),
        Algorithm("IPTINT", "IPTINT", "PTINT with per-fragment lit iso-surfaces (thesis 3.3): "
                  "iso-surfaces, alone or in the volume", _ptint_adapter(ptint.render_ptint, "iptint"),
                  ("iso", "dvr+iso"), (), ptint.GL_REQUIRES),
        Algorithm("PT", "PT", "Projected Tetrahedra with averaged colours (appendix C, the "
                  "thesis's Basic)", _ptint_adapter(ptint.render_ptint, "pt"), ("dvr",), (),
                  ptint.GL_REQUIRES),
        Algorithm("REFERENCE", "Reference", "Exact CPU ray caster (thesis 3.1, appendix B); slow, "
                  "volume only", _reference_adapter(render_reference), ("dvr",), ()),
        Algorithm("VFRAY", "VF-Ray", "Visible-Face Driven Ray Casting in compute shaders (thesis "
                  "3.1): exact, volume only", _vfray_adapter(vfray), ("dvr",), (), vfray.GL_REQUIRES,
                  early_termination=True),
        Algorithm("RPTINT", "RPTINT", "Regular grids (thesis 3.2): the five tetrahedra of each cell "
                  "placed from its indices, no tetrahedra stored; volume, lit iso-surfaces, clipping",
                  _rptint_adapter(rptint), ("dvr", "iso", "dvr+iso"), ("psi", "average"),
                  rptint.GL_REQUIRES, grids=True, options=("clip_box", "clip_plane")),
    ]


ALGORITHMS: list[Algorithm] = _algorithms()
BY_ID = {a.id: a for a in ALGORITHMS}
#: enum number of each algorithm (its position: stable while new ones are appended)
NUMBERS = {a.id: i for i, a in enumerate(ALGORITHMS)}

_MODE_NAMES = {"dvr": "Volume", "iso": "Iso-Surfaces", "dvr+iso": "Volume + Iso"}

#: (capabilities or None, why there are none), found once: the context is one per process
_CONTEXT_STATE: list = []
#: EnumProperty items per availability (kept alive here: Blender needs the strings to outlive
#: the callback)
_ENUM_CACHE: dict = {}


def _context_capabilities():
    """(GLCapabilities of the process's context, None) or (None, why there is no context)."""
    if not _CONTEXT_STATE:
        gpu = _core("gpu")
        try:
            _CONTEXT_STATE.append((gpu.capabilities(), None))
        except gpu.GLContextError as exc:
            _CONTEXT_STATE.append((None, f"no OpenGL context ({exc})"))
    return _CONTEXT_STATE[0]


def availability(caps=None, no_context: str | None = None) -> list[tuple[Algorithm, str | None]]:
    """Each algorithm with None (it runs here) or the reason it cannot run on the context.

    ``caps``: a ``core.gpu.GLCapabilities`` to judge against (default: the process's context,
    created on first use); ``no_context``: the reason to give when there is no context."""
    if caps is None and no_context is None:
        caps, no_context = _context_capabilities()
    out = []
    for a in ALGORITHMS:
        if a.requires is None:
            reason = None
        elif caps is None:
            reason = f"needs {a.requires.text}; {no_context}"
        else:
            reason = a.requires.unmet(caps)
        out.append((a, reason))
    return out


def chosen(settings) -> str:
    """The algorithm id a settings block holds, also when this context cannot run it (the enum
    lists only runnable algorithms, so ``settings.algorithm`` then reads ''): the stored number
    is the algorithm's position in :data:`ALGORITHMS`."""
    value = settings.algorithm
    if value:
        return value
    number = settings.get("algorithm")
    if isinstance(number, int) and 0 <= number < len(ALGORITHMS):
        return ALGORITHMS[number].id
    return value


def enum_items(caps=None) -> list[tuple]:
    """EnumProperty items of the algorithms that run on the context (id, label, description,
    number)."""
    runs = tuple(a.id for a, reason in availability(caps) if reason is None)
    if runs not in _ENUM_CACHE:
        _ENUM_CACHE[runs] = [(BY_ID[i].id, BY_ID[i].label, BY_ID[i].description, NUMBERS[i])
                             for i in runs]
    return _ENUM_CACHE[runs]


def render(algorithm_id: str, volume, camera, tf, *, mode="dvr", iso=(), integration="psi",
           sort="centroid", session: dict | None = None, max_opacity: float | None = None, **options):
    """Render with the named algorithm; ``iso`` = ``[(value in data units, (r, g, b, a)), ...]``;
    ``options`` (e.g. ``clip_box``) go to the algorithms that take them (``Algorithm.options``).

    ``session``: a dict owned by the caller (one per loaded volume) in which a renderer may keep
    its GPU resources between frames; free them with :func:`release_session`. ``max_opacity``:
    the early ray termination threshold of the algorithms that have it (``early_termination``;
    None: their default, 1: off).
    Returns ``(image, timings)``. Raises ValueError for an algorithm that does not exist or a
    mode it does not render (the message says what to choose instead).
    """
    algo = BY_ID.get(algorithm_id)
    runs = {a.id: reason for a, reason in availability()}
    if algo is None:
        raise ValueError(f"renderer {algorithm_id!r} is not available; available: "
                         f"{', '.join(i for i, r in runs.items() if r is None) or 'none'}")
    if runs[algo.id] is not None:
        raise ValueError(f"{algo.label} cannot run here: it {runs[algo.id]}")
    if mode not in algo.modes:
        can = ", ".join(_MODE_NAMES[m] for m in algo.modes)
        others = [a.label for a in ALGORITHMS if mode in a.modes]
        raise ValueError(f"{algo.label} cannot show {_MODE_NAMES.get(mode, mode)} (it shows: {can})"
                         + (f"; use {' or '.join(others)}" if others else ""))
    if algo.integrations and integration not in algo.integrations:
        raise ValueError(f"{algo.label} has no {integration!r} integration")
    extra = {k: v for k, v in options.items() if k in algo.options}
    # early ray termination: only for the algorithms that have it (the others ignore the setting)
    if algo.early_termination and max_opacity:
        extra["max_opacity"] = float(max_opacity)
    if algo.requires is None:
        return algo.render(volume, camera, tf, mode=mode, iso=iso, integration=integration,
                           sort=sort, session=session, **extra)
    with _core("gpu").gl_scope():
        return algo.render(volume, camera, tf, mode=mode, iso=iso, integration=integration,
                           sort=sort, session=session, **extra)
