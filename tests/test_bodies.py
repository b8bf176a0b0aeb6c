"""Telescopic bodies: springs, energy, damper sign, L^dens, momentum, contacts, pins, taps."""

import numpy as np
import pytest

from telesph import Domain, Material, Scene, Simulation, Solver, Walls
from telesph.scene import Body, FluidBlock, Tap

LB = 0.05  # body spacing, m (half the fluid spacing 0.1)


def body_scene(dim, bodies, gravity=0.0, walls="none", nu=0.0, fluid=(), taps=(), **solver):
    """Bodies (and optional fluid) in the box [-1, 1]^dim; fluid spacing 0.1 m, c = 10 m/s."""
    g = (0.0,) * (dim - 1) + (gravity,)
    solver.setdefault("spacing", 0.1)
    return Scene(dim=dim, domain=Domain((-1.0,) * dim, (1.0,) * dim), fluid=list(fluid),
                 body=list(bodies), tap=list(taps), gravity=g, walls=Walls(model=walls),
                 material=Material(viscosity=nu, sound_speed=10.0, clamp_negative=False),
                 solver=Solver(**solver))


def square(dim, n, k=1000.0, d=0.0, h_spr=2.4, corner=None, **kw):
    lo = corner if corner is not None else (-n * LB / 2,) * dim
    hi = tuple(c + n * LB for c in lo)
    return Body(shape="box", spacing=LB, lo=lo, hi=hi, k=k, d=d, h_spr=h_spr, **kw)


def springs_per_particle(sim):
    P, B = sim.particles, sim.bodies
    return np.diff(B.spr_start)[P["pid"]]


def energy(sim):
    return sim.kinetic_energy() + sim.spring_energy()


@pytest.mark.parametrize("dim,h_spr,expected", [(2, 1.2, 4), (2, 1.5, 8), (2, 2.4, 20),
                                                (3, 1.2, 6), (3, 1.5, 18), (3, 2.1, 32)])
def test_lattice_network_has_expected_springs_per_particle(dim, h_spr, expected):
    n = 8 if dim == 2 else 6
    sim = Simulation(body_scene(dim, [square(dim, n, h_spr=h_spr)]))
    P = sim.particles
    x = P.x
    reach = int(np.floor(h_spr))  # furthest lattice offset along an axis
    lo, hi = x.min(axis=0), x.max(axis=0)
    interior = np.all((x > lo + (reach - 0.5) * LB) & (x < hi - (reach - 0.5) * LB), axis=1)
    counts = springs_per_particle(sim)
    assert interior.any() and np.all(counts[interior] == expected)
    assert np.all(counts <= expected) and sim.bodies.springs == counts.sum() // 2
    r0 = sim.bodies.spr_r0
    assert r0.max() < h_spr * LB and r0.min() == pytest.approx(LB)


def shaken(dim, n, d, damper="upwind", seed=0):
    sim = Simulation(body_scene(dim, [square(dim, n, d=d, damper=damper)], dt=1e-4))
    rng = np.random.default_rng(seed)
    P = sim.particles
    v = rng.normal(0.0, 0.05, (P.n, dim))
    P["v"][:] = v - v.mean(axis=0)
    return sim


def test_undamped_body_conserves_energy():
    sim = shaken(2, 6, d=0.0)
    e0 = energy(sim)
    samples = []
    for _ in range(60):  # 0.6 s: about 10 periods of the stiffest mode, 4 of the slowest
        sim.run(steps=100)
        samples.append(energy(sim))
    assert np.max(np.abs(np.array(samples) - e0)) < 0.01 * e0


@pytest.mark.parametrize("damper", ["upwind", "exact"])
def test_damper_never_adds_energy(damper):
    """One spring, stretched and let go: energy falls at every step."""
    body = Body(shape="box", spacing=LB, lo=(0.0, 0.0), hi=(2 * LB, LB), k=1000.0, d=20.0,
                damper=damper)
    sim = Simulation(body_scene(2, [body], dt=1e-4))
    P = sim.particles
    assert P.n == 2 and sim.bodies.springs == 1
    P["x"][np.argmax(P.x[:, 0]), 0] += 0.2 * LB
    e = [energy(sim)]
    for _ in range(3000):  # 0.3 s: about 1.3 periods, damping ratio 0.28
        sim.step()
        e.append(energy(sim))
    e = np.array(e)
    assert e[-1] < 0.05 * e[0]
    assert np.all(np.diff(e) <= 1e-12 * e[0])


