"""core.volume.view: a host's camera composed into the renderers' Camera, against the geometry of
a pinhole / parallel camera worked out by hand (field of view from lens and sensor, the view plane
from the orthographic scale, shift in units of the fitted dimension, clip planes at NDC -1 / +1),
and the normalised-volume camera against the plain product P @ V @ A."""
import numpy as np
import pytest

from core.volume.view import (CameraParameters, ViewError, camera_projection, camera_view,
                              image_size, render_aspect, sensor_fit, volume_camera)


def _ndc(projection, points):
    p = np.concatenate([np.asarray(points, float), np.ones((len(points), 1))], axis=1) @ projection.T
    return p[:, :3] / p[:, 3:]


def test_image_size_and_render_aspect():
    assert image_size(100, 2.0) == (100, 50)
    assert image_size(100, 0.5) == (50, 100)
    assert image_size(64, 1.0) == (64, 64)
    assert render_aspect(1920, 1080) == pytest.approx(16 / 9)
    assert render_aspect(100, 100, pixel_aspect_x=2.0) == pytest.approx(2.0)
    for bad in ((0, 1.0), (64, 0.0), (64, float("nan"))):
        with pytest.raises(ViewError):
            image_size(*bad)


def test_perspective_field_of_view_from_lens_and_sensor():
    z = 7.0
    # horizontal fit on a landscape image: the sensor width spans the width
    p = CameraParameters(lens=50.0, sensor_width=36.0, sensor_fit="HORIZONTAL", clip_start=0.1)
    m = camera_projection(p, 200, 100)
    edge = _ndc(m, [[18 / 50 * z, 0, -z], [0, 18 / 50 * z / 2, -z], [0, 0, -z]])
    np.testing.assert_allclose(edge[:, :2], [[1, 0], [0, 1], [0, 0]], atol=1e-12)
    # vertical fit: the sensor height spans the height
    p = CameraParameters(lens=35.0, sensor_height=24.0, sensor_fit="VERTICAL")
    m = camera_projection(p, 200, 100)
    np.testing.assert_allclose(_ndc(m, [[0, 12 / 35 * z, -z], [24 / 35 * z, 0, -z]])[:, :2],
                               [[0, 1], [1, 0]], atol=1e-12)
    # auto fit on a portrait image: the sensor width spans the (longer) height
    p = CameraParameters(lens=50.0, sensor_width=36.0, sensor_height=10.0, sensor_fit="AUTO")
    assert sensor_fit(p, 100, 200) == "VERTICAL" and sensor_fit(p, 200, 100) == "HORIZONTAL"
    np.testing.assert_allclose(_ndc(camera_projection(p, 100, 200), [[0, 18 / 50 * z, -z]])[0, :2],
                               [0, 1], atol=1e-12)


def test_orthographic_scale_shift_and_clip_planes():
    p = CameraParameters(perspective=False, ortho_scale=10.0, clip_start=0.5, clip_end=40.0)
    m = camera_projection(p, 200, 100)
    assert m[3].tolist() == [0, 0, 0, 1]
    np.testing.assert_allclose(_ndc(m, [[5, 2.5, -3], [-5, -2.5, -30]])[:, :2], [[1, 1], [-1, -1]],
                               atol=1e-12)
    for persp in (False, True):
        p = CameraParameters(perspective=persp, ortho_scale=10.0, clip_start=0.5, clip_end=40.0)
        z = _ndc(camera_projection(p, 64, 48), [[0, 0, -0.5], [0, 0, -40.0]])[:, 2]
        np.testing.assert_allclose(z, [-1, 1], atol=1e-9)
    # shift: in units of the fitted dimension (here the width), in both axes
    p = CameraParameters(lens=50.0, sensor_width=36.0, shift_x=0.25, shift_y=-0.1)
    m = camera_projection(p, 200, 100)
    z = 3.0
    centre = [[0.25 * 36 / 50 * z, -0.1 * 36 / 50 * z, -z]]
    np.testing.assert_allclose(_ndc(m, centre)[0, :2], [0, 0], atol=1e-12)
    o = CameraParameters(perspective=False, ortho_scale=8.0, shift_x=0.5)
    np.testing.assert_allclose(_ndc(camera_projection(o, 100, 100), [[4.0, 0, -1]])[0, :2], [0, 0],
                               atol=1e-12)


