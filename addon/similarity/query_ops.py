"""Show Similarity and Select Similar Regions: the SAMPLE dual-space queries (thesis 4.1 eq 4.5, 5.2).

Show Similarity colours every vertex by its dual distance to the exemplar (blue = most similar, red
= least; by rank or linearly, ``core.sample.query.distance_colours``); Select Similar selects the
non-overlapping similar regions (their centres or every vertex of each).
"""
from __future__ import annotations

import time

import numpy as np

import bpy

from .. import bridge
from .common import (SIMILARITY_ATTRIBUTE, Gathered, TargetOptions, poll_mesh, run, writing)


def show_attribute_colours(context):
    """Switch the 3D views of the current screen to attribute colours (no viewport: nothing)."""
    screen = getattr(context, "screen", None)
    if screen is None:
        return 0
    n = 0
    for area in screen.areas:
        if area.type == "VIEW_3D":
            for space in area.spaces:
                if space.type == "VIEW_3D":
                    if space.shading.type not in {"SOLID", "WIREFRAME"}:
                        space.shading.type = "SOLID"
                    space.shading.color_type = "VERTEX"
                    n += 1
    return n



# ---------------------------------------------------------------------- show similarity
class VOLSAMPLE_OT_similarity_show(bpy.types.Operator):
    """Colour the mesh by dual distance to the active vertex: blue = most similar, red = least"""

    bl_idname = "volsample.similarity_show"
    bl_label = "Show Similarity"
    bl_options = {"REGISTER", "UNDO"}

    colour_mode: bpy.props.EnumProperty(
        name="Colouring", description="How dual distances become colours", items=[("rank", "By Order", "Colour by the order of the dual distances "
                                  "(thesis 5.2)"),
                                 ("linear", "Linear", "Colour linearly from the smallest to the "
                                  "largest distance")], default="rank")

    @classmethod
    def poll(cls, context):
        return poll_mesh(cls, context)

    def execute(self, context):
        def body(active, work):
            from ...core.sample.query import distance_colours, dual_distances

            t0 = time.perf_counter()
            g = Gathered(context, active, work)
            rgb = distance_colours(dual_distances(g.space, g.centre), mode=self.colour_mode)
            rgba = np.concatenate([g.to_caller(rgb, fill=0.5), np.ones((len(g.selection), 1))], axis=1)
            with writing(work):
                bridge.set_point_colours(g.mesh, SIMILARITY_ATTRIBUTE, rgba)
            views = show_attribute_colours(context)
            self.report({"INFO"}, f"Similarity to vertex {g.centre_caller} in attribute "
                                  f"{SIMILARITY_ATTRIBUTE!r} ({time.perf_counter() - t0:.2f} s"
                                  f"{'' if views else ', no 3D view to switch'})")
            return {"FINISHED"}
        return run(self, context, body)


# ---------------------------------------------------------------------- select similar
class VOLSAMPLE_OT_select_similar(TargetOptions, bpy.types.Operator):
    """Select the regions similar to the active vertex's region (SAMPLE dual neighbours whose
    regions do not overlap)"""

    bl_idname = "volsample.select_similar"
    bl_label = "Select Similar Regions"
    bl_options = {"REGISTER", "UNDO"}

    select: bpy.props.EnumProperty(
        name="Select", description="What is selected of each similar region", items=[("CENTRES", "Centres", "Select the centre vertex of each region"),
                              ("REGIONS", "Regions", "Select every vertex of each region")],
        default="CENTRES")
    extend: bpy.props.BoolProperty(name="Extend", description="Keep the exemplar and the current "
                                   "selection", default=True)

    @classmethod
    def poll(cls, context):
        return poll_mesh(cls, context)

    def draw(self, context):
        layout = self.layout
        self.draw_targets(layout)
        layout.prop(self, "select", expand=True)
        layout.prop(self, "extend")

    def execute(self, context):
        def body(active, work):
            from ...core.sample.propagate import exemplar_region, vertex_adjacency

            g = Gathered(context, active, work)
            found, radius = self.find_targets(g)
            centres = np.concatenate([[g.centre], found.centres])
            if self.select == "CENTRES":
                chosen = centres
            else:
                adjacency = vertex_adjacency(g.space.faces, len(g.space.vertices))
                chosen = np.concatenate([exemplar_region(g.space, c, radius=radius,
                                                         adjacency=adjacency).vertices
                                         for c in centres])
            sel = g.caller_mask(chosen)
            if self.extend:
                sel |= g.selection
            with writing(work):
                bridge.set_vertex_selection(g.mesh, sel)
            self.report({"INFO"}, f"{len(found)} similar region{'s' if len(found) != 1 else ''} "
                                  f"found ({int(sel.sum())} vertices selected)")
            return {"FINISHED"}
        return run(self, context, body)


CLASSES = (VOLSAMPLE_OT_similarity_show, VOLSAMPLE_OT_select_similar)

