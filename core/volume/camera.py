"""One camera model for every renderer and for the Blender add-on.

A :class:`Camera` is a world->view matrix (OpenGL convention: the camera looks down -Z of view
space, +Y up), a view->clip projection (orthographic or perspective) and an image size.

Build it from orbit angles (:meth:`Camera.orbit`, the convention of VTK's ``Azimuth`` /
``Elevation`` about a target, so the peers in bench/ see the same view) or from matrices
(:meth:`Camera.from_matrices`, which is how the add-on passes Blender's camera).

Image convention, shared by the GPU renderers, the reference ray caster and Blender images:
``image[row, col]`` with row 0 the *bottom* row (OpenGL readback order); pixel ``(row, col)``
has its centre at NDC ``x = (col + .5) / W * 2 - 1``, ``y = (row + .5) / H * 2 - 1``.
Matrices are numpy row-major; :meth:`Camera.gl_matrix` gives the bytes for a GLSL ``mat4``.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def dot_rows(points: np.ndarray, vector) -> np.ndarray:
    """``points`` (N, 3) dotted with ``vector`` (3,) row by row, in ``points``' dtype, as three
    numpy multiply-adds rather than a matrix product: numpy's OpenBLAS runs a product this size
    on its worker threads, which then spin for about 0.1 s waiting for more, taking a core from
    llvmpipe's rasteriser threads every frame on a 2-core machine (docs/benchmarks.md, "Making
    HAPT faster")."""
    p = np.asarray(points)
    v = np.asarray(vector, dtype=p.dtype)
    return p[:, 0] * v[0] + p[:, 1] * v[1] + p[:, 2] * v[2]


