"""Volume import and preview in background Blender (issue 8), through the installed extension.

Expectations are computed independently of the add-on's camera/TF plumbing: the camera composed
here by hand (object transform, normalisation, the scale moved into the projection) from the
scene camera's matrices (core.volume.view's camera model, itself checked against Blender's own
``calc_matrix_camera``), the transfer function from the colour-ramp stops by linear interpolation,
and the image by calling the installed core renderer directly.
"""
from __future__ import annotations

import importlib
import os
from pathlib import Path

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

ROOT = Path(__file__).resolve().parents[2]
PKG = "bl_ext.user_default.volsample"
SIZE = 64


def _data(name: str) -> Path:
    """A file of sample_data/ (it ships with the repository: missing is a failure, not a skip)."""
    path = ROOT / "sample_data" / name
    assert path.exists(), f"{path} is missing from the repository"
    return path


def _core():
    """The installed extension's core, with the submodules the tests use imported."""
    import importlib

    for sub in ("volume.io", "volume.model", "volume.camera", "volume.transfer_function",
                "volume.reference", "render.hapt", "render.ptint"):
        importlib.import_module(f"{PKG}.core.{sub}")
    return importlib.import_module(f"{PKG}.core")


def _import(path, **kw):
    before = set(bpy.data.objects)
    result = bpy.ops.volsample.volume_import(filepath=str(path), **kw)
    assert result == {"FINISHED"}, result
    new = set(bpy.data.objects) - before
    assert len(new) == 1
    obj = new.pop()
    bpy.context.view_layer.objects.active = obj
    return obj


def _look_at_camera(scene, target, offset, *, ortho_scale=None, lens=50.0, name="Cam"):
    from mathutils import Vector

    cam_data = bpy.data.cameras.new(name)
    if ortho_scale is not None:
        cam_data.type = "ORTHO"
        cam_data.ortho_scale = ortho_scale
    else:
        cam_data.lens = lens
    cam_data.clip_start, cam_data.clip_end = 0.01, 1000.0
    cam = bpy.data.objects.new(name, cam_data)
    scene.collection.objects.link(cam)
    cam.location = Vector(target) + Vector(offset)
    cam.rotation_euler = (Vector(target) - cam.location).to_track_quat("-Z", "Y").to_euler()
    scene.camera = cam
    scene.render.resolution_x = scene.render.resolution_y = 100
    scene.render.pixel_aspect_x = scene.render.pixel_aspect_y = 1.0
    bpy.context.view_layer.update()
    return cam


def _camera_matrices(cam, w, h):
    """The scene camera's view and projection: Blender's camera model as core.volume.view restates
    it (test_camera_settings_give_blenders_own_projection checks it against Blender's own
    ``calc_matrix_camera`` to float32 precision; the images here need the same rounding)."""
    view_mod = importlib.import_module(f"{PKG}.core.volume.view")
    d = cam.data
    params = view_mod.CameraParameters(
        perspective=d.type == "PERSP", lens=d.lens, sensor_width=d.sensor_width,
        sensor_height=d.sensor_height, sensor_fit=d.sensor_fit, ortho_scale=d.ortho_scale,
        shift_x=d.shift_x, shift_y=d.shift_y, clip_start=d.clip_start, clip_end=d.clip_end)
    return view_mod.camera_view(np.array(cam.matrix_world)), view_mod.camera_projection(params, w, h)


def _expected_camera(scene, obj, volume, w=SIZE, h=SIZE, matrices=None):
    """Blender camera -> core Camera for the normalised volume, composed by hand (``matrices``:
    the camera's (view, projection) to use instead of :func:`_camera_matrices`)."""
    Camera = _core().volume.camera.Camera
    cam = scene.camera
    view, proj = matrices if matrices is not None else _camera_matrices(cam, w, h)
    model = np.array(obj.matrix_world) @ np.block(
        [[np.eye(3) * volume.scale, np.asarray(volume.center).reshape(3, 1)], [np.zeros((1, 3)), np.ones((1, 1))]])
    k = abs(np.linalg.det(model[:3, :3])) ** (1.0 / 3.0)
    proj_k = proj @ np.diag([k, k, k, 1])
    if cam.data.type == "PERSP":  # w must stay -z_view: divide the whole matrix by k
        proj_k = proj_k / k
    return Camera.from_matrices(np.diag([1 / k, 1 / k, 1 / k, 1]) @ view @ model, proj_k, w, h)


def _render(obj):
    with bpy.context.temp_override(object=obj, active_object=obj):
        result = bpy.ops.volsample.preview_render()
    assert result == {"FINISHED"}, result
    img = bpy.data.images[obj.name]
    assert obj.volsample_volume.image == img
    from bl_ext.user_default.volsample.addon import bridge

    return bridge.array_from_image(img)


def _expected_image(obj, tf=None, matrices=None, **kw):
    core = _core()
    s = obj.volsample_volume
    vol = core.volume.io.load_tet_volume(s.filepath, **s.options_dict()).normalized()
    cam = _expected_camera(bpy.context.scene, obj, vol, matrices=matrices)
    if tf is None:
        tf = core.volume.transfer_function.TransferFunction.preset("hapt")
    img, _ = core.render.hapt.render_hapt(vol, cam, tf, **kw)
    return img


@pytest.fixture
def scene(clean_scene):
    for coll in (bpy.data.cameras, bpy.data.textures):
        for item in list(coll):
            coll.remove(item)
    sc = bpy.context.scene
    sc.frame_start, sc.frame_end = 1, 3
    sc.frame_set(1)
    return sc


@pytest.fixture
def spx(scene):
    obj = _import(_data("spx.vtk"))
    obj.volsample_volume.resolution = SIZE
    _look_at_camera(scene, (0, 0, 0), (9.0, -12.0, 7.0), lens=35.0)
    return obj


