"""Volume import and preview (issue 8): File > Import > VolSample Volume, the Volume Preview panel
(sidebar tab "VolSample" and Object properties), Render Preview / Render Animation operators,
live re-render and the frame-change handler for time series.

Modules, registered in this order (and unregistered in reverse):

* :mod:`.properties` -- the per-object settings (``Object.volsample_volume``), which also keep
  the link to the data (path + load options), so a saved .blend can reload it;
* :mod:`.data_cache` -- the in-memory cache object -> loaded core volume (lazily reloaded);
* :mod:`.import_op` -- ``volsample.volume_import`` and the reload operator;
* :mod:`.preview` -- rendering a preview into the image named after the object (the camera
  gathered from Blender, composed by ``core.volume.view``), ``volsample.preview_render``, and the
  preview image packed into the .blend when it is saved;
* :mod:`.live` -- live re-render (debounced) and the frame-change handler for time series;
* :mod:`.animation` -- ``volsample.preview_render_animation``;
* :mod:`.tf_operators` -- the transfer-function preset and Make Single User operators;
* :mod:`.panels` -- the Volume Preview panels.
"""
from __future__ import annotations

from ..utils import ModuleList

MODULE_NAMES = ("properties", "data_cache", "import_op", "preview", "live", "animation",
                "tf_operators", "panels")
MODULES = ModuleList(__name__, MODULE_NAMES)

#: All classes of the sub-modules, in registration order (the add-on's registration checks walk
#: each module's ``CLASSES``).
CLASSES = MODULES.classes()
