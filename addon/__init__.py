"""Everything that touches bpy. Thin: gathers inputs, calls ``core``, writes results back.

``register()`` / ``unregister()`` walk :data:`MODULES` in order (and back).
"""
from __future__ import annotations

import importlib

#: Sub-modules with register()/unregister(), in registration order.
MODULE_NAMES = ("preferences", "operators_gl", "panels", "similarity", "volume")


def _modules():
    return [importlib.import_module(f".{name}", __name__) for name in MODULE_NAMES]


def register():
    for mod in _modules():
        mod.register()


def unregister():
    for mod in reversed(_modules()):
        mod.unregister()
