"""A host's view of a volume object -> the renderers' :class:`~.camera.Camera` (thesis 3.4).

The add-on gathers Blender's numbers (the camera's lens, sensor, shift, clip planes, orthographic
scale, its object matrix, the render size and pixel aspect, or a viewport's own view and window
matrices) and this module composes them; nothing here knows Blender's types.

Camera model (:func:`camera_projection`), Blender's ``BKE_camera_params_compute_viewplane`` and
``BKE_camera_params_compute_matrix`` restated for a camera object (zoom 1, no viewport offset):

* the sensor dimension that spans the image is chosen by the sensor fit: ``HORIZONTAL`` the
  width, ``VERTICAL`` the height, ``AUTO`` the longer image side (against the sensor width);
* perspective: the view plane at distance ``clip_start`` is ``sensor * clip_start / lens`` across
  that image dimension (``ortho_scale`` across it for an orthographic camera), the other
  dimension follows the image aspect;
* the lens shift moves the view plane by ``shift`` times that dimension (in both axes);
* the projection is glFrustum / glOrtho of that plane between ``clip_start`` and ``clip_end``.

View (:func:`camera_view`): the inverse of the camera's object matrix with its axes normalised
(an object scale on the camera does not change what it sees, as in Blender's render).

Normalised volume (:func:`volume_camera`): the renderers draw the volume centred and scaled into
[-1, 1] (``p_data = p * scale + center``), so that the opacity unit distance is in normalised units.
With ``A = object_matrix @ translate(center) @ scale(scale)`` and the host's view ``V`` and
projection ``P``, the model-view ``V @ A`` has a uniform scale ``k = |det(A_3x3)|^(1/3)`` (the
object's scale times the normalisation scale; the geometric mean for a non-uniform object scale),
which moves into the projection: ``view = diag(1/k, 1/k, 1/k, 1) @ V @ A``,
``projection = P @ diag(k, k, k, 1) / c``, ``c`` restoring the standard last row (``c = k`` for a
perspective camera, whose ``w`` stays ``-z_view``; ``c = 1`` orthographic). The product is
``P @ V @ A`` up to a positive factor (same NDC, same clipping: the image is unchanged), and
view-space lengths are normalised lengths, which is where HAPT measures the thickness of a cell.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .camera import Camera

__all__ = ["ViewError", "CameraParameters", "image_size", "render_aspect", "sensor_fit",
           "camera_projection", "camera_view", "volume_camera"]

SENSOR_FITS = ("AUTO", "HORIZONTAL", "VERTICAL")


class ViewError(ValueError):
    """The view cannot be composed (a zero object scale, a camera with no extent...)."""


@dataclass(frozen=True)
class CameraParameters:
    """A camera object's optics, in Blender's units: ``lens`` and the sensor in millimetres,
    ``ortho_scale``, the clip distances and the shift in scene units / fractions of the image."""

    perspective: bool = True
    lens: float = 50.0
    sensor_width: float = 36.0
    sensor_height: float = 24.0
    sensor_fit: str = "AUTO"
    ortho_scale: float = 6.0
    shift_x: float = 0.0
    shift_y: float = 0.0
    clip_start: float = 0.1
    clip_end: float = 1000.0

    def __post_init__(self):
        if self.sensor_fit not in SENSOR_FITS:
            raise ViewError(f"sensor fit must be one of {', '.join(SENSOR_FITS)}, got {self.sensor_fit!r}")
        numbers = {"clip start": self.clip_start, "clip end": self.clip_end}
        if self.perspective:
            numbers.update({"focal length": self.lens, "sensor width": self.sensor_width,
                            "sensor height": self.sensor_height})
        else:
            numbers["orthographic scale"] = self.ortho_scale
        for what, value in numbers.items():
            if not (np.isfinite(value) and value > 0):
                raise ViewError(f"the camera's {what} must be positive, got {value}")
        if not self.clip_end > self.clip_start:
            raise ViewError(f"the camera's clip end ({self.clip_end}) must be beyond its clip start "
                            f"({self.clip_start})")


def image_size(resolution: int, aspect: float) -> tuple[int, int]:
    """(width, height) with the longer side ``resolution`` and width / height = ``aspect``."""
    resolution = int(resolution)
    if resolution < 1 or not (np.isfinite(aspect) and aspect > 0):
        raise ViewError(f"cannot size an image of {resolution} pixels with aspect {aspect}")
    if aspect >= 1.0:
        return resolution, max(1, int(round(resolution / aspect)))
    return max(1, int(round(resolution * aspect))), resolution


def render_aspect(resolution_x: int, resolution_y: int, pixel_aspect_x: float = 1.0,
                  pixel_aspect_y: float = 1.0) -> float:
    """Width / height of the rendered picture as displayed (pixel aspect applied)."""
    return (resolution_x * pixel_aspect_x) / max(resolution_y * pixel_aspect_y, 1e-9)


def sensor_fit(params: CameraParameters, width: float, height: float) -> str:
    """``HORIZONTAL`` or ``VERTICAL``: which image dimension the sensor (or ortho scale) spans."""
    if params.sensor_fit == "AUTO":
        return "HORIZONTAL" if width >= height else "VERTICAL"
    return params.sensor_fit


def _frustum(left, right, bottom, top, near, far) -> np.ndarray:
    m = np.zeros((4, 4))
    m[0, 0] = 2.0 * near / (right - left)
    m[1, 1] = 2.0 * near / (top - bottom)
    m[0, 2] = (right + left) / (right - left)
    m[1, 2] = (top + bottom) / (top - bottom)
    m[2, 2] = -(far + near) / (far - near)
    m[2, 3] = -2.0 * far * near / (far - near)
    m[3, 2] = -1.0
    return m


def _ortho(left, right, bottom, top, near, far) -> np.ndarray:
    m = np.eye(4)
    m[0, 0] = 2.0 / (right - left)
    m[1, 1] = 2.0 / (top - bottom)
    m[2, 2] = -2.0 / (far - near)
    m[0, 3] = -(right + left) / (right - left)
    m[1, 3] = -(top + bottom) / (top - bottom)
    m[2, 3] = -(far + near) / (far - near)
    return m


def camera_projection(params: CameraParameters, width: int, height: int) -> np.ndarray:
    """View -> clip matrix (4, 4) of a camera for an image of ``width`` x ``height`` square pixels
    (the module docstring; equal to Blender's ``Object.calc_matrix_camera(x=width, y=height)``)."""
    if width < 1 or height < 1:
        raise ViewError(f"image size must be positive, got {width}x{height}")
    fit = sensor_fit(params, width, height)
    if params.perspective:
        sensor = params.sensor_height if params.sensor_fit == "VERTICAL" else params.sensor_width
        extent = sensor * params.clip_start / params.lens
    else:
        extent = params.ortho_scale
    across = float(width if fit == "HORIZONTAL" else height)
    pixel = extent / across
    dx, dy = params.shift_x * across, params.shift_y * across
    left, right = (-0.5 * width + dx) * pixel, (0.5 * width + dx) * pixel
    bottom, top = (-0.5 * height + dy) * pixel, (0.5 * height + dy) * pixel
    make = _frustum if params.perspective else _ortho
    return make(left, right, bottom, top, params.clip_start, params.clip_end)


def camera_view(camera_to_world) -> np.ndarray:
    """World -> view matrix (4, 4) of a camera object: its matrix with unit axes, inverted."""
    m = np.array(camera_to_world, dtype=np.float64).reshape(4, 4)
    lengths = np.linalg.norm(m[:3, :3], axis=0)
    if not np.all(lengths > 0):
        raise ViewError("the camera object's scale is zero")
    m[:3, :3] /= lengths
    return np.linalg.inv(m)


def volume_camera(view, projection, width: int, height: int, object_matrix, center,
                  scale: float) -> Camera:
    """The Camera that shows the normalised volume (``p_data = p * scale + center``) of an object
    placed by ``object_matrix`` as the host's ``view`` / ``projection`` show the object."""
    norm = np.eye(4)
    norm[:3, :3] *= float(scale)
    norm[:3, 3] = np.asarray(center, dtype=np.float64)
    model = np.asarray(object_matrix, dtype=np.float64).reshape(4, 4) @ norm
    k = abs(np.linalg.det(model[:3, :3])) ** (1.0 / 3.0)
    if not (np.isfinite(k) and k > 0):
        raise ViewError("The object's scale is zero: cannot render its volume")
    d = np.diag([k, k, k, 1.0])
    d_inv = np.diag([1.0 / k, 1.0 / k, 1.0 / k, 1.0])
    proj = np.asarray(projection, dtype=np.float64).reshape(4, 4)
    scaled = proj @ d
    # keep the projection in standard form (perspective: w = -z_view; orthographic: w = 1), which
    # the renderers assume; a positive factor on the whole matrix leaves NDC and clipping unchanged
    scaled *= np.linalg.norm(proj[3]) / np.linalg.norm(scaled[3])
    return Camera.from_matrices(d_inv @ np.asarray(view, dtype=np.float64).reshape(4, 4) @ model,
                                scaled, width, height)