# ---------------------------------------------------------------------- import
def test_import_bluntfin_plot3d_object_and_data(scene):
    core = _core()
    xyz = _data("bluntfinxyz.bin")
    obj = _import(xyz)
    s = obj.volsample_volume
    truth = core.volume.io.load_tet_volume(str(xyz))
    assert s.is_volume and s.filepath == str(xyz)
    assert (s.n_vertices, s.n_tets) == (truth.n_vertices, truth.n_tets) == (40960, truth.n_tets)
    assert 187395 - 77 <= s.n_tets <= 187395
    assert s.field_name == "density"
    assert s.scalar_min == pytest.approx(0.1926, abs=1e-4) and s.scalar_max == pytest.approx(4.9775, abs=1e-4)
    # the mesh is the boundary surface in the data's coordinates
    mesh = obj.data
    assert len(mesh.polygons) == len(truth.boundary_faces)
    co = np.empty(len(mesh.vertices) * 3, np.float32)
    mesh.vertices.foreach_get("co", co)
    co = co.reshape(-1, 3)
    np.testing.assert_allclose([co.min(0), co.max(0)], truth.bbox, rtol=0, atol=1e-5)
    assert len(mesh.vertices) == len(np.unique(truth.boundary_faces))
    # data cached; its render equals the core's
    s.resolution = SIZE
    lo, hi = truth.bbox
    c = (lo + hi) / 2
    _look_at_camera(scene, c, (hi - lo).max() * np.array([1.2, -1.6, 0.9]), lens=35.0)
    np.testing.assert_allclose(_render(obj), _expected_image(obj), rtol=0, atol=1e-6)


def test_import_field_selection(scene):
    xyz = _data("bluntfinxyz.bin")
    obj = _import(xyz, field="energy")
    assert obj.volsample_volume.field_name == "energy"
    truth = _core().volume.io.load_tet_volume(str(xyz), field="energy")
    assert obj.volsample_volume.scalar_max == pytest.approx(truth.scalar_range[1], rel=1e-6)
    # change the field of the existing object (the panel's reload button)
    with bpy.context.temp_override(object=obj, active_object=obj):
        assert bpy.ops.volsample.volume_reload(field="momentum-x") == {"FINISHED"}
        before = obj.volsample_volume.load_options
        with pytest.raises(RuntimeError, match="no-such-field"):
            bpy.ops.volsample.volume_reload(field="no-such-field")
    s = obj.volsample_volume
    assert s.field_name == "momentum-x" and s.load_options == before
    truth = _core().volume.io.load_tet_volume(str(xyz), field="momentum-x")
    assert (s.scalar_min, s.scalar_max) == pytest.approx(truth.scalar_range, rel=1e-6)


def test_import_raw_with_file_browser_options(scene, tmp_path):
    """dims / dtype / byte order / spacing from the import options reach the reader."""
    values = (np.arange(4 * 3 * 2) * 7).astype(">u2")  # x fastest, big-endian uint16
    raw = tmp_path / "ramp.raw"
    raw.write_bytes(values.tobytes())
    with pytest.raises(RuntimeError, match="dimensions"):  # a raw file needs its dims
        bpy.ops.volsample.volume_import(filepath=str(raw))
    obj = _import(raw, raw_dims=(4, 3, 2), raw_dtype="uint16", raw_endian="big",
                  raw_spacing=(2.0, 1.0, 0.5))
    s = obj.volsample_volume
    assert s.n_vertices == 24 and s.n_tets == 5 * 3 * 2 * 1
    assert (s.scalar_min, s.scalar_max) == (0.0, 7.0 * 23)
    co = np.empty(len(obj.data.vertices) * 3, np.float32)
    obj.data.vertices.foreach_get("co", co)
    np.testing.assert_allclose(co.reshape(-1, 3).max(0), [6.0, 2.0, 0.5])
    assert s.options_dict() == {"dims": [4, 3, 2], "dtype": "uint16", "endian": "big",
                                "spacing": [2.0, 1.0, 0.5]}


def test_corrupted_file_reports_error_and_creates_nothing(scene, tmp_path):
    bad = tmp_path / "broken.off"
    bad.write_text("4 1\n0 0 0 1\n1 0 0 oops\n")
    n_obj, n_mesh = len(bpy.data.objects), len(bpy.data.meshes)
    with pytest.raises(RuntimeError, match="broken.off"):
        bpy.ops.volsample.volume_import(filepath=str(bad))
    assert (len(bpy.data.objects), len(bpy.data.meshes)) == (n_obj, n_mesh)
    with pytest.raises(RuntimeError, match="no such file|missing.vtk"):
        bpy.ops.volsample.volume_import(filepath=str(tmp_path / "missing.vtk"))
    unsupported = tmp_path / "notes.txt"
    unsupported.write_text("hello volume\n")
    with pytest.raises(RuntimeError, match="notes.txt"):
        bpy.ops.volsample.volume_import(filepath=str(unsupported))
    assert (len(bpy.data.objects), len(bpy.data.meshes)) == (n_obj, n_mesh)


def _write_grid(tmp_path, dims=(9, 7, 5), spacing=(0.5, 1.0, 2.0), origin=(1.0, -2.0, 3.0)):
    """A detached NRRD of a linear ramp (uint16, x fastest); returns its path."""
    nx, ny, nz = dims
    z, y, x = np.meshgrid(np.arange(nz), np.arange(ny), np.arange(nx), indexing="ij")
    (tmp_path / "ramp.raw").write_bytes((3 * x + 5 * y + 7 * z).astype("<u2").tobytes())
    f = tmp_path / "ramp.nhdr"
    f.write_text(f"NRRD0004\ntype: ushort\ndimension: 3\nsizes: {nx} {ny} {nz}\n"
                 f"space dimension: 3\nspace directions: ({spacing[0]},0,0) (0,{spacing[1]},0) (0,0,{spacing[2]})\n"
                 f"space origin: ({origin[0]},{origin[1]},{origin[2]})\nendian: little\nencoding: raw\n"
                 "data file: ramp.raw\n")
    return f


