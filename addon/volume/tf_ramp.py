"""The transfer function as a Blender colour ramp (thesis 2.1: C(s) and the opacity behind tau(s)).

A ColorRamp must live in an ID, so each volume object owns a hidden BLEND texture
(``.VolSample TF <object>``, ``use_color_ramp``) referenced by ``settings.tf_texture`` and drawn
with ``layout.template_color_ramp``. The 256-entry table of
:class:`core.volume.transfer_function.TransferFunction` is the ramp evaluated at ``i / 255``
(ramp colour = emission colour, ramp alpha = opacity of a slab of ``unit_distance``).

A preset (256 entries) is put into the ramp as at most 32 stops (Blender's limit), chosen by
``core.volume.ramp_fit`` (exact for the piecewise-linear presets of the core).
"""
from __future__ import annotations

import numpy as np

import bpy

TF_SIZE = 256


def texture_name(obj) -> str:
    return f".VolSample TF {obj.name}"


def ensure_texture(obj, preset: str | None = "hapt") -> bpy.types.Texture:
    """The object's transfer-function texture, created (with ``preset``) if missing."""
    settings = obj.volsample_volume
    tex = settings.tf_texture
    if tex is None:
        tex = bpy.data.textures.new(texture_name(obj), type="BLEND")
        tex.use_color_ramp = True
        settings.tf_texture = tex
        if preset:
            set_ramp_table(tex.color_ramp, preset_table(preset))
    elif not tex.use_color_ramp:
        tex.use_color_ramp = True
    return tex


def objects_sharing(obj) -> list:
    """Other volume objects whose transfer function is the same texture as ``obj``'s (a duplicated
    object shares it, as duplicates share materials)."""
    tex = obj.volsample_volume.tf_texture
    if tex is None:
        return []
    return [o for o in bpy.data.objects
            if o is not obj and getattr(o, "volsample_volume", None) is not None
            and o.volsample_volume.tf_texture == tex]


def make_single_user(obj) -> bpy.types.Texture:
    """Give ``obj`` its own copy of a shared transfer-function texture (named after it)."""
    tex = obj.volsample_volume.tf_texture
    copy = tex.copy()
    copy.name = texture_name(obj)
    obj.volsample_volume.tf_texture = copy
    return copy


def ramp_table(ramp: bpy.types.ColorRamp) -> np.ndarray:
    """(256, 4) float32: the ramp evaluated at ``i / 255`` (clipped to [0, 1])."""
    table = np.array([ramp.evaluate(i / (TF_SIZE - 1)) for i in range(TF_SIZE)], dtype=np.float64)
    return np.clip(table, 0.0, 1.0).astype(np.float32)


def preset_table(name: str) -> np.ndarray:
    from ...core.volume.transfer_function import TransferFunction

    return np.asarray(TransferFunction.preset(name).rgba, dtype=np.float32)


def set_ramp_table(ramp: bpy.types.ColorRamp, table: np.ndarray) -> None:
    """Replace the ramp's stops by a piecewise-linear fit of ``table`` (256, 4)
    (``core.volume.ramp_fit.ramp_stops``), linear RGB interpolation."""
    from ...core.volume.ramp_fit import MAX_STOPS, ramp_stops

    positions, colours = ramp_stops(table, MAX_STOPS)
    ramp.color_mode = "RGB"
    ramp.interpolation = "LINEAR"
    elems = ramp.elements
    while len(elems) > 1:
        elems.remove(elems[-1])
    first = elems[0]
    first.position = float(positions[0])
    first.color = tuple(colours[0])
    for position, colour in zip(positions[1:], colours[1:]):
        e = elems.new(float(position))
        e.color = tuple(colour)


def transfer_function(settings):
    """The core TransferFunction of an object's settings (ramp + unit distance + opacity scale)."""
    from ...core.volume.transfer_function import TransferFunction

    tex = settings.tf_texture
    if tex is None or not tex.use_color_ramp or tex.color_ramp is None:
        rgba = preset_table("hapt")
    else:
        rgba = ramp_table(tex.color_ramp)
    return TransferFunction(rgba, unit_distance=float(settings.unit_distance),
                            opacity_scale=float(settings.opacity_scale))