def test_camera_parameters_refuse_what_has_no_view():
    for bad in (dict(lens=0.0), dict(sensor_width=-1.0), dict(clip_start=0.0),
                dict(clip_start=5.0, clip_end=5.0), dict(sensor_fit="DIAGONAL"),
                dict(perspective=False, ortho_scale=0.0)):
        with pytest.raises(ViewError):
            CameraParameters(**bad)
    CameraParameters(perspective=False, lens=0.0)  # an orthographic camera has no lens to check


def _rotation(rng):
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    return q * np.sign(np.linalg.det(q))


def test_camera_view_ignores_the_camera_objects_scale():
    rng = np.random.default_rng(0)
    r, t = _rotation(rng), rng.normal(size=3)
    rigid = np.eye(4)
    rigid[:3, :3], rigid[:3, 3] = r, t
    scaled = rigid.copy()
    scaled[:3, :3] = r @ np.diag([2.0, 0.5, 3.0])
    np.testing.assert_allclose(camera_view(scaled), np.linalg.inv(rigid), atol=1e-12)
    v = camera_view(rigid)
    np.testing.assert_allclose(v @ np.append(t, 1), [0, 0, 0, 1], atol=1e-12)  # the eye at 0
    np.testing.assert_allclose(v[:3, :3] @ (-r[:, 2]), [0, 0, -1], atol=1e-12)  # looks down -Z
    with pytest.raises(ViewError):
        camera_view(np.diag([0.0, 1.0, 1.0, 1.0]))


@pytest.mark.parametrize("perspective", [True, False])
def test_volume_camera_shows_what_the_host_shows(perspective):
    """Normalised points p (p_data = p * scale + center) land where P @ V @ A puts the object's
    points; the projection keeps its standard last row; view-space lengths are normalised lengths."""
    rng = np.random.default_rng(1)
    obj = np.eye(4)
    obj[:3, :3] = _rotation(rng) * 2.5  # a rotated, uniformly scaled object
    obj[:3, 3] = (1.0, -2.0, 0.5)
    center, scale = np.array([3.0, 1.0, -4.0]), 7.0
    cam = np.eye(4)
    cam[:3, :3] = _rotation(rng)
    data_centre = obj @ np.append(center, 1)
    cam[:3, 3] = data_centre[:3] + cam[:3, 2] * 60.0  # 60 units behind, looking at the volume
    view = camera_view(cam)
    params = CameraParameters(perspective=perspective, lens=35.0, ortho_scale=40.0, clip_start=1.0,
                              clip_end=200.0)
    proj = camera_projection(params, 80, 60)
    c = volume_camera(view, proj, 80, 60, obj, center, scale)
    p = rng.uniform(-1, 1, (50, 3))
    data = p * scale + center
    world = np.concatenate([data, np.ones((50, 1))], axis=1) @ obj.T
    expected = _ndc(proj @ view, world[:, :3])
    got, _ = c.project(p)
    np.testing.assert_allclose(got, expected, atol=1e-9)
    assert c.is_perspective == perspective
    np.testing.assert_allclose(c.projection[3], [0, 0, -1, 0] if perspective else [0, 0, 0, 1])
    d_view = np.linalg.norm(c.to_view(p[:1]) - c.to_view(p[1:2]))
    assert d_view == pytest.approx(np.linalg.norm(p[0] - p[1]))
    with pytest.raises(ViewError):
        volume_camera(view, proj, 80, 60, np.diag([0.0, 1.0, 1.0, 1.0]), center, scale)
