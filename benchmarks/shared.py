"""Speed on a shared machine: each threading setup quiet and beside a busy process.

The shipped ``dam_break_2d`` and ``dam_break_3d`` scenes, each timed in a
fresh process (:mod:`benchmarks._shared_worker`, after a few steps of
kernel loading) under every setup of :data:`SETUPS`:

- ``telesph default``: nothing set in the environment, the scene's threads
  (all cores): what a user gets (:func:`telesph.parallel.configure_runtime`
  sets ``GOMP_SPINCOUNT`` to its default);
- ``spin N``: all cores, ``GOMP_SPINCOUNT=N``: a waiting thread spins N
  rounds before it sleeps; 300,000 is libgomp's own default when nothing is
  set, what telesph ran with before (a round is a pause instruction, tens to
  hundreds of cycles);
- ``passive``: all cores, ``OMP_WAIT_POLICY=PASSIVE`` (waiting threads
  sleep at once);
- ``1 thread``: ``solver.threads = 1``.

Two conditions: ``quiet`` (nothing else running) and ``busy``: beside
:mod:`benchmarks._busy_worker`, a process of ``BUSY_THREADS`` threads of
pure compute (no barriers). Rounds run in turns (every setup and scene
quiet, then every one busy, then the next round), so the machine's drift
hits all alike. Reported per scene and setup: the median seconds per step
quiet and busy, and ``kept``, busy throughput / quiet throughput of the
same setup (a fair share of 2 cores beside a 2-thread process is 0.5),
with the target ``TARGET_KEPT``; and ``kept_of_best``, busy throughput /
the best quiet throughput of any setup. Writes ``shared.json`` and
``shared.png``. ``--quick``: one round of the 2D scene, few steps, three setups: a smoke test.
"""

from __future__ import annotations

import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

from refcodes.workers import REPO_ROOT, run_worker
from telesph.parallel import WAIT_VARIABLES

from .common import atomic_path, footer, metadata, source_fingerprint, write_json

NAME = "shared"
SCENES = {"dam_break_2d": 400, "dam_break_3d": 20}  # scene -> timed steps (quiet)
QUICK_STEPS = {"dam_break_2d": 40}  # quick: the 2D scene and three setups only
QUICK_SETUPS = ("telesph default", "spin 300000", "1 thread")
SETUPS = {
    "telesph default": {"env": {}, "threads": None},
    "spin 300000": {"env": {"GOMP_SPINCOUNT": "300000"}, "threads": None},
    "spin 10000": {"env": {"GOMP_SPINCOUNT": "10000"}, "threads": None},
    "spin 1000": {"env": {"GOMP_SPINCOUNT": "1000"}, "threads": None},
    "passive": {"env": {"OMP_WAIT_POLICY": "PASSIVE"}, "threads": None},
    "1 thread": {"env": {}, "threads": 1},
}
CONDITIONS = ("quiet", "busy")
BUSY_THREADS = 2
ROUNDS = 3
TARGET_KEPT = 0.4  # busy / quiet throughput of the same setup
WORKER = "benchmarks._shared_worker"
BUSY_WORKER = "benchmarks._busy_worker"
SETTLE_S = 2.0  # after starting or stopping the busy process, s


def _start_busy() -> subprocess.Popen:
    proc = subprocess.Popen([sys.executable, "-m", BUSY_WORKER, str(BUSY_THREADS)],
                            cwd=REPO_ROOT, stdout=subprocess.PIPE, text=True)
    proc.stdout.readline()  # "busy": its threads run
    time.sleep(SETTLE_S)
    return proc


def _stop(proc: subprocess.Popen) -> None:
    proc.kill()
    proc.wait()
    time.sleep(SETTLE_S)


def _run_one(scene: str, setup: dict, steps: int) -> dict:
    """One worker run; the worker starts from this environment less every wait-policy
    variable (this process's telesph set one at import), plus the setup's."""
    env = {k: v for k, v in os.environ.items() if k not in WAIT_VARIABLES}
    return run_worker({"scene": scene, "threads": setup["threads"], "steps": steps},
                      setup["env"], module=WORKER, timeout_s=1800.0, base_env=env)


