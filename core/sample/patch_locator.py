"""Point location on the exemplar patch (thesis 4.1, "Propagating Mesh Processing").

The exemplar's value at a target vertex is the barycentric interpolation on the exemplar triangles
embedded in the exemplar's (u, v) plane (``PatchLocator``: a uniform-grid point location,
vectorised); a target point outside the exemplar's footprint takes the nearest exemplar vertex's
value.
"""
from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from .exemplar import PropagationError

__all__ = ["PatchLocator"]

BIN_DENSITY = 8.0


class PatchLocator:
    """Point location in a triangulated 2-D patch, vectorised with a uniform bin grid.

    uv: (n, 2) vertex positions in the plane; faces: (f, 3) indices into uv.  ``weights(points)``
    returns (corners (m, 3), barycentric (m, 3), hit (m,)): for points inside a triangle, its corners
    and barycentric coordinates; for points outside every triangle, the nearest vertex (weight 1).
    """

    def __init__(self, uv, faces, tolerance=1e-6):
        self.uv = np.asarray(uv, dtype=np.float64)
        self.faces = np.asarray(faces, dtype=np.int64)
        self.tolerance = tolerance
        f = self.faces.shape[0]
        if f == 0:
            raise PropagationError("patch has no triangles")
        tri = self.uv[self.faces]
        lo, hi = tri.min(axis=1), tri.max(axis=1)
        self.origin = lo.min(axis=0)
        extent = float(np.max(hi.max(axis=0) - self.origin))
        self.nbins = int(max(1, min(512, np.sqrt(BIN_DENSITY * f))))
        self.cell = max(extent, 1e-300) / self.nbins * (1 + 1e-9)
        i0 = np.clip(np.floor((lo - self.origin) / self.cell).astype(np.int64), 0, self.nbins - 1)
        i1 = np.clip(np.floor((hi - self.origin) / self.cell).astype(np.int64), 0, self.nbins - 1)
        # barycentric transform: [l1, l2] = Minv @ (p - a)
        a = tri[:, 0]
        e1 = tri[:, 1] - a
        e2 = tri[:, 2] - a
        det = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
        self.valid = np.abs(det) > 1e-14 * max(extent, 1e-300) ** 2
        det = np.where(self.valid, det, 1.0)
        self.a = a
        self.minv = np.stack([np.stack([e2[:, 1], -e2[:, 0]], axis=1),
                              np.stack([-e1[:, 1], e1[:, 0]], axis=1)], axis=1) / det[:, None, None]
        # one row per triangle for the point tests: a (2), Minv row-major (4)
        self._rows = np.concatenate([a, self.minv.reshape(-1, 4)], axis=1)
        # degenerate triangles never win a point (their score would be -inf): left out of the bins
        wx = i1[:, 0] - i0[:, 0] + 1
        counts = np.where(self.valid, wx * (i1[:, 1] - i0[:, 1] + 1), 0)
        tri_id = np.repeat(np.arange(f), counts)
        local = np.arange(tri_id.shape[0]) - np.repeat(np.cumsum(counts) - counts, counts)
        wxr = wx[tri_id]
        bx = i0[tri_id, 0] + local % wxr
        by = i0[tri_id, 1] + local // wxr
        b = by * self.nbins + bx
        order = np.argsort(b, kind="stable")
        self.bin_tris = tri_id[order]
        self.bin_start = np.searchsorted(b[order], np.arange(self.nbins * self.nbins + 1))
        self._tree = None

    def weights(self, points, nearest=True):
        """(corners, barycentric, hit) of every point; ``nearest`` False leaves the points
        outside every triangle without the nearest-vertex fallback (corners 0, weights 0)."""
        p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        m = p.shape[0]
        corners = np.zeros((m, 3), dtype=np.int64)
        bary = np.zeros((m, 3))
        hit = np.zeros(m, dtype=bool)
        g = np.floor((p - self.origin) / self.cell).astype(np.int64)
        inside_grid = np.all((g >= 0) & (g < self.nbins), axis=1)
        pts = np.flatnonzero(inside_grid)
        if pts.shape[0]:
            b = g[pts, 1] * self.nbins + g[pts, 0]
            start = self.bin_start[b]
            cnt = self.bin_start[b + 1] - start
            busy = cnt > 0
            pts, start, cnt = pts[busy], start[busy], cnt[busy]
            # (point, triangle of its bin) pairs, a point's pairs contiguous
            first = np.cumsum(cnt) - cnt
            pair_pt = np.repeat(pts, cnt)
            pair_tri = self.bin_tris[np.arange(pair_pt.shape[0]) + np.repeat(start - first, cnt)]
            row = np.take(self._rows, pair_tri, axis=0)
            dx = p[pair_pt, 0] - row[:, 0]
            dy = p[pair_pt, 1] - row[:, 1]
            l1 = row[:, 2] * dx + row[:, 3] * dy
            l2 = row[:, 4] * dx + row[:, 5] * dy
            l0 = 1.0 - l1 - l2
            score = np.minimum(l0, np.minimum(l1, l2))
            # best triangle per point (the first of the highest score): a maximum per group, no
            # sort; the first top pair of each group by a search among the top pairs
            sel = np.zeros(0, dtype=np.int64)
            if first.shape[0]:
                best = np.maximum.reduceat(score, first)
                top = np.flatnonzero(score == np.repeat(best, cnt))
                sel = top[np.searchsorted(top, first)]
            ok = score[sel] >= -self.tolerance
            sel = sel[ok]
            q = pair_pt[sel]
            corners[q] = self.faces[pair_tri[sel]]
            bb = np.stack([l0[sel], l1[sel], l2[sel]], axis=1)
            bb = np.clip(bb, 0.0, None)
            bary[q] = bb / bb.sum(axis=1, keepdims=True)
            hit[q] = True
        miss = np.flatnonzero(~hit) if nearest else np.zeros(0, dtype=np.int64)
        if miss.shape[0]:
            if self._tree is None:
                used = np.unique(self.faces)
                self._used = used
                self._tree = cKDTree(self.uv[used])
            _, nearest = self._tree.query(p[miss])
            corners[miss] = self._used[nearest][:, None]
            bary[miss] = [1.0, 0.0, 0.0]
        return corners, bary, hit

    def interpolate(self, values, points, nearest=True):
        """The values interpolated at the points, and hit; ``nearest`` False: 0 outside every
        triangle instead of the nearest vertex's value."""
        corners, bary, hit = self.weights(points, nearest=nearest)
        vals = np.asarray(values, dtype=np.float64)
        out = np.einsum("mk,mk...->m...", bary, vals[corners])
        return out, hit
