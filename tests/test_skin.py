"""Neighbour lists with a skin (solver.skin): exact, rebuilt only when needed, resumable."""

import numpy as np
import pytest
from scipy.spatial import cKDTree

from telesph import PHASE_FLUID, Simulation, scenes

SKIN = 0.3


def dam(**solver):
    """Boundary particles with mirrored pressure: lists of the fluid and body rows only
    (the wall rows of extrapolated pressure: test_wall_lists_...)."""
    sc = scenes.dam_break(dim=2, spacing=0.04, width=0.4, tank=1.2, walls="particles",
                          dt=2e-4, **solver)
    sc.walls.pressure = "mirror"
    return sc


def pairs_within_h(sim):
    """(i, j) rows of active particles i and every j within h, from the solver's lists."""
    P = sim.particles
    x = P.arrays["x"][: P.n]
    start, index = sim.ctx.lists.start, sim.ctx.lists.index
    rows = np.repeat(np.arange(P.n), np.diff(start[: P.n + 1]))
    cols = index[: start[P.n]]
    keep = np.sum((x[rows] - x[cols]) ** 2, axis=1) <= sim.k.h**2
    return set(zip(rows[keep].tolist(), cols[keep].tolist(), strict=True))


def true_pairs(sim):
    P = sim.particles
    x = P.arrays["x"][: P.n]
    active = P.arrays["phase"][: P.n] >= 0
    out = set()
    for i, js in enumerate(cKDTree(x).query_ball_point(x, sim.k.h)):
        if active[i]:
            out.update((i, j) for j in js if j != i)
    return out


def test_lists_with_a_skin_hold_every_pair_within_h_and_are_reused():
    sim = Simulation(dam(skin=SKIN))
    steps = 400  # 0.08 s: the front is moving at about 1 m/s
    for _ in range(steps):
        sim.compute_forces()  # builds (or keeps) the lists for the current positions
        assert pairs_within_h(sim) == true_pairs(sim)
        sim.step()
    assert 1 < sim.ctx.lists.builds < steps // 2  # the lists were kept for several steps at a time


def test_added_particles_force_a_new_build():
    sim = Simulation(dam(skin=SKIN))
    sim.run(steps=5)
    builds = sim.ctx.lists.builds
    sim.particles.add(np.array([[0.6, 0.1], [0.62, 0.1]]), mass=sim.k.fluid_mass,
                      rest_density=1000.0, phase=PHASE_FLUID)
    sim.compute_forces()
    assert sim.ctx.lists.builds == builds + 1
    assert pairs_within_h(sim) == true_pairs(sim)


@pytest.mark.parametrize("wall_pressure", ["mirror", "extrapolated"])
def test_a_skin_changes_the_motion_by_round_off_only(wall_pressure):
    runs = []
    for skin in (0.0, SKIN):
        scene = dam(skin=skin)
        scene.walls.pressure = wall_pressure  # extrapolated: the walls get lists too
        sim = Simulation(scene)
        sim.run(steps=300)
        order = np.argsort(sim.particles["pid"])
        runs.append(sim.particles.x[order].astype(float))
    moved = np.abs(runs[0] - Simulation(dam()).particles.x).max()
    assert moved > 0.01  # the column collapses: the lists were rebuilt many times
    assert np.abs(runs[0] - runs[1]).max() < 1e-9


def test_a_restored_state_continues_bitwise_and_needs_its_own_lists():
    sim = Simulation(dam(skin=SKIN))
    sim.run(steps=37)
    saved = sim.get_state()
    sim.run(steps=40)
    reference = sim.particles.state()

    resumed = Simulation(dam(skin=SKIN))
    resumed.set_state(saved)
    resumed.run(steps=40)
    for name, arr in reference.items():
        assert np.array_equal(resumed.particles.state()[name], arr), name

    # rebuilding the lists from the restored positions instead gives other round-off
    fresh = Simulation(dam(skin=SKIN))
    fresh.set_state(saved)
    fresh.ctx.lists.from_state = False
    fresh.run(steps=40)
    assert not np.array_equal(fresh.particles.state()["x"], reference["x"])


def test_a_checkpoint_without_lists_still_restores():
    sim = Simulation(dam(skin=SKIN))
    sim.run(steps=10)
    saved = sim.get_state()
    older = {k: v for k, v in saved.items() if k not in ("particles/x_list", "lists")}
    older["counters"] = saved["counters"][:3]  # what checkpoints held before solver.skin
    resumed = Simulation(dam(skin=SKIN))
    resumed.set_state(older)
    resumed.compute_forces()
    assert pairs_within_h(resumed) == true_pairs(resumed)


def test_a_checkpoint_with_the_lists_in_its_counters_continues_bitwise():
    """Checkpoints before the step context kept the lists' two numbers at the end of the
    counters; they resume bitwise as their own runs did."""
    sim = Simulation(dam(skin=SKIN))
    sim.run(steps=23)
    saved = sim.get_state()
    sim.run(steps=20)
    older = {k: v for k, v in saved.items() if k != "lists"}
    older["counters"] = np.concatenate([saved["counters"], saved["lists"]])
    resumed = Simulation(dam(skin=SKIN))
    resumed.set_state(older)
    assert resumed.ctx.lists.from_state and resumed.ctx.lists.builds == saved["lists"][0]
    resumed.run(steps=20)
    assert np.array_equal(resumed.particles.state()["x"], sim.particles.state()["x"])
