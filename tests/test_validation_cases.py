"""Every validation case builds its runs' scenes with ``scene(quick, **overrides)`` (valid,
with ``--set``-style keys reaching them) and measures a run from its run directory alone."""

import numpy as np
import pytest

from telesph import Scene, Simulation
from validation import archimedes, dam_break, damped_spring, hydrostatic, penetration, runs
from validation.__main__ import CASES

MODULES = [hydrostatic, archimedes, penetration, damped_spring, dam_break]


def test_every_case_is_listed():
    assert set(CASES.values()) == set(MODULES)


@pytest.mark.parametrize("case", MODULES, ids=lambda m: m.NAME)
def test_a_case_has_the_run_api(case):
    for name in ("scene", "measure", "measure_run", "runs", "run", "plot"):
        assert callable(getattr(case, name, None)), (case.NAME, name)


@pytest.mark.parametrize("case", MODULES, ids=lambda m: m.NAME)
def test_scene_is_a_valid_scene_and_takes_overrides(case):
    sc = case.scene(True)
    assert isinstance(sc, Scene)
    assert sc.output.frame_interval > 0 and "phase" in sc.output.fields
    changed = case.scene(True, sets={"solver.cfl": 0.3, "solver.precision": "float32"})
    assert changed.solver.cfl == 0.3 and changed.solver.precision == "float32"
    assert sc.solver.cfl != 0.3  # the override reached only the scene it was given to
    as_text = case.scene(True, sets=["solver.cfl=0.3"])
    assert as_text.solver.cfl == 0.3


@pytest.mark.parametrize("case", [hydrostatic, archimedes, penetration, dam_break],
                         ids=lambda m: m.NAME)
def test_every_run_of_the_quick_mode_has_a_valid_scene(case):
    named = case.runs(True)
    assert len({name for name, _ in named}) == len(named)  # one run directory each
    for _, params in named:
        assert isinstance(case.scene(True, **params), Scene)


def test_an_override_is_validated_as_a_file_is():
    with pytest.raises(ValueError, match="solver.cfl"):
        hydrostatic.scene(True, sets={"solver.cfl": 2.0})
    with pytest.raises(ValueError, match="solver.kernal"):
        hydrostatic.scene(True, sets={"solver.kernal": "wendland"})


def test_set_values_are_written_as_toml():
    assert runs.set_items({"a.b": True, "c": "wendland", "d": 0.1, "e": 3, "f": [1.0, 2]}) == [
        "a.b=true", 'c="wendland"', "d=0.1", "e=3", "f=[1.0, 2]"]
    assert runs.set_items(["solver.cfl=0.2"]) == ["solver.cfl=0.2"]
    assert runs.set_items(None) == []


def test_a_run_and_a_simulation_of_the_same_scene_agree_bitwise(tmp_path):
    """The damped spring through a run directory (its stretch set before the first step)
    against the same scene stepped in process: the same energies, to the bit."""
    sc = damped_spring.scene(True, zeta=0.1, periods=1, steps_per_period=100, frame_steps=10)
    result = damped_spring.execute(sc, tmp_path / "run", {"zeta": 0.1})
    assert result.status == "completed" and result.steps == 100
    r = damped_spring.measure_run(tmp_path / "run")

    sim = Simulation(sc)
    init = damped_spring.initial_state(sim)
    order = np.argsort(sim.particles["pid"])
    sim.particles["x"][order, 0] = sim.particles.x[order, 0] + np.asarray(init["dx"])
    energy = [sim.kinetic_energy() + sim.spring_energy()]
    for _ in range(100):
        sim.step()
        energy.append(sim.kinetic_energy() + sim.spring_energy())
    assert np.array_equal(r["e_sim"], np.array(energy))
    assert r["x_end"][-1] == sim.particles.x[order][-1, 0] - init["x0"][-1]
    assert len(r["t_frames"]) == 11  # every 10 steps from the start
    assert 0 < damped_spring.energy_error(r) < 0.05  # first order in dt: 1.4 % at T / 200


def test_dam_break_sensitivity_runs_its_variants_on_the_base_its_labels_name():
    """The study's base is pinned (the paper's fluid keys, free-slip walls, nu = 1e-4), not
    the shipped defaults, and a variant's own keys replace the base's."""
    from validation import _dam_break_sensitivity as study
    from validation.dam_break import scene

    def built(kw):  # as the study's front(cells, sets=base_for(kw), **kw) builds it
        return scene(False, 20, sets=study.base_for(kw), **kw)

    base = built(study.VARIANTS["base (free_slip, muller 1.5 l, linear, nu 1e-4)"])
    assert (base.solver.kernel, base.solver.support_ratio, base.material.eos) == (
        "muller", 1.5, "linear")
    assert base.walls.model == "free_slip" and base.material.viscosity == 1e-4
    assert base.material.artificial_viscosity == 0.0 and base.solver.density == "mass"
    spline = built(study.VARIANTS["cubic_spline 2 l"])
    assert (spline.solver.kernel, spline.solver.support_ratio) == ("cubic_spline", 2.0)
    assert spline.solver.pressure_force == "paper" and spline.material.eos == "linear"
    tait = built(study.VARIANTS["tait gamma 7"])
    assert tait.material.eos == "tait" and tait.solver.kernel == "muller"
