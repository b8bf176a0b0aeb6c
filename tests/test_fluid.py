"""SPH forces: momentum conservation, repulsion, EOS, hydrostatics, settling."""

import functools

import numpy as np
import pytest
from conftest import blob_scene

from telesph import FluidBlock, Simulation, scenes
from telesph.fluid import pressure


def perturbed(sim, rng, amp=0.2, vel=0.5):
    """Jitter positions by amp spacings and give random velocities (m/s)."""
    P = sim.particles
    l = sim.k.spacing
    P.arrays["x"][: P.n, : P.dim] += amp * l * rng.uniform(-1, 1, (P.n, P.dim))
    P.arrays["v"][: P.n, : P.dim] = vel * rng.uniform(-1, 1, (P.n, P.dim))


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("kernel,ratio", [("muller", 1.5), ("cubic_spline", 2.0)])
@pytest.mark.parametrize("form", ["paper", "consistent"])
def test_fluid_forces_conserve_linear_momentum(dim, kernel, ratio, form, rng):
    sim = Simulation(blob_scene(dim, kernel, ratio, form, n=6 if dim == 3 else 10))
    perturbed(sim, rng)
    sim.compute_forces()
    P = sim.particles
    F = P["m"][:, None] * P["a"]
    assert np.abs(F).sum() > 0
    assert np.all(np.abs(F.sum(axis=0)) < 1e-12 * np.abs(F).sum())
    p0 = sim.momentum()
    sim.run(steps=20)
    scale = np.sum(P["m"] * np.linalg.norm(P.v, axis=1))
    assert np.all(np.abs(sim.momentum() - p0) < 1e-12 * scale)


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("form", ["paper", "consistent"])
def test_two_overlapping_particles_with_positive_pressure_move_apart(dim, form):
    sc = blob_scene(dim, form=form, n=1, nu=0.0)
    sc.material.eos = "linear"  # p = c^2 rho / 2 at half the threshold (Tait: 127 B)
    sim = Simulation(sc)
    P = sim.particles
    centre = P.arrays["x"][0].copy()
    P.add(centre[None, :dim] + np.array([[0.03] + [0.0] * (dim - 1)]), mass=P["m"][0],
          rest_density=P["rho0"][0], phase=0)
    sim.compute_forces()
    P["rho0"][:] = 0.5 * P["rho"]  # two lone particles: lower the threshold so that p > 0
    sim.compute_forces()
    assert np.all(P["p"] > 0)
    d0 = np.linalg.norm(P.x[1] - P.x[0])
    ax = P["a"][:, 0]
    assert ax[0] < 0 < ax[1]  # particle 0 sits at -x of particle 1
    sim.run(steps=10)
    assert np.linalg.norm(P.x[1] - P.x[0]) > d0


@pytest.mark.parametrize("dim", [2, 3])
def test_artificial_viscosity_resists_approach_only_and_conserves_momentum(dim):
    """Two lone particles (pressure clamped at 0) approaching at +-u: the artificial
    viscosity pushes them apart with Monaghan's Pi, equal and opposite; receding, nothing."""
    alpha, u, gap = 0.3, 0.7, 0.12
    acc = {}
    for sign in (1.0, -1.0):
        sc = blob_scene(dim, n=1, nu=0.0)
        sc.material.clamp_negative = True
        sc.material.artificial_viscosity = alpha
        sim = Simulation(sc)
        P = sim.particles
        centre = P.arrays["x"][0].copy()
        P.add(centre[None, :dim] + np.array([[gap] + [0.0] * (dim - 1)]), mass=P["m"][0],
              rest_density=P["rho0"][0], phase=0)
        P.arrays["v"][0, 0], P.arrays["v"][1, 0] = sign * u, -sign * u
        sim.compute_forces()
        assert np.all(P["p"] == 0.0)
        acc[sign] = P["a"][:2, 0].copy()
        h, c, m, rho = sim.k.h, sim.k.sound_speed, P["m"][0], P["rho"][:2]
        from telesph.kernels import grad_over_r_and_laplacian
        g = grad_over_r_and_laplacian(gap, sim.k.kc)[0]
    vr = -2 * u * gap  # (v_0 - v_1) . (x_0 - x_1) when approaching
    pi = -alpha * c * h * vr / ((gap**2 + 0.01 * h**2) * 0.5 * (rho[0] + rho[1]))
    expected = -m * pi * g * (-gap)  # a_0 = -m Pi grad_0 W, grad_0 W = g (x_0 - x_1)
    np.testing.assert_allclose(acc[1.0], [expected, -expected], rtol=1e-12)
    assert acc[1.0][0] < 0 < acc[1.0][1]  # particle 0 (at -x, moving +x) is slowed
    np.testing.assert_array_equal(acc[-1.0], [0.0, 0.0])  # receding: no artificial force


