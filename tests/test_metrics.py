"""The leak counter on hand-made configurations."""

import numpy as np
import pytest

from telesph.metrics import leaked_below_sheet

L, LB = 1.0, 0.5


def sheet(width=10.0, z0=0.0, layers=3, sag=0.0, dim=2):
    """A sheet of ``layers`` rows at body spacing, optionally sagging as a parabola."""
    xs = np.arange(0.0, width + 1e-9, LB)
    if dim == 2:
        plane = xs[:, None]
    else:
        plane = np.stack(np.meshgrid(xs, xs, indexing="ij"), -1).reshape(-1, 2)
    r2 = np.sum((plane - width / 2) ** 2, axis=1) / (width / 2) ** 2
    top = z0 - sag * (1 - np.minimum(r2, 1))
    rows = [np.column_stack([plane, top - k * LB]) for k in range(layers)]
    return np.concatenate(rows)


@pytest.mark.parametrize("dim", [2, 3])
def test_fluid_above_a_flat_sheet_has_not_leaked(dim):
    body = sheet(dim=dim)
    plane = np.full((5, dim - 1), 5.0)
    above = np.column_stack([plane, np.linspace(0.5, 3, 5)])
    assert not leaked_below_sheet(above, body, L).any()
    below = np.column_stack([plane, np.linspace(-2.0, -5.0, 5)])
    assert leaked_below_sheet(below, body, L).all()


def test_fluid_inside_a_bag_below_the_rim_has_not_leaked():
    body = sheet(sag=4.0)
    inside = np.array([[5.0, -3.0], [4.0, -2.5], [6.5, -1.0]])  # below the rim, above the bag
    assert not leaked_below_sheet(inside, body, L).any()
    under = np.array([[5.0, -6.5], [3.0, -5.5]])  # under the bag's bottom layer
    assert leaked_below_sheet(under, body, L).all()


def test_fluid_beyond_the_sheet_edge_never_counts():
    body = sheet(width=10.0)
    beside = np.array([[12.0, -3.0], [-2.0, -8.0]])
    assert not leaked_below_sheet(beside, body, L).any()


def test_margin_and_torn_sheet():
    body = sheet()
    just_below = np.array([[5.0, -1.2]])  # the bottom layer sits at -1.0
    assert leaked_below_sheet(just_below, body, L).all()
    assert not leaked_below_sheet(just_below, body, L, margin=0.5).any()
    torn = body[np.abs(body[:, 0] - 5.0) > 1.2]  # a gap across x = 4..6
    through = np.array([[5.0, -3.0]])
    assert leaked_below_sheet(through, torn, L).all()  # the gap takes its neighbours' height
    assert leaked_below_sheet(np.zeros((0, 2)), body, L).shape == (0,)