def test_import_grid_stays_a_grid_until_a_tet_renderer_asks(scene, tmp_path):
    """A regular grid imports as its box (8 corners, 6 outward quads) without tetrahedra; the
    first render with a tetrahedral renderer builds them once, and the image is the core's."""
    from bl_ext.user_default.volsample.addon.volume import data_cache

    core = _core()
    dims, spacing, origin = (9, 7, 5), np.array([0.5, 1.0, 2.0]), np.array([1.0, -2.0, 3.0])
    obj = _import(_write_grid(tmp_path, dims, tuple(spacing), tuple(origin)))
    s = obj.volsample_volume
    assert (s.n_vertices, s.n_tets) == (9 * 7 * 5, 5 * 8 * 6 * 4)
    assert s.scalar_min == 0 and s.scalar_max == 3 * 8 + 5 * 6 + 7 * 4
    mesh = obj.data
    assert len(mesh.vertices) == 8 and len(mesh.polygons) == 6
    assert all(p.loop_total == 4 for p in mesh.polygons)
    co = np.array([v.co for v in mesh.vertices])
    far = origin + spacing * (np.array(dims) - 1)
    np.testing.assert_allclose(co.min(0), origin, atol=1e-6)
    np.testing.assert_allclose(co.max(0), far, atol=1e-6)
    centre = (origin + far) / 2
    for p in mesh.polygons:  # outward
        assert np.dot(np.array(p.center) - centre, np.array(p.normal)) > 0
    entry = data_cache.entry_for(obj)
    assert isinstance(entry.first, core.volume.model.RegularVolume) and not entry._normalized
    grid = entry.grid()
    assert grid.dims == dims and np.abs(grid.bbox).max() == pytest.approx(1.0)
    s.resolution = SIZE
    _look_at_camera(scene, centre, (far - origin).max() * np.array([1.3, -1.7, 1.1]), lens=35.0)
    got = _render(obj)
    assert got[..., 3].max() > 0.05
    np.testing.assert_allclose(got, _expected_image(obj), rtol=0, atol=1e-6)
    tets = entry.normalized(0)
    assert tets.n_tets == s.n_tets and entry.normalized(0) is tets  # built once, kept
    _render(obj)
    assert entry.normalized(0) is tets


def _tetra10_vtk(path):
    """Two tetra10 cells sharing the face (1, 2, 3): 5 corners, 9 distinct edge nodes."""
    corners = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 1]], float)
    edges_a = [(0, 1), (1, 2), (0, 2), (0, 3), (1, 3), (2, 3)]  # VTK's tetra10 edge order
    edges_b = [(1, 2), (2, 4), (1, 4), (1, 3), (2, 3), (4, 3)]  # cell (1, 2, 4, 3)
    mids = {}
    for a, b in edges_a + edges_b:
        mids.setdefault(frozenset((a, b)), 5 + len(mids))
    pts = np.vstack([corners] + [[(corners[a] + corners[b]) / 2] for a, b in
                                 sorted((tuple(sorted(k)) for k in mids), key=lambda e: mids[frozenset(e)])])
    cells = [[0, 1, 2, 3] + [mids[frozenset(e)] for e in edges_a], [1, 2, 4, 3] + [mids[frozenset(e)] for e in edges_b]]
    lines = ["# vtk DataFile Version 4.2", "tetra10", "ASCII", "DATASET UNSTRUCTURED_GRID",
             f"POINTS {len(pts)} double"] + [" ".join(map(repr, p.tolist())) for p in pts]
    lines += [f"CELLS 2 {2 * 11}"] + [" ".join(map(str, [10] + c)) for c in cells]
    lines += ["CELL_TYPES 2", "24", "24", f"POINT_DATA {len(pts)}", "SCALARS s double 1", "LOOKUP_TABLE default"]
    lines += [repr(float(v)) for v in pts.sum(axis=1)]
    path.write_text("\n".join(lines) + "\n")
    return len(mids)


def test_quadratic_cells_are_reported(scene, tmp_path, capfd):
    f = tmp_path / "quad.vtk"
    n_mid = _tetra10_vtk(f)
    assert n_mid == 9
    capfd.readouterr()
    obj = _import(f)
    out = capfd.readouterr()
    text = out.out + out.err
    assert "2 tetra10 cells reduced to their corner vertices (9 nodes dropped" in text
    assert "Imported quad: 5 vertices, 2 tetrahedra" in text
    assert obj.volsample_volume.n_vertices == 5


def test_drop_on_the_3d_view_imports(scene, tmp_path):
    """The FileHandler (Blender 4.1+) accepts the volume formats on the 3D View and calls the
    importer with the dropped path, which imports without a file browser."""
    fh = getattr(bpy.types, "VOLSAMPLE_FH_volume", None)
    assert fh is not None and issubclass(fh, bpy.types.FileHandler)
    assert fh.bl_import_operator == "volsample.volume_import"
    exts = set(fh.bl_file_extensions.split(";"))
    assert {".vtu", ".nrrd", ".nhdr", ".vti", ".vtk", ".off", ".bin", ".xyz", ".raw"} <= exts
    assert ".q" not in exts  # a PLOT3D solution file is not a grid
    areas = [(w, a) for w in bpy.context.window_manager.windows for a in w.screen.areas]
    view3d = next(((w, a) for w, a in areas if a.type == "VIEW_3D"), None)
    other = next(((w, a) for w, a in areas if a.type != "VIEW_3D"), None)
    if view3d is None:
        pytest.skip("no 3D viewport in this session")
    with bpy.context.temp_override(window=view3d[0], area=view3d[1]):
        assert fh.poll_drop(bpy.context)
        before = set(bpy.data.objects)
        result = bpy.ops.volsample.volume_import("INVOKE_DEFAULT", filepath=str(_data("tetraMesh.vtk")))
    assert result == {"FINISHED"}
    new = set(bpy.data.objects) - before
    assert len(new) == 1 and new.pop().volsample_volume.n_tets == 160
    if other is not None:
        with bpy.context.temp_override(window=other[0], area=other[1]):
            assert not fh.poll_drop(bpy.context)


# ---------------------------------------------------------------------- render preview
def test_render_preview_equals_core(spx):
    got = _render(spx)
    assert got.shape == (SIZE, SIZE, 4)
    expected = _expected_image(spx)
    assert expected[..., 3].max() > 0.2  # the volume is in view
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-6)
    # with Blender's own (float32) camera matrices: the same picture up to their rounding
    cam = bpy.context.scene.camera
    dg = bpy.context.evaluated_depsgraph_get()
    blender = (np.linalg.inv(np.array(cam.matrix_world, dtype=np.float64)),
               np.array(cam.calc_matrix_camera(dg, x=SIZE, y=SIZE, scale_x=1.0, scale_y=1.0)))
    np.testing.assert_allclose(got, _expected_image(spx, matrices=blender), rtol=0, atol=1e-3)


