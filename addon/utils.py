"""Small shared helpers for the add-on (names of the extension package, register helpers)."""
from __future__ import annotations

import importlib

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


class ModuleList:
    """Sub-modules of ``package`` with register()/unregister(), registered in the given order and
    unregistered in reverse (the add-on and each feature package use one)."""

    def __init__(self, package: str, names):
        self.package, self.names = package, tuple(names)

    def modules(self):
        return [importlib.import_module(f".{name}", self.package) for name in self.names]

    def classes(self) -> tuple:
        """Every class the sub-modules register (their ``CLASSES``), in registration order."""
        return tuple(cls for mod in self.modules() for cls in getattr(mod, "CLASSES", ()))

    def register(self):
        for mod in self.modules():
            mod.register()

    def unregister(self):
        for mod in reversed(self.modules()):
            mod.unregister()