def test_damper_sign_as_printed_would_add_energy():
    """Guard that the test above can fail: a negative d (the printed sign) gains energy."""
    body = Body(shape="box", spacing=LB, lo=(0.0, 0.0), hi=(2 * LB, LB), k=1000.0, d=20.0)
    sim = Simulation(body_scene(2, [body], dt=1e-4))
    sim.bodies.d[1] = -20.0
    sim.particles["x"][np.argmax(sim.particles.x[:, 0]), 0] += 0.2 * LB
    e0 = energy(sim)
    sim.run(steps=200)
    assert energy(sim) > e0


def test_damped_body_loses_energy():
    sim = shaken(2, 6, d=5.0)
    e0 = energy(sim)
    sim.run(steps=3000)
    assert energy(sim) < 0.5 * e0


@pytest.mark.parametrize("dim", [2, 3])
def test_ldens_is_one_unstretched_and_inverse_power_of_uniform_scale(dim):
    n = 6 if dim == 2 else 4
    sc = body_scene(dim, [square(dim, n, h_spr=2.1, ldens="body_fluid")])
    sc.material.eos = "linear"  # the pressures below are checked against p = c^2 (rho - rho0)
    sim = Simulation(sc)
    P = sim.particles
    sim.compute_forces()
    assert np.all(P["ldens"] == 1.0)
    assert np.array_equal(P["rho0"], P["rho0_base"])
    by_pid = np.empty_like(P.x)
    by_pid[P["pid"]] = P.x  # initial positions by stable id (rows get reordered)
    centre = by_pid.mean(axis=0)
    for s in (1.5, 0.8):
        P["x"][:, :dim] = centre + s * (by_pid[P["pid"]] - centre)
        sim.compute_forces()
        assert np.allclose(P["ldens"], (1.0 / s) ** dim, rtol=1e-12)
        # body_fluid variant: the threshold toward fluid drops, the one toward bodies does not
        assert np.allclose(P["rho0"], P["ldens"] * P["rho0_base"], rtol=1e-12)
        assert np.array_equal(P["rho0_bb"], P["rho0_base"])
        c2 = sim.k.stiffness
        assert np.allclose(P["p"], c2 * (P["rho"] - P["rho0"]), rtol=1e-10)
        assert np.allclose(P["p_bb"], c2 * (P["rho"] - P["rho0_base"]), rtol=1e-10)


@pytest.mark.parametrize("variant,lower_f,lower_b,lower_v", [
    ("off", False, False, False), ("literal", True, True, False),
    ("rest_volume", True, True, True)])
def test_ldens_variants_move_the_right_thresholds(variant, lower_f, lower_b, lower_v):
    sim = Simulation(body_scene(2, [square(2, 6, ldens=variant,
                                           body_pressure=variant == "literal")],
                                density="volume"))
    P = sim.particles
    x0 = P.x.copy()
    P["x"][:, :2] = 1.4 * x0
    sim.compute_forces()
    L, base = P["ldens"], P["rho0_base"]
    assert np.allclose(L, 1 / 1.4**2)
    assert np.allclose(P["rho0"], L * base if lower_f else base)
    assert np.allclose(P["rho0_bb"], L * base if lower_b else base)
    assert np.allclose(P["vol"], P["m"] / (L * base if lower_v else base))


@pytest.mark.parametrize("scale", [1.4, 0.8])
def test_hybrid_scales_the_rest_volume_only_where_compressed(scale):
    """rest_volume_hybrid: stretched (L^dens < 1) the rest volume stays and the threshold
    toward fluid falls (as body_fluid); compressed (L^dens > 1) both follow L^dens (as
    rest_volume)."""
    sim = Simulation(body_scene(2, [square(2, 6, ldens="rest_volume_hybrid")],
                                density="volume"))
    P = sim.particles
    P["x"][:, :2] = scale * P.x[:, :2].copy()
    sim.compute_forces()
    L, base = P["ldens"], P["rho0_base"]
    assert np.allclose(L, 1 / scale**2)
    assert np.allclose(P["rho0"], L * base) and np.allclose(P["rho0_bb"], L * base)
    assert np.allclose(P["vol"], P["m"] / (base * np.maximum(L, 1.0)))
    assert (L < 1).all() if scale > 1 else (L > 1).all()


