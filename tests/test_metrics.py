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


# -- the mesh leak counter (telesph.metrics.leak_census) -------------------------------

from telesph.metrics import below_mesh, leak_census, sheet_mesh  # noqa: E402


def census(x_fluid, x0, x_now=None, floor=-100.0, margin=0.0, contact=L, rim_radius=0.5 * L):
    """The census of fluid ``x_fluid`` against a sheet built at ``x0`` and now at ``x_now``
    (the same rows), ids 0..n-1."""
    ids = np.arange(len(x0))
    mesh = sheet_mesh(ids, x0, LB)
    now = x0 if x_now is None else x_now
    return leak_census(np.asarray(x_fluid, float), mesh, lambda q: now[q], floor, margin,
                       contact, rim_radius)


def polyline(points, step=LB):
    """A one-layer 2D sheet built flat at y = 0 (x0) and bent now along ``points`` with
    its particles spread evenly along the path (same count)."""
    pts = np.asarray(points, float)
    seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    n = int(round(s[-1] / step)) + 1
    u = np.linspace(0.0, s[-1], n)
    now = np.column_stack([np.interp(u, s, pts[:, 0]), np.interp(u, s, pts[:, 1])])
    x0 = np.column_stack([np.arange(n) * LB, np.zeros(n)])
    return x0, now


def test_mesh_counter_agrees_with_the_column_counter_on_a_flat_and_a_sagging_sheet():
    for body in (sheet(), sheet(sag=4.0)):
        rng = np.random.default_rng(1)
        fluid = np.column_stack([rng.uniform(0.2, 9.8, 400), rng.uniform(-9, 3, 400)])
        c = census(fluid, sheet(), body)  # built flat, sagging now
        # away from the sheet (within a spacing the columns are coarse)
        far = np.min(np.abs(fluid[:, 1:2] - body[None, :, 1]), axis=1) > 1.5
        assert np.array_equal((c.leaked | c.past_rim)[far],
                              leaked_below_sheet(fluid, body, L)[far])
        assert far.sum() > 100 and c.leaked[far].sum() > 50


def test_fluid_beside_a_bag_above_its_lowest_point_has_leaked():
    # a bag hung from (0, 0) and (12, 0): slanted walls down to y = -8
    x0, now = polyline([(0, 0), (2, -8), (10, -8), (12, 0)])
    outside = np.array([[1.0, -6.0], [10.6, -7.0]])  # between the bag's walls and the rim
    inside = np.array([[2.5, -3.0], [6.0, -7.0]])
    assert census(outside, x0, now).leaked.all()
    assert not census(inside, x0, now).leaked.any()
    # the column counter is blind there: its column holds the wall down to y = -8
    assert not leaked_below_sheet(outside, now, L).any()


def test_body_fragments_do_not_lower_the_surface():
    body = sheet(layers=3)  # bottom layer at y = -1
    moved = body.copy()
    frag = (np.abs(body[:, 0] - 5.0) < 0.6) & np.isclose(body[:, 1], 0.0)  # top-layer bits
    moved[frag, 1] = -6.0
    leaked = np.array([[5.0, -3.0]])  # under the sheet, above the fragment
    assert census(leaked, body, moved).leaked.all()
    assert not leaked_below_sheet(leaked, moved, L).any()  # the column counter misses it


def test_stretched_gaps_follow_the_springs_not_empty_bins():
    x0 = np.column_stack([np.arange(3) * LB, np.zeros(3)])
    now = np.array([[0.0, 0.0], [3.0, -3.0], [6.0, 0.0]])  # springs stretched 12x
    above_segment = np.array([[1.2, -0.5]])  # above the line (0,0)-(3,-3): inside the V
    below_segment = np.array([[1.5, -2.5]])
    assert not census(above_segment, x0, now).leaked.any()
    assert census(below_segment, x0, now).leaked.all()
    assert leaked_below_sheet(above_segment, now, L).all()  # empty bins: a false leak


def test_fluid_outside_the_footprint_never_counts():
    x0, now = polyline([(0, 0), (3, -4), (6, 0)])
    beyond = np.array([[-1.0, -5.0], [7.0, -10.0], [6.2, -0.3]])
    assert not census(beyond, x0, now).leaked.any()
    assert not census(beyond, x0, now).past_rim.any()


def test_fluid_past_a_pinned_rim_is_reported_apart():
    x0, now = polyline([(0, 0), (5, -4), (10, 0)])
    past_rim = np.array([[0.3, -1.0]])  # just under the rim at x = 0
    through = np.array([[5.0, -6.0]])
    c = census(np.concatenate([past_rim, through]), x0, now)
    assert c.past_rim.tolist() == [True, False]
    assert c.leaked.tolist() == [False, True]


def test_a_sheet_resting_on_the_floor_is_undecidable():
    body = sheet(z0=0.0, layers=3)  # bottom layer at -1
    fluid = np.array([[5.0, 2.0]])
    assert census(fluid, body, floor=-1.5).floor_contact  # 0.5 m: no fluid fits below
    c = census(fluid, body, floor=-5.0)
    assert not c.floor_contact and c.clearance == pytest.approx(4.0)


def test_3d_mesh_counter_against_the_interpolated_height_field():
    from scipy.interpolate import griddata

    flat = sheet(width=8.0, layers=2, dim=3)
    bag = sheet(width=8.0, sag=3.0, layers=2, dim=3)
    rng = np.random.default_rng(3)
    fluid = np.column_stack([rng.uniform(0.3, 7.7, (300, 2)), rng.uniform(-6, 2, 300)])
    c = census(fluid, flat, bag)
    bottom = np.isclose(flat[:, 2], flat[:, 2].min())
    z = griddata(bag[bottom, :2], bag[bottom, 2], fluid[:, :2], method="linear")
    clear = np.abs(fluid[:, 2] - z) > 0.2  # away from the surface the two must agree
    assert np.array_equal((c.leaked | c.past_rim)[clear], (fluid[:, 2] < z)[clear])
    assert 50 < c.leaked[clear].sum() < clear.sum() - 50
    assert below_mesh(np.zeros((0, 3)), bag, np.zeros((0, 3), np.int64)).shape == (0,)


def test_a_run_that_touched_the_floor_is_never_reported_held():
    from validation import penetration

    t = np.arange(0.0, 5.0, 0.5)
    run = {"t": t, "leaked": np.zeros(len(t), int), "stretch": np.linspace(1.0, 1.5, len(t)),
           "local_stretch": np.ones(len(t)), "body_ymin": np.zeros(len(t)),
           "leaked_m0": np.zeros(len(t), int), "leaked_m2": np.zeros(len(t), int),
           "past_rim": np.zeros(len(t), int), "n_fluid": 600, "design": 2.0, "diverged": None,
           "floor_contact": np.zeros(len(t), bool)}
    assert penetration.summarise(run)["verdict"] == "held"
    run["floor_contact"][6:] = True
    got = penetration.summarise(run)
    assert got["verdict"].startswith("undecidable") and got["floor_contact_t"] == 3.0
    assert penetration.misses([{"t1": got["design_frac"], "t2": None}]) == 1
