"""SAMPLE similarity editing in Blender (thesis chapter 4): build the dual space, show it, select
similar regions, propagate UVs, colours, weights and edits.  Algorithms live in ``core.sample``."""
from __future__ import annotations

from ..utils import ModuleList

#: Sub-modules in registration order (cache first: the operators use its object properties).
SUBMODULES = ("cache", "build_op", "query_ops", "uv_op", "edit_ops", "attribute_op", "panels",
              "menus")
MODULES = ModuleList(__name__, SUBMODULES)


def __getattr__(name):
    if name == "CLASSES":  # every class the package registers (the extension tests read this)
        return MODULES.classes()
    raise AttributeError(name)
