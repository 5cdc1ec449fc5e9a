"""Conforming tetrahedralisation of grids and unstructured cells (thesis 3.2, appendix C).

Expectations are geometric facts: total volume equals the cells' volume, every tetrahedron is
positively oriented, and a conforming mesh has every interior triangle shared by exactly two
tetrahedra, so its boundary triangles are exactly the outer faces of the cells.
"""
import numpy as np
import pytest

from core.volume.model import TetVolume, VolumeError, signed_volumes
from core.volume.tetrahedralize import (
    CELL_FACES, FIVE_TET_TEMPLATES, grid_to_tets, split_cells, split_quads,
)


def face_counts(tets):
    f = np.concatenate([tets[:, [1, 2, 3]], tets[:, [0, 2, 3]], tets[:, [0, 1, 3]], tets[:, [0, 1, 2]]])
    key, counts = np.unique(np.sort(f, axis=1), axis=0, return_counts=True)
    return key, counts


def grid_points(dims, jitter=0.0, seed=0):
    nx, ny, nz = dims
    z, y, x = np.meshgrid(np.arange(nz), np.arange(ny), np.arange(nx), indexing="ij")
    p = np.stack([x.ravel(), y.ravel(), z.ravel()], axis=1).astype(np.float64)
    if jitter:
        p += np.random.default_rng(seed).uniform(-jitter, jitter, p.shape)
    return p


def test_templates_are_two_mirror_five_tet_splits_of_the_unit_cube():
    corners = np.array([[c & 1, (c >> 1) & 1, (c >> 2) & 1] for c in range(8)], dtype=float)
    for parity in (0, 1):
        t = FIVE_TET_TEMPLATES[parity]
        vol6 = signed_volumes(corners, t)
        assert np.all(vol6 > 0)
        assert np.isclose(vol6.sum() / 6, 1.0)  # the five fill the cube
        assert np.isclose(vol6[0] / 6, 1 / 3)  # central tetrahedron
        assert np.allclose(vol6[1:] / 6, 1 / 6)
    # the central tetrahedra use complementary corner sets
    assert set(FIVE_TET_TEMPLATES[0][0]) | set(FIVE_TET_TEMPLATES[1][0]) == set(range(8))


@pytest.mark.parametrize("dims", [(2, 2, 2), (3, 4, 5), (6, 3, 2)])
def test_grid_to_tets_counts_orientation_volume_and_conformity(dims):
    nx, ny, nz = dims
    cx, cy, cz = nx - 1, ny - 1, nz - 1
    tets = grid_to_tets(dims)
    assert tets.dtype == np.int32 and tets.shape == (5 * cx * cy * cz, 4)
    # exact volume on the regular grid; orientation also survives a small jitter
    vol6 = signed_volumes(grid_points(dims), tets)
    assert np.all(vol6 > 0)
    assert np.isclose(vol6.sum() / 6, cx * cy * cz)
    p = grid_points(dims, jitter=0.1, seed=1)
    assert np.all(signed_volumes(p, tets) > 0)
    key, counts = face_counts(tets.astype(np.int64))
    assert counts.max() == 2
    # boundary triangles: 2 per boundary quad
    assert np.count_nonzero(counts == 1) == 2 * 2 * (cx * cy + cy * cz + cx * cz)
    vol = TetVolume.from_arrays(p, tets, p[:, 0])
    assert vol.degenerate_removed == 0 and vol.reoriented == 0
    assert np.unique(tets).size == nx * ny * nz


def test_grid_neighbours_share_diagonals():
    """Cells of opposite parity cut their shared face with the same diagonal."""
    tets = grid_to_tets((3, 2, 2)).astype(np.int64)
    key, counts = face_counts(tets)
    # the shared face x=1 has corners 1, 4, 7, 10 (i=1): both triangles on it appear twice
    on_face = key[np.all(np.isin(key, [1, 4, 7, 10]), axis=1)]
    assert len(on_face) == 2
    assert np.all(counts[np.all(np.isin(key, [1, 4, 7, 10]), axis=1)] == 2)


def test_iblank_drops_cells_touching_blanked_points():
    dims = (4, 3, 3)
    ib = np.ones(36, dtype=np.int32)
    ib[0] = 0  # corner point: only cell (0,0,0) touches it
    assert len(grid_to_tets(dims, iblank=ib)) == 5 * (3 * 2 * 2 - 1)
    ib[:] = 1
    ib[1 + 4 * (1 + 3 * 1)] = 0  # interior point (1,1,1): 8 cells touch it
    assert len(grid_to_tets(dims, iblank=ib)) == 5 * (12 - 8)
    ib[:] = -1  # negative iblank (overset fringe) is not blanked
    assert len(grid_to_tets(dims, iblank=ib)) == 60


