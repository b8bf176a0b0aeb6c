"""Wall particles: the extrapolated wall pressure (Adami et al. 2012) of a column at rest."""

import numpy as np
import pytest
from scipy.spatial import cKDTree

from telesph import Simulation, fluid, scenes
from telesph.particles import PHASE_WALL

G = 9.81


def column(dim, pressure, ratio=2.0):
    """A 0.4 m column (spacing 0.05 m) filling a 0.4 m wide tank, wall particles."""
    sc = scenes.hydrostatic(dim=dim, spacing=0.05, width=0.4, depth=0.4, walls="particles",
                            kernel="cubic_spline", support_ratio=ratio, viscosity=0.0)
    sc.material.eos = "tait"
    sc.walls.pressure = pressure
    sim = Simulation(sc)
    sim.compute_forces()  # buckets, neighbour lists (with the walls' own when extrapolated)
    return sim


def hydrostatic_state(sim, H, eos_density=False):
    """Give every fluid particle p = rho0 g (H - z) by hand, and rho = rho0 or (with
    ``eos_density``) the Tait EOS's density at that pressure."""
    P = sim.particles
    f = P["phase"] == 0
    rho0 = sim.scene.material.rest_density
    p = rho0 * G * (H - P.x[f, -1])
    P["p"][f] = p
    tait = rho0 * (1 + 7.0 * p / (rho0 * sim.k.stiffness)) ** (1 / 7)
    P["rho"][f] = tait if eos_density else rho0
    return f


def walls_from_fluid(sim):
    A, k = sim.particles.arrays, sim.k
    fluid.wall_pressure(A["x"], A["rho"], A["p"], A["rho0"], A["phase"], sim.particles.n,
                        sim.ctx.lists.wall_start, sim.ctx.lists.wall_index, k.kc, k.gravity, k.eos,
                        k.stiffness, k.gamma, k.clamp, A["rho"], A["p"])


@pytest.mark.parametrize("dim", [2, 3])
def test_extrapolated_wall_pressure_is_the_hydrostatic_pressure_at_the_wall(dim):
    sim = column(dim, "extrapolated")
    P, h = sim.particles, sim.k.h
    H = 0.4
    f = hydrostatic_state(sim, H)
    walls_from_fluid(sim)
    rho0 = sim.scene.material.rest_density
    w = P["phase"] == PHASE_WALL
    # every wall particle with a fluid particle within h, floor, side walls and corners alike
    reach = cKDTree(P.x[f]).query(P.x[w], distance_upper_bound=h)[0] < h
    zw = P.x[w, -1][reach]
    expected = np.maximum(rho0 * G * (H - zw), 0.0)  # above the surface: clamped to 0
    assert reach.sum() > 20
    np.testing.assert_allclose(P["p"][w][reach], expected, rtol=1e-9, atol=1e-9 * rho0 * G * H)
    # the floor under the column carries its full depth (and more, below the floor)
    floor = zw < 0
    assert np.all(P["p"][w][reach][floor] > rho0 * G * H)
    # the wall density is the EOS's at that pressure
    c2 = sim.k.stiffness
    rho_w = P["rho"][w][reach]
    np.testing.assert_allclose(rho0 * c2 / 7.0 * ((rho_w / rho0) ** 7 - 1.0), expected,
                               rtol=1e-9, atol=1e-6)
    # walls out of reach of every fluid particle: no pressure
    assert np.all(P["p"][w][~reach] == 0.0)


@pytest.mark.parametrize("dim", [2, 3])
def test_extrapolated_floor_holds_the_bottom_layer_up_and_mirroring_does_not(dim):
    """Hydrostatic p on the lattice: the pressure force on the bottom layers is -g."""
    az = {}
    for mode in ("mirror", "extrapolated"):
        sim = column(dim, mode)
        P = sim.particles
        f = hydrostatic_state(sim, 0.4, eos_density=True)
        if mode == "extrapolated":
            walls_from_fluid(sim)
        A, k, L = P.arrays, sim.k, sim.ctx.lists
        assert L.pairs is not None  # no bodies: the pair lists (their forces: test_pair_scan)
        fluid.pair_acceleration(
            A["x"], A["v"], A["m"], A["rho"], A["p"], A["p_bb"], A["phase"], P.n,
            L.pairs.order, L.pairs.chunks, L.pairs.rows, L.pairs.cap, L.pairs.owns,
            L.pairs.totals, k.kc,
            k.pressure_form, 0.0, 0.0, True, mode == "extrapolated", sim.ctx.body_pressure,
            *(np.empty_like(A["p"]) for _ in range(3)), A["a"])
        x = P.x[f]
        mid = np.all((x[:, :-1] > 0.15) & (x[:, :-1] < 0.25), axis=1)
        bottom = mid & (x[:, -1] < 0.05)  # the layer next to the floor (the next is at h)
        az[mode] = P["a"][f][bottom, -1] / G
    # the cubic spline at h = 2 l: lattice gradient sum 1.01 (2D) / 1.02 (3D)
    np.testing.assert_allclose(az["extrapolated"], 1.0, atol=0.03)
    assert np.all(az["mirror"] < 0.6)  # the mirrored floor carries about half of it


def test_the_wall_pressure_stage_runs_only_when_the_switch_is_on():
    names = {}
    for mode in ("mirror", "extrapolated"):
        sc = scenes.hydrostatic(dim=2, spacing=0.1, width=0.4, depth=0.4, walls="particles")
        sc.walls.pressure = mode
        names[mode] = [s.name for s in Simulation(sc).stages]
    assert not any("wall pressure" in n for n in names["mirror"])
    assert sum("wall pressure" in n for n in names["extrapolated"]) == 1
    assert len(names["extrapolated"]) == len(names["mirror"]) + 1


@pytest.mark.parametrize("backstop", [False, True])
def test_backstop_keeps_a_fast_particle_from_passing_the_wall_layers(backstop):
    """One fluid particle shot at the floor at 19 m/s, alone (so its pressure is clamped at
    zero and the wall particles barely push): without the backstop it goes through the
    layers; with it, it stops on the first layer's plane with no downward velocity."""
    sc = scenes.hydrostatic(dim=2, spacing=0.05, width=0.4, depth=0.2, walls="particles",
                            dt=2e-4, max_speed=100.0)  # (the sound speed is 19.8 m/s)
    sc.walls.backstop = backstop
    sc.material.artificial_viscosity = 0.0  # the pressure alone: it lets the particle through
    sim = Simulation(sc)
    P = sim.particles
    f = np.flatnonzero(P["phase"] == 0)
    keep = np.concatenate([np.flatnonzero(P["phase"] != 0), f[:1]])
    P.keep(keep)
    i = int(np.flatnonzero(P["phase"] == 0)[0])
    P.x[i] = (0.2, 0.1)
    P.v[i] = (0.0, -19.0)
    sim.run(steps=150)  # 0.03 s: 0.3 m of travel at the launch speed
    i = int(np.flatnonzero(P["phase"] == 0)[0])
    first_layer = -0.5 * sc.fluid[0].spacing
    if backstop:
        assert P.x[i, 1] >= first_layer - 1e-12
        assert P.v[i, 1] >= 0.0
    else:
        assert P.x[i, 1] < first_layer  # through the layers


def test_backstop_off_needs_wall_particles():
    from telesph import scenefile
    from telesph.scene import SceneError

    with pytest.raises(SceneError, match="walls.backstop"):
        scenefile.load("dam_break_2d", ["walls.model=clamp", "walls.backstop=false"])
