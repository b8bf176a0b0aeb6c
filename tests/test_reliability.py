"""Reliability: every bad input ends in one line and exit 2, no stop loses work.

Each case runs the command line and asserts its exit status and its one-line
message: in this process (``cli.main``, with stdout and stderr captured and any
escaping exception printed as the traceback a user would see), or as a
subprocess where a process is what is tested (a memory cap, signals, a lock,
the exit of ``python -m telesph.cli`` itself). The cases: bad scene files and
values, sizes refused before anything is allocated (under a memory cap, so
an attempted allocation would fail the test), mesh files meshio cannot read,
output folders that cannot be written, infinite end times, SIGTERM at any
moment followed by ``--resume`` (bitwise equal to an uninterrupted run), and
damaged checkpoints skipped on resume. The slow cases: the scene fuzzer
(200 mutants) and the bounds-checked kernel pass, whose kernels loaded from the
disk cache must run bitwise as they did compiled.
"""

from __future__ import annotations

import contextlib
import io
import json
import logging
import os
import resource
import signal
import subprocess
import sys
import time
import traceback
import warnings
from pathlib import Path

import meshio
import numpy as np
import pytest
from conftest import BODY, TINY, every_thread_env

HERE = Path(__file__).resolve().parent
CLI = [sys.executable, "-m", "telesph.cli"]
CAP = 4 * 1024**3  # address-space cap (B) for the cases that ask for huge sizes


def _cap_memory():
    resource.setrlimit(resource.RLIMIT_AS, (CAP, CAP))


def _in_process(argv: list[str], cwd=None) -> tuple[int, str]:
    """``telesph.cli.main(argv)`` here: (exit status, stderr). An exception that escapes
    is printed as the interpreter would print it; the thread count, the serial switch,
    the working folder and the logging handlers are restored after."""
    from telesph import cli, parallel

    err = io.StringIO()
    threads, serial, here = parallel.thread_count(), parallel.is_serial(), os.getcwd()
    handler = logging.StreamHandler(err)  # the command's log lines go to its stderr
    log = logging.getLogger("telesph")
    log.addHandler(handler)
    try:
        if cwd is not None:
            os.chdir(cwd)
        with (contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(err),
              warnings.catch_warnings()):
            # warnings print to the command's stderr, as they would outside pytest
            warnings.showwarning = lambda msg, cat, name, line, file=None, text=None: err.write(
                warnings.formatwarning(msg, cat, name, line, text))
            try:
                code = cli.main(argv)
            except SystemExit as stop:  # argparse's refusals, a run's own exit
                code = stop.code if isinstance(stop.code, int) else int(stop.code is not None)
            except Exception:
                traceback.print_exc()
                code = 1
    finally:
        os.chdir(here)
        log.removeHandler(handler)
        parallel.set_threads(threads)
        parallel.set_serial(serial)
    return int(code or 0), err.getvalue()


def telesph(*args, cwd=None, cap=False, timeout=120, process=False):
    """Run the command line (a subprocess under a memory cap or when ``process`` is set,
    else in this process); returns (exit status, stderr lines that start with 'telesph:',
    the whole stderr)."""
    if cap or process:
        r = subprocess.run([*CLI, *map(str, args)], capture_output=True, text=True, cwd=cwd,
                           timeout=timeout, preexec_fn=_cap_memory if cap else None)
        code, stderr = r.returncode, r.stderr
    else:
        code, stderr = _in_process([str(a) for a in args], cwd)
    said = [line for line in stderr.splitlines() if line.startswith("telesph:")]
    return code, said, stderr


def refused(*args, key: str, cap=False, cwd=None, process=False) -> str:
    """Assert a refusal: exit 2, one line naming ``key``, no traceback; returns the line."""
    code, said, err = telesph(*args, cap=cap, cwd=cwd, process=process)
    assert code == 2, err
    assert "Traceback" not in err, err
    assert len(said) == 1, err
    assert key in said[0], said[0]
    return said[0]


@pytest.fixture
def tiny(tmp_path):
    path = tmp_path / "tiny.toml"
    path.write_text(TINY)
    return path


@pytest.fixture
def tiny_body(tmp_path):
    path = tmp_path / "tiny_body.toml"
    path.write_text(TINY + BODY)
    return path


# -- scene files and values ----------------------------------------------------

def test_binary_scene_file(tmp_path):
    path = tmp_path / "binary.toml"
    path.write_bytes(b"name = 1\n" + bytes(range(128, 256)))
    # as a subprocess: the exit status and stderr of ``python -m telesph.cli`` itself
    line = refused("run", path, "--out", tmp_path / "o", key="SCENE", process=True)
    assert "not a UTF-8 text file" in line


