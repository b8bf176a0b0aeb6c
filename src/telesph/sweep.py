"""Sweeps: one scene run over a grid of ``--set`` overrides, gathered into one table.

    telesph sweep SCENE --grid KEY=V1,V2,... [--grid ...] [--zip] [--repeat N]
                  [--workers N] [--threads N] [--dask ADDRESS] [--set KEY=VALUE ...]
                  [--t-end T | --steps N] [--metric NAME ...] [--out DIR]

The variants are the Cartesian product of the grid's values (``--zip``:
their element-wise pairing), each repeated ``--repeat`` times. Every variant
is loaded and validated before anything runs, so a bad key or value is
refused up front, naming the variant. Each variant is an ordinary run
directory ``DIR/NAME`` (named for its overrides; ``run.json`` records them
under ``sweep``) plus ``metrics.json`` and ``series.csv``; the sweep writes
``DIR/sweep.csv`` (one row per run: overrides, status, error, the commit
the run came from, metrics),
``DIR/sweep.json`` (the same rows with the grid and provenance) and the
plots ``DIR/sweep.png`` and ``DIR/sweep_series.png``.

A variant that diverges or fails is a row with its status and error; the
others go on. Running the same sweep again skips the variants already
finished (completed or diverged), continues interrupted ones from their
checkpoints and reruns failed ones, so an interrupted sweep resumes.

Variants run in a local process pool (``--workers``, each worker pinned to
``--threads`` numba threads; by default the machine's cores are divided
among the workers) or, with ``--dask tcp://host:port``, on a
``dask.distributed`` scheduler (the optional ``dask`` extra; the workers
must see ``DIR`` at the same path and have telesph installed).
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import math
import os
import re
import signal
import traceback
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

from . import provenance, scenefile
from .output import atomic_write
from .scene import MISSING, SceneError
from .sweep_metrics import METRICS, Metric, RunData


@dataclass(frozen=True)
class Variant:
    """One run of a sweep: its overrides ``(key, value text)`` in grid order and repeat index."""

    values: tuple[tuple[str, str], ...]
    rep: int = 0
    repeats: int = 1

    @property
    def sets(self) -> list[str]:
        """The overrides as ``--set`` items."""
        return [f"{k}={v}" for k, v in self.values]

    @property
    def name(self) -> str:
        """Directory name: ``key=value`` pairs joined by ``__`` (hashed when too long)."""
        name = "__".join(f"{_slug(k)}={_slug(v)}" for k, v in self.values)
        if len(name) > 120:
            digest = hashlib.sha1(name.encode()).hexdigest()[:10]
            name = f"{name[:100]}__{digest}"
        return f"{name}__rep{self.rep}" if self.repeats > 1 else name


@dataclass
class SweepResult:
    """What a sweep produced: rows (one dict per run, grid order) and its files."""

    rows: list[dict]
    out: Path
    table: Path
    plot: Path | None
    interrupted: bool = False

    @property
    def failed(self) -> list[dict]:
        """Rows of runs that did not complete (diverged, failed or interrupted)."""
        return [r for r in self.rows if r["status"] != "completed"]


def _slug(text: str) -> str:
    text = re.sub(r"[\[\]\"' ]", "", str(text))
    return re.sub(r"[^A-Za-z0-9._=+,-]", "-", text)


# -- the grid --------------------------------------------------------------

def split_values(text: str) -> list[str]:
    """Split ``V1,V2,...`` at commas outside brackets and quotes (``[0, 1],[2, 3]`` is two)."""
    out, depth, quote, cur = [], 0, None, []
    for ch in text:
        if quote:
            quote = None if ch == quote else quote
        elif ch in "\"'":
            quote = ch
        elif ch == "[":
            depth += 1
        elif ch == "]":
            depth -= 1
        elif ch == "," and depth == 0:
            out.append("".join(cur).strip())
            cur = []
            continue
        cur.append(ch)
    out.append("".join(cur).strip())
    return out


def parse_grid(items: Sequence[str]) -> dict[str, list[str]]:
    """``--grid KEY=V1,V2`` items as {key: [value text, ...]} (keys in the order given)."""
    grid: dict[str, list[str]] = {}
    for item in items:
        if "=" not in item:
            raise SceneError("--grid", item, "expected KEY=V1,V2,..., e.g. "
                             "--grid body[0].layers=1,2,3")
        key, text = (s.strip() for s in item.split("=", 1))
        values = split_values(text)
        if not key or any(v == "" for v in values):
            raise SceneError("--grid", item, "a key and one or more non-empty values, "
                             "comma-separated")
        if key in grid:
            raise SceneError("--grid", item, f"{key} is swept twice: give all its values in "
                             "one --grid")
        grid[key] = values
    return grid


def _value_text(value) -> str:
    """A Python value as the ``--set`` text that reads back as it (TOML)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int | float):
        return repr(value)
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_value_text(v) for v in value) + "]"
    return str(value)


