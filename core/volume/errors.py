"""The error of bad volume input, in a module of its own so that every module of ``core.volume``
(the model, the tetrahedralization, the readers) can raise it without importing each other."""
from __future__ import annotations


class VolumeError(ValueError):
    """Bad volume input. The message names the file (when there is one) and what is wrong."""
