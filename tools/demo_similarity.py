"""The SAMPLE similarity-editing demo (thesis chapter 4, section 5.2): the artist's workflow driven
through the installed extension's operators, exactly as from the VolSample sidebar tab.

1. import ``sample_data/bumpy-cube.obj`` (a cube with one near-identical bump on each face);
2. Build Similarity Space (``volsample.similarity_build``: heightmaps, Zernike descriptors, Gaussian
   region average -- the dual space of thesis 4.1);
3. click one bump's tip (the active vertex) and Show Similarity (``volsample.similarity_show``,
   blue = most similar, red = least, the colouring of thesis 5.2) -> ``sample_similarity.png``;
4. Select Similar (``volsample.select_similar``): the other bumps are found (the count is checked
   against the bump tips found geometrically, independently of SAMPLE);
5. Propagate UVs (``volsample.propagate_uv``) into a new UV map: the exemplar's disc
   parameterization (mean value coordinates) copied to every similar region; a material with a
   generated colour-grid image on that UV map assigned to the same regions (Select Similar >
   Regions, Assign), plain clay elsewhere -> ``similarity_uvs.png`` (Workbench, texture colours);
6. Edit Begin, the artist's own edit of the exemplar bump (its tip pulled out with a
   proportional-editing ``transform.translate``), then Propagate Edit
   (``volsample.propagate_edit``): every bump follows;
7. the .blend saved (``similarity_demo.blend``; the dual space is in the extension's cache folder,
   or beside the .blend with the "Similarity Spaces" preference set so) and the result
   rendered -> ``similarity_demo.png``.  The three pictures are copied to ``docs/images/``
   (``similarity_demo.png``, ``similarity_uvs.png``, ``similarity_colouring.png``).

``run(out_dir, ext_module)`` runs inside a Python process where ``bpy`` is imported and the
extension is installed and enabled as ``ext_module`` (``bl_ext.user_default.volsample``).
Standalone: ``python tools/demo_similarity.py --zip build/ext/volsample-<v>.zip --out out``
installs the zip first (with HOME and Blender's user folders sandboxed by the caller, as
``make demo`` does) and prints the result as one JSON line.
"""
from __future__ import annotations

import argparse
import importlib
import json
import shutil
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
MESH_NAME = "bumpy-cube.obj"
MESH_CANDIDATES = (ROOT / "sample_data" / MESH_NAME,)  # in the repository (sample_data/README.md)
EXT_ID = "volsample"
UV_MAP = "Bumps"
IMAGE_NAME = "VolSample Grid"
#: Region radius in units of eps (the heightmap radius, 2.5% of the diagonal): the bumps' domes.
REGION_SCALE = 5.0
#: The artist's edit: the exemplar's tip pulled out by LIFT x eps, proportional size FALLOFF x eps.
LIFT, FALLOFF = 1.5, 2.5


class DemoError(RuntimeError):
    """The demo could not run (missing data, an operator refused)."""


def _mesh_path() -> Path:
    for path in MESH_CANDIDATES:
        if path.is_file():
            return path
    raise DemoError(f"{MESH_NAME} not found (looked in {', '.join(map(str, MESH_CANDIDATES))})")


def _call(name: str, timings: dict, **kwargs) -> None:
    """Run ``bpy.ops.volsample.<name>`` (or any ``module.op`` name), time it, insist on FINISHED."""
    import bpy

    module, _, op_name = name.rpartition(".")
    op = getattr(getattr(bpy.ops, module or "volsample"), op_name)
    t0 = time.perf_counter()
    try:
        result = op(**kwargs)
    except RuntimeError as exc:  # the operator's self.report({'ERROR'}, ...)
        raise DemoError(f"{name} failed: {exc}") from None
    timings[op_name] = round(time.perf_counter() - t0, 3)
    if result != {"FINISHED"}:
        raise DemoError(f"{name} returned {result}")


def _positions(mesh) -> np.ndarray:
    co = np.empty(len(mesh.vertices) * 3, dtype=np.float32)
    mesh.vertices.foreach_get("co", co)
    return co.reshape(-1, 3).astype(np.float64)


def _selected(obj) -> np.ndarray:
    obj.update_from_editmode()
    sel = np.empty(len(obj.data.vertices), dtype=bool)
    obj.data.vertices.foreach_get("select", sel)
    return np.flatnonzero(sel)