def expand_grid(grid: Mapping[str, Sequence], zipped: bool = False, repeat: int = 1
                ) -> list[Variant]:
    """The variants of a grid {key: values}: Cartesian product, or with ``zipped`` the
    element-wise pairing (all value lists the same length); each ``repeat`` times."""
    if not grid:
        raise SceneError("--grid", MISSING, "give at least one KEY=V1,V2,... to sweep")
    if repeat < 1:
        raise SceneError("--repeat", repeat, "an integer >= 1")
    keys = list(grid)
    columns = [[_value_text(v) for v in grid[k]] for k in keys]
    for k, col in zip(keys, columns, strict=True):
        if not col:
            raise SceneError("--grid", k, "no values to sweep")
        if not zipped and len(set(col)) != len(col):
            raise SceneError("--grid", k, f"a value is given twice: {', '.join(col)}")
    if zipped:
        sizes = {k: len(c) for k, c in zip(keys, columns, strict=True)}
        if len(set(sizes.values())) > 1:
            raise SceneError("--zip", MISSING, "every --grid needs the same number of values "
                             "to pair them: " + ", ".join(f"{k} has {n}"
                                                          for k, n in sizes.items()))
        combos = list(zip(*columns, strict=True))
        twice = [c for i, c in enumerate(combos) if c in combos[:i]]
        if twice:
            raise SceneError("--zip", MISSING, "a variant is given twice: " + ", ".join(
                f"{k}={v}" for k, v in zip(keys, twice[0], strict=True)))
    else:
        combos = [()]
        for col in columns:
            combos = [c + (v,) for c in combos for v in col]
    return [Variant(tuple(zip(keys, combo, strict=True)), rep, repeat)
            for combo in combos for rep in range(repeat)]


# -- planning: validate everything, decide what each variant needs --------

def _comparable(d: dict) -> dict:
    d = json.loads(json.dumps(d))
    d["solver"].pop("threads", None)
    d["solver"].pop("t_end", None)
    return d


def _reached(info: dict, steps: int | None, t_end: float) -> bool:
    if steps is not None:
        return info.get("steps", 0) >= steps
    return info.get("t", 0.0) >= t_end - 1e-12 * max(1.0, t_end)


def _action(vdir: Path, scene, steps: int | None, t_end: float, metric_names: list[str]
            ) -> tuple[str, int | None]:
    """What a variant's directory needs: skip, metrics, resume or fresh (and saved threads)."""
    info_path = vdir / "run.json"
    if not info_path.exists():
        return "fresh", None
    from .runner import first_difference

    saved = scenefile.to_dict(scenefile.load(str(vdir / "scene.toml")))
    before, now = _comparable(saved), _comparable(scenefile.to_dict(scene))
    if before != now:
        raise SceneError("--out", str(vdir), "holds a run of another scene (differs at "
                         f"{first_difference(before, now)}): choose another --out or remove "
                         "that directory")
    info = json.loads(info_path.read_text())
    threads = saved["solver"].get("threads")
    status = info.get("status")
    has_ckpt = any((vdir / "checkpoints").glob("step_*.npz"))
    if status == "diverged" or (status == "completed" and _reached(info, steps, t_end)):
        mpath = vdir / "metrics.json"
        if mpath.exists():
            m = json.loads(mpath.read_text())
            if m.get("status") == status and m.get("metric_names") == metric_names:
                return "skip", threads
        return "metrics", threads
    if status in ("completed", "interrupted", "running") and has_ckpt:
        return "resume", threads
    return "fresh", None


@dataclass
class Task:
    """One variant's run, as a worker process receives it."""

    scene: str  # the scene file or built-in name
    sets: list[str]  # its --set overrides (the sweep's, then the variant's)
    out: str  # its run directory
    name: str  # the variant's name (its folder)
    values: dict  # grid key -> value of this variant
    rep: int  # repeat index
    action: str  # fresh, resume, measure (the run is done) or skip (measured too)
    steps: int | None  # run length, as given to the sweep
    t_end: float | None
    saved_threads: int | None  # a run to resume: the thread count it ran with