def test_scene_file_with_a_byte_order_mark_is_read(tiny, tmp_path):
    bom = tmp_path / "bom.toml"
    bom.write_bytes(b"\xef\xbb\xbf" + tiny.read_bytes())
    code, _, err = telesph("plan", bom)
    assert code == 0, err


@pytest.mark.parametrize("args, key, words", [
    (("run", "dam_break_2d", "--set", "fluid[0].spacing=1e-5"), "fluid[0].spacing",
     "at most 2147483647"),
    (("plan", "dam_break_2d", "--set", "fluid[0].spacing=1e-5"), "fluid[0].spacing",
     "at most 2147483647"),
    (("run", "dam_break_3d", "--set", "fluid[0].spacing=4e-4"), "fluid[0].spacing",
     "particles"),
    (("run", "dam_break_2d", "--set", "fluid[0].spacing=1.26e-4"), "fluid[0].spacing", "GiB"),
    (("run", "dam_break_2d", "--set", "domain.hi=[1e4, 1e4]", "--set", "walls.model=particles"),
     "domain", "GiB"),
    (("run", "telescopic_box_2d", "--set", "body[0].spacing=1e-5"), "body[0].spacing",
     "particles"),
    (("run", "dam_break_2d", "--set", "solver.max_memory=0.001"), "fluid[0].spacing",
     "solver.max_memory"),
])
def test_sizes_refused_before_anything_is_allocated(tmp_path, args, key, words):
    # under a 4 GiB address-space cap: an allocation of the sizes asked would fail with a
    # MemoryError traceback, so a clean refusal shows nothing was allocated first
    line = refused(*args, "--out", tmp_path / "o", key=key, cap=True) if args[0] == "run" \
        else refused(*args, key=key, cap=True)
    assert words in line
    assert not (tmp_path / "o").exists()  # refused before the run directory was made


def test_raising_max_memory_allows_what_the_default_refuses(tmp_path):
    code, _, err = telesph("plan", "dam_break_2d", "--set", "solver.max_memory=0.001")
    assert code == 2 and "solver.max_memory" in err
    code, _, err = telesph("plan", "dam_break_2d", "--set", "solver.max_memory=1")
    assert code == 0, err


def test_huge_domain_with_clamp_walls_runs(tmp_path):
    code, _, err = telesph("run", "dam_break_2d", "--set", "domain.hi=[1e30, 1e30]",
                           "--set", "walls.model=clamp",
                           "--steps", "2", "--quiet", "--out", tmp_path / "o", timeout=60)
    assert code == 0, err
    assert "Warning" not in err  # no invalid cast in the grid


@pytest.mark.parametrize("scene, value", [("dam_break_2d", "1e30"), ("membrane_2d", "1e30"),
                                          ("dam_break_2d", "1e-7")])
def test_solver_spacing_out_of_reach(tmp_path, scene, value):
    line = refused("run", scene, "--set", f"solver.spacing={value}", "--steps", "2",
                   "--out", tmp_path / "o", key="solver.spacing")
    assert "support radius" in line


def test_body_spacing_huge(tmp_path):
    refused("run", "telescopic_box_2d", "--set", "body[0].spacing=1e30", "--out",
            tmp_path / "o", key="body[0]")


def test_threads_above_the_machine(tmp_path):
    refused("run", "dam_break_2d", "--set", "solver.threads=1000", "--out", tmp_path / "o",
            key="solver.threads")


# -- body mesh files -------------------------------------------------------------

def _vtu(path: Path, pts) -> Path:
    pts = np.asarray(pts, float)
    meshio.write(str(path), meshio.Mesh(pts, [("vertex", np.arange(len(pts))[:, None])]))
    return path


def _mesh_cases(tmp: Path) -> dict[str, tuple[Path, str]]:
    grid = [[0.42 + 0.02 * i, 0.3 + 0.02 * j, 0.0] for i in range(3) for j in range(3)]
    nan = [list(p) for p in grid]
    nan[4][0] = float("nan")
    (tmp / "empty.stl").write_text("")
    (tmp / "points.xyz").write_text("0 0 0\n1 1 1\n")
    (tmp / "noext").write_text("0 0 0\n")
    (tmp / "scene.toml").write_text(TINY)
    (tmp / "garbage.vtu").write_text("not xml at all")
    (tmp / "garbage.vtk").write_text("# vtk DataFile\nnonsense\n")
    return {
        "empty": (tmp / "empty.stl", "body[0].file"),
        "unknown format": (tmp / "points.xyz", "body[0].file"),
        "no extension": (tmp / "noext", "body[0].file"),
        "a TOML file": (tmp / "scene.toml", "body[0].file"),
        "garbage vtu": (tmp / "garbage.vtu", "body[0].file"),
        "garbage vtk": (tmp / "garbage.vtk", "body[0].file"),
        "a NaN point": (_vtu(tmp / "nan.vtu", nan), "body[0].file"),
        "duplicated points": (_vtu(tmp / "dup.vtu", [*grid, grid[3]]), "body[0]"),
        "one point": (_vtu(tmp / "one.vtu", grid[:1]), "body[0]"),
    }