def look_at(eye, target, up=(0.0, 1.0, 0.0)) -> np.ndarray:
    """World->view matrix of a camera at ``eye`` looking at ``target``."""
    eye = np.asarray(eye, dtype=np.float64)
    f = np.asarray(target, dtype=np.float64) - eye
    f /= np.linalg.norm(f)
    up = np.asarray(up, dtype=np.float64)
    if abs(np.dot(f, up / np.linalg.norm(up))) > 0.999:  # looking straight up/down
        up = np.array([0.0, 0.0, 1.0]) if abs(f[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    s = np.cross(f, up)
    s /= np.linalg.norm(s)
    u = np.cross(s, f)
    m = np.eye(4)
    m[0, :3], m[1, :3], m[2, :3] = s, u, -f
    m[:3, 3] = -m[:3, :3] @ eye
    return m


def orthographic(half_height: float, aspect: float, near: float, far: float) -> np.ndarray:
    """glOrtho-style projection; ``half_height`` is VTK's ParallelScale."""
    hw = half_height * aspect
    m = np.eye(4)
    m[0, 0] = 1.0 / hw
    m[1, 1] = 1.0 / half_height
    m[2, 2] = -2.0 / (far - near)
    m[2, 3] = -(far + near) / (far - near)
    return m


def perspective(fov_y_deg: float, aspect: float, near: float, far: float) -> np.ndarray:
    """gluPerspective-style projection; ``fov_y_deg`` is the vertical angle (VTK's ViewAngle)."""
    f = 1.0 / np.tan(np.radians(fov_y_deg) / 2.0)
    m = np.zeros((4, 4))
    m[0, 0] = f / aspect
    m[1, 1] = f
    m[2, 2] = (far + near) / (near - far)
    m[2, 3] = 2.0 * far * near / (near - far)
    m[3, 2] = -1.0
    return m


@dataclass
class Camera:
    view: np.ndarray  # (4, 4) world -> view
    projection: np.ndarray  # (4, 4) view -> clip
    width: int = 512
    height: int = 512

    def __post_init__(self):
        self.view = np.asarray(self.view, dtype=np.float64).reshape(4, 4)
        self.projection = np.asarray(self.projection, dtype=np.float64).reshape(4, 4)
        self.width, self.height = int(self.width), int(self.height)
        if self.width < 1 or self.height < 1:
            raise ValueError(f"image size must be positive, got {self.width}x{self.height}")

    # ------------------------------------------------------------------ constructors
    @classmethod
    def orbit(
        cls,
        azimuth: float = 30.0,
        elevation: float = 20.0,
        *,
        target=(0.0, 0.0, 0.0),
        distance: float | None = None,
        fov: float | None = None,
        ortho_scale: float = float(np.sqrt(3.0)),
        size: int | tuple[int, int] = 512,
        radius: float = float(np.sqrt(3.0)),
    ) -> "Camera":
        """A camera orbiting ``target``: from +Z, turned ``azimuth`` degrees about +Y, then raised
        ``elevation`` degrees (VTK's ``Azimuth``/``Elevation`` after a reset camera).

        ``fov`` (vertical, degrees) makes it perspective, else orthographic with
        ``ortho_scale`` = half the view height (VTK's ParallelScale). ``radius`` bounds the scene
        (default: the [-1, 1] cube) and sets the distance (if not given) and clip planes.
        """
        w, h = (size, size) if np.isscalar(size) else size
        if int(w) < 1 or int(h) < 1:
            raise ValueError(f"image size must be positive, got {w}x{h}")
        az, el = np.radians(azimuth), np.radians(elevation)
        direction = np.array([np.sin(az) * np.cos(el), np.sin(el), np.cos(az) * np.cos(el)])
        if distance is None:
            distance = radius / np.sin(np.radians(fov) / 2.0) if fov else 3.0 * radius
        target = np.asarray(target, dtype=np.float64)
        eye = target + distance * direction
        up = np.array([0.0, 1.0, 0.0])
        if abs(np.cos(el)) < 1e-6:
            up = np.array([-np.sin(az), 0.0, -np.cos(az)]) * np.sign(np.sin(el))
        view = look_at(eye, target, up)
        # outside the bounding sphere the near plane stays in front of the data; inside (the
        # eye in the volume) it sits at 1% of the radius, cutting the data there (ParaView's
        # behaviour: what lies in front of the near plane is rendered)
        near = max(distance - radius * 1.01, radius * 1e-2)
        far = distance + radius * 1.01
        aspect = w / h
        proj = perspective(fov, aspect, near, far) if fov else orthographic(ortho_scale, aspect, near, far)
        return cls(view, proj, w, h)

    @classmethod
    def from_matrices(cls, view, projection, width: int, height: int) -> "Camera":
        """From a world->view and a view->clip matrix (e.g. Blender's camera)."""
        return cls(np.asarray(view), np.asarray(projection), width, height)

    # ------------------------------------------------------------------ properties
    @property
    def is_perspective(self) -> bool:
        return abs(self.projection[3, 3]) < 1e-12

    @property
    def eye(self) -> np.ndarray:
        """Camera position in world space."""
        return np.linalg.inv(self.view)[:3, 3]

    @property
    def view_direction(self) -> np.ndarray:
        """Unit world-space direction the camera looks along (view -Z)."""
        d = -self.view[2, :3]
        return d / np.linalg.norm(d)

    @property
    def view_projection(self) -> np.ndarray:
        return self.projection @ self.view

    @property
    def near(self) -> float:
        """Distance of the near clipping plane along the view axis (view z = -near), read from
        the projection's z row (clip z = -w there)."""
        p = self.projection
        if self.is_perspective:
            return float(p[2, 3] / (p[2, 2] - 1.0))
        return float((p[2, 3] + 1.0) / p[2, 2])

    def near_plane(self) -> np.ndarray:
        """The near clipping plane in world space: ``(n, d)`` (4,) with ``n . x + d`` the signed
        distance of ``x`` to the plane, positive on the visible side (clip ``z >= -w``).

        Every renderer draws the volume from this plane on: what lies between the eye and the
        plane is cut away, as in Blender's and ParaView's views. The far plane cuts nothing."""
        row = (self.projection[2] + self.projection[3]) @ self.view
        return row / np.linalg.norm(row[:3])

    def near_distances(self, points) -> np.ndarray:
        """Signed distances (N,) of world points to :meth:`near_plane` (>= 0: visible side)."""
        plane = self.near_plane()
        return dot_rows(np.asarray(points, dtype=np.float64), plane[:3]) + plane[3]

    def without_far_plane(self) -> np.ndarray:
        """The projection with the same near plane and none at the far end (clip z < w for
        every point beyond the near plane), for GL stages that keep the clipper's near plane."""
        p = self.projection.copy()
        n = self.near
        if self.is_perspective:
            p[2] = (0.0, 0.0, -1.0, -2.0 * n)
        else:  # the far plane pushed out by 1e8 x the near distance scale (float32-safe)
            reach = 1e8 * max(abs(n), 1.0)
            p[2] = (0.0, 0.0, -2.0 / reach, -1.0 - 2.0 * n / reach)
        return p

    def ray_start(self, origins, dirs) -> np.ndarray:
        """Ray parameter (...,) where rays ``origins + t dirs`` (as :meth:`pixel_rays`) cross the
        near plane: 0 for orthographic rays (they start on it), ``near / cos`` for perspective."""
        plane = self.near_plane()
        o = np.asarray(origins, dtype=np.float64)
        d = np.asarray(dirs, dtype=np.float64)
        h = o @ plane[:3] + plane[3]
        dn = d @ plane[:3]  # > 0 for every ray through the view (they point through the plane)
        return np.maximum(-h / np.where(dn > 0, dn, 1.0), 0.0)

    def gl_matrix(self, m: np.ndarray | None = None) -> bytes:
        """Column-major float32 bytes of ``m`` (default: view_projection) for a GLSL mat4."""
        m = self.view_projection if m is None else m
        return np.ascontiguousarray(np.asarray(m, dtype=np.float32).T).tobytes()

    # ------------------------------------------------------------------ geometry
    def to_view(self, points) -> np.ndarray:
        p = np.asarray(points, dtype=np.float64)
        return p @ self.view[:3, :3].T + self.view[:3, 3]

    def project(self, points) -> tuple[np.ndarray, np.ndarray]:
        """World points -> (NDC xyz (N, 3), clip w (N,))."""
        p = np.asarray(points, dtype=np.float64)
        clip = np.concatenate([p, np.ones((len(p), 1))], axis=1) @ self.view_projection.T
        w = clip[:, 3]
        return clip[:, :3] / w[:, None], w

    def depth(self, points) -> np.ndarray:
        """Visibility depth: distance along the view direction (orthographic) or from the eye
        (perspective). Larger is farther."""
        v = self.to_view(points)
        if self.is_perspective:
            return np.linalg.norm(v, axis=1)
        return -v[:, 2]

    def pixel_rays(self) -> tuple[np.ndarray, np.ndarray]:
        """World-space ray origins and unit directions, each (H, W, 3), row 0 at the bottom.

        Orthographic rays start on the near plane; perspective rays start at the eye.
        """
        w, h = self.width, self.height
        x = (np.arange(w) + 0.5) / w * 2.0 - 1.0
        y = (np.arange(h) + 0.5) / h * 2.0 - 1.0
        X, Y = np.meshgrid(x, y)  # (H, W), row 0 = bottom
        inv = np.linalg.inv(self.view_projection)

        def unproject(z):
            ndc = np.stack([X, Y, np.full_like(X, z), np.ones_like(X)], axis=-1)
            p = ndc @ inv.T
            return p[..., :3] / p[..., 3:4]

        near, far = unproject(-1.0), unproject(1.0)
        d = far - near
        d /= np.linalg.norm(d, axis=-1, keepdims=True)
        origin = np.broadcast_to(self.eye, near.shape).copy() if self.is_perspective else near
        return origin, d