def plan(scene: str, variants: list[Variant], out: Path, sets: Sequence[str] = (),
         steps: int | None = None, t_end: float | None = None,
         metric_names: Sequence[str] = ()) -> list[Task]:
    """Validate every variant and decide its action; one :class:`Task` per variant.

    Raises SceneError (naming the variant) before anything runs when a variant's
    scene is invalid or its directory holds a run of a different scene.
    """
    tasks = []
    for var in variants:
        base = list(sets) + var.sets
        try:
            sc = scenefile.load(scene, base)
        except SceneError as err:
            raise SceneError(f"--grid variant {var.name}", MISSING, str(err)) from None
        end = sc.solver.t_end if t_end is None else float(t_end)
        vdir = Path(out) / var.name
        action, saved_threads = _action(vdir, sc, steps, end, list(metric_names))
        tasks.append(Task(scene=scene, sets=base, out=str(vdir), name=var.name,
                          values=dict(var.values), rep=var.rep, action=action, steps=steps,
                          t_end=t_end, saved_threads=saved_threads))
    return tasks


def pin_threads(tasks: list[Task], threads: int) -> None:
    """Add ``solver.threads`` to every task's overrides (a resumed run keeps its own count)
    unless the user set it."""
    for t in tasks:
        if any(s.split("=", 1)[0].strip() == "solver.threads" for s in t.sets):
            continue
        n = t.saved_threads if t.action == "resume" else threads
        t.sets = [*t.sets, f"solver.threads={n}"]


# -- running one variant (in a worker process) ----------------------------

def _ignore_sigint() -> None:
    # Ctrl-C reaches the workers too: an idle one ignores it, a running one checkpoints
    # (the run loop installs its own handler) and the parent writes the table.
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _series_csv(series: dict) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(list(series))
    for row in zip(*series.values(), strict=True):
        w.writerow(["" if not math.isfinite(v) else f"{v:.9g}" for v in row])
    return buf.getvalue()


_WARM: set = set()  # kinds of plan (dim, precision, models) compiled in this process


def _warm_up(scene) -> float:
    """Compile (or load from cache) this scene's kernels with one throwaway step, once per
    process and kind of plan, so that no run's wall time includes compilation (a kernel
    only some steps need, e.g. collisions, may still compile inside a run). Returns s."""
    import time

    from .clock import Divergence
    from .simulation import Simulation

    sv = scene.solver
    key = (scene.dim, sv.precision, sv.kernel, sv.density, sv.pressure_force, sv.serial,
           scene.material.eos, scene.walls.model, bool(scene.body), bool(scene.tap),
           bool(scene.actuation))
    if key in _WARM:
        return 0.0
    t0 = time.perf_counter()
    sim = Simulation(scene)
    try:
        sim.step()
    except Divergence:
        pass
    _WARM.add(key)
    return time.perf_counter() - t0


def run_variant(task: Task, metrics: Mapping[str, Metric]) -> dict:
    """Run (or resume, or only measure) one variant; returns its table row. Never raises:
    an error becomes ``status = "failed"`` with the message (traceback in error.txt)."""
    from .runner import Run

    out = Path(task.out)
    row = {"variant": task.name, "rep": task.rep, **task.values}
    status, error, values = "failed", None, {}
    try:
        if task.action in ("fresh", "resume"):
            out.mkdir(parents=True, exist_ok=True)
            for name in ("metrics.json", "series.csv", "error.txt"):
                (out / name).unlink(missing_ok=True)
            sc = scenefile.load(task.scene, task.sets)
            sweep_info = {"variant": task.name, "grid": task.values, "rep": task.rep,
                          "warm_up_s": _warm_up(sc)}
            result = Run(sc, out, source=task.scene, overrides=tuple(task.sets),
                         steps=task.steps, t_end=task.t_end,
                         resume=task.action == "resume", overwrite=True, quiet=True,
                         extra_info={"sweep": sweep_info}).execute()
            status, error = result.status, result.error
        else:
            info = json.loads((out / "run.json").read_text())
            status, error = info["status"], info.get("error")
        data = RunData.open(out)
        values["commit"] = data.info.get("commit")
        for fn in metrics.values():
            values.update(fn(data))
        atomic_write(out / "series.csv",
                     lambda tmp: Path(tmp).write_text(_series_csv(data.series())))
    except Exception as err:  # noqa: BLE001 - a failed variant is a row, not a crash
        status, error = "failed", f"{type(err).__name__}: {err}"
        out.mkdir(parents=True, exist_ok=True)
        (out / "error.txt").write_text(traceback.format_exc())
    record = {"status": status, "error": error, "metric_names": list(metrics),
              "metrics": values}
    text = json.dumps(record, indent=2, default=str) + "\n"
    atomic_write(out / "metrics.json", lambda tmp: Path(tmp).write_text(text))
    return {**row, "status": status, "error": error, **values}


