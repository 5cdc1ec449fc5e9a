"""Everything that touches bpy. Thin: gathers inputs, calls ``core``, writes results back.

``register()`` / ``unregister()`` walk :data:`MODULE_NAMES` in order (and back).
"""
from __future__ import annotations

from .utils import ModuleList

#: Sub-modules with register()/unregister(), in registration order.
MODULE_NAMES = ("preferences", "operators_gl", "panels", "similarity", "volume")
_MODULES = ModuleList(__name__, MODULE_NAMES)


def register():
    _MODULES.register()


def unregister():
    _MODULES.unregister()
