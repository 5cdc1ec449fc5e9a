"""Propagate UVs: the exemplar's parameterization carried to every similar region (thesis 4.2, first
application, figure 4.7), so that one texture covers all of them.

The exemplar's UVs come from the source UV map when they cover it without a seam
(``core.sample.parameterize.exemplar_uvs_from_corners``), else from a mean-value or xatlas
parameterization; faces entirely inside the exemplar and the similar regions get UVs in the target
map, the rest of the map is left as it was.
"""
from __future__ import annotations

import numpy as np

import bpy

from .. import bridge
from .common import (Gathered, OperatorError, TargetOptions, poll_mesh, run, writing)


# ---------------------------------------------------------------------- propagate UVs
class VOLSAMPLE_OT_propagate_uv(TargetOptions, bpy.types.Operator):
    """Copy the exemplar region's UVs (its UV map, or a mean-value / xatlas parameterization) to
    every similar region, so one texture covers all of them"""

    bl_idname = "volsample.propagate_uv"
    bl_label = "Propagate UVs"
    bl_options = {"REGISTER", "UNDO"}

    source: bpy.props.EnumProperty(
        name="Source", description="Where the exemplar's UVs come from", items=[("AUTO", "Existing or Computed", "The source UV map's exemplar UVs if "
                               "they cover it without seams, else the chosen method"),
                              ("MVC", "Mean Value", "Parameterize the exemplar onto a disc (Floater's "
                               "mean value coordinates)"),
                              ("XATLAS", "xatlas", "Parameterize the exemplar with xatlas")],
        default="AUTO")
    method: bpy.props.EnumProperty(
        name="Method", description="How the exemplar is parameterized when its UV map cannot serve",
        items=[("MVC", "Mean Value", "Mean value coordinates"),
                              ("XATLAS", "xatlas", "xatlas charts")], default="MVC")
    source_map: bpy.props.StringProperty(name="Source UV Map", description="UV map the exemplar's "
                                         "UVs are read from (empty: the active map)", default="")
    target_map: bpy.props.StringProperty(name="Target UV Map", description="UV map written (created "
                                         "if missing)", default="VolSample UV")

    @classmethod
    def poll(cls, context):
        return poll_mesh(cls, context)

    def draw(self, context):
        layout = self.layout
        self.draw_targets(layout)
        layout.prop(self, "source")
        if self.source == "AUTO":
            layout.prop(self, "method")
            layout.prop(self, "source_map")
        layout.prop(self, "target_map")

    def _existing_uvs(self, g, exemplar):
        """Per-cleaned-vertex UVs of the exemplar from the source map, or None (no map, a seam in
        the exemplar, or a degenerate layout: ``exemplar_uvs_from_corners``)."""
        from ...core.sample.parameterize import exemplar_uvs_from_corners

        uv = bridge.uv_coordinates(g.mesh, self.source_map or None)
        if uv is None:
            return None
        corners = g.space.vertex_map[bridge.mesh_loop_vertices(g.mesh)]
        return exemplar_uvs_from_corners(len(g.space.vertices), exemplar, corners, uv)

    def execute(self, context):
        def body(active, work):
            from ...core.sample.corners import complete_face_corners
            from ...core.sample.parameterize import (ParameterizationError, propagate_exemplar_uvs,
                                                     propagate_parameterization)

            g = Gathered(context, active, work)
            found, plan = self.plan(g)
            exemplar = plan.exemplar
            existing = self._existing_uvs(g, exemplar) if self.source == "AUTO" else None
            try:
                if existing is not None:
                    tex, _ = propagate_exemplar_uvs(g.space, exemplar, found.centres, existing, plan=plan)
                    how = "the exemplar's UVs"
                else:
                    method = self.method if self.source == "AUTO" else self.source
                    disc, _ = propagate_parameterization(g.space, exemplar, found.centres,
                                                         method=method.lower(), plan=plan)
                    tex = (disc + 1.0) / 2.0
                    how = {"MVC": "mean value coordinates", "XATLAS": "xatlas"}[method]
            except ParameterizationError as exc:
                raise OperatorError(f"Exemplar cannot be parameterized: {exc}") from None
            per_vertex = g.to_caller(tex, fill=np.nan)
            lv = bridge.mesh_loop_vertices(g.mesh)
            write, face_ok = complete_face_corners(np.isfinite(per_vertex[:, 0]), lv,
                                                   bridge.polygon_loop_starts(g.mesh))
            if not write.any():
                raise OperatorError("No face lies entirely inside the exemplar and similar regions")
            name = self.target_map.strip() or "VolSample UV"
            with writing(work):
                layer = g.mesh.uv_layers.get(name) or g.mesh.uv_layers.new(name=name)
                if layer is None:
                    raise OperatorError("Blender refused a new UV map (limit reached?)")
                current = bridge.uv_coordinates(g.mesh, layer.name)
                current[write] = per_vertex[lv[write]]
                bridge.set_uv_coordinates(g.mesh, current, layer.name)
                g.mesh.uv_layers.active = layer
            self.report({"INFO"}, f"UVs from {how} propagated to {len(found)} similar regions "
                                  f"({int(face_ok.sum())} faces) in UV map {layer.name!r}")
            return {"FINISHED"}
        return run(self, context, body)


CLASSES = (VOLSAMPLE_OT_propagate_uv,)

