"""Throughput of the telesph 3D dam break: fluid particle-steps per second.

A Martin & Moyce column (``width`` x ``width`` x 2 ``width``, spacing
``SPACING``) in a tank 4 ``width`` long, stepped with a fixed dt of 0.9 times
the CFL estimate of the scene at rest, no output. Configurations: walls
``clamp`` (position clamp, fluid only) and ``particles`` (static boundary
particles, also bucketed and searched), each at 1 thread and at all numba
threads.

Every measurement runs in a fresh ``python -m benchmarks._throughput_worker``
process, so runs are independent and the start-up of a new process with a
warm numba cache is measured (``first_step_s``). Repeats run in turns (A, B,
C, D, A, B, ...), so slow drifts of the machine spread over all
configurations; the summary is the median over repeats. One extra worker runs
with ``NUMBA_CACHE_DIR`` set to an empty temporary folder: its
``first_step_s`` is the cold compile time of every kernel the step uses.

The parent also measures how much CPU the rest of the machine used during
each run (``other_cores``, from /proc/stat). Threaded numba kernels slow
down many times over when another process holds a core, so a timed run with
``other_cores`` > ``BUSY_CORES`` (the cold run too) is kept in the JSON as
"discarded" and redone (at most ``BUSY_RETRIES`` times); the table flags
what stayed busy.

Units: seconds (wall clock, ``time.perf_counter``) unless a name says otherwise;
throughput in fluid particle-steps per second = fluid particles x steps / s.
"""

from __future__ import annotations

import json
import os
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from .common import (
    REPO_ROOT,
    atomic_path,
    metadata,
    source_fingerprint,
    system_busy_cpu_s,
    write_json,
)

NAME = "throughput"
SPACING = 0.01  # fluid lattice spacing l, m
TANK_RATIO = 4.0  # tank length / column width (the default 1.6 m / 0.4 m)
DT_SAFETY = 0.9  # fixed dt = DT_SAFETY x the CFL estimate at rest
WALLS = ("clamp", "particles")
WORKER_TIMEOUT_S = 900.0
BUSY_CORES = 0.1  # a run during which other processes took more cores than this is busy
BUSY_RETRIES = 4  # redo a busy run at most this often
BUSY_PAUSE_S = 10.0  # wait before redoing a busy run, s

# Full mode: the measurement. Quick mode: a smoke test of the whole pipeline.
MODES = {
    False: {"target_fluid": 50_000, "tolerance": 0.05, "steps": 100, "repeats": 3,
            "warmup_steps": 2, "cold_steps": 5},
    True: {"target_fluid": 4_000, "tolerance": 0.15, "steps": 5, "repeats": 1,
           "warmup_steps": 1, "cold_steps": 2},
}


def column_cells(target: int) -> int:
    """Lattice sites k along the column width whose count 2 k^3 is nearest ``target``."""
    k = round((target / 2.0) ** (1.0 / 3.0))
    return min((c for c in (k - 1, k, k + 1) if c >= 1), key=lambda c: abs(2 * c**3 - target))


def geometry(target: int) -> dict:
    """Spacing, column width and tank length (m) for about ``target`` fluid particles."""
    k = column_cells(target)
    width = k * SPACING
    return {"spacing": SPACING, "width": width, "tank": TANK_RATIO * width, "cells": k}


def probe_scene(geo: dict, walls: str) -> dict:
    """Build the scene once here: its particle counts and the fixed dt (s) to use."""
    from telesph import PHASE_FLUID, PHASE_WALL, Simulation, scenes

    sim = Simulation(scenes.dam_break(dim=3, spacing=geo["spacing"], width=geo["width"],
                                      tank=geo["tank"], walls=walls))
    dt_cfl = sim.dt_estimate()
    return {"fluid_particles": sim.particles.count(PHASE_FLUID),
            "wall_particles": sim.particles.count(PHASE_WALL),
            "dt_cfl_s": dt_cfl, "dt_s": DT_SAFETY * dt_cfl}


def _own_cpu_s() -> float:
    """CPU seconds (user + system) of this process and its finished children."""
    me, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(
        resource.RUSAGE_CHILDREN)
    return me.ru_utime + me.ru_stime + kids.ru_utime + kids.ru_stime


