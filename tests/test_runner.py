"""Run directories: frames, diagnostics, reproducibility, resume after SIGKILL, divergence."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import meshio
import numpy as np
import pytest
from conftest import TINY

from telesph import scenefile
from telesph.runner import DIAGNOSTICS, Run


def load_state(path):
    with np.load(path) as d:
        return {k: d[k] for k in d.files if k.startswith("particles/")}


def final_state(out):
    return load_state(sorted((Path(out) / "checkpoints").glob("step_*.npz"))[-1])


def assert_bitwise_equal(a, b):
    assert a.keys() == b.keys()
    for k in a:
        assert np.array_equal(a[k], b[k]), k


@pytest.fixture
def tiny(tmp_path):
    path = tmp_path / "tiny.toml"
    path.write_text(TINY)
    return path


def run(scene_path, out, *sets, **kw):
    sc = scenefile.load(str(scene_path), sets)
    return Run(sc, out, source=str(scene_path), overrides=sets, quiet=True, **kw).execute()


def test_run_directory_contents(tiny, tmp_path):
    out = tmp_path / "run"
    res = run(tiny, out, "output.frame_interval=0.01")
    assert res.status == "completed" and res.t == pytest.approx(0.05, abs=1e-3)
    info = json.loads((out / "run.json").read_text())
    for key in ("version", "commit", "machine", "threads", "start", "end", "steps", "particles",
                "wall_s", "fluid_particle_steps_per_s"):
        assert key in info, key
    assert info["version"]["numba"] and info["particles"]["fluid"] == 50
    assert info["overrides"] == ["output.frame_interval=0.01"]
    rows = np.genfromtxt(out / "diagnostics.csv", delimiter=",", names=True)
    assert tuple(rows.dtype.names) == DIAGNOSTICS
    assert rows["step"][0] == 0 and rows["step"][-1] == res.steps
    assert np.all(np.diff(rows["t"]) > 0)
    # energy bookkeeping: the column loses potential energy as it collapses
    assert rows["potential"][-1] < rows["potential"][0]
    pvd = (out / "tiny.pvd").read_text()
    frames = sorted((out / "frames").glob("frame_*.vtu"))
    assert len(frames) >= 5 and pvd.count("<DataSet") == len(frames)
    mesh = meshio.read(frames[-1])
    n = 50
    assert mesh.points.shape == (n, 3)
    assert mesh.point_data["velocity"].shape == (n, 3)
    for name in ("density", "pressure", "rest_density", "phase", "id"):
        assert mesh.point_data[name].shape == (n,), name
    assert np.all(mesh.point_data["rest_density"] == 1000.0)
    assert sorted(mesh.point_data["id"]) == list(range(n))
    # no temporary file left behind
    assert not list(out.rglob(".*tmp*"))


def test_resolved_scene_reproduces_the_run(tiny, tmp_path):
    first = tmp_path / "first"
    run(tiny, first, "solver.kernel=cubic_spline", "solver.support_ratio=2")
    second = tmp_path / "second"
    run(first / "scene.toml", second)
    assert_bitwise_equal(final_state(first), final_state(second))


def test_existing_run_is_not_overwritten(tiny, tmp_path):
    out = tmp_path / "run"
    run(tiny, out)
    with pytest.raises(Exception, match="already holds a run"):
        run(tiny, out)
    assert run(tiny, out, overwrite=True).status == "completed"


def test_resume_refuses_a_different_scene(tiny, tmp_path):
    out = tmp_path / "run"
    run(tiny, out)
    with pytest.raises(Exception, match="differs from the run's scene.toml at solver.kernel"):
        run(tiny, out, "solver.kernel=cubic_spline", resume=True)


def start_and_stop(cli, out, sig, after_checkpoints=2):
    """Start a run, send ``sig`` once it has written some checkpoints; returns the exit code."""
    proc = subprocess.Popen([*cli, "--out", str(out)], stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    deadline = time.time() + 120
    while time.time() < deadline:
        done = list((out / "checkpoints").glob("step_*.npz")) if out.exists() else []
        if len(done) >= after_checkpoints or proc.poll() is not None:
            break
        time.sleep(0.01)
    os.kill(proc.pid, sig)
    return proc.wait()


@pytest.mark.slow  # test_reliability's SIGTERM resume keeps a bitwise resume in the loop
@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGINT])
def test_stopped_run_resumes_bitwise_identical(tiny, tmp_path, sig):
    sets = ["--set", "solver.t_end=1.0", "--set", "output.checkpoint_every=100",
            "--set", "solver.threads=1"]
    ref = tmp_path / "ref"
    cli = [sys.executable, "-m", "telesph.cli", "run", str(tiny), "--quiet", *sets]
    subprocess.run([*cli, "--out", str(ref)], check=True, capture_output=True)
    out = tmp_path / "stopped"
    code = start_and_stop(cli, out, sig)
    assert code == (130 if sig == signal.SIGINT else -signal.SIGKILL)
    ckpts = sorted((out / "checkpoints").glob("step_*.npz"))
    total = json.loads((ref / "run.json").read_text())["steps"]
    killed_at = int(ckpts[-1].stem.split("_")[1])
    assert killed_at < total, "the run finished before it was killed: make it longer"
    r = subprocess.run([*cli, "--out", str(out), "--resume"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert_bitwise_equal(final_state(ref), final_state(out))
    a = np.genfromtxt(ref / "diagnostics.csv", delimiter=",", names=True)
    b = np.genfromtxt(out / "diagnostics.csv", delimiter=",", names=True)
    assert np.array_equal(a, b)
    info = json.loads((out / "run.json").read_text())
    assert info["resumed_from_step"] == killed_at and info["steps"] == total


def test_unstable_scene_stops_with_divergence_and_keeps_last_good_state(tiny, tmp_path):
    out = tmp_path / "boom"
    with pytest.warns(UserWarning, match="exceeds the CFL estimate"):
        res = run(tiny, out, "solver.dt=0.004", "solver.force_dt=true", "solver.t_end=0.2")
    assert res.status == "diverged"
    for part in ("diverged at step", "t = ", "particles (id)", "try solver.dt ="):
        assert part in res.error, part
    state = load_state(out / "checkpoints" / "last_good.npz")
    assert np.isfinite(state["particles/x"]).all() and np.isfinite(state["particles/v"]).all()
    mesh = meshio.read(out / "frames" / "last_good.vtu")
    assert np.isfinite(mesh.points).all()
    info = json.loads((out / "run.json").read_text())
    assert info["status"] == "diverged" and "diverged at step" in info["error"]


def test_cli_divergence_exit_code_and_message(tiny, tmp_path):
    r = subprocess.run([sys.executable, "-m", "telesph.cli", "run", str(tiny), "--quiet",
                        "--out", str(tmp_path / "x"), "--set", "solver.dt=0.004", "--set",
                        "solver.force_dt=true", "--set", "solver.t_end=0.2"],
                       capture_output=True, text=True)
    assert r.returncode == 3
    assert "diverged at step" in r.stderr and "last_good.npz" in r.stderr
    assert "Traceback" not in r.stderr


def test_body_run_records_spring_energy_and_ldens(tiny, tmp_path):
    from conftest import BODY

    tiny.write_text(TINY + BODY.replace("[0.4, 0.1]", "[0.4, 0.3]").replace("[0.5, 0.2]",
                                                                           "[0.5, 0.4]")
                    + "k = 500.0\nd = 1.0\n")
    out = tmp_path / "body"
    res = run(tiny, out, "output.frame_interval=0.05", "solver.t_end=0.35")
    assert res.status == "completed"
    rows = np.genfromtxt(out / "diagnostics.csv", delimiter=",", names=True)
    assert rows["spring"][0] == 0.0 and rows["spring"][-1] > 0.0  # it fell and deformed
    assert np.all(rows["ldens_min"] <= rows["ldens_max"]) and rows["ldens_max"][-1] != 1.0
    assert np.all(rows["collision_loops"][1:] >= 1)  # row 0 is before the first step
    mesh = meshio.read(sorted((out / "frames").glob("frame_*.vtu"))[-1])
    phase = mesh.point_data["phase"]
    assert set(np.unique(phase)) == {0, 1}
    assert np.all(mesh.point_data["ldens"][phase == 0] == 1.0)
