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


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("reach", [1, 2])
def test_near_marks_every_particle_within_h_of_a_flagged_one(dim, reach):
    """The wall particles that gather (extrapolated wall pressure) come from near()."""
    rng = np.random.default_rng(3)
    x = rng.random((1500, dim))
    flag = x[:, 0] < 0.3  # a slab of "fluid"
    x3 = as3(x)
    grid = BucketGrid(dim, H, lo=np.zeros(3), hi=np.ones(3), reach=reach)
    grid.assign(x3, len(x3))
    near = grid.near(flag, np.zeros(len(x3), dtype=np.bool_))
    dist = cKDTree(x[flag]).query(x)[0]
    assert np.all(near[dist <= H])  # every particle within h of a flagged one
    assert np.all(near[flag])
    assert not np.all(near)  # and not simply everyone: far particles are left out
    assert np.all(x[near, 0] < 0.3 + 2 * H + 1e-12)  # within the cells' reach
