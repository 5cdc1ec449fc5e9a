"""Small shared helpers for the add-on (names of the extension package, register helpers)."""
from __future__ import annotations

import bpy

#: The extension's package (e.g. ``bl_ext.user_default.volsample``), the key of its preferences.
EXTENSION_PACKAGE = __package__.rpartition(".")[0]


def preferences():
    """The add-on's preferences (``VOLSAMPLE_AddonPreferences``)."""
    return bpy.context.preferences.addons[EXTENSION_PACKAGE].preferences


def register_classes(classes):
    for cls in classes:
        bpy.utils.register_class(cls)


def unregister_classes(classes):
    for cls in reversed(classes):
        bpy.utils.unregister_class(cls)