def _read_row(task: Task) -> dict:
    m = json.loads((Path(task.out) / "metrics.json").read_text())
    return {"variant": task.name, "rep": task.rep, **task.values,
            "status": m["status"], "error": m["error"], **m["metrics"]}


# -- executors ---------------------------------------------------------------

def usable_cores() -> int:
    """Cores this process may use."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:
        return os.cpu_count() or 1


def _run_local(tasks: list[Task], metrics, workers: int, on_row: Callable[[dict], None]
               ) -> bool:
    """Run tasks in a spawn process pool; returns True when interrupted by Ctrl-C."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed

    ctx = multiprocessing.get_context("spawn")
    pool = ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=_ignore_sigint)
    futures = {pool.submit(run_variant, t, metrics): t for t in tasks}
    interrupted = False
    try:
        for fut in as_completed(futures):
            on_row(_result_or_failure(fut, futures[fut]))
    except KeyboardInterrupt:
        interrupted = True
        for fut in futures:
            fut.cancel()
        # the running variants received the same Ctrl-C and checkpoint; collect them
        for fut in futures:
            if not fut.cancelled():
                on_row(_result_or_failure(fut, futures[fut]))
    finally:
        pool.shutdown(wait=True, cancel_futures=True)
    return interrupted


def _result_or_failure(fut, task: Task) -> dict:
    """The future's row, or a failed row when its worker died (BrokenProcessPool included)."""
    try:
        return fut.result()
    except Exception as err:  # noqa: BLE001 - a worker died: record it
        return {"variant": task.name, "rep": task.rep, **task.values,
                "status": "failed", "error": f"worker process failed: {err!r}"}


def _run_dask(tasks: list[Task], metrics, address: str, on_row: Callable[[dict], None]
              ) -> None:
    try:
        from distributed import Client, as_completed
    except ImportError:
        raise SceneError("--dask", address, "needs dask.distributed: pip install "
                         "'telesph[dask]'") from None
    with Client(address) as client:
        futures = [client.submit(run_variant, t, metrics, pure=False, key=f"telesph-{t.name}"
                                 f"-{os.getpid()}-{i}") for i, t in enumerate(tasks)]
        by_key = {f.key: t for f, t in zip(futures, tasks, strict=True)}
        for fut in as_completed(futures):
            on_row(_result_or_failure(fut, by_key[fut.key]))


# -- the table -----------------------------------------------------------------

def _columns(rows: list[dict], keys: list[str]) -> list[str]:
    cols = ["variant", "rep", *keys, "status", "error", "commit"]
    for r in rows:
        cols += [k for k in r if k not in cols]
    return cols


def _cell(v) -> str:
    if v is None:
        return ""
    if isinstance(v, float):
        return "" if not math.isfinite(v) else f"{v:.9g}"
    return str(v)


def write_table(path: Path, rows: list[dict], keys: list[str]) -> None:
    """rows as CSV: one column per override and per metric (NaN and None: empty)."""
    cols = _columns(rows, keys)
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(cols)
    for r in rows:
        w.writerow([_cell(r.get(c)) for c in cols])
    atomic_write(Path(path), lambda tmp: Path(tmp).write_text(buf.getvalue()))


def read_table(path: Path) -> list[dict]:
    """A sweep.csv back as rows (numbers as floats, empty cells as NaN)."""
    with open(path) as f:
        rows = list(csv.DictReader(f))
    out = []
    for r in rows:
        d = {}
        for k, v in r.items():
            if k in ("variant", "status", "error", "commit"):
                d[k] = v or None
                continue
            try:
                d[k] = float(v) if v != "" else math.nan
            except ValueError:
                d[k] = v
        out.append(d)
    return out


# -- the whole sweep -----------------------------------------------------------

def _metric_functions(metrics) -> dict[str, Metric]:
    if metrics is None:
        return dict(METRICS)
    if isinstance(metrics, Mapping):
        return dict(metrics)
    chosen = {}
    for name in metrics:
        if name not in METRICS:
            raise SceneError("--metric", name, "one of " + ", ".join(METRICS))
        chosen[name] = METRICS[name]
    return chosen


def _check_picklable(fns: Mapping[str, Metric]) -> None:
    import pickle

    for name, fn in fns.items():
        try:
            pickle.dumps(fn)
        except (pickle.PicklingError, AttributeError, TypeError):
            raise SceneError("metrics", name, "a metric for the process pool must be an "
                             "importable module-level function (not a lambda or a function "
                             "defined inside another)") from None