def test_object_transform_and_orthographic_camera(spx, scene):
    """Moving, rotating and scaling the object moves the preview; a scaled object seen from a
    proportionally farther camera gives the same image (the opacity unit is in normalised units)."""
    from mathutils import Vector

    first = _render(spx)
    spx.location = (1.0, 2.0, -0.5)
    spx.rotation_euler = (0.3, -0.2, 0.5)
    bpy.context.view_layer.update()
    moved = _render(spx)
    assert np.abs(moved - first).max() > 0.05
    np.testing.assert_allclose(moved, _expected_image(spx), rtol=0, atol=1e-6)
    # scale x2 and camera offset x2 about the object's origin: same picture
    cam = scene.camera
    offset = cam.location - spx.location
    spx.scale = (2.0, 2.0, 2.0)
    cam.location = spx.location + 2.0 * Vector(offset)
    bpy.context.view_layer.update()
    np.testing.assert_allclose(_render(spx), moved, rtol=0, atol=2e-4)
    # orthographic
    scene.camera.data.type = "ORTHO"
    scene.camera.data.ortho_scale = 30.0
    bpy.context.view_layer.update()
    ortho = _render(spx)
    np.testing.assert_allclose(ortho, _expected_image(spx), rtol=0, atol=1e-6)
    assert ortho[..., 3].max() > 0.2


def test_camera_settings_give_blenders_own_projection(spx, scene):
    """The preview's camera (gathered here, composed by core.volume.view) is the projection Blender
    renders the scene with (``calc_matrix_camera`` at the render size and pixel aspect) for
    perspective and orthographic cameras, every sensor fit, lens shift, portrait and landscape
    frames and non-square pixels; the view ignores a scale on the camera object, as Blender does."""
    from bl_ext.user_default.volsample.addon.volume import preview

    cam = scene.camera
    cam.scale = (2.0, 0.5, 3.0)
    r = scene.render
    cases = 0
    for typ in ("PERSP", "ORTHO"):
        for fit in ("AUTO", "HORIZONTAL", "VERTICAL"):
            for (rx, ry, pax), shift in (((200, 100, 1.0), (0.0, 0.0)), ((100, 160, 1.0), (0.2, -0.1)),
                                         ((100, 100, 2.0), (-0.05, 0.3))):
                cam.data.type, cam.data.sensor_fit = typ, fit
                cam.data.lens, cam.data.sensor_width, cam.data.sensor_height = 28.0, 36.0, 20.0
                cam.data.ortho_scale, (cam.data.shift_x, cam.data.shift_y) = 12.0, shift
                r.resolution_x, r.resolution_y, r.pixel_aspect_x = rx, ry, pax
                bpy.context.view_layer.update()
                view, proj, w, h = preview.view_projection(bpy.context, spx)
                assert w / h == pytest.approx(rx * pax / ry)
                dg = bpy.context.evaluated_depsgraph_get()
                blender = np.array(cam.calc_matrix_camera(dg, x=rx, y=ry, scale_x=pax, scale_y=1.0))
                np.testing.assert_allclose(proj, blender, rtol=1e-6, atol=1e-6 * np.abs(blender).max())
                np.testing.assert_allclose(view, np.array(cam.matrix_world.normalized().inverted()),
                                           atol=1e-4)
                cases += 1
    assert cases == 18
    r.pixel_aspect_x = 1.0
    cam.data.type = "PANO"
    with pytest.raises(preview.PreviewError, match="panoramic"):
        preview.view_projection(bpy.context, spx)


def test_a_scaled_camera_object_sees_the_same_picture(spx, scene):
    """(up to the float32 rounding of the camera's scaled axes: 1e-4, where the volume's pixels
    reach 0.5)"""
    first = _render(spx)
    scene.camera.scale = (3.0, 3.0, 0.25)
    bpy.context.view_layer.update()
    np.testing.assert_allclose(_render(spx), first, rtol=0, atol=1e-4)
    assert first[..., 3].max() > 0.2


def test_colour_ramp_edit_changes_image_as_core_predicts(spx):
    core = _core()
    before = _render(spx)
    ramp = spx.volsample_volume.tf_texture.color_ramp
    stops = [(0.0, (0.1, 0.2, 0.9, 0.05)), (0.4, (0.9, 0.9, 0.1, 0.5)), (1.0, (1.0, 0.1, 0.0, 0.9))]
    while len(ramp.elements) > 1:
        ramp.elements.remove(ramp.elements[-1])
    ramp.elements[0].position, ramp.elements[0].color = stops[0]
    for pos, col in stops[1:]:
        ramp.elements.new(pos).color = col
    spx.volsample_volume.opacity_scale = 1.5
    after = _render(spx)
    assert np.abs(after - before).max() > 0.05
    x = np.arange(256) / 255.0
    rgba = np.stack([np.interp(x, [p for p, _ in stops], [c[i] for _, c in stops]) for i in range(4)], 1)
    tf = core.volume.transfer_function.TransferFunction(rgba.astype(np.float32), unit_distance=0.5,
                                                         opacity_scale=1.5)
    np.testing.assert_allclose(after, _expected_image(spx, tf), rtol=0, atol=1e-5)


def test_preset_operator_sets_core_preset(spx):
    core = _core()
    with bpy.context.temp_override(object=spx, active_object=spx):
        assert bpy.ops.volsample.tf_preset(preset="cool-warm") == {"FINISHED"}
    tf = core.volume.transfer_function.TransferFunction.preset("cool-warm")
    ramp = spx.volsample_volume.tf_texture.color_ramp
    table = np.array([ramp.evaluate(i / 255) for i in range(256)])
    np.testing.assert_allclose(table, tf.rgba, atol=1e-5)
    np.testing.assert_allclose(_render(spx), _expected_image(spx, tf), rtol=0, atol=1e-5)


def test_iso_values(spx):
    s = spx.volsample_volume
    s.mode = "iso"
    with pytest.raises(RuntimeError, match="iso-value"):  # none enabled: a clear error
        with bpy.context.temp_override(object=spx, active_object=spx):
            bpy.ops.volsample.preview_render()
    s.iso_0.enabled, s.iso_0.value, s.iso_0.color = True, 0.8, (1.0, 0.5, 0.2, 1.0)
    s.iso_2.enabled, s.iso_2.value, s.iso_2.color = True, 1.6, (0.2, 0.6, 1.0, 0.5)
    iso = [(0.8, (1.0, 0.5, 0.2, 1.0)), (1.6, (0.2, 0.6, 1.0, 0.5))]
    got = _render(spx)
    assert got[..., 3].max() > 0.5
    np.testing.assert_allclose(got, _expected_image(spx, mode="iso", iso=iso), rtol=0, atol=1e-5)
    s.mode = "dvr+iso"
    np.testing.assert_allclose(_render(spx), _expected_image(spx, mode="dvr+iso", iso=iso),
                               rtol=0, atol=1e-5)