def run_worker(cfg: dict, env_extra: dict | None = None) -> dict:
    """Run one worker process on ``cfg``; returns its result plus ``process_s`` (s).

    Also ``other_cpu_s``: CPU seconds the rest of the machine used while the
    worker ran (None where /proc/stat is missing), and ``other_cores``, that
    divided by ``process_s``: how many cores other work took from the run.
    """
    env = dict(os.environ)
    env.update(env_extra or {})
    cmd = [sys.executable, "-m", "benchmarks._throughput_worker", json.dumps(cfg)]
    busy0, own0 = system_busy_cpu_s(), _own_cpu_s()
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, cwd=REPO_ROOT, env=env, capture_output=True, text=True,
                          timeout=WORKER_TIMEOUT_S)
    process_s = time.perf_counter() - t0
    busy1, own1 = system_busy_cpu_s(), _own_cpu_s()
    other = None if busy0 is None or busy1 is None else max(0.0, busy1 - busy0 - (own1 - own0))
    if proc.returncode != 0:
        raise RuntimeError(f"worker failed (exit {proc.returncode}) on {cfg}:\n"
                           f"{proc.stderr[-4000:]}")
    lines = [ln for ln in proc.stdout.splitlines() if ln.strip()]
    result = json.loads(lines[-1])
    result["process_s"] = process_s
    result["other_cpu_s"] = other
    result["other_cores"] = None if other is None else other / process_s
    if proc.stderr.strip():
        result["stderr_tail"] = proc.stderr[-2000:]
    return result


def _max_or_none(values) -> float | None:
    vals = [v for v in values if v is not None]
    return max(vals) if vals else None


def _redo_busy(r: dict, attempt: int, label: str, what: str, discarded: list) -> bool:
    """Print one run's line; True if it ran on a busy machine and may be redone.

    A run to redo gets role "discarded" and is appended to ``discarded``;
    then this waits BUSY_PAUSE_S seconds for the machine to calm down.
    """
    busy = r["other_cores"] is not None and r["other_cores"] > BUSY_CORES
    redo = busy and attempt < BUSY_RETRIES
    print(f"  {label}  {what}; other load {_fmt(r['other_cores'], 0, 2).strip()} cores"
          + ("  -> busy machine, redo" if redo else ""), flush=True)
    if redo:
        r["role"] = "discarded"
        discarded.append(r)
        time.sleep(BUSY_PAUSE_S)
    return redo


def summarise(name: str, walls: str, threads: int, runs: list[dict]) -> dict:
    """Median (and min, max) over the repeats of one configuration."""
    def med(key: str) -> float:
        return statistics.median(r[key] for r in runs)

    rate = [r["particle_steps_per_s"] for r in runs]
    util = [r["cpu_s"] / r["timed_s"] for r in runs]
    return {
        "name": name,
        "walls": walls,
        "threads": threads,
        "threads_used": sorted({r["threads"] for r in runs}),
        "threading_layer": runs[0]["threading_layer"],
        "fluid_particles": runs[0]["fluid_particles"],
        "wall_particles": runs[0]["wall_particles"],
        "steps": runs[0]["steps"],
        "repeats": len(runs),
        "median_particle_steps_per_s": statistics.median(rate),
        "min_particle_steps_per_s": min(rate),
        "max_particle_steps_per_s": max(rate),
        "median_s_per_step": med("s_per_step"),
        "median_timed_s": med("timed_s"),
        "median_cpu_utilisation": statistics.median(util),  # process CPU s / wall s
        "median_import_s": med("import_s"),
        "median_setup_s": med("setup_s"),
        "median_first_step_s": med("first_step_s"),
        "median_process_s": med("process_s"),
        "max_other_cores": _max_or_none(r["other_cores"] for r in runs),
        "warnings": sorted({w for r in runs for w in r["warnings"]}),
    }


