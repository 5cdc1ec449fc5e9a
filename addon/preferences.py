"""Add-on preferences: default render resolution, where caches live and where similarity spaces go.

The cache folder holds what VolSample derives and keeps on disk: the similarity spaces
(``similarity/cache.py``). Volumes are not cached on disk: their arrays live in memory and are
reloaded from the original file (``volume/data_cache.py``); a preview travels inside the .blend
(``volume/preview.py``)."""
from __future__ import annotations

import os

import bpy

from .utils import EXTENSION_PACKAGE


class VOLSAMPLE_AddonPreferences(bpy.types.AddonPreferences):
    bl_idname = EXTENSION_PACKAGE

    render_resolution: bpy.props.IntProperty(
        name="Default Resolution",
        description="Default width and height in pixels of volume previews",
        default=512, min=16, max=8192, subtype="PIXEL",
    )
    cache_directory: bpy.props.StringProperty(
        name="Cache Directory",
        description="Folder for VolSample's cached data: the similarity spaces (when Similarity "
                    "Spaces is Cache Folder). Empty: the extension's own user folder",
        default="", subtype="DIR_PATH",
    )
    similarity_storage: bpy.props.EnumProperty(
        name="Similarity Spaces",
        description="Where Build Similarity Space keeps the dual space of a mesh on disk",
        items=[("CACHE", "Cache Folder", "In the cache directory, found again by the mesh's "
                "geometry from any .blend on this computer; written right after the build"),
               ("SIDECAR", "Beside the .blend", "In a <file>.volsample folder next to the .blend, "
                "travelling with the project folder; written after the build once the .blend "
                "has a file, and on every save")],
        default="CACHE",
    )

    def draw(self, context):
        layout = self.layout
        layout.use_property_split = True
        layout.prop(self, "render_resolution")
        layout.prop(self, "cache_directory")
        layout.label(text=f"In use: {cache_directory(create=False)}", icon="FILE_FOLDER")
        layout.prop(self, "similarity_storage")


def cache_directory(create: bool = True) -> str:
    """The cache folder in use: the preference, or the extension's user folder ``cache`` when it is
    empty.  Created when ``create`` (drawing the preferences does not create it)."""
    prefs = bpy.context.preferences.addons[EXTENSION_PACKAGE].preferences
    path = bpy.path.abspath(prefs.cache_directory) if prefs.cache_directory else ""
    if not path:
        path = bpy.utils.extension_path_user(EXTENSION_PACKAGE, path="cache", create=create)
    elif create:
        os.makedirs(path, exist_ok=True)
    return path


CLASSES = (VOLSAMPLE_AddonPreferences,)

