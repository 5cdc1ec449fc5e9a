"""Menu entries (Select > Select Similar Regions, Mesh > Similarity) and keymap entries."""
from __future__ import annotations

import bpy



class VOLSAMPLE_MT_similarity(bpy.types.Menu):
    bl_idname = "VOLSAMPLE_MT_similarity"
    bl_label = "Similarity (VolSample)"

    def draw(self, context):
        layout = self.layout
        layout.operator("volsample.similarity_build")
        layout.operator("volsample.similarity_show")
        layout.operator("volsample.select_similar")
        layout.separator()
        layout.operator("volsample.propagate_uv")
        layout.operator("volsample.propagate_attribute")
        layout.separator()
        layout.operator("volsample.edit_begin")
        layout.operator("volsample.propagate_edit")
        layout.operator("volsample.crater")


def _select_menu(self, context):
    self.layout.separator()
    self.layout.operator("volsample.select_similar", text="Select Similar Regions")


def _mesh_menu(self, context):
    self.layout.separator()
    self.layout.menu(VOLSAMPLE_MT_similarity.bl_idname)


CLASSES = (VOLSAMPLE_MT_similarity,)
MENUS = ((bpy.types.VIEW3D_MT_select_edit_mesh, _select_menu), (bpy.types.VIEW3D_MT_edit_mesh, _mesh_menu))
_keymaps = []


def on_register():
    """Shift+Alt+G: Select Similar Regions; Ctrl+Shift+Alt+G: the Similarity menu (Mesh keymap)."""
    kc = bpy.context.window_manager.keyconfigs.addon if bpy.context.window_manager else None
    if kc is not None:  # None in some background sessions
        km = kc.keymaps.new(name="Mesh", space_type="EMPTY")
        kmi = km.keymap_items.new("volsample.select_similar", "G", "PRESS", shift=True, alt=True)
        _keymaps.append((km, kmi))
        kmi = km.keymap_items.new("wm.call_menu", "G", "PRESS", shift=True, alt=True, ctrl=True)
        kmi.properties.name = VOLSAMPLE_MT_similarity.bl_idname
        _keymaps.append((km, kmi))


def on_unregister():
    for km, kmi in _keymaps:
        try:
            km.keymap_items.remove(kmi)
        except (ReferenceError, RuntimeError):
            pass
    _keymaps.clear()