def test_no_camera_error_keeps_image(spx, scene):
    first = _render(spx)
    scene.camera = None
    with pytest.raises(RuntimeError, match="no active camera"):
        with bpy.context.temp_override(object=spx, active_object=spx):
            bpy.ops.volsample.preview_render()
    from bl_ext.user_default.volsample.addon import bridge

    np.testing.assert_array_equal(bridge.array_from_image(bpy.data.images[spx.name]), first)
    assert "no active camera" in spx.volsample_volume.last_error


def test_live_rerender_after_debounce(spx):
    from bl_ext.user_default.volsample.addon.volume import live

    s = spx.volsample_volume
    first = _render(spx)
    s.live = True
    s.opacity_scale = 3.0  # the update callback queues a request
    assert spx.name in live._pending
    t = live._pending[spx.name]
    live.live_step(bpy.context, now=t + 0.01)  # inside the debounce: nothing yet
    assert spx.name in live._pending
    live.live_step(bpy.context, now=t + live.DEBOUNCE_S + 0.01)
    from bl_ext.user_default.volsample.addon import bridge

    rendered = bridge.array_from_image(bpy.data.images[spx.name])
    assert np.abs(rendered - first).max() > 0.05
    core = _core()
    tf = core.volume.transfer_function.TransferFunction.preset("hapt", opacity_scale=3.0)
    np.testing.assert_allclose(rendered, _expected_image(spx, tf), rtol=0, atol=1e-5)
    assert s.last_frame_ms > 0
    # unchanged inputs: further requests (e.g. from the depsgraph handler reacting to the new
    # image) render nothing new, and the queue drains
    ms = s.last_frame_ms
    live.request_live_render(spx)
    for _ in range(5):
        if spx.name not in live._pending:
            break
        live.live_step(bpy.context, now=max(live._pending.values()) + 1.0)
    assert spx.name not in live._pending
    assert s.last_frame_ms == ms
    s.live = False


# ---------------------------------------------------------------------- time series
def _write_off(path, positions, tets, scalars):
    lines = [f"{len(positions)} {len(tets)}"]
    lines += [f"{x!r} {y!r} {z!r} {v!r}" for (x, y, z), v in zip(positions.tolist(), scalars.tolist())]
    lines += [" ".join(str(i) for i in t) for t in tets.tolist()]
    path.write_text("\n".join(lines) + "\n")


def _series(tmp_path):
    core = _core()
    base = core.volume.io.load_tet_volume(str(_data("spx.vtk")))
    p = base.positions.astype(np.float64)
    files = []
    for k in range(3):  # three different scalar fields on one mesh
        s = np.sin(p[:, 0] * (0.5 + 0.4 * k)) + 0.3 * k * p[:, 2] / 5.0
        f = tmp_path / f"blob_{k:03d}.off"
        _write_off(f, p, base.tets.astype(np.int64), s)
        files.append(f)
    return files


def test_time_series_follows_frame(scene, tmp_path):
    core = _core()
    files = _series(tmp_path)
    obj = _import(files[1], use_sequence=True)
    s = obj.volsample_volume
    assert s.n_frames == 3 and obj.name.startswith("blob")
    s.resolution = SIZE
    _look_at_camera(scene, (0, 0, 0), (9.0, -12.0, 7.0), lens=35.0)
    vols = [core.volume.io.load_tet_volume(str(f)) for f in files]
    series = core.volume.model.TimeSeries(mesh=vols[0], scalars=[v.scalars for v in vols])
    tf = core.volume.transfer_function.TransferFunction.preset("hapt")
    from bl_ext.user_default.volsample.addon import bridge

    images = []
    for frame in (1, 2, 3):
        scene.frame_set(frame)  # the frame-change handler renders the current time step
        got = bridge.array_from_image(bpy.data.images[obj.name])
        vol = series.frame(frame - 1).normalized()
        cam = _expected_camera(scene, obj, vol)
        exp, _ = core.render.hapt.render_hapt(vol, cam, tf)
        np.testing.assert_allclose(got, exp, rtol=0, atol=1e-6)
        images.append(got)
    for a in range(3):
        for b in range(a + 1, 3):
            assert np.abs(images[a] - images[b]).max() > 0.02

    # the same series from a multiple selection in the file browser (files + directory)
    again = _import(files[0], directory=str(tmp_path), files=[{"name": f.name} for f in reversed(files)])
    assert again.volsample_volume.n_frames == 3
    assert [Path(f).name for f in again.volsample_volume.files()] == [f.name for f in files]

    out = tmp_path / "anim" / "frame_"
    with bpy.context.temp_override(object=obj, active_object=obj):
        assert bpy.ops.volsample.preview_render_animation(filepath=str(out)) == {"FINISHED"}
    written = sorted(os.listdir(tmp_path / "anim"))
    assert written == ["frame_0001.png", "frame_0002.png", "frame_0003.png"]
    assert scene.frame_current == 3


# ---------------------------------------------------------------------- persistence
def _save_and_reopen(blend) -> None:
    assert bpy.ops.wm.save_as_mainfile(filepath=str(blend)) == {"FINISHED"}
    assert bpy.ops.wm.open_mainfile(filepath=str(blend)) == {"FINISHED"}


def test_save_and_reopen_keeps_the_link(spx, scene, tmp_path):
    from bl_ext.user_default.volsample.addon.volume import data_cache

    first = _render(spx)
    name = spx.name
    blend = tmp_path / "volume.blend"
    _save_and_reopen(blend)
    obj = bpy.data.objects[name]
    assert obj.volsample_volume.is_volume and obj.volsample_volume.filepath.endswith("spx.vtk")
    assert not data_cache.is_loaded(obj)  # reloaded lazily from the stored path
    assert obj.volsample_volume.tf_texture is not None
    bpy.context.view_layer.objects.active = obj
    again = _render(obj)
    assert data_cache.is_loaded(obj)
    np.testing.assert_allclose(again, first, rtol=0, atol=1e-6)


