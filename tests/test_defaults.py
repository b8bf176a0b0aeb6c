"""The shipped defaults are the defaults study's choice, and the choice follows its rule."""

import json
from pathlib import Path

import pytest

from telesph import scenefile
from validation import defaults

RESULTS = Path(defaults.DEFAULT_OUT) / "defaults.json"
GOVERNED = {k for keys, _ in defaults.SETS.values() for k in keys}  # the keys the study picks


def test_the_schema_defaults_are_the_sets_the_study_chose():
    doc = json.loads(RESULTS.read_text())
    assert not doc["quick"] and doc["chosen"] in doc["sets"]
    assert doc["summary"][doc["chosen"]]["passed"]
    chosen = doc["chosen_keys"]
    assert chosen == defaults.SETS[doc["chosen"]][0]  # the study's set is still that one
    sc = scenefile.load("hydrostatic_2d")  # a shipped scene setting none of these keys
    differ = {k: (effective(sc, k), v) for k, v in chosen.items() if effective(sc, k) != v}
    assert not differ, f"default != the study's choice: {differ}"


def effective(scene, path: str):
    """The value a run uses for a dotted key (walls.pressure's auto resolved)."""
    if path == "walls.pressure":
        return scene.walls.effective_pressure()
    section, leaf = path.split(".")
    return getattr(getattr(scene, section), leaf)


def test_a_builtin_fluid_scene_sets_none_of_the_keys_the_defaults_govern():
    for name in ("hydrostatic_2d", "hydrostatic_3d", "dam_break_2d", "dam_break_3d"):
        raw, _ = scenefile.read_raw(name)
        set_here = {f"{s}.{k}" for s, t in raw.items() if isinstance(t, dict) for k in t}
        assert not set_here & GOVERNED, name


def _result(costs: dict, passed: dict, ratio: dict) -> dict:
    """Results of sets with one problem each: wall time, pass and value / tolerance."""
    return {n: {"keys": {}, "problems": {"hydrostatic_2d": {
        "wall_s": costs[n], "checks": {"L2": {"value": ratio[n], "tolerance": 1.0,
                                               "passed": passed[n]}}}}} for n in costs}


def test_choose_takes_the_cheapest_passing_set_and_breaks_near_ties_by_accuracy():
    costs = {"a": 10.0, "b": 10.5, "c": 5.0, "d": 30.0}
    passed = {"a": True, "b": True, "c": False, "d": True}
    ratio = {"a": 0.9, "b": 0.5, "c": 0.1, "d": 0.1}
    assert defaults.choose(_result(costs, passed, ratio)) == "b"  # a, b within 10 %
    costs["b"] = 12.0
    assert defaults.choose(_result(costs, passed, ratio)) == "a"
    assert defaults.choose(_result(costs, {n: False for n in costs}, ratio)) is None


def test_a_set_without_boundary_particles_also_runs_the_dam_break_with_them():
    assert "dam_break_2d_particles" in defaults.problems_of({"walls.model": "clamp"})
    assert "dam_break_2d_particles" not in defaults.problems_of({"walls.model": "particles"})


@pytest.mark.parametrize("name", list(defaults.SETS))
def test_every_candidate_set_is_a_valid_override_of_every_problem(name):
    keys = defaults.SETS[name][0]
    for problem in defaults.problems_of(keys):
        k = {**keys, **defaults.PARTICLE_WALLS} if problem.endswith("_particles") else keys
        sc = defaults.scene(problem, k, quick=True)
        assert sc.solver.kernel == k["solver.kernel"]


@pytest.mark.slow
def test_quick_study_writes_its_results_and_renders_them_again(tmp_path):
    code = defaults.main(["--quick", "--sets", "paper", "cubic2_av05_volume",
                          "--out", str(tmp_path)])
    doc = json.loads((tmp_path / "defaults_quick.json").read_text())
    assert doc["quick"] and sorted(doc["sets"]) == ["cubic2_av05_volume", "paper"]
    assert code == (0 if doc["chosen"] else 1)
    assert doc["chosen"] == defaults.choose(doc["sets"])
    for r in doc["sets"].values():
        assert set(r["problems"]) >= set(defaults.PROBLEMS)
        assert all(row["status"] == "completed" for row in r["problems"].values())
    assert "dam_break_2d_particles" in doc["sets"]["paper"]["problems"]  # clamp walls
    assert (tmp_path / "defaults_quick.md").read_text() == defaults.table(doc)
    assert (tmp_path / "defaults_quick_front.png").stat().st_size > 0