@pytest.mark.parametrize("case", ["empty", "unknown format", "no extension", "a TOML file",
                                  "garbage vtu", "garbage vtk", "a NaN point",
                                  "duplicated points", "one point"])
def test_bad_mesh_file(tiny_body, tmp_path, case):
    path, key = _mesh_cases(tmp_path)[case]
    line = refused("run", tiny_body, "--set", "body[0].shape=points", "--set",
                   f"body[0].file={json.dumps(str(path))}", "--out", tmp_path / "o", key=key)
    assert str(tiny_body) in line


def test_good_mesh_file_runs(tiny_body, tmp_path):
    pts = [[0.42 + 0.02 * i, 0.3 + 0.02 * j, 0.0] for i in range(3) for j in range(3)]
    path = _vtu(tmp_path / "good.vtu", pts)
    code, _, err = telesph("run", tiny_body, "--set", "body[0].shape=points", "--set",
                           f"body[0].file={json.dumps(str(path))}", "--steps", "2", "--quiet",
                           "--out", tmp_path / "o")
    assert code == 0, err


def test_bad_mesh_file_in_the_python_api_raises_scene_error(tmp_path):
    from telesph import SceneError, Simulation, scenefile

    bad = tmp_path / "g.vtu"
    bad.write_text("not xml")
    (tmp_path / "s.toml").write_text(TINY + BODY)
    with pytest.raises(SceneError, match="body.0..file"):
        Simulation(scenefile.load(str(tmp_path / "s.toml"),
                                  ["body[0].shape=points", f"body[0].file={json.dumps(str(bad))}"]))


# -- output folders and run length ----------------------------------------------------

def test_out_is_a_file(tmp_path):
    f = tmp_path / "afile"
    f.write_text("x")
    assert "is a file" in refused("run", "dam_break_2d", "--out", f, key="--out")
    assert "cannot be written" in refused("run", "dam_break_2d", "--out", f / "sub",
                                          key="--out")


def test_out_cannot_be_written(tmp_path):
    target = Path("/sys/telesph_reliability_test")  # sysfs: no new folders, even for root
    try:
        target.mkdir()
        target.rmdir()
        pytest.skip("this machine lets us write in /sys")
    except OSError:
        pass
    assert "cannot be written" in refused("run", "dam_break_2d", "--out", target, key="--out")


def test_empty_out(tmp_path):
    refused("run", "dam_break_2d", "--out", "", key="--out", cwd=tmp_path)
    assert not (tmp_path / "runs").exists()


@pytest.mark.parametrize("value", ["inf", "nan", "-1"])
def test_t_end_must_be_finite(tmp_path, value):
    refused("run", "dam_break_2d", "--t-end", value, "--out", tmp_path / "o", key="--t-end")
    refused("sweep", "dam_break_2d", "--grid", "solver.cfl=0.3,0.4", "--t-end", value,
            "--out", tmp_path / "s", key="--t-end")


def test_api_refuses_an_infinite_end(tiny, tmp_path):
    from telesph import SceneError, scenefile
    from telesph.runner import Run

    with pytest.raises(SceneError, match="t_end"):
        Run(scenefile.load(str(tiny)), tmp_path / "o", t_end=float("inf"))


@pytest.mark.parametrize("sets", [("output.frame_interval=1e-300",),
                                  ("solver.dt=1e9", "solver.force_dt=true")])
def test_steps_spanning_many_frames_end(tiny, tmp_path, sets):
    args = [a for s in sets for a in ("--set", s)]
    code, _, err = telesph("run", tiny, *args, "--steps", "3", "--quiet", "--out",
                           tmp_path / "o", timeout=60)
    assert code == 0, err


# -- the repro of the out-of-bounds write ---------------------------------------------

BOX_IN_TANK = """
name = "box_in_tank"
dim = 2
gravity = [0.0, -9.81]
[domain]
lo = [0.0, 0.0]
hi = [2.4, 3.0]
[[fluid]]
lo = [0.0, 0.0]
hi = [2.4, 1.5]
spacing = 0.05
[[body]]
shape = "box"
lo = [0.8, 1.1]
hi = [1.6, 1.9]
spacing = 0.025
specific_gravity = 0.5
k = 1e5
d = 100.0
[solver]
t_end = 1.0
density = "volume"
kernel = "cubic_spline"
support_ratio = 2.0
[material]
eos = "tait"
[walls]
model = "particles"
"""


