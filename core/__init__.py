"""VolSample core: the algorithms (volume rendering, SAMPLE). Never imports bpy.

Importable as a top-level package from the repository root (``python -m core.volume``)
and as a subpackage of the Blender extension, so every import inside is relative.
"""
