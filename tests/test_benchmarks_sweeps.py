"""The sweep-based studies keep working: the extremes map and the shipped ablation (quick)."""

import csv
import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


def run_study(name: str, out: Path) -> None:
    r = subprocess.run([sys.executable, "-m", "benchmarks", name, "--quick", "--out", str(out)],
                       cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]


@pytest.mark.slow
def test_extremes_quick_every_run_ends_finite_or_stopped(tmp_path):
    run_study("extremes", tmp_path)
    data = json.loads((tmp_path / "extremes.json").read_text())
    points = data["results"]["points"]
    # 2 body models x (base, stretch 5) x (adaptive, 0.5, 4 x CFL)
    assert len(points) == 2 * 2 * 3
    assert {p["model"] for p in points} == {"defaults", "rest_volume"}
    assert {p["outcome"] for p in points} <= {"completed", "diverged"}
    for p in points:
        if p["dt_factor"] is None:
            assert p["dt"] == 0.0
        else:
            assert p["dt"] == p["dt_factor"] * p["cfl_estimate"] > 0
    targets = data["results"]["targets"]
    assert set(targets) == {"defaults", "rest_volume"}
    assert all(t["passed"] for model in targets.values() for t in model.values()), targets
    assert (tmp_path / "extremes.png").stat().st_size > 0


@pytest.mark.slow
def test_ablation_quick_table(tmp_path):
    run_study("ablation", tmp_path)
    folder = tmp_path / "ablation_membrane_quick"
    with open(folder / "sweep.csv") as f:
        rows = list(csv.DictReader(f))
    assert {(r["body[0].ldens"], r["body[0].layers"]) for r in rows} == {
        (a, b) for a in ("rest_volume_hybrid", "off") for b in ("1", "2")}
    for r in rows:
        assert r["status"] == "completed"
        assert float(r["leaked_peak"]) >= float(r["leaked_final"]) >= 0
        z_min, z_final = float(r["body1_com_z_min"]), float(r["body1_com_z_final"])
        assert math.isfinite(z_final) and z_min <= z_final
    table = (folder / "ablation.md").read_text()
    assert table.count("| rest_volume_hybrid |") == 2 and table.count("| off |") == 2
    assert (folder / "sweep.png").stat().st_size > 0


def test_ablation_table_has_a_line_per_run_and_writes_nan_as_its_column_says():
    from benchmarks.ablation import COLUMNS, markdown

    rows = [{"body[0].ldens": "off", "body[0].layers": 1, "status": "completed",
             "leaked_peak": 12.0, "leaked_final": 3.0, "leaked_peak_fraction": 0.02,
             "t_first_leak": float("nan"), "t_on_floor": 4.25, "body1_com_z_min": -1.5,
             "wall_s": 9.96}]
    table = markdown(rows).splitlines()
    assert len(table) == 3 and table[1] == "|" + "---|" * len(COLUMNS)
    cells = [c.strip() for c in table[2].strip("|").split("|")]
    assert cells == ["off", "1", "completed", "12", "3", "2.00%", "never", "4.2", "-1.50",
                     "10.0"]
    assert [c.strip() for c in markdown([{}]).splitlines()[2].strip("|").split("|")] == [
        nan for _, _, _, nan in COLUMNS]


def test_extremes_miss_names_the_runaway_of_the_fixed_dt_completions():
    from benchmarks.extremes import check

    def point(case, factor, outcome, kinetic_peak):
        return {"case": case, "dt_factor": factor, "outcome": outcome,
                "kinetic_peak": kinetic_peak}

    points = [point("base", f, "completed", 2.0) for f in (None, 0.25, 1.0)]
    points += [point("heavy", None, "diverged", 40.0), point("heavy", 0.25, "completed", 20.0),
               point("heavy", 1.0, "diverged", 50.0)]
    miss = check(points)["adaptive_completes_what_fixed_below_estimate_completes"]
    assert not miss["passed"] and miss["cases_missed"] == ["heavy"]
    assert "0.25 x CFL, peak kinetic energy 10 x the base's" in miss["detail"]
    points[3]["outcome"] = "completed"
    assert check(points)["adaptive_completes_what_fixed_below_estimate_completes"]["passed"]