def box_in_water(ldens, steps=60):
    sc = body_scene(2, [square(2, 6, k=2e4, d=20.0, corner=(-0.15, -0.5), ldens=ldens)],
                    gravity=-9.81, walls="clamp", nu=0.05,
                    fluid=[FluidBlock(lo=(-1.0, -1.0), hi=(1.0, 0.0), spacing=0.1)])
    sc.material.sound_speed = 0.0  # 10 sqrt(2 g H)
    sc.material.clamp_negative = True
    sim = Simulation(sc)
    body = sim.particles["phase"] == 1
    x = sim.particles["x"]
    x[body] = x[body].mean(axis=0) + 1.2 * (x[body] - x[body].mean(axis=0))  # start stretched
    return sim


def test_ldens_off_is_exactly_the_conventional_model():
    a = box_in_water("off")
    b = box_in_water("off")
    b.plan.stages = [s for s in b.stages if s.steps != (4, 5)]  # no threshold update at all
    for sim in (a, b):
        sim.run(steps=300)
    for name in ("x", "v", "rho", "p", "rho0"):
        assert np.array_equal(a.particles[name], b.particles[name]), name
    c = box_in_water("body_fluid")  # while the method itself does differ
    c.run(steps=300)
    assert not np.array_equal(a.particles["x"], c.particles["x"])


def test_free_bodies_conserve_momentum_through_springs_and_collisions():
    left = square(2, 5, k=300.0, d=2.0, corner=(-0.4, -0.1), velocity=(2.0, 0.0))
    right = square(2, 5, k=300.0, d=2.0, corner=(0.05, -0.1), velocity=(-2.0, 0.3))
    sim = Simulation(body_scene(2, [left, right], dt=1e-4))
    P = sim.particles
    rng = np.random.default_rng(3)
    P["v"][:] += rng.normal(0, 0.2, (P.n, 2))
    p0 = sim.momentum()
    scale = np.sum(P["m"] * np.linalg.norm(P.v, axis=1))
    contacts = 0
    for _ in range(100):
        sim.run(steps=10)
        contacts = max(contacts, sim.ctx.scratch.collision_loops)
        assert np.all(np.abs(sim.momentum() - p0) < 1e-12 * scale)
    assert contacts > 1, "the bodies never collided: the test would not test collisions"


@pytest.mark.parametrize("dim", [2, pytest.param(3, marks=pytest.mark.slow)])
def test_bodies_dropped_onto_each_other_do_not_interpenetrate(dim):
    n = 6 if dim == 2 else 4
    base = (-n * LB / 2,) * (dim - 1)
    lower = square(dim, n, k=500.0, d=5.0, corner=base + (-1.0,))
    upper = square(dim, n, k=500.0, d=5.0, corner=base + (-1.0 + n * LB + 3 * LB,))
    sim = Simulation(body_scene(dim, [lower, upper], gravity=-9.81, walls="clamp", dt=2e-4))
    sim.run(steps=2500)
    P = sim.particles
    a, b = P.x[P["phase"] == 1], P.x[P["phase"] == 2]
    from scipy.spatial import cKDTree

    gap = cKDTree(a).query(b)[0].min()
    assert gap > 0.5 * LB  # contact distance LB; overlap never more than half of it
    assert b[:, -1].min() > a[:, -1].min()  # the upper body rests on the lower
    assert np.abs(P.v).max() < 0.5


def test_pinned_particles_never_move():
    sheet = Body(shape="sheet", spacing=LB, center=(0.0, 0.0), size=(1.0, 0.0), layers=2,
                 k=200.0, d=2.0, pin="rim")
    sim = Simulation(body_scene(2, [sheet], gravity=-9.81, dt=2e-4))
    P = sim.particles
    pinned = P["pinned"].copy()
    assert 2 <= pinned.sum() <= 8
    def pinned_by_pid():
        rows = np.flatnonzero(P["pinned"])
        return P.x[rows[np.argsort(P["pid"][rows])]].copy()

    x0 = pinned_by_pid()
    sim.run(steps=500)
    assert np.array_equal(pinned_by_pid(), x0)  # bitwise: not even round-off
    assert P.x[~P["pinned"]][:, 1].min() < -0.01  # while the free part sagged


