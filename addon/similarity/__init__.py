"""SAMPLE similarity editing in Blender (thesis chapter 4): build the dual space, show it, select
similar regions, propagate UVs, colours, weights and edits.  Algorithms live in ``core.sample``."""
from __future__ import annotations

import importlib

#: Sub-modules in registration order (cache first: the operators use its object properties).
SUBMODULES = ("cache", "build_op", "operators", "panels", "menus")


def _modules():
    return [importlib.import_module(f".{name}", __name__) for name in SUBMODULES]


def __getattr__(name):
    if name == "CLASSES":  # every class the package registers (the extension tests read this)
        return tuple(cls for mod in _modules() for cls in getattr(mod, "CLASSES", ()))
    raise AttributeError(name)


def register():
    for mod in _modules():
        mod.register()


def unregister():
    for mod in reversed(_modules()):
        mod.unregister()