def test_the_preview_survives_save_and_reopen(spx, scene, tmp_path):
    """Saving packs the float preview into the .blend (OpenEXR, 32-bit float): the reopened file
    shows exactly the last preview, Non-Color and premultiplied; the next render writes into the
    same image, and a second save keeps that one."""
    from bl_ext.user_default.volsample.addon import bridge
    from bl_ext.user_default.volsample.addon.volume import preview

    first = _render(spx)
    name = spx.name
    blend = tmp_path / "preview.blend"
    _save_and_reopen(blend)
    obj = bpy.data.objects[name]
    img = obj.volsample_volume.image
    assert img is not None and img.name == name and img.packed_file is not None
    assert img.is_float and img.colorspace_settings.name == "Non-Color" and img.alpha_mode == "PREMUL"
    np.testing.assert_array_equal(bridge.array_from_image(img), first)
    assert not preview.pack_preview(img)  # unchanged since it was packed: not packed again

    bpy.context.view_layer.objects.active = obj
    ramp = obj.volsample_volume.tf_texture.color_ramp
    ramp.elements[0].color = (0.0, 1.0, 0.0, 0.8)
    second = _render(obj)
    assert np.abs(second - first).max() > 0.01
    assert obj.volsample_volume.image.name == name and name + ".old" not in bpy.data.images
    _save_and_reopen(blend)
    np.testing.assert_array_equal(bridge.array_from_image(bpy.data.objects[name].volsample_volume.image),
                                  second)


def test_render_animation_cancel_cleans_up(spx, scene, tmp_path):
    """When Blender aborts the modal Render Animation (a file loaded, the window closed) its
    cancel() removes the timer, ends the progress bar and puts the frame back; unregistering the
    add-on does the same for a run still going."""
    import types

    from bl_ext.user_default.volsample.addon.volume import animation

    wm = bpy.context.window_manager
    window = wm.windows[0] if len(wm.windows) else None
    run = animation.AnimationRun(bpy.context, spx.name, [1, 2, 3], str(tmp_path / "f_"), "PNG")
    run.start(bpy.context, timer_window=window)
    assert run in animation._RUNS and (window is None or run.timer is not None)
    assert run.step(bpy.context) and run.step(bpy.context)
    assert scene.frame_current == 2 and len(run.written) == 2
    operator = types.SimpleNamespace(_run=run)  # the operator's state as Blender holds it
    animation.VOLSAMPLE_OT_preview_render_animation.cancel(operator, bpy.context)
    assert operator._run is None and run.ended and run.timer is None
    assert run not in animation._RUNS and scene.frame_current == 1
    assert sorted(os.listdir(tmp_path)) == ["f_0001.png", "f_0002.png"]
    run.end(bpy.context)  # a second end (Esc, then an abort) does nothing
    other = animation.AnimationRun(bpy.context, spx.name, [1], str(tmp_path / "g_"), "PNG")
    other.start(bpy.context, timer_window=window)
    animation.on_unregister()
    assert other.ended and other.timer is None and not animation._RUNS


# ---------------------------------------------------------------------- algorithms
def test_algorithm_menu_lists_what_core_has(spx):
    import importlib

    from bl_ext.user_default.volsample.addon.volume import renderers

    expected = []
    for ids, module, fn in ((["HAPT"], "render.hapt", "render_hapt"),
                            (["PTINT", "IPTINT", "PT"], "render.ptint", "render_ptint"),
                            (["REFERENCE"], "volume.reference", "render_reference"),
                            (["VFRAY"], "render.vfray", "render_vfray"),
                            (["RPTINT"], "render.rptint", "render_rptint")):
        try:
            ok = callable(getattr(importlib.import_module(f"{PKG}.core.{module}"), fn, None))
        except ImportError:
            ok = False
        if ok:
            expected += ids
    items = [i[0] for i in renderers.enum_items()]  # this context (llvmpipe 4.5) runs them all
    assert sorted(items) == sorted(expected)
    assert all(reason is None for _, reason in renderers.availability())
    for ident in items:  # each is a valid value of the property
        spx.volsample_volume.algorithm = ident
        assert spx.volsample_volume.algorithm == ident
    with pytest.raises(TypeError):
        spx.volsample_volume.algorithm = "NO_SUCH_RENDERER"
    assert "HAPT" in expected and "REFERENCE" in expected


def test_algorithms_the_context_cannot_run_are_left_out_with_the_reason(spx, monkeypatch):
    """On a context without what a renderer needs (judged from capabilities: a GL 3.3 one here),
    the menu leaves it out, the panel says why, and rendering with it fails with that reason;
    a 4.1 context (macOS) runs every renderer the add-on has today but VF-Ray (compute, 4.3)."""
    from bl_ext.user_default.volsample.addon.volume import panels, renderers
    from bl_ext.user_default.volsample.core.gpu import GLCapabilities

    def caps(version):
        return GLCapabilities(version=version, glsl_version=version, backend="test",
                              renderer="Old GL", vendor="test", version_string="",
                              max_texture_size=16384, max_geometry_output_vertices=1024)

    # (VF-Ray needs compute shaders, 4.3: tests/blender/test_volume_vfray.py)
    assert [i[0] for i in renderers.enum_items(caps(410))] == [a.id for a in renderers.ALGORITHMS
                                                                if a.id != "VFRAY"]
    assert [i[0] for i in renderers.enum_items(caps(330))] == ["REFERENCE"]
    numbers = {i[0]: i[3] for i in renderers.enum_items(caps(410))}
    assert numbers["REFERENCE"] == renderers.enum_items(caps(330))[0][3]  # stable saved value
    why = dict((a.id, r) for a, r in renderers.availability(caps(330)))
    assert "needs OpenGL 4.1" in why["HAPT"] and "geometry shaders" in why["HAPT"]
    assert "Old GL" in why["PTINT"] and why["REFERENCE"] is None

    monkeypatch.setattr(renderers, "_CONTEXT_STATE", [(caps(330), None)])
    s = spx.volsample_volume
    s.algorithm = "REFERENCE"
    log = []
    with bpy.context.temp_override(object=spx, active_object=spx):
        panels.draw_volume_panel(_Layout(log), bpy.context)
    labels = [n for kind, n in log if kind == "label"]
    assert any("Not available" in t for t in labels)
    for label in ("HAPT", "PTINT", "IPTINT", "PT"):
        assert any(t.startswith(f"{label}: needs OpenGL 4.1") for t in labels), labels
    with pytest.raises(ValueError, match="HAPT cannot run here: it needs OpenGL 4.1"):
        renderers.render("HAPT", None, None, None)