def test_box_in_tank_runs_with_sane_steps(tmp_path):
    """The scene whose slot map was written past its end (a body and wall particles)."""
    scene = tmp_path / "box_in_tank.toml"
    scene.write_text(BOX_IN_TANK)
    out = tmp_path / "o"
    code, _, err = telesph("run", scene, "--steps", "20", "--quiet", "--out", out)
    assert code == 0, err
    rows = np.genfromtxt(out / "diagnostics.csv", delimiter=",", names=True)
    assert np.all(rows["dt"][1:] > 1e-5)  # the corrupted runs took dt = 1.5e-8 s
    assert rows["max_speed"].max() < 1.0  # and moved particles at 2e5 m/s


def test_slot_map_covers_every_issued_id(tmp_path):
    from telesph import Simulation, scenefile

    scene = tmp_path / "box_in_tank.toml"
    scene.write_text(BOX_IN_TANK)
    sim = Simulation(scenefile.load(str(scene)))
    P = sim.particles
    assert P["pid"].max() + 1 == P.ids_issued  # wall particles took ids after the bodies
    sim.spring_energy()  # the first caller that used to write past the map
    assert sim.bodies.slot.size >= P.ids_issued
    rows = sim.bodies.slot[P["pid"]]
    assert np.array_equal(rows, np.arange(P.n))


# -- stops and resumes ------------------------------------------------------------------

LONG = ("--set", "solver.t_end=1.0", "--set", "output.checkpoint_every=100", "--set",
        "solver.threads=1", "--quiet")


def _state(out: Path) -> dict:
    from telesph.runner import load_checkpoint

    final = sorted((out / "checkpoints").glob("step_*.npz"))[-1]
    state = load_checkpoint(final)
    state.pop("run_meta")
    return state


def _same_run(a: Path, b: Path) -> None:
    sa, sb = _state(a), _state(b)
    assert sa.keys() == sb.keys()
    for k in sa:
        assert np.array_equal(sa[k], sb[k]), k
    assert (a / "diagnostics.csv").read_bytes() == (b / "diagnostics.csv").read_bytes()
    fa = sorted(p.name for p in (a / "frames").glob("frame_*.vtu"))
    assert fa == sorted(p.name for p in (b / "frames").glob("frame_*.vtu"))


def _reference_run(tmp_path_factory, args: tuple) -> tuple[Path, Path]:
    """TINY run uninterrupted with ``args``: (scene file, run directory)."""
    tmp = tmp_path_factory.mktemp("ref")
    scene = tmp / "tiny.toml"
    scene.write_text(TINY)
    out = tmp / "ref"
    subprocess.run([*CLI, "run", scene, *args, "--out", out], check=True, capture_output=True)
    return scene, out


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    return _reference_run(tmp_path_factory, LONG)


def _resume_until_done(scene: Path, out: Path) -> None:
    r = subprocess.run([*CLI, "run", str(scene), *LONG, "--out", str(out), "--resume"],
                       capture_output=True, text=True, timeout=180)
    assert r.returncode == 0, r.stderr