def run_sweep(scene: str, grid: Mapping[str, Sequence], out: Path | str, *,
              sets: Sequence[str] = (), zipped: bool = False, repeat: int = 1,
              workers: int | None = None, threads: int | None = None,
              dask: str | None = None, steps: int | None = None, t_end: float | None = None,
              metrics: Sequence[str] | Mapping[str, Metric] | None = None, plot: bool = True,
              progress: bool = True) -> SweepResult:
    """Run a scene over a grid of overrides and gather the table.

    ``grid`` maps scene keys (``--set`` paths) to the values to sweep (strings as
    on the command line, or numbers, booleans and lists); ``metrics`` are names
    from :data:`telesph.sweep_metrics.METRICS` (default: all) or {name: function}
    (functions must be importable by the worker processes). Returns the rows
    (dicts, grid order) with the paths of ``sweep.csv`` and the plot.
    """
    out = Path(out)
    variants = expand_grid(grid, zipped, repeat)
    fns = _metric_functions(metrics)
    if dask is None:
        _check_picklable(fns)
    if workers is not None and workers < 1:
        raise SceneError("--workers", workers, "an integer >= 1")
    if threads is not None and threads < 1:
        raise SceneError("--threads", threads, "an integer >= 1")
    cores = usable_cores()
    tasks = plan(scene, variants, out, sets, steps, t_end, list(fns))
    todo = [t for t in tasks if t.action != "skip"]
    if workers is None:
        workers = max(1, min(len(todo), cores)) if dask is None else len(todo)
    if threads is None:
        threads = 1 if dask else max(1, cores // max(1, min(workers, len(todo) or 1)))
    pin_threads(todo, threads)
    out.mkdir(parents=True, exist_ok=True)
    rows = {t.name: _read_row(t) for t in tasks if t.action == "skip"}
    keys = list(grid)
    bar = _progress(len(tasks), len(rows), progress)

    def on_row(row: dict) -> None:
        rows[row["variant"]] = row
        bar.update(1)
        name = row["variant"] if len(row["variant"]) <= 40 else row["variant"][:37] + "..."
        bar.set_postfix_str(f"{name}: {row['status']}")
        _write_outputs(out, scene, sets, grid, zipped, repeat, fns, steps, t_end, dask,
                       workers, threads, tasks, rows, keys)

    interrupted = False
    try:
        if todo and dask:
            _run_dask(todo, fns, dask, on_row)
        elif todo:
            interrupted = _run_local(todo, fns, min(workers, len(todo)), on_row)
    finally:
        bar.close()
    ordered = _write_outputs(out, scene, sets, grid, zipped, repeat, fns, steps, t_end, dask,
                             workers, threads, tasks, rows, keys)
    figure = None
    if plot and ordered:
        from .sweep_plot import plot_sweep

        figure = plot_sweep(out, ordered, keys)
    return SweepResult(ordered, out, out / "sweep.csv", figure, interrupted)


def _progress(total: int, done: int, enabled: bool):
    from tqdm import tqdm

    return tqdm(total=total, initial=done, unit="run", disable=not enabled, desc="sweep")


def _scene_text(scene: str, out: Path) -> str:
    """The scene as ``sweep.json`` records it: a built-in name as it is, a file's path
    relative to the repository (or to ``out``; :func:`provenance.relative_to_repo`)."""
    path = Path(scene)
    if path.suffix == ".toml" or path.exists():  # a file, as scenefile.read_raw tells
        return provenance.relative_to_repo(path, out)
    return scene


def _write_outputs(out, scene, sets, grid, zipped, repeat, fns, steps, t_end, dask, workers,
                   threads, tasks, rows, keys) -> list[dict]:
    ordered = [rows[t.name] for t in tasks if t.name in rows]
    write_table(out / "sweep.csv", ordered, keys)
    meta = {"scene": _scene_text(scene, out), "sets": list(sets),
            "grid": {k: [_value_text(v) for v in vs] for k, vs in grid.items()},
            "zip": zipped, "repeat": repeat, "metrics": list(fns), "steps": steps,
            "t_end": t_end, "backend": f"dask {dask}" if dask else "local process pool",
            "workers": workers, "threads_per_run": threads, "variants": len(tasks),
            "finished": len(ordered), "commit": provenance.git_commit(),
            "machine": provenance.machine_info(), "version": provenance.versions(),
            "written": provenance.utc_now(), "rows": ordered}
    text = json.dumps(meta, indent=2, default=str) + "\n"
    atomic_write(out / "sweep.json", lambda tmp: Path(tmp).write_text(text))
    return ordered