def test_reference_and_ptint_algorithms_equal_core(spx):
    core = _core()
    s = spx.volsample_volume
    tf = core.volume.transfer_function.TransferFunction.preset("hapt")
    s.algorithm = "REFERENCE"
    vol = core.volume.io.load_tet_volume(s.filepath).normalized()
    cam = _expected_camera(bpy.context.scene, spx, vol)
    np.testing.assert_allclose(_render(spx), core.volume.reference.render_reference(vol, cam, tf),
                               rtol=0, atol=1e-6)
    s.mode = "iso"
    with pytest.raises(RuntimeError, match="Reference cannot show"):
        with bpy.context.temp_override(object=spx, active_object=spx):
            s.iso_0.enabled = True
            bpy.ops.volsample.preview_render()
    ptint = getattr(core.render, "ptint", None)
    if ptint is None:
        pytest.skip("core.render.ptint is not in this build")
    s.algorithm = "IPTINT"
    s.iso_0.value, s.iso_0.color = 1.0, (0.9, 0.8, 0.2, 1.0)
    exp, _ = ptint.render_ptint(vol, cam, tf, variant="iptint", iso=[(1.0, (0.9, 0.8, 0.2, 1.0))],
                                iso_units="data", iso_only=True)
    np.testing.assert_allclose(_render(spx), exp, rtol=0, atol=1e-6)
    s.mode = "dvr"
    s.algorithm = "PTINT"
    exp, _ = ptint.render_ptint(vol, cam, tf, variant="ptint")
    np.testing.assert_allclose(_render(spx), exp, rtol=0, atol=1e-6)


# ---------------------------------------------------------------------- clear errors
def test_no_gl_context_is_reported(spx, monkeypatch):
    core = _core()
    first = _render(spx)

    def no_context(*a, **k):
        raise core.gpu.GLContextError("EGL is not available: install libegl1 and libegl-mesa0")

    from bl_ext.user_default.volsample.addon.volume import data_cache

    data_cache.clear()  # a fresh session: the renderer (and its GL context) is made anew
    monkeypatch.setattr(core.render.hapt, "get_context", no_context)
    with pytest.raises(RuntimeError, match="No OpenGL context.*libegl1"):
        with bpy.context.temp_override(object=spx, active_object=spx):
            bpy.ops.volsample.preview_render()
    from bl_ext.user_default.volsample.addon import bridge

    np.testing.assert_array_equal(bridge.array_from_image(bpy.data.images[spx.name]), first)


def test_out_of_memory_is_reported_and_creates_nothing(scene, monkeypatch):
    core = _core()

    def too_big(*a, **k):
        raise MemoryError()

    monkeypatch.setattr(core.volume.io, "load_volume", too_big)
    n = len(bpy.data.objects), len(bpy.data.meshes), len(bpy.data.textures)
    with pytest.raises(RuntimeError, match="Out of memory"):
        bpy.ops.volsample.volume_import(filepath=str(_data("spx.vtk")))
    assert (len(bpy.data.objects), len(bpy.data.meshes), len(bpy.data.textures)) == n


def test_viewport_camera_source(spx):
    """Camera = the 3D viewport's view and window matrices (the factory startup has one)."""
    core = _core()
    area = next((a for w in bpy.context.window_manager.windows for a in w.screen.areas
                 if a.type == "VIEW_3D"), None)
    if area is None:
        pytest.skip("no 3D viewport in this session")
    r3d = area.spaces.active.region_3d
    region = next(r for r in area.regions if r.type == "WINDOW")
    # (the factory view looks at the origin, where spx sits; RegionView3D.update() needs a drawn
    # viewport and is not called in background mode)
    s = spx.volsample_volume
    s.camera_source = "VIEWPORT"
    got = _render(spx)
    aspect = region.width / region.height
    w, h = (SIZE, round(SIZE / aspect)) if aspect >= 1 else (round(SIZE * aspect), SIZE)
    assert got.shape == (h, w, 4)
    vol = core.volume.io.load_tet_volume(s.filepath).normalized()
    view = np.array(r3d.view_matrix, dtype=np.float64)
    proj = np.array(r3d.window_matrix, dtype=np.float64)
    model = np.array(spx.matrix_world, dtype=np.float64) @ np.block(
        [[np.eye(3) * vol.scale, np.asarray(vol.center).reshape(3, 1)], [np.zeros((1, 3)), np.ones((1, 1))]])
    k = abs(np.linalg.det(model[:3, :3])) ** (1.0 / 3.0)
    proj_k = proj @ np.diag([k, k, k, 1])
    if r3d.is_perspective:
        proj_k /= k
    cam = core.volume.camera.Camera.from_matrices(np.diag([1 / k, 1 / k, 1 / k, 1]) @ view @ model,
                                                  proj_k, w, h)
    tf = core.volume.transfer_function.TransferFunction.preset("hapt")
    exp, _ = core.render.hapt.render_hapt(vol, cam, tf)
    assert exp[..., 3].max() > 0.2
    np.testing.assert_allclose(got, exp, rtol=0, atol=1e-6)


