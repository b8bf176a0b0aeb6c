"""The bucket grid returns exactly the pairs scipy's cKDTree returns (r <= h)."""

import numpy as np
import pytest
from scipy.spatial import cKDTree

from telesph.grid import BucketGrid

H = 0.1


def as3(x):
    out = np.zeros((x.shape[0], 3))
    out[:, : x.shape[1]] = x
    return out


def grid_pairs(x, h=H, lo=None, hi=None, sort=True, reach=1):
    dim = x.shape[1]
    x3 = as3(x)
    grid = BucketGrid(dim, h, lo=lo, hi=hi, reach=reach)
    order = grid.assign(x3, len(x3))
    ids = np.arange(len(x3))
    if sort:  # the way the solver uses it: permute memory, then search
        x3 = np.ascontiguousarray(x3[order])
        ids = ids[order]
        grid.mark_sorted()
    start, index = grid.neighbours(x3)
    pairs = set()
    counts = np.diff(start)
    rows = np.repeat(np.arange(len(x3)), counts)
    for i, j in zip(ids[rows], ids[index], strict=True):
        pairs.add((min(i, j), max(i, j)))
    # every pair must be listed from both sides
    assert len(index) == 2 * len(pairs)
    return pairs


def tree_pairs(x, h=H):
    return {(int(i), int(j)) for i, j in cKDTree(x).query_pairs(h)}


def configurations(dim, rng):
    n = 600 if dim == 2 else 1500
    uniform = rng.random((n, dim))
    centres = rng.random((5, dim))
    clustered = centres[rng.integers(0, 5, n)] + 0.02 * rng.standard_normal((n, dim))
    base = rng.random((n // 3, dim))
    coincident = np.concatenate([base, base, base[: n // 6]])
    # on cell faces: multiples of the cell size and of half of it
    lattice = np.stack(np.meshgrid(*([np.arange(0, 0.8, H / 2)] * dim), indexing="ij"), -1)
    faces = lattice.reshape(-1, dim)
    return {"uniform": uniform, "clustered": clustered, "coincident": coincident,
            "cell_faces": faces}


@pytest.mark.parametrize("dim", [2, 3])
def test_grid_matches_ckdtree(dim):
    rng = np.random.default_rng(1)
    for name, x in configurations(dim, rng).items():
        for sort in (True, False):
            for reach in (1, 2):
                assert grid_pairs(x, sort=sort, reach=reach) == tree_pairs(x), (name, sort, reach)


@pytest.mark.parametrize("dim", [2, 3])
def test_particles_outside_fixed_grid_are_still_found(dim):
    rng = np.random.default_rng(2)
    x = rng.random((800, dim)) * 3.0 - 1.0  # box [-1, 2]^d, grid only on [0, 1]^d
    lo, hi = np.zeros(3), np.ones(3)
    for reach in (1, 2):
        assert grid_pairs(x, h=0.15, lo=lo, hi=hi, reach=reach) == tree_pairs(x, h=0.15)


def test_non_finite_positions_do_not_crash_and_others_stay_exact():
    rng = np.random.default_rng(3)
    x = rng.random((300, 2))
    x[7] = np.nan
    x[11] = np.inf
    pairs = grid_pairs(x)
    good = np.isfinite(x).all(axis=1)
    expected = {(int(np.flatnonzero(good)[i]), int(np.flatnonzero(good)[j]))
                for i, j in cKDTree(x[good]).query_pairs(H)}
    assert pairs == expected


def test_counting_sort_groups_particles_by_cell():
    rng = np.random.default_rng(4)
    x = as3(rng.random((500, 3)))
    grid = BucketGrid(3, 0.2)
    order = grid.assign(x, 500)
    cells = grid.cell[:500][order]
    assert np.all(np.diff(cells) >= 0)
    assert sorted(order.tolist()) == list(range(500))


def test_cell_size_below_support_is_refused():
    with pytest.raises(ValueError, match="cell size"):
        BucketGrid(2, 0.1, cell_size=0.05)
    with pytest.raises(ValueError, match="reach"):
        BucketGrid(2, 0.1, reach=0)


def grid_order_rows(grid, x3, h, rows_of, among):
    """Brute force: for each particle in ``rows_of``, the particles of ``among`` within h, in
    grid order (ascending cell, then the order within a cell): the order a scan gives."""
    pos = np.empty(grid.n, dtype=np.int64)
    pos[grid.order[: grid.n]] = np.arange(grid.n)
    tree = cKDTree(x3)
    out = {}
    for i in np.flatnonzero(rows_of):
        js = [j for j in tree.query_ball_point(x3[i], h) if j != i and among[j]]
        out[int(i)] = sorted(js, key=lambda j: pos[j])
    return out


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("reach", [1, 2])
@pytest.mark.parametrize("sort", [True, False])
def test_lists_are_in_grid_order_and_gathered_rows_hold_the_active_neighbours(dim, reach, sort):
    """The scan (rows cut to the cells within h) lists each neighbour in grid order; rows of
    ``gather`` particles (the wall particles that gather their pressure) are read off the
    active rows by symmetry and hold exactly the active particles within h, in grid order."""
    rng = np.random.default_rng(5)
    x = rng.random((1500, dim))
    x[:40] = x[40:80]  # coincident pairs
    x[80:120, 0] = 1.4 + rng.random(40)  # clamped into the border cells of a fixed grid
    x3 = as3(x)
    grid = BucketGrid(dim, H, lo=np.zeros(3), hi=np.ones(3), reach=reach)
    order = grid.assign(x3, len(x3))
    if sort:
        x3 = np.ascontiguousarray(x3[order])
        grid.mark_sorted()
    active = x3[:, 1] < 0.5  # "fluid": half the box
    gather = ~active
    start, index = grid.neighbours(x3, active, gather=gather)
    rows = {i: index[start[i]:start[i + 1]].tolist() for i in range(len(x3))}
    everyone = np.ones(len(x3), dtype=bool)
    want = grid_order_rows(grid, x3, H, active, everyone)
    assert all(rows[i] == want[i] for i in want)
    want = grid_order_rows(grid, x3, H, gather, active)
    assert all(rows[i] == want[i] for i in want)
    assert sum(len(r) for i, r in rows.items() if gather[i]) > 100  # some rows were gathered
    assert start[-1] == sum(len(r) for r in rows.values())
