"""Precision, threads, the stage plan, the time step and the particle store."""

import os
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest
from conftest import blob_scene, every_thread_env

import telesph
from telesph import Simulation, scenes
from telesph.parallel import (
    BALANCE_PARTS,
    WORK_PHASE_NONWALL,
    WORK_PHASE_WALL,
    WORK_SET,
    ParallelKernel,
    balanced_ranges,
)
from telesph.particles import Particles
from telesph.shapes import wall_particle_positions
from telesph.walls import clamp_to_box

ROOT = Path(__file__).resolve().parent.parent


def dam(precision="float64", **solver):
    """A coarse dam break in clamp walls (the paper's; no wall particles: cheap)."""
    return scenes.dam_break(dim=2, spacing=0.04, width=0.4, tank=1.2, precision=precision,
                            dt=2e-4, walls="clamp", **solver)


def test_float32_and_float64_agree_on_a_short_dam_break():
    runs = {}
    for prec in ("float64", "float32"):
        sim = Simulation(dam(prec))
        assert sim.particles["x"].dtype == np.dtype(prec)
        sim.run(steps=300)  # 0.06 s: the column has started to collapse
        order = np.argsort(sim.particles["pid"])
        runs[prec] = sim.particles.x[order].astype(float), sim.particles.v[order].astype(float)
    (x64, v64), (x32, v32) = runs["float64"], runs["float32"]
    moved = np.abs(x64 - dam().fluid[0].lo[0]).max()
    assert moved > 0
    # stated tolerance: positions within 1e-3 spacings, velocities within 1e-3 of v_max
    assert np.abs(x64 - x32).max() < 1e-3 * 0.04
    assert np.abs(v64 - v32).max() < 1e-3 * np.abs(v64).max()


def serial_and_threaded_states_agree() -> int:
    """Run the coarse dam break serial, threaded on 1 thread and on every thread; assert
    the states are bitwise equal and return the number of threads of the last run."""
    states = []
    for serial, threads in [(True, 1), (False, 1), (False, 0)]:
        sim = Simulation(dam(serial=serial, threads=threads))
        sim.run(steps=50)
        states.append(sim.particles.state())
    telesph.set_serial(False)
    for other in states[1:]:
        for name in ("x", "v", "rho", "p"):
            assert np.array_equal(states[0][name], other[name]), name
    return telesph.parallel.thread_count()


def test_serial_and_threaded_runs_are_bitwise_identical():
    import numba

    env = every_thread_env()
    wanted = int(env.get("NUMBA_NUM_THREADS", numba.config.NUMBA_DEFAULT_NUM_THREADS))
    if numba.config.NUMBA_NUM_THREADS >= wanted:
        serial_and_threaded_states_agree()
        return
    # an xdist worker runs numba on one thread (conftest): check the threaded kernels on
    # every thread in a process of their own
    code = ("import sys; sys.path.insert(0, 'tests'); import test_engine; "
            "print(test_engine.serial_and_threaded_states_agree())")
    r = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=env, capture_output=True,
                       text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]
    assert int(r.stdout.split()[-1]) == wanted  # the threaded run had every thread


def test_serial_switch_selects_serial_variant():
    telesph.set_serial(True)
    assert telesph.get_threads() == 1
    telesph.set_serial(False)
    assert telesph.get_threads() >= 1


def test_the_runtime_gets_a_short_spin_unless_the_user_chose_a_wait_policy():
    from telesph import parallel

    env = {"PATH": "/bin"}
    assert parallel.configure_runtime(env) == {"GOMP_SPINCOUNT": parallel.DEFAULT_SPINCOUNT}
    for name in parallel.WAIT_VARIABLES:  # any of them set: telesph sets nothing
        env = {name: "user's"}
        assert parallel.configure_runtime(env) == {name: "user's"} and len(env) == 1
    assert any(k in os.environ for k in parallel.WAIT_VARIABLES)  # done on import
    ours = set(parallel._state["set_in_environment"])  # what telesph set (none if the user did)
    assert not ours & set(parallel.environment_without_ours())


@pytest.mark.parametrize("works", [
    np.r_[np.ones(500, bool), np.zeros(1500, bool), np.ones(300, bool)],  # clustered
    np.random.default_rng(3).random(1001) < 0.3,
    np.zeros(50, bool),  # nothing to do
    np.ones(7, bool),  # fewer rows than ranges
])
def test_balanced_ranges_cover_every_row_once_with_equal_work(works):
    b = balanced_ranges(works, works.size, WORK_SET)
    phase = np.where(works, 0, -1).astype(np.int32)  # working rows as fluid, the rest walls
    assert np.array_equal(balanced_ranges(phase, works.size, WORK_PHASE_NONWALL), b)
    walls = balanced_ranges(phase, works.size, WORK_PHASE_WALL)
    assert np.array_equal(walls, balanced_ranges(~works, works.size, WORK_SET))
    assert b.size == BALANCE_PARTS + 1 and b[0] == 0 and b[-1] == works.size
    assert np.all(np.diff(b) >= 0)  # consecutive, so every row lies in exactly one range
    per = np.add.reduceat(np.r_[works, False].astype(int), b[:-1]) * (np.diff(b) > 0)
    assert per.sum() == works.sum()
    # every range within one row of its fair share, so any equal run of ranges is balanced
    assert np.all(np.abs(per - works.sum() / BALANCE_PARTS) <= 1)