def _click_vertex(obj, index: int) -> None:
    """What a click on a vertex does in Edit Mode (vertex select mode): it alone is selected and
    becomes the active element of the selection history."""
    import bmesh
    import bpy

    if obj.mode != "EDIT":
        bpy.ops.object.mode_set(mode="EDIT")
    bpy.context.tool_settings.mesh_select_mode = (True, False, False)
    bpy.ops.mesh.select_all(action="DESELECT")
    bm = bmesh.from_edit_mesh(obj.data)
    bm.verts.ensure_lookup_table()
    v = bm.verts[index]
    v.select = True
    bm.select_history.clear()
    bm.select_history.add(v)
    bmesh.update_edit_mesh(obj.data)


def _look_at(cam_obj, target) -> None:
    from mathutils import Vector

    direction = Vector(target) - cam_obj.location
    cam_obj.rotation_euler = direction.to_track_quat("-Z", "Y").to_euler()


def _setup_scene(obj):
    """Camera on a corner of the cube (three bumps in view), studio light, white world."""
    import bpy
    from mathutils import Vector

    scene = bpy.context.scene
    m = np.array(obj.matrix_world)
    corners = np.array(obj.bound_box) @ m[:3, :3].T + m[:3, 3]
    lo, hi = corners.min(axis=0), corners.max(axis=0)
    centre, size = (lo + hi) / 2, float(np.max(hi - lo))
    cam_data = bpy.data.cameras.get("Demo Camera") or bpy.data.cameras.new("Demo Camera")
    cam_data.lens = 50
    cam = bpy.data.objects.get("Demo Camera") or bpy.data.objects.new("Demo Camera", cam_data)
    if cam.name not in scene.collection.objects:
        scene.collection.objects.link(cam)
    direction = Vector((1.0, -1.15, 0.95)).normalized()
    cam.location = Vector(centre) + direction * 2.3 * size
    _look_at(cam, centre)
    scene.camera = cam
    world = scene.world or bpy.data.worlds.new("Demo World")
    scene.world = world
    world.color = (1.0, 1.0, 1.0)
    scene.render.engine = "BLENDER_WORKBENCH"
    scene.render.resolution_x, scene.render.resolution_y = 960, 720
    scene.render.resolution_percentage = 100
    scene.render.image_settings.file_format = "PNG"
    scene.render.image_settings.color_mode = "RGB"
    scene.render.image_settings.compression = 100
    scene.render.film_transparent = False
    scene.display.render_aa = "16"
    shading = scene.display.shading
    shading.light = "STUDIO"
    shading.show_cavity = False
    shading.show_specular_highlight = True
    scene.view_settings.view_transform = "Standard"
    return scene


def _render(scene, path: Path, color_type: str) -> float:
    import bpy

    scene.display.shading.color_type = color_type
    scene.render.filepath = str(path)
    t0 = time.perf_counter()
    bpy.ops.render.render(write_still=True)
    if not path.is_file():
        raise DemoError(f"Workbench render did not write {path}")
    return round(time.perf_counter() - t0, 3)


def _materials(obj):
    """Slot 0: plain clay for the cube; slot 1: a generated colour-grid image read through the
    propagated UV map (Workbench's Texture colouring shows a material's image texture, and the
    material's viewport colour where it has none)."""
    import bpy

    clay = bpy.data.materials.new("Clay")
    clay.diffuse_color = (0.62, 0.62, 0.6, 1.0)
    img = bpy.data.images.get(IMAGE_NAME) or bpy.data.images.new(IMAGE_NAME, 512, 512)
    img.generated_type = "COLOR_GRID"  # 4 x 4 labelled cells: A1 ... D4
    grid = bpy.data.materials.new("Propagated UV Grid")
    if grid.node_tree is None:  # Blender < 5.0 (5.0 always uses nodes, use_nodes is deprecated)
        grid.use_nodes = True
    nodes, links = grid.node_tree.nodes, grid.node_tree.links
    bsdf = next(n for n in nodes if n.type == "BSDF_PRINCIPLED")
    tex = nodes.new("ShaderNodeTexImage")
    tex.image = img
    tex.extension = "EXTEND"
    uv = nodes.new("ShaderNodeUVMap")
    uv.uv_map = UV_MAP
    links.new(uv.outputs["UV"], tex.inputs["Vector"])
    links.new(tex.outputs["Color"], bsdf.inputs["Base Color"])
    nodes.active = tex
    obj.data.materials.clear()
    obj.data.materials.append(clay)
    obj.data.materials.append(grid)
    layer = obj.data.uv_layers[UV_MAP]
    obj.data.uv_layers.active = layer
    layer.active_render = True
    return img


