"""Volume import and preview (issue 8): File > Import > VolSample Volume, the Volume Preview panel
(sidebar tab "VolSample" and Object properties), Render Preview / Render Animation operators,
live re-render and the frame-change handler for time series.

Modules, registered in this order (and unregistered in reverse):

* :mod:`.properties` -- the per-object settings (``Object.volsample_volume``), which also keep
  the link to the data (path + load options), so a saved .blend can reload it;
* :mod:`.data_cache` -- the in-memory cache object -> loaded core volume (lazily reloaded);
* :mod:`.import_op` -- ``volsample.volume_import`` and the reload operator;
* :mod:`.preview` -- ``volsample.preview_render``, ``volsample.preview_render_animation``, the
  transfer-function preset operator, live re-render and the frame-change handler;
* :mod:`.panels` -- the Volume Preview panels.
"""
from __future__ import annotations

from ..utils import ModuleList

MODULE_NAMES = ("properties", "data_cache", "import_op", "preview", "panels")
_MODULES = ModuleList(__name__, MODULE_NAMES)

#: All classes of the sub-modules, in registration order (the add-on's registration checks walk
#: each module's ``CLASSES``).
CLASSES = _MODULES.classes()


def register():
    _MODULES.register()


def unregister():
    _MODULES.unregister()