def test_scene_camera_inside_the_volume(scene):
    """Issue 16: a scene camera placed inside an imported volume (the blunt fin, a PLOT3D grid),
    rendered through the Volume Preview panel's operator: the part of the volume in front of the
    camera's clip start is drawn (as ParaView does), finite everywhere, and HAPT and PTINT agree
    with the exact reference renderer on the same camera over the pixels it covers."""
    core = _core()
    obj = _import(_data("bluntfinxyz.bin"))
    s = obj.volsample_volume
    s.resolution = 48
    vol = core.volume.io.load_tet_volume(s.filepath, **s.options_dict()).normalized()
    # the eye: a cell centre near the middle of the data, in world space
    mid = int(np.argmin(np.linalg.norm(vol.centroids - np.array([0.2, 0.0, 0.0]), axis=1)))
    local = vol.centroids[mid].astype(np.float64) * vol.scale + vol.center
    eye = np.array(obj.matrix_world) @ np.append(local, 1.0)
    cam = _look_at_camera(scene, tuple(eye[:3] + np.array([-2.0, 0.4, 0.6])), (2.0, -0.4, -0.6), lens=18.0)
    cam.data.clip_start = 0.01
    bpy.context.view_layer.update()
    assert np.allclose(np.array(cam.location), eye[:3], atol=1e-5)
    expected_cam = _expected_camera(scene, obj, vol, 48, 48)
    assert core.volume.reference._eye_cells(vol, *core.volume.reference.tet_planes(vol),
                                            core.volume.reference.flat_cells(vol), expected_cam.eye,
                                            1e-9).size  # the eye is in a cell of the mesh
    tf = core.volume.transfer_function.TransferFunction.preset("hapt")
    ref = core.volume.reference.render_reference(vol, expected_cam, tf)
    covered = ref[..., 3] > 0
    assert covered.mean() > 0.9  # inside: the volume is all around
    for algorithm in ("HAPT", "PTINT", "REFERENCE"):
        s.algorithm = algorithm
        got = _render(obj)
        assert got.shape == (48, 48, 4) and np.isfinite(got).all(), algorithm
        mse = float(np.mean((got[covered] - ref[covered]) ** 2))
        assert mse == 0 or 10 * np.log10(1 / mse) >= 50.0, (algorithm, mse)


# ---------------------------------------------------------------------- panels
class _Layout:
    """Records a panel's draw calls and checks every property and operator it names exists."""

    def __init__(self, log):
        self.log = log
        self.use_property_split = self.use_property_decorate = self.active = False
        self.scale_y = 1.0

    def _child(self, *a, **k):
        return _Layout(self.log)

    row = column = box = split = _child

    def label(self, text="", icon="NONE"):
        self.log.append(("label", text))

    def prop(self, data, name, **kw):
        assert name in data.bl_rna.properties, (data, name)
        self.log.append(("prop", name))

    def operator(self, idname, **kw):
        mod, op = idname.split(".")
        assert hasattr(getattr(bpy.ops, mod), op), idname
        self.log.append(("operator", idname))

    def operator_menu_enum(self, idname, prop, **kw):
        self.operator(idname)

    def template_color_ramp(self, data, name, **kw):
        assert name in data.bl_rna.properties
        self.log.append(("ramp", data.name))

    def template_ID(self, data, name, **kw):
        assert name in data.bl_rna.properties
        self.log.append(("template_ID", name))

    def template_icon(self, **kw):
        self.log.append(("icon", kw.get("icon_value")))

    def icon(self, data):
        return 0


def test_panel_draws_existing_fields(spx):
    from bl_ext.user_default.volsample.addon.volume import panels

    _render(spx)
    spx.volsample_volume.algorithm = "HAPT"
    log = []
    with bpy.context.temp_override(object=spx, active_object=spx):
        panels.draw_volume_panel(_Layout(log), bpy.context)
    props = {n for kind, n in log if kind == "prop"}
    assert {"algorithm", "mode", "resolution", "camera_source", "sort", "integration",
            "opacity_scale", "unit_distance", "live", "enabled", "value", "color"} <= props
    assert ("ramp", spx.volsample_volume.tf_texture.name) in log
    assert ("operator", "volsample.preview_render") in log and ("template_ID", "image") in log
    assert sum(1 for kind, n in log if kind == "prop" and n == "value") == 4  # four iso slots
    assert any(kind == "label" and "Last frame" in n for kind, n in log)
    # an algorithm without integration modes does not show the integration field
    from bl_ext.user_default.volsample.addon.volume import renderers

    if "REFERENCE" in renderers.BY_ID:
        spx.volsample_volume.algorithm = "REFERENCE"
        log.clear()
        with bpy.context.temp_override(object=spx, active_object=spx):
            panels.draw_volume_panel(_Layout(log), bpy.context)
        assert ("prop", "integration") not in log


def test_demo_writes_blend_and_previews(scene, tmp_path):
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "tools"))
    from demo_volume import build_volume_demo

    data_dir = str(_data("bluntfinxyz.bin").parent)
    written = build_volume_demo(str(tmp_path), data_dir, resolution=SIZE)
    names = sorted(Path(p).name for p in written)
    assert names == ["volume_demo.blend", "volume_preview_bluntfin_hapt.png",
                     "volume_preview_bluntfin_hapt_iso.png"]
    for p in written:
        assert Path(p).stat().st_size > 0
    a = bpy.data.images.load(written[0], check_existing=False)
    b = bpy.data.images.load(written[1], check_existing=False)
    pa, pb = (np.array(i.pixels[:]).reshape(SIZE, SIZE, 4) for i in (a, b))
    assert pa[..., 3].max() > 0.3 and np.abs(pa - pb).max() > 0.05  # the iso-surface shows


def test_duplicate_shares_transfer_function_until_made_single_user(spx, scene):
    """A duplicated volume object shares the transfer-function texture (as duplicates share
    materials); Make Single User gives it its own copy, after which editing one ramp leaves the
    other object's image as the core renders it with the original transfer function."""
    from bl_ext.user_default.volsample.addon.volume import tf_ramp

    dup = spx.copy()
    scene.collection.objects.link(dup)
    assert tf_ramp.objects_sharing(dup) == [spx]
    with bpy.context.temp_override(object=spx, active_object=spx):
        assert bpy.ops.volsample.tf_single_user.poll()
    with bpy.context.temp_override(object=dup, active_object=dup):
        assert bpy.ops.volsample.tf_single_user() == {"FINISHED"}
        assert not bpy.ops.volsample.tf_single_user.poll()
    assert dup.volsample_volume.tf_texture != spx.volsample_volume.tf_texture
    assert tf_ramp.objects_sharing(spx) == [] and tf_ramp.objects_sharing(dup) == []
    ramp = dup.volsample_volume.tf_texture.color_ramp
    for e in ramp.elements:
        e.color = (0.0, 1.0, 0.0, 0.9)
    np.testing.assert_allclose(_render(spx), _expected_image(spx), rtol=0, atol=1e-6)
