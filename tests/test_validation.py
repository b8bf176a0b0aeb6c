"""The validation suite runs (--quick) and its physics checks hold where they are met.

Known misses are listed with their reason; every other check must pass, so
a regression in any of them fails this test. Every run of a case leaves its run
directory under ``OUT/runs/CASE``, and the case's checks are what ``measure``
reads back from those directories.
"""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import QUICK_CASES

ROOT = Path(__file__).resolve().parent.parent

# The checks the quick mode misses, by metric, with the value measured when they were
# listed (python -m validation --quick at the commit that added them); why each misses is
# in its case module's MISSES, which docs/validation.md carries. A listed check that starts
# passing, or whose error |value - reference| grows by more than WORSE, fails the test;
# every other check must pass. The quick mode holds every check to the full mode's
# tolerance, except those with a convergence series, whose tolerance is carried to the quick
# spacing by the measured order (validation/quick_tolerances.py); the coarse runs miss where
# resolution or settling time is short and no series says by how much.
KNOWN_MISSES: dict[str, float] = {
    "(a) volume: fluid force / (rho0 g V)": 0.7963,
    "(a) 3D volume: fluid force / (rho0 g V)": 0.7125,
    "(c) volume, ldens off, body pressure off: sink threshold s": 0.0,
}
WORSE = 0.05  # relative growth of a known miss's error that counts as worse (round-off: 0)


def guard(checks: list[dict]) -> list[str]:
    """What is wrong with a quick run's checks against :data:`KNOWN_MISSES`: a check that
    misses unlisted, a listed one that passes, gets worse, or has no reason in its case."""
    from validation import miss_reason

    bad = []
    for c in checks:
        known = KNOWN_MISSES.get(c["metric"])
        if known is None:
            if not c["passed"]:
                bad.append(f"{c['case']}: {c['metric']} misses ({c['value']:.4g})")
            continue
        err, was = abs(c["value"] - c["reference"]), abs(known - c["reference"])
        if c["passed"]:
            bad.append(f"{c['metric']} passes now ({c['value']:.4g}): drop it from the list")
        elif err > was * (1 + WORSE) + 1e-12:
            bad.append(f"{c['metric']} got worse: {c['value']:.4g} (listed {known:.4g})")
        if miss_reason(c["case"], c["metric"]) is None:
            bad.append(f"{c['metric']}: no reason in validation/{c['case']}.py MISSES")
    return bad


def test_guard_flags_each_kind_of_change():
    from validation import miss_reason

    metric = "(a) volume: fluid force / (rho0 g V)"
    assert miss_reason("archimedes", metric)
    base = {"case": "archimedes", "metric": metric, "reference": 1.0, "tolerance": 0.05}
    assert guard([{**base, "value": 0.7963, "passed": False}]) == []
    assert "passes now" in guard([{**base, "value": 0.99, "passed": True}])[0]
    assert "got worse" in guard([{**base, "value": 0.70, "passed": False}])[0]
    other = {**base, "metric": "(b) volume: draft", "value": 0.5, "passed": False}
    assert "misses" in guard([other])[0]


@pytest.mark.slow
@pytest.mark.xdist_group("validation_quick")  # with the body-model study, which reads its runs
def test_validation_quick(quick_validation):
    tmp_path, r = quick_validation
    assert r.returncode in (0, 1), r.stderr[-3000:]
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["quick"] is True and "machine" in summary and "commit" in summary
    for case in QUICK_CASES:
        assert (tmp_path / f"{case}.png").stat().st_size > 0
        data = json.loads((tmp_path / f"{case}.json").read_text())
        assert data["wall_s"] > 0
    checks = summary["checks"]
    # every run went through a run directory, and measuring them again gives the same checks
    from validation.__main__ import CASES

    for case in QUICK_CASES:
        module = CASES[case]
        for name, _ in module.runs(True):
            info = json.loads((tmp_path / "runs" / case / name / "run.json").read_text())
            assert info["status"] in ("completed", "diverged"), (case, name)
            assert info["validation"]["case"] == case
            assert any((tmp_path / "runs" / case / name / "frames").glob("*.vtu"))
        again, _ = module.measure(tmp_path / "runs" / case, True)
        mine = [c for c in checks if c["case"] == case]
        assert [(c.metric, c.value) for c in again] == [(c["metric"], c["value"])
                                                       for c in mine], case
    for c in checks:
        assert set(c) >= {"case", "metric", "value", "reference", "tolerance", "passed"}
    assert len([c for c in checks if c["case"] == "damped_spring"]) >= 10
    assert guard(checks) == []
    assert (r.returncode == 1) == any(not c["passed"] for c in checks)
    assert "passed" in r.stdout and "FAIL" in r.stdout

    # Archimedes (c), coarse: the conventional squeezed box never sinks, the shipped
    # L^dens box floats at s = 0.95 and sinks at s = 0.75
    squeeze = json.loads((tmp_path / "archimedes.json").read_text())["series"]["squeeze"]
    vel = {(q["ldens"], q["s"]): q["velocity"] for q in squeeze}
    assert all(v > 0 for (ldens, _), v in vel.items() if ldens == "off")
    assert vel[("rest_volume_hybrid", 0.95)] > 0 > vel[("rest_volume_hybrid", 0.75)]