def test_equations_of_state():
    rho = np.array([900.0, 1000.0, 1100.0])
    rho0 = np.full(3, 1000.0)
    phase = np.zeros(3, dtype=np.int32)
    p, p_bb = np.zeros(3), np.zeros(3)
    pressure(rho, rho0, rho0, phase, 3, 0, 4.0, 7.0, False, p, p_bb)
    assert np.allclose(p, [-400.0, 0.0, 400.0]) and np.array_equal(p, p_bb)
    pressure(rho, rho0, rho0, phase, 3, 0, 4.0, 7.0, True, p, p_bb)
    assert np.allclose(p, [0.0, 0.0, 400.0])
    pressure(rho, rho0, rho0, phase, 3, 1, 4.0, 7.0, False, p, p_bb)
    B = 1000.0 * 4.0 / 7.0
    assert np.allclose(p, B * ((rho / rho0) ** 7 - 1), rtol=1e-14, atol=0)
    # gamma = 7 goes by multiplications, any other gamma by pow: the same law
    pressure(rho, rho0, rho0, phase, 3, 1, 4.0, 5.0, False, p, p_bb)
    assert np.allclose(p, 1000.0 * 4.0 / 5.0 * ((rho / rho0) ** 5 - 1), rtol=1e-14, atol=0)
    # Tait's slope at rest is c^2, like the linear EOS
    pressure(np.array([1000.001]), rho0[:1], rho0[:1], phase[:1], 1, 1, 4.0, 7.0, False, p[:1],
             p_bb[:1])
    assert p[0] / 0.001 == pytest.approx(4.0, rel=1e-4)
    # a body particle (phase 1) gets a second pressure from its body-body threshold
    body = np.ones(1, dtype=np.int32)
    pressure(np.array([1000.0]), np.array([800.0]), np.array([1000.0]), body, 1, 0, 4.0, 7.0,
             False, p[:1], p_bb[:1])
    assert p[0] == pytest.approx(800.0) and p_bb[0] == 0.0


def column_slope(sim, spacing):
    """Fitted -dp/dz / (rho0 g) of the fluid away from surface, floor and side walls."""
    P = sim.particles
    f = sim.fluid()
    x = P.x[f]
    z, p = x[:, -1], P["p"][f]
    H = z.max()
    width = sim.scene.domain.hi[0]
    sel = (z < H - 3 * spacing) & (z > 3 * spacing)
    for ax in range(sim.scene.dim - 1):
        sel &= (x[:, ax] > 3 * spacing) & (x[:, ax] < width - 3 * spacing)
    slope = np.polyfit(z[sel], p[sel], 1)[0]
    return -slope / (sim.scene.material.rest_density * 9.81)


@functools.cache  # two tests share the consistent column
def settled_slope(kernel, ratio, form, walls, t_end=3.0):
    sc = scenes.hydrostatic(dim=2, spacing=0.05, walls=walls, kernel=kernel,
                            support_ratio=ratio, pressure_force=form)
    sim = Simulation(sc)
    sim.run(t_end=t_end - 1.0)
    samples = []
    while sim.t < t_end:
        sim.run(steps=50)
        samples.append(column_slope(sim, 0.05))
    return float(np.mean(samples))


@pytest.mark.parametrize("walls", ["clamp", "particles"])
def test_settled_column_pressure_gradient_is_rho_g_with_consistent_force(walls):
    """Cubic spline at h = 2 l (lattice gradient sum 1.01): dp/dz within 5 % of rho g."""
    slope = settled_slope("cubic_spline", 2.0, "consistent", walls)
    assert slope == pytest.approx(1.0, abs=0.05)


@pytest.mark.parametrize("kernel,ratio", [("cubic_spline", 2.0),
                                          pytest.param("muller", 1.5, marks=pytest.mark.slow)])
def test_paper_pressure_force_needs_twice_the_pressure(kernel, ratio):
    """docs/method.md 2: the paper's (5) gives half the gradient, so the column settles at ~2x."""
    paper = settled_slope(kernel, ratio, "paper", "clamp")
    consistent = settled_slope(kernel, ratio, "consistent", "clamp")
    assert paper / consistent == pytest.approx(2.0, abs=0.15)
    if kernel == "muller":
        # with the spiky lattice deficiency (0.66 at 1.5 l) on top: 2 / 0.66 ~ 3x on the
        # ideal lattice; the compressed column has a few more neighbours, so a bit less
        assert 2.4 < paper < 3.2


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("walls", ["clamp", "particles"])
def test_block_dropped_in_walled_box_stays_finite_and_settles(dim, walls):
    """A block released 2 spacings above the floor: the impact's kinetic energy decays."""
    n, l, lift = (10 if dim == 2 else 6), 0.1, 0.2
    sc = scenes.hydrostatic(dim=dim, spacing=l, width=n * l, depth=n * l, walls=walls)
    b = sc.fluid[0]
    sc.fluid[0] = FluidBlock(lo=b.lo[:-1] + (lift,), hi=b.hi[:-1] + (b.hi[-1] + lift,),
                             spacing=l)
    sim = Simulation(sc)
    ke = []
    for _ in range(15):
        sim.run(steps=40)
        ke.append(sim.kinetic_energy())
    P = sim.particles
    assert np.isfinite(P["x"]).all() and np.isfinite(P["v"]).all()
    assert np.mean(ke[-3:]) < 0.25 * max(ke)
    lo, hi = np.array(sc.domain.lo), np.array(sc.domain.hi)
    assert np.all((P.x[sim.fluid()] >= lo - 0.5 * l) & (P.x[sim.fluid()] <= hi))  # none escaped