def plot(path: Path, data: dict) -> None:
    """Bar chart of the median throughput per configuration (min-max as error bars)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    configs = data["results"]["configs"]
    names = [c["name"] for c in configs]
    med = [c["median_particle_steps_per_s"] / 1e6 for c in configs]
    lo = [m - c["min_particle_steps_per_s"] / 1e6 for m, c in zip(med, configs, strict=True)]
    hi = [c["max_particle_steps_per_s"] / 1e6 - m for m, c in zip(med, configs, strict=True)]
    colours = {"clamp": "tab:blue", "particles": "tab:orange"}
    fig, ax = plt.subplots(figsize=(7.0, 4.2), layout="constrained")
    bars = ax.bar(names, med, yerr=[lo, hi], capsize=4,
                  color=[colours.get(c["walls"], "tab:gray") for c in configs])
    ax.bar_label(bars, labels=[f"{m:.2f}" for m in med], padding=3)
    ax.set_ylabel("fluid particle-steps per second (millions)")
    p, mach = data["parameters"], data["machine"]
    reps = p["repeats"]
    ax.set_title(f"telesph 3D dam break, {configs[0]['fluid_particles']} fluid particles, "
                 f"{p['steps']} steps\nmedian of {reps} run{'s' if reps > 1 else ''} "
                 "(bars: min-max)", fontsize=10)
    ax.margins(y=0.15)
    commit = data["commit"] or "none"
    commit = commit[:12] + ("-dirty" if commit.endswith("-dirty") else "")
    fig.get_layout_engine().set(rect=(0.0, 0.04, 1.0, 0.96))  # room for the footer
    fig.text(0.01, 0.01, f"{mach['cpu_model']}, {mach['cpu_usable']} cores; commit {commit}"
             + ("; QUICK" if data["quick"] else ""), fontsize=7, color="0.4")
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=120)
    plt.close(fig)


def _fmt(value: float | None, width: int, digits: int) -> str:
    return f"{'n/a':>{width}}" if value is None else f"{value:>{width}.{digits}f}"


def table(data: dict) -> str:
    """The summary as a fixed-width text table (only numbers measured in this run)."""
    res = data["results"]
    head = (f"{'configuration':<22}{'fluid':>7}{'wall':>8}{'steps':>6}{'Mpart-steps/s':>15}"
            f"{'(min-max)':>15}{'ms/step':>9}{'CPU/wall':>9}{'1st step s':>11}{'setup s':>9}"
            f"{'other cores':>12}")
    lines = [head, "-" * len(head)]
    for c in res["configs"]:
        spread = (f"{c['min_particle_steps_per_s'] / 1e6:.2f}-"
                  f"{c['max_particle_steps_per_s'] / 1e6:.2f}")
        lines.append(
            f"{c['name']:<22}{c['fluid_particles']:>7}{c['wall_particles']:>8}{c['steps']:>6}"
            f"{c['median_particle_steps_per_s'] / 1e6:>15.3f}{spread:>15}"
            f"{1e3 * c['median_s_per_step']:>9.2f}{c['median_cpu_utilisation']:>9.2f}"
            f"{c['median_first_step_s']:>11.3f}{c['median_setup_s']:>9.3f}"
            f"{_fmt(c['max_other_cores'], 12, 2)}")
    cold, warm = res["compile"], res["compile"]["warm_first_step_s_median"]
    lines.append("")
    lines.append(f"first step, cold numba cache ({cold['config']}): "
                 f"{cold['cold_first_step_s']:.2f} s (setup {cold['cold_setup_s']:.2f} s, "
                 f"import {cold['cold_import_s']:.2f} s; other load "
                 f"{_fmt(cold['cold_other_cores'], 0, 2).strip()} cores); "
                 f"warm cache, median of all runs: {warm:.3f} s")
    lines.append("ms/step, CPU/wall, first step, setup: medians over repeats; other cores: the "
                 "most CPU other processes used during a repeat, in cores")
    busy = [c["name"] for c in res["configs"]
            if c["max_other_cores"] is not None and c["max_other_cores"] > BUSY_CORES]
    if cold["cold_other_cores"] is not None and cold["cold_other_cores"] > BUSY_CORES:
        busy.append("cold compile")
    if res["discarded_busy_runs"]:
        lines.append(f"{res['discarded_busy_runs']} run(s) on a busy machine were redone "
                     "(kept in the JSON as role 'discarded')")
    if data.get("source_changed"):
        lines.append("WARNING: the sources under src/ changed while this study ran")
    if busy:
        lines.append(f"WARNING: other processes used > {BUSY_CORES} cores during {busy}: "
                     "those numbers (threaded ones most) are not of an idle machine")
    return "\n".join(lines)


def run(out: Path, quick: bool) -> dict:
    """Measure, write ``OUT/throughput.json`` and ``OUT/throughput.png``; return the results."""
    import numba

    source_at_start = source_fingerprint()
    mode = MODES[bool(quick)]
    geo = geometry(mode["target_fluid"])
    all_threads = int(numba.config.NUMBA_NUM_THREADS)
    thread_counts = sorted({1, all_threads})

    probes = {w: probe_scene(geo, w) for w in WALLS}
    fluid = probes[WALLS[0]]["fluid_particles"]
    if abs(fluid - mode["target_fluid"]) > mode["tolerance"] * mode["target_fluid"]:
        raise RuntimeError(f"{fluid} fluid particles, wanted {mode['target_fluid']} "
                           f"+- {100 * mode['tolerance']:.0f} %")

    configs = []
    for walls in WALLS:
        for t in thread_counts:
            name = f"{walls}, {t} thread{'s' if t > 1 else ''}"
            cfg = {"walls": walls, "threads": t, "spacing": geo["spacing"],
                   "width": geo["width"], "tank": geo["tank"], "dt": probes[walls]["dt_s"],
                   "steps": mode["steps"]}
            configs.append((name, cfg))

    parameters = {
        "scene": "scenes.dam_break(dim=3)",
        "spacing_m": geo["spacing"], "width_m": geo["width"], "tank_m": geo["tank"],
        "column_cells": [geo["cells"], geo["cells"], 2 * geo["cells"]],
        "target_fluid_particles": mode["target_fluid"], "tolerance": mode["tolerance"],
        "dt_safety": DT_SAFETY, "probes": probes,
        "steps": mode["steps"], "repeats": mode["repeats"],
        "warmup_steps": mode["warmup_steps"], "cold_steps": mode["cold_steps"],
        "configs": {name: cfg for name, cfg in configs},
        "numba_num_threads": all_threads,
        "numba_cache_dir": os.environ.get("NUMBA_CACHE_DIR"),
        "python": sys.executable,
        "pythonpath": os.environ.get("PYTHONPATH"),
    }

    # 1. Cold compile: an empty numba cache. The clamp config runs every kernel the
    #    particles config runs, plus the wall clamp.
    cold_name, cold_cfg = next(c for c in configs
                               if c[1]["walls"] == "clamp" and c[1]["threads"] == all_threads)
    discarded = []
    for attempt in range(BUSY_RETRIES + 1):
        cold_dir = tempfile.mkdtemp(prefix="telesph-numba-cold-")
        try:
            cold = run_worker({**cold_cfg, "steps": mode["cold_steps"]},
                              {"NUMBA_CACHE_DIR": cold_dir})
        finally:
            shutil.rmtree(cold_dir, ignore_errors=True)
        cold.update(role="cold", config=cold_name, attempt=attempt)
        if not _redo_busy(cold, attempt, f"cold compile ({cold_name}, empty NUMBA_CACHE_DIR)",
                          f"first step {cold['first_step_s']:.2f} s", discarded):
            break

    # 2. Warm-up: fill the normal cache (recompiles here if the sources changed).
    warmups = []
    for walls in WALLS:
        name, cfg = next(c for c in configs if c[1]["walls"] == walls)
        print(f"warm-up run ({name}) ...", flush=True)
        r = run_worker({**cfg, "steps": mode["warmup_steps"]})
        r.update(role="warmup", config=name)
        warmups.append(r)

    # 3. The measurement, configurations in turns.
    #    A busy run is redone (see _redo_busy), at most BUSY_RETRIES times.
    runs = []
    for rep in range(mode["repeats"]):
        for name, cfg in configs:
            for attempt in range(BUSY_RETRIES + 1):
                r = run_worker(cfg)
                r.update(role="timed", config=name, repeat=rep, attempt=attempt)
                what = (f"{r['particle_steps_per_s'] / 1e6:8.3f} M particle-steps/s  "
                        f"({r['timed_s']:.2f} s for {r['steps']} steps)")
                if not _redo_busy(r, attempt, f"repeat {rep + 1}/{mode['repeats']}  "
                                  f"{name:<22}", what, discarded):
                    break
            runs.append(r)

    summaries = [summarise(name, cfg["walls"], cfg["threads"],
                           [r for r in runs if r["config"] == name]) for name, cfg in configs]
    for s in summaries:
        if s["fluid_particles"] != probes[s["walls"]]["fluid_particles"]:
            raise RuntimeError(f"{s['name']}: worker built {s['fluid_particles']} fluid "
                               "particles, the parent scene had "
                               f"{probes[s['walls']]['fluid_particles']}")
    compile_info = {
        "config": cold_name,
        "cold_first_step_s": cold["first_step_s"],
        "cold_setup_s": cold["setup_s"],
        "cold_import_s": cold["import_s"],
        "cold_process_s": cold["process_s"],
        "cold_other_cores": cold["other_cores"],
        "warm_first_step_s_median": statistics.median(r["first_step_s"] for r in runs),
        "warm_first_step_s_min": min(r["first_step_s"] for r in runs),
        "warm_first_step_s_max": max(r["first_step_s"] for r in runs),
        "warmup_first_step_s": {r["config"]: r["first_step_s"] for r in warmups},
    }
    data = {
        **metadata(NAME, thread_counts, parameters, quick, source_at_start),
        "results": {"configs": summaries, "compile": compile_info,
                    "discarded_busy_runs": len(discarded),
                    "runs": [cold, *warmups, *runs, *discarded]},
    }
    json_path = write_json(out / f"{NAME}.json", data)
    png_path = out / f"{NAME}.png"
    plot(png_path, data)
    print(table(data))
    for s in summaries:
        for w in s["warnings"]:
            print(f"warning ({s['name']}): {w}")
    print(f"wrote {json_path}\nwrote {png_path}")
    return data