@pytest.mark.parametrize("dim", [2, 3])
def test_tap_emits_the_count_its_rate_and_window_imply(dim):
    tap = Tap(position=(0.0,) * dim, velocity=(1.0,) + (0.0,) * (dim - 1), radius=0.15,
              start=0.1, end=0.6)
    sc = body_scene(dim, [], taps=[tap], dt=1e-3)
    sc.material.clamp_negative = True  # a lone jet is not pulled together
    sim = Simulation(sc)
    per_layer = len(sim.ctx.emitters[0].sites)
    assert per_layer == (3 if dim == 2 else 9)
    sim.run(t_end=1.0)
    layers = 1 + int(np.floor((0.6 - 0.1) * 1.0 / 0.1 + 1e-9))  # one at the start, then |v|/l
    assert sim.ctx.emitters[0].emitted == layers * per_layer == sim.particles.count(0)
    assert np.allclose(sim.particles["m"], sim.k.fluid_mass)


def test_shapes_and_points_from_a_mesh_file(tmp_path):
    import meshio

    from telesph import shapes

    ball = shapes.sphere((0.0, 0.0, 0.0), 0.2, LB)
    assert np.all(np.linalg.norm(ball, axis=1) <= 0.2 + 1e-12)
    assert len(ball) == 257  # lattice points of spacing 0.05 within radius 4 spacings
    shell = shapes.shell((0.0, 0.0), 0.5, 2, LB, 2)
    radii = np.unique(np.round(np.linalg.norm(shell, axis=1), 9))
    assert np.allclose(radii, [0.45, 0.5])
    cap = shapes.shell((0.0, 0.0, 0.0), 0.5, 1, LB, 3, cap_angle=60.0)
    assert np.all(cap[:, 2] / 0.5 >= np.cos(np.radians(60.0)) - 1e-12)
    ring = shapes.shell((0.0, 0.0, 0.0), 0.5, 1, LB, 3)
    gaps = np.sort(np.linalg.norm(ring[:, None] - ring[None], axis=2), axis=1)[:, 1]
    assert 0.6 * LB < np.median(gaps) < 1.2 * LB  # about one body spacing apart
    pts = shapes.box((0.0, 0.0, 0.0), (0.2, 0.1, 0.1), LB)
    path = tmp_path / "cloud.vtu"
    meshio.write(path, meshio.Mesh(pts, [("vertex", np.arange(len(pts))[:, None])]))
    body = Body(shape="points", spacing=LB, file=str(path), k=100.0, d=0.0)
    sim = Simulation(body_scene(3, [body]))
    got = sim.particles.x[np.argsort(sim.particles["pid"])]
    assert np.allclose(got, pts)
    assert sim.bodies.springs > 0


@pytest.mark.parametrize("dim", [2, pytest.param(3, marks=pytest.mark.slow)])
def test_strain_actuation_contracts_a_free_body_uniformly(dim):
    """unit = "strain": springs carry k r0 eps, so the body settles at (1 - eps) of its size."""
    from telesph.scene import Actuation

    eps = 0.2
    n = 5 if dim == 2 else 4
    act = Actuation(body=0, times=(0.0,), forces=(eps,), unit="strain")
    sc = body_scene(dim, [square(dim, n, d=5.0)], dt=2e-4)
    sc.actuation = [act]
    sim = Simulation(sc)
    x0 = sim.particles.x[np.argsort(sim.particles["pid"])]
    sim.run(steps=8000)  # 1.6 s: the lightly damped body rings down
    x = sim.particles.x[np.argsort(sim.particles["pid"])]
    r0 = x0 - x0.mean(axis=0)
    r = x - x.mean(axis=0)
    far = np.linalg.norm(r0, axis=1) > LB
    scale = np.linalg.norm(r[far], axis=1) / np.linalg.norm(r0[far], axis=1)
    assert np.allclose(scale, 1.0 - eps, atol=2e-3), (scale.min(), scale.max())
