"""The benchmark studies keep working (quick smoke runs; no timing assertions)."""

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def test_throughput_quick(tmp_path):
    r = subprocess.run([sys.executable, "-m", "benchmarks", "throughput", "--quick", "--out",
                        str(tmp_path)], cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    data = json.loads((tmp_path / "throughput.json").read_text())
    assert data["commit"] is None or len(data["commit"]) >= 40
    assert data["machine"]["cpu_count"] >= 1
    assert (tmp_path / "throughput.png").stat().st_size > 0
    configs = data["results"]["configs"]
    assert {c["walls"] for c in configs} == {"clamp", "particles"}
    for c in configs:
        assert c["fluid_particles"] > 1000 and c["median_particle_steps_per_s"] > 0


def test_scaling_memory_and_profile_quick(tmp_path):
    for study in ("scaling", "memory", "profile"):
        r = subprocess.run([sys.executable, "-m", "benchmarks", study, "--quick", "--out",
                            str(tmp_path)], cwd=ROOT, capture_output=True, text=True,
                           timeout=600)
        assert r.returncode == 0, r.stderr[-2000:]
        assert (tmp_path / f"{study}.png").stat().st_size > 0
    scaling = json.loads((tmp_path / "scaling.json").read_text())
    points = scaling["results"]["points"]
    counts = sorted({p["fluid_particles"] for p in points})
    assert len(counts) == 2 and counts[1] > 3 * counts[0]  # the column grew as asked
    for fit in scaling["results"]["fits"].values():
        assert fit["exponent_all_points"] == fit["exponent_all_points"]  # finite, not NaN
    memory = json.loads((tmp_path / "memory.json").read_text())
    assert {p["precision"] for p in memory["results"]["points"]} == {"float64", "float32"}
    for p in memory["results"]["points"]:
        assert p["peak_rss_bytes"] >= p["peak_rss_after_import_bytes"] > 0
    profile = json.loads((tmp_path / "profile.json").read_text())["results"]
    assert [r["label"] for r in profile] == ["3D dam break, clamp walls", "telescopic_box_2d"]
    for r in profile:  # every stage of the plan was timed, and the step took time
        assert r["stage_seconds"] and all(v >= 0 for v in r["stage_seconds"].values())
        assert sum(r["stage_seconds"].values()) > 0
    box = next(r for r in profile if r["label"] == "telescopic_box_2d")
    assert any("spring" in name for name in box["stage_seconds"])
