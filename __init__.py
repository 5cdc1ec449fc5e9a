# SPDX-License-Identifier: GPL-3.0-or-later
"""VolSample Blender extension: registers what ``addon/`` defines (and nothing else)."""


def register():
    from .addon import register as _register

    _register()


def unregister():
    from .addon import unregister as _unregister

    _unregister()
