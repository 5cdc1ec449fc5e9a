"""Everything that touches bpy. Thin: gathers inputs, calls ``core``, writes results back.

``register()`` / ``unregister()`` walk :data:`MODULE_NAMES` in order (and back): each module
declares what it adds to Blender (``CLASSES``, ``PROPERTIES``, ``HANDLERS``, ``MENUS``, optional
``on_register`` / ``on_unregister`` hooks) and :class:`.utils.ModuleList` registers it.
"""
from __future__ import annotations

from .utils import ModuleList

#: Sub-modules and sub-packages, in registration order.
MODULE_NAMES = ("preferences", "operators_gl", "panels", "similarity", "volume")
MODULES = ModuleList(__name__, MODULE_NAMES)


def register():
    MODULES.register()


def unregister():
    MODULES.unregister()
