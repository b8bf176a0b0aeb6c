"""What the validation cases share for their runs: a case's scene with ``--set`` keys, one run
through :class:`telesph.runner.Run` into its run directory, and its frames read back.

A case builds the scene of each of its runs (``scene(quick, **params)``), runs it here into a
run directory (``scene.toml``, ``run.json``, ``diagnostics.csv``, ``frames/*.vtu``) and
measures it from that directory only (``measure``), so what a check reports is what the
run's frames show when they are opened in ParaView.
"""

from __future__ import annotations

import importlib
import math
import numbers
import os
import sys
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

import numpy as np

from telesph import Scene, scenefile
from telesph.provenance import git_commit
from telesph.rundir import Frame, diagnostics, frame_times, frames, run_info
from telesph.runner import Run, RunResult
from telesph.scenefile import SceneError

__all__ = ["Frame", "diagnostics", "run_info", "with_sets", "set_items", "execute", "frames",
           "frame_times", "particle_count", "run_all", "scene_of", "params_of", "steps_table",
           "by_id", "set_resume", "run_pool"]

_RESUME = {"on": False}
# run directory -> its run.json "validation" block, for the runs this process's pool made
# (run_pool): execute keeps them as they are, at any commit and on a dirty checkout
_MADE: dict[Path, dict] = {}


def set_resume(on: bool) -> None:
    """Let :func:`execute` continue the run directories an earlier, stopped run of this
    commit left (``python -m validation --resume``) instead of replacing them."""
    _RESUME["on"] = bool(on)


def resumable(out: Path, validation: dict) -> bool:
    """Whether ``out`` holds a run that :func:`execute` may continue: resuming is on, the
    checkout is clean, and the run was made at this commit for the same case parameters
    (its scene is compared when it resumes)."""
    out = Path(out)
    if not _RESUME["on"] or not (out / "run.json").exists():
        return False
    commit = git_commit(Path(__file__).resolve().parent)
    if commit is None or commit.endswith("-dirty"):
        return False
    info = run_info(out)
    return info.get("commit") == commit and info.get("validation") == validation


def toml_value(value) -> str:
    """``value`` as the text of a ``--set KEY=VALUE`` (TOML: strings quoted, arrays)."""
    if isinstance(value, bool | np.bool_):
        return "true" if value else "false"
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, Sequence | np.ndarray):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    if isinstance(value, numbers.Integral):
        return str(int(value))
    return repr(float(value))


def set_items(sets: Mapping | Sequence[str] | None) -> list[str]:
    """``KEY=VALUE`` strings of ``sets``: a dict of dotted keys (``{"solver.cfl": 0.3}``) or
    already a sequence of ``KEY=VALUE`` strings."""
    if not sets:
        return []
    if isinstance(sets, Mapping):
        return [f"{key}={toml_value(value)}" for key, value in sets.items()]
    return [str(item) for item in sets]


def with_sets(scene: Scene, sets: Mapping | Sequence[str] | None = None,
              source: str | None = None) -> Scene:
    """``scene`` with ``sets`` applied as ``--set`` applies them, validated as a file is.

    Every case's ``scene()`` ends here, with or without keys, so the scene of a run is one
    a scene file could hold (``telesph.scenefile.apply_set`` then ``validate``).
    """
    raw = scenefile.to_dict(scene, resolve=False)
    for item in set_items(sets):
        scenefile.apply_set(raw, item, source)
    return scenefile.validate(raw, source)


def execute(scene: Scene, out: Path, *, case: str, params: dict | None = None,
            prepare: Callable | None = None, steps: int | None = None,
            info: dict | None = None, require: bool = True,
            after: Callable | None = None) -> RunResult:
    """Run ``scene`` into the run directory ``out`` (replaced, or continued when
    :func:`resumable`) through :class:`Run`.

    ``params`` (the keyword arguments the case's ``scene()`` took) and ``info`` go into
    run.json under ``validation``, so ``measure`` reads them back from the directory.
    ``prepare(sim)`` changes the built state before the first step (the damped spring's
    initial stretch, which a scene cannot hold: its springs are at rest as built); what
    it set belongs in ``info``. ``steps`` ends the run after that many steps. ``after(sim)``
    is called with the run's simulation as it ended, for what a run directory does not
    record (the time-step limits of its last step). Raises RuntimeError when ``require``
    and the run did not complete; exits (130 or 143) when a signal stopped it.
    """
    # as_scene: the run is its scene's alone, from the built state to t_end (what another
    # study may measure in place of the same scene: validation.body_models --runs-from)
    extra = {"validation": {"case": case, "params": dict(params or {}), **(info or {})},
             "as_scene": prepare is None and steps is None}
    plain = prepare is None and after is None and steps is None
    if plain and _MADE.get(Path(out).resolve()) == extra["validation"]:
        return _made_result(Path(out), case, require)
    kw = {"source": f"validation.{case}", "steps": steps, "quiet": True, "extra_info": extra}
    run = None
    if prepare is None and after is None and steps is None and resumable(out, extra["validation"]):
        try:  # a finished run is kept as it is; a stopped one continues from its checkpoint
            run = Run(scene, Path(out), resume=True, **kw)
        except SceneError:  # another scene, or no good checkpoint: run it again
            run = None
    if run is None:
        run = Run(scene, Path(out), overwrite=True, **kw)
    if prepare is not None:
        try:
            prepare(run.sim)
        except BaseException:
            run.lock.release()
            raise
    result = run.execute()
    if result.status == "interrupted":  # SIGINT / SIGTERM stop the whole case, not one run
        print(f"validation.{case}: {result.error}, checkpointed in {out}; --resume continues "
              "from there", file=sys.stderr)
        raise SystemExit(result.info.get("exit_status", 130))
    if after is not None:
        after(run.sim)
    if require and result.status != "completed":
        raise RuntimeError(f"validation.{case}: run {result.status} ({result.error}); see "
                           f"{out}")
    return result