def test_grid_to_tets_rejects_flat_grids():
    with pytest.raises(VolumeError, match="no hexahedral cells"):
        grid_to_tets((5, 5, 1))
    with pytest.raises(VolumeError, match="iblank"):
        grid_to_tets((2, 2, 2), iblank=np.ones(7))


def test_split_quads_uses_the_smallest_vertex_diagonal():
    tris = split_quads(np.array([[7, 3, 9, 5], [2, 8, 4, 6]]))
    assert tris.tolist() == [[3, 9, 5], [3, 5, 7], [2, 8, 4], [2, 4, 6]]


CANONICAL = {
    "hexahedron": (np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0, 0, 1], [1, 0, 1], [1, 1, 1], [0, 1, 1]], float), 1.0),
    "wedge": (np.array([[0, 0, 0], [0, 1, 0], [1, 0, 0], [0, 0, 1], [0, 1, 1], [1, 0, 1]], float), 0.5),
    "pyramid": (np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0.5, 0.5, 1]], float), 1 / 3),
}


@pytest.mark.parametrize("ctype", sorted(CANONICAL))
def test_split_each_cell_type_for_every_labelling(ctype):
    """Whatever vertex is the smallest, the split fills the cell with positive tetrahedra."""
    pts, volume = CANONICAL[ctype]
    n = len(pts)
    rng = np.random.default_rng(2)
    for trial in range(40):
        labels = rng.permutation(100)[:n]  # global ids of the local vertices
        p = np.zeros((100, 3))
        p[labels] = pts
        tets, parent = split_cells(ctype, labels[None, :])
        vol6 = signed_volumes(p, tets)
        assert np.all(vol6 > 1e-12), (ctype, labels)
        assert np.isclose(vol6.sum() / 6, volume)
        assert np.all(parent == 0)
    # outward faces really are outward for the canonical cell
    c = pts.mean(axis=0)
    for f in CELL_FACES[ctype]:
        a, b, d = pts[f[0]], pts[f[1]], pts[f[2]]
        assert np.dot(np.cross(b - a, d - a), a - c) > 0


def _mixed_mesh(rng):
    """A 2x2x1 block of unit cubes: one hex, one cube as 2 wedges, one as 6 pyramids (+centre),
    one hex; random global vertex numbering."""
    corners = {}

    def vid(x, y, z):
        return corners.setdefault((x, y, z), len(corners))

    def cube(i, j):
        return [vid(i, j, 0), vid(i + 1, j, 0), vid(i + 1, j + 1, 0), vid(i, j + 1, 0),
                vid(i, j, 1), vid(i + 1, j, 1), vid(i + 1, j + 1, 1), vid(i, j + 1, 1)]

    hexes = [cube(0, 0), cube(1, 1)]
    c = cube(1, 0)  # split into two wedges along the diagonal 0-2 of its bottom face
    # VTK wedge order: the base triangle (0, 1, 2) faces away from (3, 4, 5)
    wedges = [[c[0], c[2], c[1], c[4], c[6], c[5]], [c[0], c[3], c[2], c[4], c[7], c[6]]]
    d = cube(0, 1)
    centre = len(corners)
    corners[(0.5, 1.5, 0.5)] = centre
    faces = [(0, 3, 2, 1), (4, 5, 6, 7), (0, 1, 5, 4), (1, 2, 6, 5), (2, 3, 7, 6), (3, 0, 4, 7)]
    pyramids = [[d[f[0]], d[f[3]], d[f[2]], d[f[1]], centre] for f in faces]  # base seen from apex CCW
    pts = np.zeros((len(corners), 3))
    for xyz, i in corners.items():
        pts[i] = xyz
    perm = rng.permutation(len(pts))  # new id of old vertex i
    newpts = np.zeros_like(pts)
    newpts[perm] = pts
    mp = lambda cells: perm[np.array(cells)]  # noqa: E731
    return newpts, {"hexahedron": mp(hexes), "wedge": mp(wedges), "pyramid": mp(pyramids)}


def test_mixed_cells_conform_across_shared_quads():
    rng = np.random.default_rng(3)
    for trial in range(30):
        pts, cells = _mixed_mesh(rng)
        tets = np.concatenate([split_cells(k, v)[0] for k, v in cells.items()])
        vol6 = signed_volumes(pts, tets)
        assert np.all(vol6 > 1e-12)
        assert np.isclose(vol6.sum() / 6, 4.0)
        key, counts = face_counts(tets)
        assert counts.max() == 2
        # outer boundary of the 2x2x1 block: 4 + 4 (top/bottom) + 8 (sides) unit quads, 2 tris each
        assert np.count_nonzero(counts == 1) == 32


def test_split_cells_rejects_bad_input():
    with pytest.raises(VolumeError, match="cannot split"):
        split_cells("polyhedron", np.zeros((1, 8), int))
    with pytest.raises(VolumeError, match="8 vertices"):
        split_cells("hexahedron", np.zeros((1, 6), int))
