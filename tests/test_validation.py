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

import pytest

ROOT = Path(__file__).resolve().parent.parent

# metric -> why it is missed (measured, explained in the validation issue's note)
KNOWN_MISSES: dict[str, str] = {}


@pytest.mark.slow
def test_validation_quick(tmp_path):
    r = subprocess.run([sys.executable, "-m", "validation", "damped_spring", "hydrostatic",
                        "archimedes", "penetration", "--quick", "--out", str(tmp_path)], cwd=ROOT,
                       capture_output=True, text=True, timeout=900)
    assert r.returncode in (0, 1), r.stderr[-3000:]
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["quick"] is True and "machine" in summary and "commit" in summary
    for case in ("damped_spring", "hydrostatic", "archimedes", "penetration"):
        assert (tmp_path / f"{case}.png").stat().st_size > 0
        data = json.loads((tmp_path / f"{case}.json").read_text())
        assert data["wall_s"] > 0
    checks = summary["checks"]
    # every run went through a run directory, and measuring them again gives the same checks
    from validation.__main__ import CASES

    for case in ("damped_spring", "hydrostatic", "archimedes", "penetration"):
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
    spring = [c for c in checks if c["case"] == "damped_spring"]
    assert len(spring) >= 10
    bad = [c["metric"] for c in spring if not c["passed"] and c["metric"] not in KNOWN_MISSES]
    assert not bad, bad
    assert (r.returncode == 1) == any(not c["passed"] for c in checks)
    assert "passed" in r.stdout and "FAIL" in r.stdout

    # Archimedes (c), coarse: the conventional squeezed box never sinks, the shipped
    # L^dens box floats at s = 0.95 and sinks at s = 0.75
    squeeze = json.loads((tmp_path / "archimedes.json").read_text())["series"]["squeeze"]
    vel = {(q["ldens"], q["s"]): q["velocity"] for q in squeeze}
    assert all(v > 0 for (ldens, _), v in vel.items() if ldens == "off")
    assert vel[("rest_volume_hybrid", 0.95)] > 0 > vel[("rest_volume_hybrid", 0.75)]
    fixed = json.loads((tmp_path / "archimedes.json").read_text())["series"]["fixed"][0]
    # buoyancy of a pinned box, coarse (a 4 l box): the artificial viscosity's drag of the
    # still-settling tank lowers it there, 0.796 at the default alpha 0.5 against 0.954 with
    # alpha 0 (measured at a555a1d); the case's own run (a 10 l box) gives 1.006 at alpha 0.5
    assert 0.75 < fixed["ratio"] < 1.05
    # penetration, coarse: with the shipped L^dens no fluid gets through
    pen = [c for c in checks if c["case"] == "penetration"]
    assert pen and all(c["passed"] for c in pen), pen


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