def _made_result(out: Path, case: str, require: bool) -> RunResult:
    """The result of a run the pool made, read from its run.json (see :func:`execute`)."""
    info = {**run_info(out), "already_done": True}
    result = RunResult(status=info["status"], out=out, steps=info.get("steps", 0),
                       t=info.get("t", math.nan), wall_s=info.get("wall_s", math.nan),
                       error=info.get("error"), info=info)
    if require and result.status != "completed":
        raise RuntimeError(f"validation.{case}: run {result.status} ({result.error}); see "
                           f"{out}")
    return result


# -- runs of several cases in a pool of processes ------------------------------

def run_cost(scene: Scene) -> float:
    """A run's relative cost, to start the longest first: particles x simulated time x
    neighbours per particle (support_ratio^dim); the time step is left out."""
    from telesph import shapes, sizes

    n = sizes.estimate(scene, shapes.wall_layers(scene)).total_particles
    return n * scene.solver.t_end * scene.solver.support_ratio ** scene.dim


def _pool_run(task: tuple) -> tuple[str, str, dict, float]:
    """One run in a worker: ``(case module, out, quick, resume, name, params)``; returns
    the case, the run directory, its run.json "validation" block and its wall time (s)."""
    module, out, quick, resume, name, params = task
    case = importlib.import_module(module)
    set_resume(resume)
    run_dir = Path(out) / "runs" / case.NAME / name
    result = execute(case.scene(quick, **params), run_dir, case=case.NAME, params=params,
                     require=False)
    return case.NAME, str(run_dir), {"case": case.NAME, "params": dict(params)}, result.wall_s


def run_pool(cases: Sequence, out: Path, quick: bool, jobs: int) -> list[tuple[str, str, float]]:
    """Every run of ``cases`` (modules whose ``POOLED`` is not False: each run is
    ``execute(scene(quick, **params), out/runs/NAME/name)``) in ``jobs`` processes, the
    costliest first (:func:`run_cost`), each with ``NUMBA_NUM_THREADS`` = cores // jobs
    (results do not depend on it: threaded and serial runs are bitwise equal). The cases'
    own ``run`` then keeps these run directories as they are (:func:`execute`). Returns
    (case, run directory, wall s) per run, in the order they finished."""
    import concurrent.futures as cf
    import multiprocessing

    tasks = []
    for case in cases:
        if getattr(case, "POOLED", True):
            for name, params in case.runs(quick):
                cost = run_cost(case.scene(quick, **params))
                tasks.append((cost, (case.__name__, str(out), quick, _RESUME["on"], name,
                                     params)))
    tasks.sort(key=lambda t: -t[0])
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    saved = os.environ.get("NUMBA_NUM_THREADS")
    os.environ["NUMBA_NUM_THREADS"] = str(max(1, (cores or 1) // jobs))
    done = []
    try:  # spawn: a worker imports numba afresh, with its share of the cores
        with cf.ProcessPoolExecutor(jobs, mp_context=multiprocessing.get_context("spawn")) as ex:
            for fut in cf.as_completed([ex.submit(_pool_run, t) for _, t in tasks]):
                try:
                    name, run_dir, block, wall = fut.result()
                except BaseException:
                    ex.shutdown(wait=True, cancel_futures=True)
                    raise
                _MADE[Path(run_dir).resolve()] = block
                done.append((name, run_dir, wall))
                print(f"validation.{name}: {Path(run_dir).name} done ({wall:.0f} s), "
                      f"{len(done)} of {len(tasks)}", flush=True)
    finally:
        if saved is None:
            os.environ.pop("NUMBA_NUM_THREADS", None)
        else:
            os.environ["NUMBA_NUM_THREADS"] = saved
    return done


def run_all(case, out: Path, quick: bool):
    """Every run of a case module (its ``runs(quick)``: name and ``scene`` keywords) into
    ``out/runs/NAME/RUN`` through :func:`execute`, then the case's ``measure`` of them."""
    root = Path(out) / "runs" / case.NAME
    for name, params in case.runs(quick):
        execute(case.scene(quick, **params), root / name, case=case.NAME, params=params)
    return case.measure(root, quick)


# -- reading a run directory back ---------------------------------------------

def particle_count(run_dir: Path) -> int:
    """Every particle of the run at its start: fluid, body and wall (the frames hold the
    fluid and bodies, run.json counts the walls)."""
    first = next(frames(run_dir, t_max=0.0), None)
    walls = run_info(run_dir)["particles"]["wall"]
    if first is None:
        return int(walls)
    in_frame = int(np.count_nonzero(first.phase < 0)) if "phase" in first.fields else 0
    return len(first.points) + (0 if in_frame else int(walls))


def by_id(frame: Frame) -> np.ndarray:
    """Row order of a frame's points by particle id (needs the ``id`` field)."""
    return np.argsort(frame.fields["id"], kind="stable")


def scene_of(run_dir: Path) -> Scene:
    """The run's scene (its scene.toml)."""
    return scenefile.load(str(Path(run_dir) / "scene.toml"))


def params_of(run_dir: Path) -> dict:
    """The case's record in run.json: ``case``, ``params`` and what it added (empty
    ``params`` for a run not started by :func:`execute`)."""
    return {"params": {}, **run_info(run_dir).get("validation", {})}


def steps_table(run_dir: Path) -> dict[str, np.ndarray]:
    """diagnostics.csv with one row per step, in step order (the run writes the last
    step's row twice when it completes: the first is kept)."""
    d = diagnostics(run_dir)
    _, first = np.unique(d["step"], return_index=True)
    return {k: v[first] for k, v in d.items()}
