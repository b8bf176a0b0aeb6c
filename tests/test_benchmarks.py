"""The benchmark studies keep working (quick smoke runs; no timing assertions)."""

import copy
import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


@pytest.mark.slow
def test_throughput_quick(tmp_path):
    r = subprocess.run([sys.executable, "-m", "benchmarks", "throughput", "--quick", "--out",
                        str(tmp_path)], cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    data = json.loads((tmp_path / "throughput.json").read_text())
    assert data["commit"] is None or len(data["commit"]) >= 40
    assert data["machine"]["cpu_count"] >= 1
    assert (tmp_path / "throughput.png").stat().st_size > 0
    res = data["results"]
    configs = res["configs"]
    telesph = [c for c in configs if c["code"] == "telesph"]
    assert {c["walls"] for c in telesph} == {"clamp", "particles"}
    for c in telesph:
        assert c["status"] == "measured"
        assert c["fluid_particles"] > 1000 and c["median_particle_steps_per_s"] > 0
    # the reference codes are present whether installed or not: measured, or marked
    refs = {code: [c for c in configs if c["code"] == code]
            for code in ("pySPlisHSPlasH", "PySPH")}
    threads = sorted({c["threads"] for c in telesph})
    for code, entries in refs.items():
        assert sorted({c["threads"] for c in entries}) == threads, code
        installed = data["parameters"]["references"][code]["installed"]
        for c in entries:
            if installed:
                assert c["status"] == "measured", (code, c.get("error"))
                assert c["fluid_particles"] > 1000 and c["median_particle_steps_per_s"] > 0
            else:
                assert c["status"] == "not installed"
                assert c["median_particle_steps_per_s"] is None
    # every telesph config has a ratio to each reference; the two targets per thread count
    assert len(res["ratios"]) == len(telesph) * (len(configs) - len(telesph)) // len(threads)
    assert {(t["reference_code"], t["threads"]) for t in res["targets"]} == {
        (code, t) for code in refs for t in threads}
    for t in res["targets"]:
        assert (t["passed"] is None) == (t["ratio"] is None)
    # the float32 rows are measured but judge no target
    single = [c for c in telesph if c["precision_variant"] == "float32"]
    assert sorted(c["threads"] for c in single) == threads
    assert all(c["precision"] == "float32" and c["walls"] == "particles" for c in single)
    assert res["differences"]
    _check_without_references(data, tmp_path)


def _check_without_references(data, tmp_path):
    """Summary, table and plot of the quick run redone as if no reference code were installed."""
    if str(ROOT) not in sys.path:
        sys.path.insert(0, str(ROOT))
    from benchmarks import throughput

    fake = copy.deepcopy(data)
    res = fake["results"]
    res["configs"] = [c if c["code"] == "telesph" else
                      {k: c[k] for k in ("name", "code", "walls", "threads",
                                         "support_in_spacings")}
                      | {"status": "not installed", "median_particle_steps_per_s": None}
                      for c in res["configs"]]
    res["ratios"] = throughput.ratios(res["configs"])
    assert res["ratios"] and all(r["ratio"] is None for r in res["ratios"])
    res["targets"] = throughput.targets(res["ratios"], fake["threads"])
    assert all(t["passed"] is None and t["status"] == "not installed" for t in res["targets"])
    runs = [r for r in res["runs"] if r.get("role") == "timed"
            and r["config"].startswith("telesph")]
    res["setups"] = throughput.setups(res["configs"], runs, fake["parameters"]["probes"],
                                      {"spacing": fake["parameters"]["spacing_m"],
                                       "width": fake["parameters"]["width_m"],
                                       "tank": fake["parameters"]["tank_m"]})
    assert res["setups"]["PySPH"] == {"status": "not installed"}
    res["differences"] = throughput.differences(res["setups"], res["configs"])
    assert "not installed" in throughput.table(fake)
    throughput.plot(tmp_path / "no_references.png", fake)
    assert (tmp_path / "no_references.png").stat().st_size > 0


def test_reference_code_harness(tmp_path):
    """refcodes.workers: the subprocess runner, its errors, the environment of the workers."""
    import importlib.util

    if str(ROOT) not in sys.path:
        sys.path.insert(0, str(ROOT))
    from benchmarks import throughput
    from refcodes import workers

    for module in throughput.WORKERS.values():  # every worker the study runs exists
        assert importlib.util.find_spec(module) is not None, module
    assert importlib.util.find_spec(workers.PYSPH_2D_WORKER) is not None
    assert workers.last_json_line('log\n{"a": 1}\n{ not json\n') == {"a": 1}
    with pytest.raises(json.JSONDecodeError):
        workers.last_json_line("only a log\n")
    assert workers.splash_env(2, "/lib/libGLdispatch.so.0") == {
        "OMP_NUM_THREADS": "2", "LD_PRELOAD": "/lib/libGLdispatch.so.0"}
    assert workers.splash_env(1, None) == {"OMP_NUM_THREADS": "1"}
    status = workers.reference_status()
    assert set(status) == {"pySPlisHSPlasH", "PySPH"} and "ld_preload" in status["pySPlisHSPlasH"]
    assert all(set(st) >= {"installed", "module", "version"} for st in status.values())

    (tmp_path / "echo_worker.py").write_text(
        "import os, sys\nfrom refcodes.common import worker_main\n"
        "print('a library logging to stdout')\n"
        "sys.exit(worker_main(lambda cfg: {'cfg': cfg, 'x': os.environ.get('TELESPH_X')},"
        " sys.argv[1:], 'usage'))\n")
    env = {"PYTHONPATH": str(tmp_path), "TELESPH_X": "y"}
    r = workers.run_worker({"n": 1}, env, module="echo_worker")
    assert r["cfg"] == {"n": 1} and r["x"] == "y" and r["process_s"] > 0
    assert "other_cores" in r and "other_cpu_s" in r
    with pytest.raises(workers.WorkerError) as err:
        workers.run_worker({}, module="refcodes.no_such_worker")
    assert "No module named" in err.value.stderr


def test_skin_quick(tmp_path):
    r = subprocess.run([sys.executable, "-m", "benchmarks", "skin", "--quick", "--out",
                        str(tmp_path)], cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    data = json.loads((tmp_path / "skin.json").read_text())
    for rows in data["results"].values():
        assert [row["skin"] for row in rows] == [0.0, 0.05, 0.1, 0.2]
        assert rows[0]["speed_up"] == 1.0 and rows[0]["steps_per_build"] == 1.0
        entries = [row["list_entries_per_fluid_particle"] for row in rows]
        assert entries == sorted(entries)  # a wider skin never lists fewer pairs
    assert (tmp_path / "skin.png").stat().st_size > 0


@pytest.mark.slow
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
    assert [r["label"] for r in profile] == [
        "3D dam break, clamp walls", "3D dam break, boundary particles, support 2 l",
        "telescopic_box_2d"]
    for r in profile:  # every stage of the plan was timed, and the step took time
        assert r["stage_seconds"] and all(v >= 0 for v in r["stage_seconds"].values())
        assert sum(r["stage_seconds"].values()) > 0
    box = next(r for r in profile if r["label"] == "telescopic_box_2d")
    assert any("spring" in name for name in box["stage_seconds"])


def test_shared_summary_is_busy_over_quiet_throughput():
    from benchmarks import shared

    runs = [{"scene": "s", "setup": a, "condition": c, "s_per_step": t, "particles": 10,
             "threads": 2, "omp_wait_policy": None, "gomp_spincount": None}
            for a, c, t in [("x", "quiet", 1.0), ("x", "quiet", 3.0), ("x", "busy", 4.0),
                            ("y", "quiet", 0.5), ("y", "busy", 5.0)]]
    rows = {r["setup"]: r for r in shared.summarise(runs)}
    assert rows["x"]["median_s_per_step_quiet"] == 2.0
    assert rows["x"]["kept"] == 0.5 and rows["x"]["passed"]  # half its quiet speed
    assert rows["x"]["kept_of_best"] == 0.125  # the best quiet is y's 0.5 s
    assert rows["y"]["kept"] == 0.1 and not rows["y"]["passed"]


@pytest.mark.slow
def test_shared_quick(tmp_path):
    """Each setup runs in its own process with its own environment: telesph's default spin
    count where nothing is set, the one a setup names otherwise."""
    from telesph.parallel import DEFAULT_SPINCOUNT

    r = subprocess.run([sys.executable, "-m", "benchmarks", "shared", "--quick", "--out",
                        str(tmp_path)], cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    data = json.loads((tmp_path / "shared.json").read_text())
    rows = {row["setup"]: row for row in data["results"]["rows"]}
    assert set(rows) == {"telesph default", "spin 300000", "1 thread"}
    assert rows["telesph default"]["gomp_spincount"] == DEFAULT_SPINCOUNT
    assert rows["spin 300000"]["gomp_spincount"] == "300000"
    assert rows["1 thread"]["threads"] == 1 and rows["telesph default"]["threads"] >= 1
    assert all(row["kept"] > 0 for row in rows.values())
    assert len(data["results"]["runs"]) == 2 * len(rows)  # quiet and busy
    assert (tmp_path / "shared.png").stat().st_size > 0
