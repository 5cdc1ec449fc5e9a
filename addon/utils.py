"""Small shared helpers for the add-on (names of the extension package, registration).

Registration is declarative: a module lists what it adds to Blender and :class:`ModuleList`
registers it (in order) and removes it (in reverse), so no module repeats register()/unregister()
boilerplate and nothing is left behind by an unregister:

* ``CLASSES`` -- classes for ``bpy.utils.register_classes_factory`` (operators, panels,
  property groups, menus, file handlers...);
* ``PROPERTIES`` -- ``(bpy type, attribute, bpy.props definition)``: e.g. the PointerProperty that
  puts a PropertyGroup on ``bpy.types.Object`` (set after the classes, deleted before them);
* ``HANDLERS`` -- ``(name in bpy.app.handlers, function)``: appended once, removed on unregister;
* ``MENUS`` -- ``(menu type, draw function)``: appended to the menu, removed on unregister;
* ``on_register()`` / ``on_unregister()`` -- optional hooks for the rest (keymaps, timers,
  caches to release), called after everything else is registered / before anything is removed.

A sub-package is an entry of its parent's list; it has a ``MODULES`` ModuleList of its own.
"""
from __future__ import annotations

import importlib

import bpy

#: The extension's package (e.g. ``bl_ext.user_default.volsample``), the key of its preferences.
EXTENSION_PACKAGE = __package__.rpartition(".")[0]


def preferences():
    """The add-on's preferences (``VOLSAMPLE_AddonPreferences``)."""
    return bpy.context.preferences.addons[EXTENSION_PACKAGE].preferences


def register_module(mod) -> None:
    """Register what ``mod`` declares (module docstring), in order."""
    if hasattr(mod, "register") or hasattr(mod, "unregister"):  # it would never be called
        raise RuntimeError(f"{mod.__name__} defines register()/unregister(): declare CLASSES, "
                           "PROPERTIES, HANDLERS, MENUS or on_register()/on_unregister() instead "
                           "(addon/utils.py)")
    register_classes, _ = bpy.utils.register_classes_factory(getattr(mod, "CLASSES", ()))
    register_classes()
    for owner, attribute, prop in getattr(mod, "PROPERTIES", ()):
        setattr(owner, attribute, prop)
    for name, fn in getattr(mod, "HANDLERS", ()):
        handlers = getattr(bpy.app.handlers, name)
        if fn not in handlers:
            handlers.append(fn)
    for menu, draw in getattr(mod, "MENUS", ()):
        menu.append(draw)
    hook = getattr(mod, "on_register", None)
    if hook is not None:
        hook()


def unregister_module(mod) -> None:
    """Remove what :func:`register_module` added, in reverse order."""
    hook = getattr(mod, "on_unregister", None)
    if hook is not None:
        hook()
    for menu, draw in reversed(getattr(mod, "MENUS", ())):
        menu.remove(draw)
    for name, fn in reversed(getattr(mod, "HANDLERS", ())):
        handlers = getattr(bpy.app.handlers, name)
        while fn in handlers:
            handlers.remove(fn)
    for owner, attribute, _prop in reversed(getattr(mod, "PROPERTIES", ())):
        if hasattr(owner, attribute):
            delattr(owner, attribute)
    _, unregister_classes = bpy.utils.register_classes_factory(getattr(mod, "CLASSES", ()))
    unregister_classes()


class ModuleList:
    """Sub-modules of ``package`` registered in the given order (:func:`register_module`, or the
    sub-package's own ``MODULES``) and unregistered in reverse."""

    def __init__(self, package: str, names):
        self.package, self.names = package, tuple(names)

    def modules(self):
        return [importlib.import_module(f".{name}", self.package) for name in self.names]

    def _entries(self):
        """(module, its sub-package ModuleList or None) in registration order."""
        for mod in self.modules():
            sub = getattr(mod, "MODULES", None)
            yield mod, (sub if isinstance(sub, ModuleList) else None)

    def declared(self, kind: str) -> tuple:
        """Every entry of ``kind`` ("CLASSES", "PROPERTIES", "HANDLERS", "MENUS") the modules and
        sub-packages declare, in registration order."""
        out = []
        for mod, sub in self._entries():
            out += sub.declared(kind) if sub is not None else getattr(mod, kind, ())
        return tuple(out)

    def classes(self) -> tuple:
        """Every class the modules register, in registration order."""
        return self.declared("CLASSES")

    def register(self):
        for mod, sub in self._entries():
            if sub is not None:
                sub.register()
            else:
                register_module(mod)

    def unregister(self):
        for mod, sub in reversed(list(self._entries())):
            if sub is not None:
                sub.unregister()
            else:
                unregister_module(mod)