def _bump_tips(mesh) -> np.ndarray:
    """Independent check of the result: the bump tips are the strict local maxima of max|coord|
    (the distance from the centre along the dominant axis) well above the face level."""
    v = _positions(mesh)
    h = np.abs(v).max(axis=1)
    ev = np.empty(len(mesh.edges) * 2, dtype=np.int32)
    mesh.edges.foreach_get("vertices", ev)
    e = ev.reshape(-1, 2)
    nb = np.full(len(v), -np.inf)
    np.maximum.at(nb, e[:, 0], h[e[:, 1]])
    np.maximum.at(nb, e[:, 1], h[e[:, 0]])
    level = np.median(h)
    return np.flatnonzero((h > nb) & (h > level + 0.5 * (h.max() - level)))


def run(out_dir: Path, ext_module: str = f"bl_ext.user_default.{EXT_ID}", *,
        docs_images: Path | None = None) -> dict:
    """The whole workflow; returns what was written, the counts and the timings (seconds).
    The pictures are copied into ``docs_images`` (None: not copied, as in the tests)."""
    import bpy

    out_dir = Path(out_dir).resolve()
    out_dir.mkdir(parents=True, exist_ok=True)
    if ext_module not in bpy.context.preferences.addons:
        raise DemoError(f"the extension {ext_module!r} is not enabled")
    importlib.import_module(ext_module)
    timings: dict = {}
    mesh_path = _mesh_path()

    bpy.ops.wm.read_homefile(use_empty=True)
    t0 = time.perf_counter()
    if bpy.ops.wm.obj_import(filepath=str(mesh_path)) != {"FINISHED"}:
        raise DemoError(f"{mesh_path}: OBJ import failed")
    timings["obj_import"] = round(time.perf_counter() - t0, 3)
    obj = bpy.context.selected_objects[0]
    bpy.context.view_layer.objects.active = obj
    obj.select_set(True)
    bpy.ops.object.shade_smooth()
    pos0 = _positions(obj.data)
    tips = _bump_tips(obj.data)  # the independent check of what Select Similar finds
    scene = _setup_scene(obj)

    # 1. the dual space (the modal build's synchronous path: no window in background mode)
    _call("similarity_build", timings)
    props = obj.volsample_similarity
    eps = props.radius * float(np.linalg.norm(pos0.max(axis=0) - pos0.min(axis=0)))

    # 2. the artist clicks the tip of the top bump (its highest vertex in the world: the OBJ
    #    importer turns the file's Y-up into Blender's Z-up with the object's rotation)
    world = pos0 @ np.array(obj.matrix_world)[:3, :3].T + np.array(obj.matrix_world)[:3, 3]
    tip = int(np.argmax(world[:, 2]))
    _click_vertex(obj, tip)
    _call("similarity_show", timings)
    bpy.ops.object.mode_set(mode="OBJECT")
    similarity_png = out_dir / "sample_similarity.png"
    timings["render_similarity"] = _render(scene, similarity_png, "VERTEX")

    # 3. Select Similar: every other bump's centre
    _click_vertex(obj, tip)
    _call("select_similar", timings, match="THRESHOLD", select="CENTRES", extend=True)
    centres = _selected(obj)
    regions_found = int(len(centres) - 1)  # the exemplar stays selected (Extend)
    d = np.linalg.norm(pos0[centres][:, None] - pos0[tips][None], axis=2)
    centres_on_tips = int(len(set(d.argmin(axis=1)[d.min(axis=1) < 0.25 * eps].tolist())))

    # 4. Propagate UVs into a new UV map; the regions (REGION_SCALE x eps) cover the bumps' domes
    _click_vertex(obj, tip)
    _call("propagate_uv", timings, source="MVC", target_map=UV_MAP, region_scale=REGION_SCALE)
    # the grid material on the same regions (Select Similar > Regions, assign), clay elsewhere
    image = _materials(obj)
    _click_vertex(obj, tip)
    _call("select_similar", {}, match="THRESHOLD", select="REGIONS", extend=True,
          region_scale=REGION_SCALE)
    obj.active_material_index = 1
    bpy.ops.object.material_slot_assign()
    bpy.ops.mesh.select_all(action="DESELECT")
    bpy.ops.object.mode_set(mode="OBJECT")
    material = np.empty(len(obj.data.polygons), dtype=np.int32)
    obj.data.polygons.foreach_get("material_index", material)
    grid_faces = int(np.count_nonzero(material == 1))
    uvs_png = out_dir / "similarity_uvs.png"
    timings["render_uvs"] = _render(scene, uvs_png, "TEXTURE")

    # 5. Edit Begin, the artist's edit of the exemplar (pull its tip out, smooth proportional
    #    falloff), Propagate Edit: every bump follows
    _call("edit_begin", timings)
    _click_vertex(obj, tip)
    lift = LIFT * eps
    bpy.ops.transform.translate(value=(0.0, 0.0, lift), orient_type="GLOBAL",
                                use_proportional_edit=True, proportional_edit_falloff="SMOOTH",
                                proportional_size=FALLOFF * eps)
    _call("propagate_edit", timings, match="THRESHOLD", region_scale=REGION_SCALE, output="DIRECT")
    bpy.ops.object.mode_set(mode="OBJECT")
    after = _positions(obj.data)
    moved = np.linalg.norm(after - pos0, axis=1)
    bump_lift = [float(moved[t]) for t in tips]

    # 6. save, render the result
    blend = out_dir / "similarity_demo.blend"
    if bpy.ops.wm.save_as_mainfile(filepath=str(blend)) != {"FINISHED"}:
        raise DemoError(f"could not save {blend}")
    demo_png = out_dir / "similarity_demo.png"
    timings["render_demo"] = _render(scene, demo_png, "TEXTURE")

    copies = []
    if docs_images is not None:
        images = Path(docs_images)
        images.mkdir(parents=True, exist_ok=True)
        for png, name in ((demo_png, "similarity_demo.png"), (uvs_png, "similarity_uvs.png"),
                          (similarity_png, "similarity_colouring.png")):
            shutil.copyfile(png, images / name)
            copies.append(str(images / name))
    sidecar = Path(bpy.path.abspath(props.sidecar)) if props.sidecar else None
    return {
        "mesh": str(mesh_path), "vertices": len(obj.data.vertices),
        "blend": str(blend), "sidecar": str(sidecar) if sidecar and sidecar.is_file() else None,
        "images": [str(demo_png), str(uvs_png), str(similarity_png)], "docs_images": copies,
        "texture": image.name, "exemplar_vertex": tip,
        "bumps_in_mesh": int(len(tips)), "regions_found": regions_found,
        "centres_on_distinct_bump_tips": centres_on_tips, "grid_faces": grid_faces,
        "region_radius": round(REGION_SCALE * eps, 4), "lift": round(lift, 4),
        "bumps_moved": int(sum(m > 0.5 * lift for m in bump_lift)),
        "bump_tip_displacements": [round(m, 4) for m in bump_lift], "seconds": timings,
    }


def _install(zip_path: Path) -> str:
    """Install and enable the extension zip as a user would (tests/blender/conftest.py)."""
    import bpy

    if not zip_path.is_file():
        raise DemoError(f"{zip_path}: extension zip not found (run `make ext`)")
    bpy.ops.wm.read_factory_settings(use_empty=True)
    result = bpy.ops.extensions.package_install_files(filepath=str(zip_path), repo="user_default",
                                                      enable_on_install=True)
    module = f"bl_ext.user_default.{EXT_ID}"
    if result != {"FINISHED"} or module not in bpy.context.preferences.addons:
        raise DemoError(f"{zip_path}: installing the extension failed ({result})")
    return module


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--zip", required=True, type=Path, help="the extension zip (make ext)")
    parser.add_argument("--out", required=True, type=Path, help="output folder")
    args = parser.parse_args(argv)
    import bpy  # noqa: F401  (before anything else that might load pymeshlab)

    try:
        result = run(args.out, _install(args.zip))
    except DemoError as exc:
        print(f"demo_similarity: {exc}", file=sys.stderr)
        return 1
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