def test_a_run_of_some_cases_refuses_to_merge_another_commits_entries(tmp_path):
    from validation.__main__ import main, other_commits

    old = {"quick": False, "cases": {"a": {"commit": "x"}, "b": {"commit": "y"}}, "checks": []}
    assert other_commits({"quick": False, "commit": "y"}, old, ["b"]) == {"a": "x"}
    assert other_commits({"quick": False, "commit": "x"}, old, ["b"]) == {}
    assert other_commits({"quick": True, "commit": "y"}, old, ["b"]) == {}  # never kept
    (tmp_path / "summary.json").write_text(json.dumps(
        {**old, "cases": {"hydrostatic": {"commit": "0" * 40}}}))
    with pytest.raises(SystemExit) as stop:
        main(["damped_spring", "--out", str(tmp_path)])
    assert stop.value.code == 2
    assert json.loads((tmp_path / "summary.json").read_text())["cases"] == {
        "hydrostatic": {"commit": "0" * 40}}  # untouched


def test_a_run_of_some_cases_keeps_the_others_latest_entries():
    from validation.__main__ import keep_others

    old = {"quick": False, "cases": {"a": {"commit": "x"}, "b": {"commit": "x"}},
           "checks": [{"case": "a", "metric": "m"}, {"case": "b", "metric": "m"}]}
    new = {"quick": False, "cases": {}, "checks": []}
    keep_others(new, old, ["b"])
    assert list(new["cases"]) == ["a"] and [c["case"] for c in new["checks"]] == ["a"]
    quick = {"quick": True, "cases": {}, "checks": []}
    keep_others(quick, old, ["b"])  # quick and full results never mix
    assert quick["cases"] == {} and quick["checks"] == []


