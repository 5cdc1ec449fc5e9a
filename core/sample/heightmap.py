"""Ray-cast heightmaps on vertex tangent planes (thesis 4.1, Figure 4.2).

For each centre c with frame (u, v, n), the square [-eps, eps]^2 of its tangent plane is divided
into grid x grid cells; cell (i, j) has its centre at tangent coordinates
``(u, v) = ((j + .5)/G*2 - 1) * eps, ((i + .5)/G*2 - 1) * eps`` (row i = v, column j = u).
Only cells whose centre lies inside the disc of radius eps are used (208 of 256 for G = 16); the
others are NaN.  Each used cell's centre p gets the signed height (positive along +n) of the
surface hit closest to p (smallest |t|) on the line through p along the normal, within
``max_height`` (default eps) on either side; a cell with no hit in that range is a miss, NaN.
This is the thesis's "one ray along +n and one along -n, keep the closest hit", bounded.

Rays and the origin's own surface: p lies on the tangent plane, generally off the surface, but on
flat parts exactly on it, where a ray starting on a triangle may or may not report it.  No ray
starts at p: the first ray starts at p + max_height*m (m = +-n, the side where the surface is
guessed to be below, see ``surface_side``) towards -m and reports the highest hit along m; if it
is at or below p it is the closest.  Otherwise rays restart ``offset`` (1e-3 eps) below the last
hit, bounded to the best |h| so far, until no closer hit exists (``_closest_heights``).  So a
plane through p is found at height 0 and the result is independent of the guess, which only
saves rays (about one ray per cell where it is right, two where it is wrong).

Intersections use Embree (embreex, the engine behind trimesh's RayMeshIntersector) with bounded
rays (``tfar``), ``query='DISTANCE'``, on ``threads`` threads (embree releases the GIL).
"""
from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor

import numpy as np

__all__ = ["EmbreeIntersector", "disc_mask", "cell_coordinates", "heightmaps", "surface_side",
           "DEFAULT_MAX_HEIGHT", "RAY_OFFSET"]

DEFAULT_MAX_HEIGHT = 1.0  # rays reach max_height = DEFAULT_MAX_HEIGHT * eps on each side
RAY_OFFSET = 1e-3  # ray origins start RAY_OFFSET * eps behind the tangent-plane point


def cell_coordinates(grid: int) -> np.ndarray:
    """Cell-centre coordinates in units of eps: ``(k + .5)/grid*2 - 1`` for k = 0..grid-1."""
    return ((np.arange(grid) + 0.5) / grid * 2.0 - 1.0)


def disc_mask(grid: int) -> np.ndarray:
    """(grid, grid) bool: cells whose centre lies inside the unit disc (208 for grid 16)."""
    c = cell_coordinates(grid)
    return (c[None, :] ** 2 + c[:, None] ** 2) <= 1.0


