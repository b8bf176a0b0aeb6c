"""The speed-accuracy trade-off study runs and its Pareto front is right (no timing assertions).

Its points are runs of the validation cases' own scenes with the point's keys as overrides,
each in its run directory, timed and measured from there."""

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PROBLEMS = {"hydrostatic", "archimedes", "damped_spring"}
KNOBS = {"resolution", "cfl", "support_ratio", "eos", "precision"}


@pytest.mark.slow
def test_tradeoff_quick(tmp_path):
    from validation import tradeoff_points

    env = {**os.environ, "NUMBA_NUM_THREADS": "1"}
    r = subprocess.run([sys.executable, "-m", "benchmarks", "tradeoff", "--quick", "--out",
                        str(tmp_path)], cwd=ROOT, capture_output=True, text=True, timeout=600,
                       env=env)
    assert r.returncode == 0, r.stderr[-2000:]
    assert (tmp_path / "tradeoff.png").stat().st_size > 0
    data = json.loads((tmp_path / "tradeoff.json").read_text())
    assert data["study"] == "tradeoff" and data["threads"] == 1 and data["quick"]
    assert data["commit"] is None or len(data["commit"]) >= 40
    assert data["parameters"]["paper"]["solver.pressure_force"] == "paper"
    res = data["results"]
    points = res["points"]
    assert set(res["problems"]) == PROBLEMS == {p["problem"] for p in points}
    seen = set()
    for name, prob in res["problems"].items():
        mine = [p for p in points if p["problem"] == name]
        # every knob is swept where it acts, and said not to act where it does not
        assert set(prob["knobs"]) | set(prob["not_applicable"]) == KNOBS
        assert {p["knob"] for p in mine if p["knob"]} == set(prob["knobs"])
        presets = {"default", "paper"} | ({"validated"} if prob["validated"] else set())
        assert {p["preset"] for p in mine if p["preset"]} == presets
        seen |= set(prob["knobs"])
        cap = data["parameters"]["wall_cap_s"]
        # stopped by the wall-time cap: the machine's speed, not the physics (2 of 8
        # Archimedes points passed the quick cap, then 20 s, with two other processes on 2
        # cores, and 6 of 8 with three; the cap is 60 s since)
        capped = [p for p in mine
                  if p["status"] == "stopped: " + tradeoff_points.CAP_MESSAGE.format(cap)]
        for p in capped:  # a slow or busy machine: the alarm stopped it, no error judged
            assert p["error"] is None and p["wall_s"] >= cap and p["id"] not in prob["pareto_front"]
        assert len(capped) < len(mine) // 2, [p["id"] for p in capped]
        judged = [p for p in mine if p not in capped]
        for p in judged:
            assert p["status"] == "ok", (name, p["id"], p["status"])
            assert math.isfinite(p["error"]) and p["error"] >= 0, (name, p["id"])
            assert p["wall_s"] > 0 and p["steps"] > 0 and p["particles"] > 0, (name, p["id"])
            assert p["set"]["solver.threads"] == 1
            run_dir = tmp_path / "runs" / "tradeoff" / name / p["id"]
            info = json.loads((run_dir / "run.json").read_text())
            assert info["status"] == "completed" and info["steps"] == p["steps"]
            assert p["wall_s"] == sum(info["stage_seconds"].values())  # the run's own record
            assert info["validation"]["params"]["sets"] == p["set"]
        centre = next(q for q in mine if q["preset"] == prob["centre"])
        for p in mine:  # one knob away from the centre, the rest at the centre
            if p["knob"] in ("cfl", "support_ratio", "eos", "precision"):
                key = prob["knobs"][p["knob"]]["key"]
                assert p["set"][key] == p["value"]
                assert {k: v for k, v in p["set"].items() if k != key} == \
                    {k: v for k, v in centre["set"].items() if k != key}
        # the front is non-empty, and exactly the points that no other point dominates
        front = set(prob["pareto_front"])
        assert front
        for p in judged:
            dominated = any(q["error"] <= p["error"] and q["wall_s"] <= p["wall_s"]
                            and (q["error"] < p["error"] or q["wall_s"] < p["wall_s"])
                            for q in judged)
            assert (p["id"] in front) == (not dominated), (name, p["id"])
    assert seen == KNOBS


def test_a_points_keys_reach_its_scene():
    """Every quick point's keys are overrides of its case's scene, validated as a file is
    (the study chooses the points; validation.tradeoff_points runs them, by module name)."""
    from benchmarks import tradeoff
    from validation import tradeoff_points

    assert not hasattr(tradeoff, "_instrumented") and not hasattr(tradeoff, "apply_keys")
    assert set(tradeoff_points.PROBLEMS) == {p.name for p in tradeoff.PROBLEMS}
    for problem in tradeoff.PROBLEMS:
        for label, sets, resolution in tradeoff._points(problem, True):
            sc, _ = tradeoff_points.PROBLEMS[problem.name].scene(sets, resolution, True)
            assert sc.solver.cfl == sets["solver.cfl"], (problem.name, label["id"])
            assert sc.solver.precision == sets["solver.precision"]
            assert sc.solver.threads == 1
            assert sc.material.eos == sets["material.eos"]
            if problem.has_walls:
                assert sc.walls.model == sets["walls.model"]
                assert sc.solver.support_ratio == sets["solver.support_ratio"]