def test_sigterm_checkpoints_and_resumes_bitwise(reference, tmp_path):
    scene, ref = reference
    out = tmp_path / "stopped"
    proc = subprocess.Popen([*CLI, "run", str(scene), *LONG, "--out", str(out)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 60
    while not list((out / "checkpoints").glob("step_*[1-9]*.npz")) and time.time() < deadline:
        time.sleep(0.01)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 143, err
    said = [line for line in err.splitlines() if line.startswith("telesph:")]
    assert len(said) == 1 and "SIGTERM" in said[0] and "--resume" in said[0]
    info = json.loads((out / "run.json").read_text())
    assert info["status"] == "interrupted" and info["exit_status"] == 143
    stopped_at = info["steps"]
    assert (out / "checkpoints" / f"step_{stopped_at:09d}.npz").exists()
    _resume_until_done(scene, out)
    _same_run(ref, out)


def test_resuming_a_finished_run_adds_nothing(reference, tmp_path):
    scene, ref = reference
    import shutil

    out = tmp_path / "copy"
    shutil.copytree(ref, out)
    before = (out / "diagnostics.csv").read_bytes()
    r = subprocess.run([*CLI, "run", str(scene), *LONG, "--out", str(out), "--resume"],
                       capture_output=True, text=True)
    assert r.returncode == 0 and "nothing to do" in r.stderr, r.stderr
    assert (out / "diagnostics.csv").read_bytes() == before


def _damage(path: Path, how: str) -> None:
    data = bytearray(path.read_bytes())
    if how == "half":
        path.write_bytes(bytes(data[: len(data) // 2]))
    elif how == "empty":
        path.write_bytes(b"")
    else:  # 64 bytes inverted in the middle
        mid = len(data) // 2
        data[mid: mid + 64] = bytes(b ^ 0xFF for b in data[mid: mid + 64])
        path.write_bytes(bytes(data))


@pytest.mark.parametrize("how", [pytest.param("half", marks=pytest.mark.slow),
                                 pytest.param("empty", marks=pytest.mark.slow), "flip"])
def test_resume_skips_a_damaged_checkpoint(reference, tmp_path, how):
    scene, ref = reference
    out = tmp_path / "damaged"
    r = subprocess.run([*CLI, "run", str(scene), *LONG, "--out", str(out), "--steps", "350"],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    newest = sorted((out / "checkpoints").glob("step_*.npz"))[-1]
    _damage(newest, how)
    r = subprocess.run([*CLI, "run", str(scene), *LONG, "--out", str(out), "--resume"],
                       capture_output=True, text=True, timeout=180)
    assert r.returncode == 0, r.stderr
    assert newest.name in r.stderr and "damaged" in r.stderr  # says which, and why
    info = json.loads((out / "run.json").read_text())
    assert info["resumed_from_step"] < 350 and info["skipped_checkpoints"]
    assert (newest.parent / (newest.name + ".damaged")).exists()  # kept, out of rotation
    _same_run(ref, out)


def test_checksum_catches_damage_the_zip_does_not(tmp_path):
    """A checkpoint rewritten with a changed array but a valid zip is refused."""
    from telesph.runner import CheckpointError, load_checkpoint, state_checksum

    state = {"run_meta": np.zeros(2, np.uint8), "clock": np.zeros(2), "counters": np.zeros(3),
             "particles/pid": np.arange(4)}
    good = dict(state, checksum=np.frombuffer(state_checksum(state).encode(), np.uint8))
    np.savez(tmp_path / "good.npz", **good)
    assert load_checkpoint(tmp_path / "good.npz")["clock"].shape == (2,)
    bad = dict(good, clock=np.ones(2))
    np.savez(tmp_path / "bad.npz", **bad)
    with pytest.raises(CheckpointError, match="checksum"):
        load_checkpoint(tmp_path / "bad.npz")


def test_every_checkpoint_damaged_is_one_line(reference, tmp_path):
    scene, _ = reference
    out = tmp_path / "all_damaged"
    subprocess.run([*CLI, "run", str(scene), *LONG, "--out", str(out), "--steps", "250"],
                   capture_output=True, check=True)
    for p in (out / "checkpoints").glob("step_*.npz"):
        _damage(p, "half")
    line = refused("run", scene, *LONG, "--out", out, "--resume", key="--resume")
    assert "no good checkpoint" in line


@pytest.mark.slow
@pytest.mark.parametrize("seed", range(8))
def test_sigterm_at_a_random_moment_then_resume_is_bitwise(reference, tmp_path, seed):
    """From the moment the command starts (imports, build, compile, steps, writes)."""
    scene, ref = reference
    delay = np.random.default_rng(seed).uniform(0.0, 4.0)
    out = tmp_path / f"stop{seed}"
    proc = subprocess.Popen([*CLI, "run", str(scene), *LONG, "--out", str(out)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    time.sleep(delay)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode in (0, 143, -signal.SIGTERM), err
    assert "Traceback" not in err, err
    if not (out / "scene.toml").exists():
        # stopped while Python started, before telesph's handler was installed: nothing was
        # written, so there is nothing to resume; the run starts afresh
        assert proc.returncode == -signal.SIGTERM
        r = subprocess.run([*CLI, "run", str(scene), *LONG, "--out", str(out)],
                           capture_output=True, text=True, timeout=180)
        assert r.returncode == 0, r.stderr
    elif proc.returncode != 0:
        _resume_until_done(scene, out)
    _same_run(ref, out)


# -- the slow passes ----------------------------------------------------------------------

@pytest.mark.slow
def test_fuzzed_scenes_never_reach_a_traceback(tmp_path):
    out = tmp_path / "fuzz.json"
    r = subprocess.run([sys.executable, str(HERE / "scene_fuzz.py"), str(out), "--count",
                        "200", "--seed", "0"], capture_output=True, text=True,
                       preexec_fn=_cap_memory, timeout=1500, cwd=tmp_path)
    report = json.loads(out.read_text())
    assert report["failures"] == [], json.dumps(report["failures"], indent=1)[:4000]
    assert r.returncode == 0, r.stderr[-3000:]
    tally = report["tally"]
    assert tally.get("refused", 0) > 50 and tally.get("ran", 0) > 10  # the fuzzer bites


def _kernel_pass(out: Path, env: dict, only: str = "") -> dict:
    args = [sys.executable, str(HERE / "kernel_pass.py"), str(out)]
    if only:
        args += ["--only", only]
    # every thread: the pass runs each case threaded as well as serial
    r = subprocess.run(args, capture_output=True, text=True, env={**every_thread_env(), **env},
                       timeout=1500)
    report = json.loads(out.read_text()) if out.exists() else {"cases": []}
    bad = [c for c in report["cases"] if c["status"] != "completed"]
    assert not bad, json.dumps(bad, indent=1)[:4000]
    assert r.returncode == 0, r.stderr[-3000:]
    return report


@pytest.mark.slow
def test_bounds_checked_pass_and_its_cached_kernels_run_bitwise_as_compiled(tmp_path):
    """Every scene and option with numba's bounds checks on, twice on one fresh cache
    folder: the first process compiles every kernel, the second loads them all from disk,
    and every case ends bitwise equal. (The cache test ran on the production build in a
    pass of its own until it was folded in here, to save one cold compilation of every
    kernel, about 3 minutes: the flag changes which folder the kernels go to and adds
    index checks, not how numba stores and loads them.)"""
    env = {"NUMBA_CACHE_DIR": str(tmp_path / "cache"), "NUMBA_BOUNDSCHECK": "1"}
    compiled = _kernel_pass(tmp_path / "compiled.json", env)
    assert compiled["boundscheck"] and compiled["cache_dir"].endswith("-boundscheck")
    assert len(compiled["cases"]) >= 100
    cached = _kernel_pass(tmp_path / "cached.json", env)
    assert compiled["cache"]["misses"] > 50 and compiled["cache"]["hits"] == 0
    assert cached["cache"]["misses"] == 0 and cached["cache"]["hits"] > 50
    a = {c["case"]: c["state_sha256"] for c in compiled["cases"]}
    b = {c["case"]: c["state_sha256"] for c in cached["cases"]}
    assert a == b


def test_size_estimate_counts_what_the_build_makes():
    """Exact for lattice blocks, boxes, sheets and wall layers; an upper bound for the rest
    (spheres, shells and caps are cut from larger sets); every built-in scene."""
    from telesph import scenefile, sizes
    from telesph.build import build
    from telesph.particles import PHASE_FLUID, PHASE_WALL
    from telesph.shapes import wall_layers

    for name in scenefile.builtin_names():
        sc = scenefile.load(name)
        est = sizes.estimate(sc, wall_layers(sc)).particles
        P, _, _ = build(sc)
        fluid = sum(v for k, v in est.items() if k.startswith("fluid"))
        assert P.count(PHASE_FLUID) <= fluid, name
        if not sc.body:  # no fluid carved away by a body
            assert P.count(PHASE_FLUID) == fluid, name
        assert P.count(PHASE_WALL) == est.get("domain", 0), name
        for i, b in enumerate(sc.body):
            made = int((P["phase"] == i + 1).sum())
            exact = b.shape in ("box", "sheet")
            assert (made == est[f"body[{i}].spacing"]) if exact else (
                made <= est[f"body[{i}].spacing"]), name


# -- one writer per run directory -------------------------------------------------------

BUSY = (*LONG, "--set", "output.frame_interval=0.0005")  # a frame every few steps: seconds


@pytest.fixture(scope="module")
def busy_reference(tmp_path_factory):
    return _reference_run(tmp_path_factory, BUSY)


def _start(scene: Path, out: Path, *extra: str) -> subprocess.Popen:
    return subprocess.Popen([*CLI, "run", str(scene), *BUSY, "--out", str(out), *extra],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)


def _wait_for_lock(out: Path, proc: subprocess.Popen) -> None:
    deadline = time.time() + 60
    while not (out / ".lock").exists() and proc.poll() is None and time.time() < deadline:
        time.sleep(0.01)
    assert proc.poll() is None, "the first run ended before the second started"


@pytest.mark.slow  # the stale lock's test keeps the lock in the 'not slow' loop
@pytest.mark.parametrize("second", [(), ("--overwrite",), ("--resume",)])
def test_a_second_writer_is_refused_and_the_first_finishes_untouched(busy_reference,
                                                                    tmp_path, second):
    scene, ref = busy_reference
    out = tmp_path / "shared"
    first = _start(scene, out)
    _wait_for_lock(out, first)
    line = refused("run", scene, *BUSY, "--out", out, *second, key="--out")
    assert f"pid {first.pid}" in line and "in use" in line
    _, err = first.communicate(timeout=180)
    assert first.returncode == 0, err
    _same_run(ref, out)
    assert not (out / ".lock").exists()


def test_a_stale_lock_of_a_dead_process_is_taken_over(tiny, tmp_path):
    out = tmp_path / "stale"
    out.mkdir()
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True).stdout.strip()
    (out / ".lock").write_text(json.dumps({"pid": int(dead), "host": "here"}) + "\n")
    code, _, err = telesph("run", tiny, "--steps", "3", "--out", out)
    assert code == 0, err
    assert f"pid {dead}" in err and "no longer running" in err


# -- runs that end, and nonsense refused -------------------------------------------------

def test_walls_that_make_the_motion_stop_the_run(tiny, tmp_path):
    code, said, err = telesph("run", tiny, "--set", "solver.dt=1e4", "--set",
                              "solver.force_dt=true", "--steps", "6", "--out", tmp_path / "o")
    assert code == 3, err
    assert "the walls put back every moving particle" in said[0]


@pytest.mark.parametrize("sets, key, words", [
    (("material.sound_speed=1e30",), "material.sound_speed", "never end"),
    (("fluid[0].velocity=[1e30, 1e30]",), "material.sound_speed", "derived sound speed"),
    (("fluid[0].velocity=[100.0, 0.0]", "material.sound_speed=20.0"), "fluid[0].velocity",
     "divergence bound"),
    (("material.viscosity=1e12",), "material.viscosity", "never end"),
    (("material.rest_density=1e-300",), "material.rest_density", ">= 0.001"),
    (("solver.t_end=1e30",), "material.sound_speed", "never end"),
])
def test_a_step_that_would_be_meaningless_is_refused(tiny, tmp_path, sets, key, words):
    args = [a for s in sets for a in ("--set", s)]
    assert words in refused("run", tiny, *args, "--out", tmp_path / "o", key=key)


def test_an_end_time_given_on_the_command_line_that_never_comes_is_refused(tiny, tmp_path):
    assert "never end" in refused("run", tiny, "--t-end", "1e30", "--out", tmp_path / "o",
                                  key="--t-end")


def test_specific_gravity_is_bounded(tiny_body, tmp_path):
    refused("run", tiny_body, "--set", "body[0].specific_gravity=1e30", "--out",
            tmp_path / "o", key="body[0].specific_gravity")


# -- the Python API refuses what the command line refuses -----------------------------

def test_api_run_refuses_what_the_command_line_refuses(tiny):
    from telesph import SceneError, Simulation, scenefile

    sim = Simulation(scenefile.load(str(tiny)))
    for bad, words in [({"steps": -5}, "an integer >= 1"), ({"steps": 2.5}, "an integer >= 1"),
                       ({"t_end": float("nan")}, "a finite time > 0"),
                       ({"t_end": -1.0}, "a finite time > 0"),
                       ({"steps": 2, "t_end": 1.0}, "not both")]:
        with pytest.raises(SceneError, match=words):
            sim.run(**bad)
    assert sim.step_count == 0
    sim.run(steps=np.int64(2))
    assert sim.step_count == 2


def test_api_set_state_refuses_another_scenes_state(tiny, tmp_path):
    from telesph import SceneError, Simulation, scenefile, scenes

    a = Simulation(scenes.dam_break(dim=2, spacing=0.02))
    b = Simulation(scenes.hydrostatic(dim=2))
    with pytest.raises(SceneError, match="another scene"):
        b.set_state(a.get_state())
    older = {k: v for k, v in a.get_state().items() if k != "scene"}  # an older checkpoint
    with pytest.raises(SceneError, match="wall particles"):
        b.set_state(older)
    # what may differ: the end time, threads, serial, sort cadence, skin
    c = Simulation(scenefile.load(str(tiny)))
    c.run(steps=3)
    d = Simulation(scenefile.load(str(tiny), ["solver.t_end=2", "solver.serial=true",
                                              "solver.skin=0.2"]))
    d.set_state(c.get_state())
    assert d.step_count == 3


def test_api_accepts_numpy_numbers_and_arrays():
    from telesph import Simulation, scenes

    s = scenes.dam_break(dim=2, spacing=0.02)
    ref = Simulation(scenes.dam_break(dim=2, spacing=0.02))
    s.dim = np.int64(2)
    s.fluid[0].lo = np.array([0.0, 0.0])
    s.fluid[0].hi = np.array(s.fluid[0].hi)
    s.solver.cfl = np.float64(s.solver.cfl)
    s.walls.viscosity = np.bool_(True)
    sim = Simulation(s)
    sim.run(steps=3)
    ref.run(steps=3)
    assert np.array_equal(sim.particles.x, ref.particles.x)


def test_sweep_with_a_broken_mesh_is_refused_before_anything_runs(tiny_body, tmp_path):
    bad = tmp_path / "g.vtu"
    bad.write_text("not xml")
    line = refused("sweep", tiny_body, "--set", "body[0].shape=points", "--grid",
                   f"body[0].file={bad}", "--steps", "2", "--out", tmp_path / "sw",
                   key="body[0].file")
    assert "--grid variant" in line and not (tmp_path / "sw").exists()


# -- last_good is the last state that passed every check ------------------------------------

FORCED = ("--set", "solver.t_end=1.0", "--set", "solver.dt=0.003", "--set",
          "solver.force_dt=true", "--set", "solver.threads=1", "--quiet")


def test_last_good_is_the_state_of_the_last_step_that_passed(tiny, tmp_path):
    from telesph.runner import load_checkpoint

    out = tmp_path / "boom"
    code, said, err = telesph("run", tiny, *FORCED, "--out", out)
    assert code == 3 and "diverged at step" in said[0], err
    step = int(said[0].split("diverged at step ")[1].split(",")[0])
    assert step > 5
    good = load_checkpoint(out / "checkpoints" / "last_good.npz")
    assert int(good["counters"][0]) == step
    # the same run stopped after that many steps: bitwise the same particles and fields
    code, _, err = telesph("run", tiny, *FORCED, "--steps", step, "--out", tmp_path / "upto")
    assert code == 0, err
    same = load_checkpoint(tmp_path / "upto" / "checkpoints" / f"step_{step:09d}.npz")
    for k in good:
        if k.startswith("particles/"):
            assert np.array_equal(good[k], same[k]), k


def test_last_good_has_no_non_finite_field_when_the_cause_is_non_finite(tiny, tmp_path):
    from telesph import scenefile
    from telesph.runner import Run, load_checkpoint

    run = Run(scenefile.load(str(tiny), ["solver.t_end=1.0"]), tmp_path / "nan", quiet=True)
    step, poisoned = run.sim.step, []

    def step_with_a_nan_mass():  # a NaN enters at step 10: density, pressure, a turn NaN
        if run.sim.step_count == 10 and not poisoned:
            poisoned.append(True)
            run.sim.particles.arrays["m"][0] = np.nan
        return step()

    run.sim.step = step_with_a_nan_mass
    res = run.execute()
    assert res.status == "diverged" and "non-finite" in res.error and res.steps == 10
    good = load_checkpoint(tmp_path / "nan" / "checkpoints" / "last_good.npz")
    assert int(good["counters"][0]) == 10
    for k, v in good.items():
        if v.dtype.kind == "f":
            assert np.isfinite(v).all(), k
    mesh = meshio.read(tmp_path / "nan" / "frames" / "last_good.vtu")
    for name, v in mesh.point_data.items():
        assert np.isfinite(v).all(), name


def test_a_stiff_spring_that_would_never_end_is_refused(tiny_body, tmp_path):
    line = refused("run", tiny_body, "--set", "body[0].k=1e300", "--out", tmp_path / "o",
                   key="body[0].k")
    assert "never end" in line and "spring of body 0" in line


def test_a_body_that_would_carve_a_block_away_whole_is_refused():
    from telesph import SceneError, Simulation, scenes
    from telesph.scene import Body

    s = scenes.dam_break(dim=2, spacing=0.02)
    s.body = [Body(shape="box", spacing=0.01, lo=(0.0, 0.0), hi=(0.4, 0.8))]
    with pytest.raises(SceneError, match="carve the block away whole"):
        Simulation(s)
    s.body[0].hi = (0.2, 0.8)  # half of it: carved as documented (body.gap)
    sim = Simulation(s)
    assert 0 < sim.fluid().sum() < 800


def test_a_refusal_found_while_building_names_the_file_too(tmp_path):
    """The fuzzer's find: an actuation selecting no spring is only seen when the springs exist."""
    line = refused("run", "jellyfish_3d", "--set", "actuation[0].region_hi=[16.0, 16.0, 1e-300]",
                   "--steps", "2", "--out", tmp_path / "o", key="actuation[0]")
    assert "built-in scene jellyfish_3d" in line


def test_api_run_directory_refuses_bad_lengths(tiny, tmp_path):
    from telesph import SceneError, scenefile
    from telesph.runner import Run

    sc = scenefile.load(str(tiny))
    for bad in [{"steps": "3"}, {"steps": 2.5}, {"steps": 0}, {"t_end": "1"}, {"t_end": True}]:
        with pytest.raises(SceneError):
            Run(sc, tmp_path / "o", **bad)
    assert not (tmp_path / "o").exists()  # refused before the directory was made
