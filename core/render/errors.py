"""The error every GPU renderer raises for bad arguments (mode, iso-values, sort, budget...).

Each renderer has its own subclass (``HaptError``, ``PtintError``, ...) so a caller can tell
them apart, and catches :class:`RenderError` to handle any of them (the command line turns it
into a one-line error naming the file).
"""
from __future__ import annotations


class RenderError(ValueError):
    """Bad renderer arguments; the message says which and why."""