@pytest.mark.slow
def test_dam_break_quick_writes_the_front_as_csv(tmp_path):
    import csv
    import json

    r = subprocess.run([sys.executable, "-m", "validation", "dam_break", "--quick", "--out",
                        str(tmp_path)], cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert r.returncode in (0, 1), r.stderr[-3000:]
    with open(tmp_path / "dam_break_front.csv") as f:
        rows = list(csv.DictReader(f))
    assert {row["a_over_l"] for row in rows} == {"10", "20"}  # the quick resolutions
    for cells in (10, 20):  # each through its run directory
        info = json.loads((tmp_path / "runs" / "dam_break" / f"a_over_l_{cells}" /
                           "run.json").read_text())
        assert info["status"] == "completed" and info["validation"]["params"]["cells"] == cells
    for cells in ("10", "20"):
        T = [float(row["T"]) for row in rows if row["a_over_l"] == cells]
        Z = [float(row["Z"]) for row in rows if row["a_over_l"] == cells]
        assert T[0] == 0.0 and Z[0] == 1.0 and T[-1] >= 3.0
        # the front moves out, slower than the shallow-water (Ritter) bound Z = 1 + 2 T
        assert Z[-1] > 2.0 and all(z <= 1.0 + 2.0 * t + 0.1 for t, z in zip(T, Z, strict=True))
    assert guard(json.loads((tmp_path / "summary.json").read_text())["checks"]) == []


def test_quick_tolerance_carries_the_full_one_by_the_measured_order(tmp_path):
    from validation import quick_tolerances as qt

    series = [[0.05, 0.04], [0.025, 0.01], [0.0125, 0.0025]]  # exactly second order
    assert qt.order(series) == pytest.approx(2.0)
    e = qt.derive({"series": series, "full_spacing": 0.0125, "quick_spacing": 0.1,
                   "full_tolerance": 0.03})
    assert e["quick_tolerance"] == pytest.approx(0.03 * 8.0**2)
    with pytest.raises(ValueError, match="two spacings"):
        qt.order([[0.05, 0.04]])
    path = tmp_path / "q.json"
    path.write_text(json.dumps({"checks": {"m": {"quick_tolerance": 0.5}}}))
    assert qt.tolerance("m", 0.03, path) == 0.5
    assert qt.tolerance("other", 0.03, path) == 0.03  # no series: the full tolerance
    assert qt.tolerance("m", 0.03, tmp_path / "missing.json") == 0.03


def test_committed_quick_tolerances_follow_from_their_series_and_the_full_run():
    """Each committed quick tolerance is what the rule gives for its committed series, and
    the series' finest point is the committed full check's value when both come from one
    commit (the convergence run is the full validation run)."""
    from validation import quick_tolerances as qt

    data = json.loads(qt.PATH.read_text())
    summary = json.loads((ROOT / "validation" / "output" / "summary.json").read_text())
    assert data["checks"], "no check has a quick tolerance"
    for metric, e in data["checks"].items():
        again = qt.derive({k: e[k] for k in ("series", "full_spacing", "quick_spacing",
                                             "full_tolerance")})
        assert again["order"] == e["order"] and again["quick_tolerance"] == e["quick_tolerance"]
        assert e["quick_tolerance"] >= e["full_tolerance"] > 0
        full = [c for c in summary["checks"] if c["metric"] == metric]
        assert len(full) == 1 and full[0]["tolerance"] == e["full_tolerance"], metric
        if summary["cases"][e["case"]]["commit"] in data["runs_commits"]:
            assert dict(map(tuple, e["series"]))[e["full_spacing"]] == full[0]["value"]


def test_resume_keeps_this_commits_finished_runs_and_reruns_any_other(tmp_path, monkeypatch):
    """python -m validation --resume: a run directory finished at this commit, for the same
    case parameters, is kept as it is; one from another commit, or with other parameters,
    runs again. (The commit is pinned here: a checkout being edited is dirty.)"""
    from telesph import provenance
    from validation import damped_spring, runs

    commit = {"now": "a" * 40}
    monkeypatch.setattr(provenance, "git_commit", lambda *a, **k: commit["now"])
    monkeypatch.setattr(runs, "git_commit", lambda *a, **k: commit["now"])
    sc = damped_spring.scene(True, zeta=0.1, periods=1, steps_per_period=50, frame_steps=10)
    out = tmp_path / "run"
    first = runs.execute(sc, out, case="x", params={"p": 1})
    assert first.status == "completed" and not first.info.get("already_done")
    assert runs.run_info(out)["as_scene"] is True  # nothing set before it, not cut short
    try:
        runs.set_resume(True)
        assert runs.resumable(out, {"case": "x", "params": {"p": 1}})
        again = runs.execute(sc, out, case="x", params={"p": 1})
        assert again.info.get("already_done") and again.steps == first.steps
        assert not runs.resumable(out, {"case": "x", "params": {"p": 2}})
        commit["now"] = "b" * 40  # another commit: the run is made again
        assert not runs.resumable(out, {"case": "x", "params": {"p": 1}})
        third = runs.execute(sc, out, case="x", params={"p": 1})
        assert not third.info.get("already_done")
        assert runs.run_info(out)["commit"] == "b" * 40
    finally:
        runs.set_resume(False)
    assert not runs.resumable(out, {"case": "x", "params": {"p": 1}})  # off by default


POOL_CASE = """
from validation import hydrostatic
from validation.runs import with_sets

NAME = "pool_case"
_, BASE = hydrostatic.runs(True)[0]


def runs(quick):
    return [(f"t{t:g}", {"t_end": t}) for t in (0.02, 0.06, 0.04)]


def scene(quick, t_end):
    return with_sets(hydrostatic.scene(quick, **BASE), {"solver.t_end": t_end})
"""


def test_the_pool_runs_each_run_once_bitwise_as_one_after_the_other(tmp_path, monkeypatch):
    """python -m validation --jobs: the runs of a case made in two worker processes (one
    numba thread each) end in the states a run in this process makes, to the bit; the case's
    own pass then keeps them (their run.json is not rewritten), on a dirty checkout too."""
    from validation import runs

    (tmp_path / "pool_case.py").write_text(POOL_CASE)
    monkeypatch.syspath_prepend(str(tmp_path))  # the spawned workers get this sys.path
    import pool_case

    costs = [runs.run_cost(pool_case.scene(True, **p)) for _, p in pool_case.runs(True)]
    assert costs[1] > costs[2] > costs[0]  # the pool starts t0.06 first
    done = runs.run_pool([pool_case], tmp_path / "pooled", True, 2)
    assert sorted(Path(d).name for _, d, _ in done) == ["t0.02", "t0.04", "t0.06"]
    for name, params in pool_case.runs(True):
        pooled = tmp_path / "pooled" / "runs" / "pool_case" / name
        stamp = (pooled / "run.json").stat().st_mtime_ns
        again = runs.execute(pool_case.scene(True, **params), pooled, case="pool_case",
                             params=params)
        assert again.status == "completed" and again.info["already_done"]
        assert (pooled / "run.json").stat().st_mtime_ns == stamp
        here = tmp_path / "here" / name
        runs.execute(pool_case.scene(True, **params), here, case="pool_case", params=params)
        a, b = list(runs.frames(pooled))[-1], list(runs.frames(here))[-1]
        assert a.t == b.t and a.t > 0.9 * params["t_end"]
        assert np.array_equal(a.points, b.points)
        for field in ("density", "pressure"):
            assert np.array_equal(a.fields[field], b.fields[field])
        assert runs.run_info(pooled)["steps"] == runs.run_info(here)["steps"]
    # another case's parameters in the same directory are not the pool's run: it runs again
    other = runs.execute(pool_case.scene(True, t_end=0.02), tmp_path / "pooled" / "runs" /
                         "pool_case" / "t0.02", case="pool_case", params={"t_end": 0.03})
    assert not other.info.get("already_done")


def test_jobs_below_one_is_refused():
    r = subprocess.run([sys.executable, "-m", "validation", "damped_spring", "--quick",
                        "--jobs", "0"], cwd=ROOT, capture_output=True, text=True)
    assert r.returncode == 2 and "--jobs 0: at least 1" in r.stderr


@pytest.mark.slow
def test_sigterm_stops_the_case_and_resume_finishes_it_from_the_checkpoint(tmp_path):
    """SIGTERM during a case stops the whole command (exit 143, one line, no traceback), its
    run checkpointed; --resume finishes with the runs it had kept as they were."""
    import signal
    import time

    from telesph.provenance import git_commit

    if (git_commit(ROOT) or "-dirty").endswith("-dirty"):
        pytest.skip("--resume continues only runs of a clean checkout's commit")
    cmd = [sys.executable, "-m", "validation", "hydrostatic", "--quick", "--out", str(tmp_path)]
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            text=True)
    runs = tmp_path / "runs" / "hydrostatic"
    deadline = time.time() + 300
    def stepping(run_dir: Path) -> bool:  # running, and past its first few diagnostics rows
        info = json.loads((run_dir / "run.json").read_text())
        rows = (run_dir / "diagnostics.csv").read_text().count("\n")
        return info["status"] == "running" and rows >= 3

    while time.time() < deadline and proc.poll() is None:  # a later run is under way
        try:
            dirs = [p.parent for p in runs.glob("*/run.json")]
            done = sum(json.loads((d / "run.json").read_text())["status"] == "completed"
                       for d in dirs)
            if done >= 1 and any(stepping(d) for d in dirs):
                break
        except (OSError, ValueError):  # a file being replaced as it was read
            pass
        time.sleep(0.05)
    assert proc.poll() is None, "the case ended before it could be stopped"
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 143, err[-2000:]
    assert "Traceback" not in err and "--resume continues" in err
    done = {p.parent.name: p.stat().st_mtime_ns for p in runs.glob("*/run.json")
            if json.loads(p.read_text())["status"] == "completed"}
    stopped = [p.parent.name for p in runs.glob("*/run.json")
               if json.loads(p.read_text())["status"] == "interrupted"]
    assert done and len(stopped) == 1
    r = subprocess.run([*cmd, "--resume"], cwd=ROOT, capture_output=True, text=True,
                       timeout=900)
    assert r.returncode in (0, 1), r.stderr[-2000:]
    for name, stamp in done.items():  # kept as they were
        assert (runs / name / "run.json").stat().st_mtime_ns == stamp
    info = json.loads((runs / stopped[0] / "run.json").read_text())
    assert info["status"] == "completed" and info["resumed_from_step"] > 0