class EmbreeIntersector:
    """An Embree scene of a triangle mesh answering bounded ray-distance queries.

    Built directly with embreex (as trimesh's ``ray_pyembree.RayMeshIntersector`` does); or wrap
    an existing trimesh RayMeshIntersector with ``from_trimesh``.  Coordinates are shifted by the
    bounding-box centre and scaled (``scale``) before conversion to float32 for precision.
    """

    def __init__(self, vertices, faces, *, _scene=None, _origin=None, _scale=None):
        from embreex import rtcore_scene
        from embreex.mesh_construction import TriangleMesh

        if _scene is not None:
            self.scene, self.origin, self.scale = _scene, np.asarray(_origin, float), float(_scale)
            return
        v = np.asarray(vertices, dtype=np.float64)
        f = np.asarray(faces)
        lo, hi = v.min(axis=0), v.max(axis=0)
        diag = float(np.linalg.norm(hi - lo)) or 1.0
        self.origin = (lo + hi) / 2.0
        self.scale = 100.0 / diag
        self.scene = rtcore_scene.EmbreeScene()
        TriangleMesh(scene=self.scene,
                     vertices=((v - self.origin) * self.scale).astype(np.float32),
                     indices=np.ascontiguousarray(f, dtype=np.int32))

    @classmethod
    def from_trimesh(cls, intersector):
        """Wrap ``trimesh.ray.ray_pyembree.RayMeshIntersector`` (TypeError for any other kind)."""
        try:
            from trimesh.ray.ray_pyembree import RayMeshIntersector
        except ImportError as exc:  # embreex missing
            raise TypeError(f"trimesh's embree intersector is unavailable: {exc}") from None
        if not isinstance(intersector, RayMeshIntersector):
            raise TypeError(f"intersector must be embree-backed (trimesh.ray.ray_pyembree."
                            f"RayMeshIntersector), got {type(intersector).__module__}."
                            f"{type(intersector).__name__}")
        wrap = intersector._scene  # trimesh's _EmbreeWrap: .scene, .origin, .scale
        return cls(None, None, _scene=wrap.scene, _origin=wrap.origin, _scale=wrap.scale)

    def distances(self, origins, directions, tfar, threads: int = 2, chunk: int = 65536):
        """Distance to the first hit within ``tfar`` (world units) per ray; ``inf`` for a miss.

        ``directions`` must be unit vectors.  ``tfar`` is a scalar or an (R,) array.
        """
        o = ((np.asarray(origins, np.float64) - self.origin) * self.scale).astype(np.float32)
        limit = np.asarray(tfar, np.float64) * self.scale
        t = self.scene_distances(o, directions, limit, threads=threads, chunk=chunk)
        return t.astype(np.float64) / self.scale

    def scene_distances(self, origins, directions, tfar, threads: int = 2, chunk: int = 65536):
        """``distances`` in the scene's own (shifted, scaled) float32 coordinates."""
        o = np.ascontiguousarray(origins, dtype=np.float32)
        d = np.ascontiguousarray(directions, dtype=np.float32)
        n = len(o)
        limit = np.ascontiguousarray(np.broadcast_to(np.asarray(tfar, np.float32), (n,)))
        out = np.empty(n, dtype=np.float32)

        def run(start):
            s = slice(start, min(start + chunk, n))
            t = self.scene.run(o[s], d[s], dists=limit[s].copy(), query="DISTANCE")
            out[s] = np.where(t < limit[s], t, np.inf)

        starts = range(0, n, chunk)
        if threads > 1 and n > chunk:
            with ThreadPoolExecutor(threads) as pool:
                list(pool.map(run, starts))
        else:
            for s in starts:
                run(s)
        return out


def surface_side(vertices, faces, normals) -> np.ndarray:
    """+1 where the one-ring lies below the tangent plane (locally convex along +n), else -1.

    Only a guess of which side of the tangent plane the surface lies on, used to order the rays;
    the heights do not depend on it.
    """
    v = np.asarray(vertices, np.float64)
    f = np.asarray(faces, np.int64)
    n = np.asarray(normals, np.float64)
    a = f.ravel()
    b = np.roll(f, -1, axis=1).ravel()
    acc = (np.bincount(a, weights=np.einsum("ij,ij->i", v[b] - v[a], n[a]), minlength=len(v))
           + np.bincount(b, weights=np.einsum("ij,ij->i", v[a] - v[b], n[b]), minlength=len(v)))
    return np.where(acc <= 0, 1.0, -1.0)


def _closest_heights(intersector, p, m, reach, offset, threads):
    """Signed height along m (unit, (R, 3)) of the hit closest to p within [-reach, reach].

    Everything in the intersector's scene coordinates (float32).

    Ray A starts at p + reach*m towards -m: its first hit is the highest along m, g.  If g <= 0
    it is also the closest to p (nothing lies above it).  Otherwise a hit closer to p may lie
    below g: rays are cast again from just below the last hit, towards -m, bounded to the
    current best |h|, until none is closer.  One ray per cell where the surface lies below p
    along m, two (rarely more) where it lies above.
    """
    t = intersector.scene_distances(p + reach * m, -m, 2.0 * reach + offset, threads=threads)
    g = reach - t  # -inf for a miss
    out = np.where(np.isfinite(g), g, np.nan)
    active = np.flatnonzero(g > 0)
    best = g[active]
    top = best - offset
    for _ in range(8):
        if len(active) == 0:
            break
        o = p[active] + top[:, None] * m[active]
        t = intersector.scene_distances(o, -m[active], top + best + offset, threads=threads)
        x = top - t
        hit = np.isfinite(x)
        above = hit & (x >= 0)
        below = hit & (x < 0)
        closer_below = below & (-x < best)
        out[active[closer_below]] = x[closer_below]
        done = ~above
        out[active[done & ~closer_below]] = best[done & ~closer_below]
        best = np.where(above, x, best)
        active, best, top = active[above], best[above], best[above] - offset
    if len(active):  # more than 8 sheets within reach: keep the closest found above
        out[active] = best
    return out


