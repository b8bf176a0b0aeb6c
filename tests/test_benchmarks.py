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