def test_plan_lists_only_needed_stages_in_paper_order():
    sim = Simulation(dam())
    names = [s.name for s in sim.stages]
    steps = [s.steps for s in sim.stages]
    assert steps == sorted(steps)
    assert any("box walls" in n for n in names)
    assert any(s.steps == (10,) for s in sim.stages)
    sim = Simulation(blob_scene(walls="particles"))  # no gravity, particle walls
    assert not any(s.steps == (10,) for s in sim.stages)
    assert not any("box walls" in s.name for s in sim.stages)
    text = sim.describe_plan()
    assert "wall particles" in text and "7,8" in text


def test_fixed_dt_above_cfl_estimate_warns_once_with_the_estimate():
    sc = dam()
    sim = Simulation(sc)
    est = sim.dt_estimate()
    sc.solver.dt = 1.5 * est
    sim = Simulation(sc)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        sim.run(steps=3)
    msgs = [str(w.message) for w in caught if "CFL estimate" in str(w.message)]
    assert len(msgs) == 1
    assert "exceeds the CFL estimate" in msgs[0] and "limited by sound" in msgs[0]
    sc.solver.dt = 5 * est  # past twice the estimate: refused before anything runs
    with pytest.raises(telesph.SceneError, match="CFL estimate"):
        Simulation(sc)


def test_adaptive_dt_follows_sound_speed_limit():
    sc = scenes.dam_break(dim=2, spacing=0.04, width=0.4, tank=1.2)  # dt = 0: adaptive
    sim = Simulation(sc)
    sim.step()
    expected = sc.solver.cfl * 0.04 / (sim.k.sound_speed + sim.ctx.clock.v_max)
    assert sim.dt == pytest.approx(expected, rel=1e-12)


def test_diverging_state_raises():
    sim = Simulation(dam())
    sim.particles.arrays["v"][3, 0] = np.nan
    with pytest.raises(telesph.Divergence, match="non-finite"):
        sim.run(steps=2)


def test_kernels_have_one_signature_per_precision():
    for prec in ("float64", "float32"):
        Simulation(dam(prec)).run(steps=2)
    import telesph.fluid
    import telesph.grid
    import telesph.integrate
    import telesph.timestep
    import telesph.walls

    for mod in (telesph.fluid, telesph.grid, telesph.integrate, telesph.timestep, telesph.walls):
        for name, obj in vars(mod).items():
            if isinstance(obj, ParallelKernel):
                sigs = obj.threaded.signatures
                floats = {str(t.dtype) for sig in sigs for t in sig
                          if hasattr(t, "dtype") and str(t.dtype).startswith("float")}
                assert len(sigs) <= max(len(floats), 1), (name, sigs)


def test_clamp_and_free_slip_walls():
    x = np.array([[-0.1, 0.5, 0.0], [0.5, 1.2, 0.0]])
    lo, hi = np.zeros(3), np.ones(3)
    phase = np.zeros(2, dtype=np.int32)
    pinned = np.zeros(2, dtype=np.bool_)
    for slip in (False, True):
        xs = x.copy()
        v = np.array([[-1.0, 2.0, 0.0], [3.0, 1.0, 0.0]])
        clamp_to_box(xs, v, phase, pinned, 2, lo, hi, 2, slip)
        assert np.allclose(xs[:, :2], [[0.0, 0.5], [0.5, 1.0]])
        if slip:
            assert np.allclose(v[:, :2], [[0.0, 2.0], [3.0, 0.0]])
        else:
            assert np.all(v == 0.0)


def test_wall_particles_continue_the_fluid_lattice():
    pts = wall_particle_positions((0.0, 0.0), (1.0, 0.5), 0.1, 2, 2)
    # a 10 x 5 box with 2 layers all round: (14 x 9) - (10 x 5) sites
    assert len(pts) == 14 * 9 - 10 * 5
    assert np.allclose(np.sort(np.unique(np.round(pts[:, 0], 9)))[:3], [-0.15, -0.05, 0.05])


def test_particle_store_grows_and_keeps_data():
    P = Particles(3, capacity=4)
    P.add(np.ones((3, 3)), mass=2.0, rest_density=1000.0, phase=0)
    P.add(np.zeros((10, 3)), mass=1.0, rest_density=1000.0, phase=0, v=(1.0, 0.0, 0.0))
    assert P.n == 13 and P.capacity >= 13
    assert np.all(P.x[:3] == 1.0) and np.all(P["m"][:3] == 2.0)
    assert np.all(P.v[3:, 0] == 1.0)
    assert list(P["pid"]) == list(range(13))
    with pytest.raises(ValueError, match="shape"):
        P.add(np.ones((2, 2)), mass=1.0, rest_density=1.0, phase=0)


@pytest.mark.parametrize("serial", [False, True])
def test_permutation_moves_every_field_consistently(serial):
    telesph.set_serial(serial)
    try:
        rng = np.random.default_rng(7)
        P = Particles(3)
        P.add(rng.random((5000, 3)), mass=1.0, rest_density=1000.0, phase=0,
              v=rng.random((5000, 3)))
        P["m"][:] = rng.random(5000)
        before = P.state()
        order = rng.permutation(5000)
        P.permute(order)
        for name, arr in before.items():
            assert np.array_equal(P.arrays[name][:5000], arr[order]), name
    finally:
        telesph.set_serial(False)