def heightmaps(mesh_vertices, faces, centres, normals, u, v, eps, grid: int = 16,
               intersector=None, max_height=None, threads: int = 2, batch: int = 4096,
               progress=None, side=None) -> np.ndarray:
    """Signed heightmaps (K, grid, grid) float32 for K frames (thesis 4.1).

    ``centres``, ``normals``, ``u``, ``v``: (K, 3) (unit normal, unit tangents) in mesh
    coordinates; the frames need not be those of mesh vertices (propagation samples rotated frames
    at arbitrary points).  NaN marks misses and cells outside the disc.  ``intersector``: an
    ``EmbreeIntersector`` or trimesh embree ``RayMeshIntersector`` to reuse (built from
    ``mesh_vertices``/``faces`` when None).  ``max_height`` defaults to ``DEFAULT_MAX_HEIGHT *
    eps``.  ``side`` (K,) of +-1: optional guess of the surface lying below (+1) or above (-1)
    the tangent plane, only to save rays (``surface_side``); the result does not depend on it.
    ``progress(fraction)`` is called after each batch of ``batch`` centres; if it returns False
    the computation stops and None is returned.
    """
    if intersector is None:
        intersector = EmbreeIntersector(mesh_vertices, faces)
    elif not isinstance(intersector, EmbreeIntersector):
        intersector = EmbreeIntersector.from_trimesh(intersector)
    eps = float(eps)
    if not eps > 0:
        raise ValueError(f"heightmaps: eps must be positive, got {eps}")
    reach = DEFAULT_MAX_HEIGHT * eps if max_height is None else float(max_height)
    offset = RAY_OFFSET * eps
    c = np.asarray(centres, np.float64).reshape(-1, 3)
    n = np.asarray(normals, np.float64).reshape(-1, 3)
    tu = np.asarray(u, np.float64).reshape(-1, 3)
    tv = np.asarray(v, np.float64).reshape(-1, 3)
    if not (len(c) == len(n) == len(tu) == len(tv)):
        raise ValueError("heightmaps: centres, normals, u and v must have the same length")
    sgn = np.ones(len(c)) if side is None else np.where(np.asarray(side).ravel() < 0, -1.0, 1.0)
    if len(sgn) != len(c):
        raise ValueError("heightmaps: side must have one entry per centre")
    mask = disc_mask(grid).ravel()
    k = intersector.scale
    coords = (cell_coordinates(grid) * eps * k).astype(np.float32)
    cu = np.tile(coords, grid)[mask]  # column j -> u
    cv = np.repeat(coords, grid)[mask]  # row i -> v
    cells = int(mask.sum())
    cs = ((c - intersector.origin) * k).astype(np.float32)
    tu32, tv32 = tu.astype(np.float32), tv.astype(np.float32)
    m_all = (n * sgn[:, None]).astype(np.float32)
    reach_s, offset_s = np.float32(reach * k), np.float32(offset * k)
    out = np.full((len(c), grid * grid), np.nan, dtype=np.float32)
    for start in range(0, len(c), batch):
        s = slice(start, min(start + batch, len(c)))
        p = np.empty((s.stop - s.start, cells, 3), dtype=np.float32)
        for axis in range(3):  # per component: contiguous, no (.., 3)-strided broadcasting
            p[:, :, axis] = (cs[s, axis, None] + cu[None, :] * tu32[s, axis, None]
                             + cv[None, :] * tv32[s, axis, None])
        p = p.reshape(-1, 3)
        m = np.repeat(m_all[s], cells, axis=0)
        h = _closest_heights(intersector, p, m, reach_s, offset_s, threads)
        with np.errstate(invalid="ignore"):
            h = np.where(np.abs(h) <= reach_s, h, np.nan)  # the range is symmetric
        out[s, mask] = h.reshape(-1, cells) * (sgn[s, None] / k)
        if progress is not None and progress(s.stop / len(c)) is False:
            return None
    return out.reshape(len(c), grid, grid)