def summarise(runs: list[dict]) -> list[dict]:
    """Median seconds per step per (scene, setup, condition), and the kept fractions."""
    rows = []
    for scene in dict.fromkeys(r["scene"] for r in runs):
        quiet_best = None
        per = {}
        for name in dict.fromkeys(r["setup"] for r in runs):
            med = {}
            for cond in CONDITIONS:
                vals = [r["s_per_step"] for r in runs
                        if (r["scene"], r["setup"], r["condition"]) == (scene, name, cond)]
                med[cond] = statistics.median(vals) if vals else None
            per[name] = med
            if med["quiet"] is not None:
                quiet_best = med["quiet"] if quiet_best is None else min(quiet_best,
                                                                          med["quiet"])
        for name, med in per.items():
            q, b = med["quiet"], med["busy"]
            first = next(r for r in runs if (r["scene"], r["setup"]) == (scene, name))
            rows.append({
                "scene": scene, "setup": name, "particles": first["particles"],
                "threads": first["threads"], "omp_wait_policy": first["omp_wait_policy"],
                "gomp_spincount": first["gomp_spincount"],
                "median_s_per_step_quiet": q, "median_s_per_step_busy": b,
                "kept": None if q is None or b is None else q / b,
                "kept_of_best": None if quiet_best is None or b is None else quiet_best / b,
                "target_kept": TARGET_KEPT,
                "passed": None if q is None or b is None else q / b >= TARGET_KEPT,
            })
    return rows


def run(out: Path, quick: bool) -> dict:
    """Every scene and setup, quiet and busy, in turns; returns the results."""
    src = source_fingerprint()
    steps = QUICK_STEPS if quick else SCENES
    rounds = 1 if quick else ROUNDS
    setups = {k: v for k, v in SETUPS.items() if not quick or k in QUICK_SETUPS}
    runs = []
    for rnd in range(rounds):
        for cond in CONDITIONS:
            busy = _start_busy() if cond == "busy" else None
            try:
                for scene, n in steps.items():
                    for name, setup in setups.items():
                        r = _run_one(scene, setup, n)
                        r.update(setup=name, condition=cond, round=rnd)
                        runs.append(r)
                        print(f"  round {rnd} {cond:5s} {scene:13s} {name:16s} "
                              f"{1e3 * r['s_per_step']:8.2f} ms/step ({r['threads']} threads, "
                              f"wait policy {r['omp_wait_policy']})", flush=True)
            finally:
                if busy is not None:
                    _stop(busy)
    rows = summarise(runs)
    for r in rows:
        print(f"{r['scene']:13s} {r['setup']:16s} quiet {1e3 * r['median_s_per_step_quiet']:8.2f}"
              f" busy {1e3 * r['median_s_per_step_busy']:8.2f} ms/step: kept {r['kept']:.2f} "
              f"(of the best quiet {r['kept_of_best']:.2f}) "
              f"{'PASS' if r['passed'] else 'FAIL'} (>= {TARGET_KEPT:g})")
    params = {"scenes": steps, "setups": setups, "rounds": rounds,
              "busy_threads": BUSY_THREADS, "target_kept": TARGET_KEPT}
    data = {**metadata(NAME, sorted({r["threads"] for r in runs}), params, quick, src),
            "results": {"rows": rows, "runs": runs}}
    write_json(out / f"{NAME}.json", data)
    plot(out / f"{NAME}.png", data)
    return data


def plot(path: Path, data: dict) -> None:
    """Bars of the throughput kept beside the busy process, per scene and setup."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = data["results"]["rows"]
    scenes = list(dict.fromkeys(r["scene"] for r in rows))
    setups = list(dict.fromkeys(r["setup"] for r in rows))
    fig, axes = plt.subplots(1, len(scenes), figsize=(5.2 * len(scenes), 3.8), squeeze=False)
    for ax, scene in zip(axes[0], scenes, strict=True):
        mine = [r for r in rows if r["scene"] == scene]
        ys = range(len(setups))
        kept = [next(r["kept"] for r in mine if r["setup"] == s) for s in setups]
        best = [next(r["kept_of_best"] for r in mine if r["setup"] == s) for s in setups]
        ax.barh([y + 0.2 for y in ys], kept, height=0.4, label="of its own quiet speed")
        ax.barh([y - 0.2 for y in ys], best, height=0.4, label="of the best quiet speed")
        ax.axvline(TARGET_KEPT, color="k", lw=0.8, ls="--")
        ax.axvline(0.5, color="0.6", lw=0.8, ls=":")
        ax.set_yticks(list(ys), setups, fontsize=8)
        ax.invert_yaxis()
        ax.set_xlim(0, 1.05)
        ax.set_xlabel("throughput kept beside a busy 2-thread process")
        ax.set_title(f"{scene}, {mine[0]['particles']} particles", fontsize=9)
    axes[0][0].legend(fontsize=7, loc="lower right")
    fig.suptitle(f"medians of {data['parameters']['rounds']} rounds in turns; dashed: target "
                 f"{TARGET_KEPT:g}; dotted: fair share 0.5", fontsize=9)
    fig.tight_layout(rect=(0, 0.04, 1, 0.95))
    footer(fig, data)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=110)
    plt.close(fig)
