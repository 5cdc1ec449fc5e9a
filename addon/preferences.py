"""Add-on preferences: default render resolution and where caches live."""
from __future__ import annotations

import os

import bpy

from .utils import EXTENSION_PACKAGE, register_classes, unregister_classes


class VOLSAMPLE_AddonPreferences(bpy.types.AddonPreferences):
    bl_idname = EXTENSION_PACKAGE

    render_resolution: bpy.props.IntProperty(
        name="Default Resolution",
        description="Default width and height in pixels of volume previews",
        default=512, min=16, max=8192, subtype="PIXEL",
    )
    cache_directory: bpy.props.StringProperty(
        name="Cache Directory",
        description="Folder for cached data (similarity spaces, converted volumes). "
                    "Empty: the extension's own user folder",
        default="", subtype="DIR_PATH",
    )

    def draw(self, context):
        layout = self.layout
        layout.use_property_split = True
        layout.prop(self, "render_resolution")
        layout.prop(self, "cache_directory")
        layout.label(text=f"In use: {cache_directory()}", icon="FILE_FOLDER")


def cache_directory() -> str:
    """The cache folder in use (created if missing)."""
    prefs = bpy.context.preferences.addons[EXTENSION_PACKAGE].preferences
    path = bpy.path.abspath(prefs.cache_directory) if prefs.cache_directory else ""
    if not path:
        path = bpy.utils.extension_path_user(EXTENSION_PACKAGE, path="cache", create=True)
    os.makedirs(path, exist_ok=True)
    return path


CLASSES = (VOLSAMPLE_AddonPreferences,)


def register():
    register_classes(CLASSES)


def unregister():
    unregister_classes(CLASSES)
