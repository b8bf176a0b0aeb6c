"""Throughput of the 3D dam break: fluid particle-steps per second, telesph and two reference codes.

A Martin & Moyce column (``width`` x ``width`` x 2 ``width``, spacing
``SPACING``) in a tank 4 ``width`` long, stepped with a fixed dt of 0.9 times
telesph's CFL estimate of the scene at rest, no output. Configurations, each
at 1 thread and at all cores:

- telesph with its defaults (kernel, EOS, density, pressure force: read
  from the scene and written to ``results.setups``), walls ``clamp``
  (position clamp, fluid only) and ``particles`` (static boundary
  particles, also bucketed and searched), at its default support 2 l, the
  one SPlisHSPlasH has fixed (``MATCHED_SUPPORT``); with boundary particles
  also at the paper's support 1.5 l and in float32;
- pySPlisHSPlasH's WCSPH on the same lattice in the same tank with Akinci
  boundary particles, their surface ``SPLASH_WALL_GAP`` spacings from the
  fluid (0.1 l further out than telesph's first wall layer: there the
  Akinci layer gives the wall-side fluid its rest density; at 1 l the start
  is 6 % overdense and shocks) (:mod:`refcodes.splash`);
- PySPH's WCSPH scheme on its own ``dam_break_3d`` example, at the spacing
  that gives about the same fluid count, support 2 dx and at the example's
  own hdx 1.3 (support 2.6 dx) (:mod:`refcodes.pysph_dam_break_3d`); its
  integrator evaluates the forces twice a step, so every ratio is also given
  per force evaluation.

The reference codes come from the ``reference`` extra (``pip install
pysplishsplash pysph``); one that is not installed is recorded as "not
installed" and the rest runs. What differs between the three setups (kernel,
support, neighbours, EOS, walls, integrator, precision, geometry) is measured
and written to the JSON (``results.setups`` and ``results.differences``).
The summary gives telesph / reference for every telesph configuration and the
issue's two targets (boundary particles >= ``TARGET_SPLASH`` x SPlisHSPlasH,
faster than PySPH; judged at the matched support) with pass or fail.

Every measurement runs in a fresh worker process
(:func:`refcodes.workers.run_worker`; telesph's is
:mod:`benchmarks._throughput_worker`), so runs are independent and each
code's set-up is measured apart from its stepping: telesph's
``first_step_s`` is the numba JIT (cache load; one extra telesph worker runs
with ``NUMBA_CACHE_DIR`` set to an empty folder: the cold compile), PySPH's
``setup_s`` includes its Cython build (loaded from ``~/.pysph``; in full mode
one warm-up runs with an empty ``HOME``: the cold build), SPlisHSPlasH's
``first_step_s`` its boundary sampling. Every code times the ``steps``
steps that follow its first. Repeats run in turns (A, B, C, ..., A, B, C,
...), so slow drifts of the machine spread over all configurations; the
summary is the median over repeats.

The parent also measures how much CPU the rest of the machine used during
each run (``other_cores``, from /proc/stat). Threaded kernels slow down many
times over when another process holds a core, so a timed run with
``other_cores`` > ``BUSY_CORES`` (the cold runs too) is kept in the JSON as
"discarded" and redone (at most ``BUSY_RETRIES`` times; in quick mode, a
smoke test, never); the table flags what stayed busy.

Units: seconds (wall clock, ``time.perf_counter``) unless a name says otherwise;
throughput in fluid particle-steps per second = fluid particles x steps / s.
"""

from __future__ import annotations

import os
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path

from refcodes.workers import (
    GLDISPATCH,
    PYSPH_3D_WORKER,
    SPLASH_WORKER,
    WorkerError,
    reference_status,
    run_worker,
    splash_env,
)

from .common import (
    atomic_path,
    footer,
    metadata,
    relative_to_repo,
    source_fingerprint,
    write_json,
)

NAME = "throughput"
SPACING = 0.01  # fluid lattice spacing l, m
TANK_RATIO = 4.0  # tank length / column width (the default 1.6 m / 0.4 m)
DT_SAFETY = 0.9  # fixed dt = DT_SAFETY x the CFL estimate at rest
WALLS = ("clamp", "particles")
DEFAULT_SUPPORT = 2.0  # telesph's default support radius h / l (solver.support_ratio)
PAPER_SUPPORT = 1.5  # the paper's (r_e = 1.5 l): a row too
MATCHED_SUPPORT = 2.0  # SPlisHSPlasH's support (4 particle radii), fixed in that code
PYSPH_HDX = 1.0  # PySPH h / dx: its kernels' support is 2 h = 2 dx, as MATCHED_SUPPORT
PYSPH_DEFAULT_HDX = 1.3  # its dam_break_3d example's own h / dx (support 2.6 dx): a row too
TARGET_SPLASH = 3.0  # telesph (boundary particles) / SPlisHSPlasH at least this, 1 and 2 threads
TARGET_PYSPH = 1.0  # faster than PySPH
TARGET_THREAD_SPEEDUP = 1.8  # telesph (boundary particles, 2 l): 2 threads / 1 thread
BUSY_CORES = 0.1  # a run during which other processes took more cores than this is busy
BUSY_RETRIES = 4  # redo a busy run at most this often
BUSY_PAUSE_S = 10.0  # wait before redoing a busy run, s
SPLASH_WALL_GAP = 1.1  # pySPlisHSPlasH: Akinci boundary particles to the fluid, spacings
REF_WARMUP_STEPS = 1  # reference codes: steps before the timing starts (telesph: its first)

# Full mode: the measurement. Quick mode: a smoke test of the whole pipeline.
MODES = {
    False: {"target_fluid": 50_000, "tolerance": 0.05, "steps": 100, "repeats": 3,
            "warmup_steps": 2, "cold_steps": 5, "reference_cold": True,
            "busy_retries": BUSY_RETRIES},
    True: {"target_fluid": 4_000, "tolerance": 0.15, "steps": 5, "repeats": 1,
           "warmup_steps": 1, "cold_steps": 2, "reference_cold": False,
           "busy_retries": 0},  # a smoke test: busy runs are flagged, not redone
}

WORKERS = {"telesph": "benchmarks._throughput_worker",  # python -m MODULE, per code
           "pySPlisHSPlasH": SPLASH_WORKER,
           "PySPH": PYSPH_3D_WORKER}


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
    """Build the scene once here: its particle counts, the fixed dt (s) and its c, nu."""
    from telesph import PHASE_FLUID, PHASE_WALL, Simulation, scenes

    sim = Simulation(scenes.dam_break(dim=3, spacing=geo["spacing"], width=geo["width"],
                                      tank=geo["tank"], walls=walls))
    dt_cfl = sim.dt_estimate()
    sc = sim.scene
    return {"fluid_particles": sim.particles.count(PHASE_FLUID),
            "wall_particles": sim.particles.count(PHASE_WALL),
            "dt_cfl_s": dt_cfl, "dt_s": DT_SAFETY * dt_cfl,
            "sound_speed_m_per_s": float(sim.k.sound_speed),
            "viscosity_m2_per_s": float(sim.k.nu),
            # the defaults the telesph rows run with (the setups' description reads these)
            "kernel": sc.solver.kernel, "support_ratio": sc.solver.support_ratio,
            "eos": sc.material.eos, "clamp_negative": sc.material.clamp_negative,
            "density": sc.solver.density, "pressure_force": sc.solver.pressure_force,
            "artificial_viscosity": sc.material.artificial_viscosity,
            "wall_pressure": sc.walls.effective_pressure(), "wall_volume": sc.walls.volume,
            "precision": sc.solver.precision}


def _recorded(paths: str | None) -> str | None:
    """A path list such as ``$PYTHONPATH`` (None: unset) as results record it: each entry
    :func:`relative_to_repo`'s, joined by ``os.pathsep`` (empty entries kept)."""
    if paths is None:
        return None
    return os.pathsep.join(relative_to_repo(p) if p else p for p in paths.split(os.pathsep))


def _base_env(c: dict) -> dict | None:
    """A reference code's worker starts without the OpenMP wait setting telesph put into this
    process's environment on import (it runs with its own runtime defaults)."""
    from telesph.parallel import environment_without_ours

    return None if c["code"] == "telesph" else environment_without_ours()


def _max_or_none(values) -> float | None:
    vals = [v for v in values if v is not None]
    return max(vals) if vals else None


def _median_or_none(values) -> float | None:
    vals = [v for v in values if v is not None]
    return statistics.median(vals) if vals else None


def _redo_busy(r: dict, attempt: int, label: str, what: str, discarded: list,
               retries: int = BUSY_RETRIES) -> bool:
    """Print one run's line; True if it ran on a busy machine and may be redone.

    A run to redo (at most ``retries`` times) gets role "discarded" and is
    appended to ``discarded``; then this waits BUSY_PAUSE_S seconds for the
    machine to calm down.
    """
    busy = r["other_cores"] is not None and r["other_cores"] > BUSY_CORES
    redo = busy and attempt < retries
    print(f"  {label}  {what}; other load {_fmt(r['other_cores'], 0, 2).strip()} cores"
          + ("  -> busy machine, redo" if redo else ""), flush=True)
    if redo:
        r["role"] = "discarded"
        discarded.append(r)
        time.sleep(BUSY_PAUSE_S)
    return redo


def _base_entry(c: dict) -> dict:
    return {"name": c["name"], "code": c["code"], "walls": c["walls"], "threads": c["threads"],
            "support_in_spacings": c["support"], "kernel_variant": c.get("kernel"),
            "precision_variant": c.get("precision")}


def summarise(c: dict, runs: list[dict]) -> dict:
    """Median (and min, max) over the repeats of configuration ``c``."""
    def med(key: str) -> float | None:
        return _median_or_none(r.get(key) for r in runs)

    rate = [r["particle_steps_per_s"] for r in runs]
    util = [r["cpu_s"] / r["timed_s"] for r in runs]
    nb = [r.get("neighbours_per_fluid_particle") or {} for r in runs]
    return {
        **_base_entry(c),
        "status": "measured",
        "threads_used": sorted({r["threads"] for r in runs}),
        "threading_layer": runs[0].get("threading_layer"),
        "fluid_particles": runs[0]["fluid_particles"],
        "wall_particles": runs[0]["wall_particles"],
        "steps": runs[0]["steps"],
        "repeats": len(runs),
        "force_evaluations_per_step": runs[0].get("force_evaluations_per_step", 1),
        "precision": runs[0].get("precision"),
        "kernel": runs[0].get("kernel"),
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
        "median_fluid_neighbours": _median_or_none(n.get("fluid") for n in nb),
        "median_wall_neighbours": _median_or_none(n.get("wall") for n in nb),
        "max_v_m_per_s": _max_or_none(r.get("v_max_m_per_s") for r in runs),
        "max_other_cores": _max_or_none(r["other_cores"] for r in runs),
        "warnings": sorted({w for r in runs for w in r.get("warnings", [])}),
    }


def _rate(s: dict) -> float | None:
    return s.get("median_particle_steps_per_s") if s.get("status") == "measured" else None


def ratios(summaries: list[dict]) -> list[dict]:
    """telesph / reference median throughput for every telesph config and thread count."""
    out = []
    for t in (s for s in summaries if s["code"] == "telesph"):
        for ref in (s for s in summaries if s["code"] != "telesph"
                    and s["threads"] == t["threads"]):
            a, b = _rate(t), _rate(ref)
            ea, eb = (s.get("force_evaluations_per_step") or 1 for s in (t, ref))
            out.append({"telesph": t["name"], "reference": ref["name"],
                        "reference_code": ref["code"], "walls": t["walls"],
                        "kernel_variant": t.get("kernel_variant"),
                        "support_in_spacings": t["support_in_spacings"],
                        "matched_support": t["support_in_spacings"] == ref["support_in_spacings"],
                        "threads": t["threads"],
                        "ratio": None if a is None or b is None else a / b,
                        # per evaluation of the forces (PySPH's integrator takes two a step)
                        "ratio_per_force_evaluation": None if a is None or b is None
                        else (a * ea) / (b * eb),
                        "reference_status": ref["status"]})
    return out


def targets(rat: list[dict], thread_counts: list[int]) -> list[dict]:
    """The issue's two targets at each thread count, judged at the matched support."""
    out = []
    for code, goal, what in (("pySPlisHSPlasH", TARGET_SPLASH,
                              f"telesph boundary particles >= {TARGET_SPLASH:g} x "
                              "pySPlisHSPlasH WCSPH"),
                             ("PySPH", TARGET_PYSPH, "telesph boundary particles faster "
                              "than PySPH WCSPH")):
        for t in thread_counts:
            mine = [r for r in rat if r["reference_code"] == code and r["threads"] == t
                    and r["walls"] == "particles"]
            row = next((r for r in mine if r["matched_support"]
                        and r.get("kernel_variant") is None
                        and r.get("precision_variant") is None), None)
            paper = next((r for r in mine if r["support_in_spacings"] == PAPER_SUPPORT), None)
            single = next((r for r in mine if r.get("precision_variant") == "float32"), None)
            ratio = None if row is None else row["ratio"]
            out.append({
                "target": what, "reference_code": code, "threads": t, "goal_ratio": goal,
                "support_in_spacings": MATCHED_SUPPORT, "ratio": ratio,
                "passed": None if ratio is None else (ratio >= goal if goal > 1.0
                                                      else ratio > goal),
                "ratio_at_paper_support": None if paper is None else paper["ratio"],
                "ratio_in_float32": None if single is None else single["ratio"],
                "status": "measured" if ratio is not None else
                (row["reference_status"] if row else "not configured"),
            })
    return out


def thread_speedup(summaries: list[dict], thread_counts: list[int]) -> dict:
    """telesph's own speed-up from 1 thread to the most, boundary particles at 2 l."""
    rows = {s["threads"]: s for s in summaries if s["code"] == "telesph"
            and s["walls"] == "particles" and s["support_in_spacings"] == MATCHED_SUPPORT
            and s.get("kernel_variant") is None and s.get("precision_variant") is None}
    lo, hi = min(thread_counts), max(thread_counts)
    a, b = (_rate(rows[t]) if t in rows else None for t in (lo, hi))
    ratio = None if a is None or b is None or lo == hi else b / a
    return {"threads": [lo, hi], "speed_up": ratio, "goal": TARGET_THREAD_SPEEDUP,
            "passed": None if ratio is None else ratio >= TARGET_THREAD_SPEEDUP}


def setups(summaries: list[dict], runs: list[dict], probes: dict, geo: dict) -> dict:
    """What each code's set-up is, from the first measured run of each (plain JSON)."""
    out = {}
    first = {}
    for r in runs:
        first.setdefault(r["config"], r)
    for code in WORKERS:
        names = [s["name"] for s in summaries if s["code"] == code and s["status"] == "measured"]
        r = next((first[n] for n in names if n in first), None)
        if r is None:
            out[code] = {"status": next((s["status"] for s in summaries if s["code"] == code),
                                        "not configured")}
            continue
        if code == "telesph":
            sup = sorted({s["support_in_spacings"] for s in summaries if s["code"] == code})
            pp = probes["particles"]
            out[code] = {
                "telesph_file": r.get("telesph_file"),
                "geometry": f"telesph scenes.dam_break(dim=3): column {geo['width']:.3g} x "
                            f"{geo['width']:.3g} x {2 * geo['width']:.3g} m, tank "
                            f"{geo['tank']:.3g} x {geo['width']:.3g} x {2.5 * geo['width']:.3g}"
                            " m, fluid lattice sites at (i + 1/2) l",
                "spacing_m": geo["spacing"],
                "kernel": f"{pp['kernel']} (the scene's default)",
                "support_in_spacings": sup,
                "neighbours_per_fluid_particle": {
                    s["name"]: [s["median_fluid_neighbours"], s["median_wall_neighbours"]]
                    for s in summaries if s["code"] == code},
                "density": f"{pp['density']} summation over fluid and wall particles",
                "eos": f"{pp['eos']}" + (", negative p clamped to 0" if pp["clamp_negative"]
                                         else "")
                       + f", c = {pp['sound_speed_m_per_s']:.4g} m/s",
                "pressure_force": f"{pp['pressure_force']}, artificial viscosity alpha = "
                                  f"{pp['artificial_viscosity']:g}",
                "viscosity": f"Laplacian form, nu = {pp['viscosity_m2_per_s']:g} "
                             "m^2/s, wall particles in the sum (no-slip)",
                "walls": {"clamp": "position clamp onto the tank faces, v = 0 (fluid only)",
                          "particles": f"{pp['wall_particles']} static wall particles, "
                                       f"{pp['wall_volume']} volume, {pp['wall_pressure']} "
                                       "pressure, layers covering the support"},
                "integrator": "symplectic Euler, one force evaluation per step",
                "dt_s": r["dt_s"], "precision": r.get("precision"),
                "threads": f"numba, threading layer {r.get('threading_layer')}",
            }
        elif code == "pySPlisHSPlasH":
            out[code] = {
                "version": r.get("version"),
                "geometry": "telesph's column and lattice; tank = telesph's box grown by "
                            f"{r.get('wall_gap_spacings', SPLASH_WALL_GAP) - 0.5:g} l on each "
                            "side: its boundary particles lie "
                            f"{r.get('wall_gap_spacings', SPLASH_WALL_GAP):g} l from the "
                            "nearest fluid sites (telesph's first wall layer: 1 l), where its "
                            "Akinci layer gives that fluid layer the rest density",
                "spacing_m": r.get("spacing_m"),
                "kernel": r.get("kernel"),
                "support_in_spacings": r.get("support_in_spacings"),
                "neighbours_per_fluid_particle": r.get("neighbours_per_fluid_particle"),
                "neighbours_reported_by_code": r.get("neighbours_reported_by_code"),
                "density": "summation over fluid and Akinci boundary particles",
                "eos": r.get("eos"),
                "sound_speed_m_per_s": r.get("sound_speed_m_per_s"),
                "pressure_force": "symmetric p/rho^2 form, boundary mirrored pressure (Akinci)",
                "viscosity": f"standard (XSPH-free Laplacian form), nu = "
                             f"{probes['clamp']['viscosity_m2_per_s']:g} m^2/s, fluid and "
                             "boundary",
                "walls": f"Akinci et al. 2012 boundary particles ({r['wall_particles']}, one "
                         "layer on the box surface, regular triangle sampling)",
                "integrator": "symplectic Euler (WCSPH), one force evaluation per step",
                "dt_s": r["dt_s"], "precision": r.get("precision"),
                "threads": "OpenMP (OMP_NUM_THREADS)",
            }
        else:
            sch = r.get("scheme", {})
            out[code] = {
                "version": r.get("version"),
                "geometry": "PySPH's dam_break_3d (SPHERIC benchmark 2): column 1.228 x 1 x "
                            "0.55 m in a 3.22 x 1 x 1 m tank with an obstacle",
                "spacing_m": r.get("dx_m"),
                "argv": r.get("argv"),
                "kernel": r.get("kernel"),
                "support_in_spacings": r.get("support_in_spacings"),
                "neighbours_per_fluid_particle": r.get("neighbours_per_fluid_particle"),
                "density": "continuity equation (not summation)",
                "eos": r.get("eos"),
                "sound_speed_m_per_s": r.get("sound_speed_m_per_s"),
                "pressure_force": "Monaghan momentum equation with artificial viscosity "
                                  f"alpha = {sch.get('alpha')}, beta = {sch.get('beta')}",
                "viscosity": "artificial only (no physical viscosity)",
                "walls": f"its dummy boundary particles ({r['wall_particles']}: "
                         f"{r.get('wall_particles_by_array')}), one layer, Tait pressure "
                         f"from the continuity density, hg_correction = "
                         f"{sch.get('hg_correction')}",
                "integrator": f"{sch.get('integrator')}: predictor-corrector, two force "
                              "evaluations per step (throughput is per full step)",
                "dt_s": r["dt_s"], "precision": r.get("precision"),
                "threads": "OpenMP (--openmp, OMP_NUM_THREADS)",
            }
    return out


def differences(st: dict, summaries: list[dict]) -> list[str]:
    """Plain statements of what differs between the measured set-ups."""
    out = []
    t, s, p = st.get("telesph", {}), st.get("pySPlisHSPlasH", {}), st.get("PySPH", {})
    measured = [c for c in ("pySPlisHSPlasH", "PySPH") if "kernel" in st.get(c, {})]

    def fluid_count(code: str) -> int | None:
        return next((x["fluid_particles"] for x in summaries
                     if x["code"] == code and x["status"] == "measured"), None)

    counts = {c: fluid_count(c) for c in WORKERS}
    out.append("fluid particles: " + ", ".join(f"{c} {n}" for c, n in counts.items()
                                               if n is not None))
    if "kernel" in t:
        out.append(f"kernel: telesph {t['kernel']}"
                   + "".join(f"; {c} {st[c]['kernel']}" for c in measured))
        out.append("support radius in fluid spacings: telesph "
                   + "/".join(f"{x:g}" for x in t["support_in_spacings"])
                   + "".join(f"; {c} {st[c]['support_in_spacings']:.3g}" for c in measured)
                   + " (SPlisHSPlasH's is fixed at 4 particle radii)")
        nb = [f"{x['name']} {x['median_fluid_neighbours']:.1f} fluid + "
              f"{x['median_wall_neighbours']:.1f} wall"
              for x in summaries if x["status"] == "measured"
              and x.get("median_fluid_neighbours") is not None and x["threads"] == 1]
        out.append("mean neighbours per fluid particle within the support (self excluded, "
                   "end of run): " + "; ".join(nb))
        out.append(f"EOS: telesph {t['eos']}"
                   + "".join(f"; {c} {st[c]['eos']}" for c in measured))
        out.append(f"density: telesph {t['density']}"
                   + "".join(f"; {c} {st[c]['density']}" for c in measured))
        out.append(f"walls: telesph {t['walls']['particles']} or {t['walls']['clamp']}"
                   + "".join(f"; {c} {st[c]['walls']}" for c in measured))
        out.append(f"viscosity: telesph {t['viscosity']}"
                   + "".join(f"; {c} {st[c]['viscosity']}" for c in measured))
        out.append(f"integrator: telesph {t['integrator']}"
                   + "".join(f"; {c} {st[c]['integrator']}" for c in measured))
        out.append("dt (s): " + ", ".join(f"{c} {st[c]['dt_s']:.5g}" for c in WORKERS
                                          if "dt_s" in st.get(c, {})))
        out.append("precision: " + ", ".join(f"{c} {st[c]['precision']}" for c in WORKERS
                                             if "precision" in st.get(c, {})))
        out.append(f"geometry: telesph {t['geometry']}"
                   + (f"; pySPlisHSPlasH {s['geometry']}" if "geometry" in s else "")
                   + (f"; PySPH {p['geometry']}, dx = {p['spacing_m']:.5g} m chosen for the "
                      "fluid count" if "geometry" in p else ""))
    return out


def plot(path: Path, data: dict) -> None:
    """Horizontal bars of the median throughput per configuration (min-max as error bars)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    configs = data["results"]["configs"]
    colours = {("telesph", "clamp"): "tab:blue", ("telesph", "particles"): "tab:orange",
               ("pySPlisHSPlasH", "akinci"): "tab:green",
               ("PySPH", "pysph_boundary_particles"): "tab:red"}
    fig, ax = plt.subplots(figsize=(8.5, 0.42 * len(configs) + 1.8), layout="constrained")
    ys = list(range(len(configs)))[::-1]
    top = max([c["max_particle_steps_per_s"] / 1e6 for c in configs
               if c["status"] == "measured"] or [1.0])
    for y, c in zip(ys, configs, strict=True):
        colour = colours.get((c["code"], c["walls"]), "tab:gray")
        if c["status"] != "measured":
            ax.text(0.01 * top, y, c["status"], va="center", fontsize=8, color="0.4")
            continue
        m = c["median_particle_steps_per_s"] / 1e6
        err = [[m - c["min_particle_steps_per_s"] / 1e6], [c["max_particle_steps_per_s"] / 1e6
                                                          - m]]
        hatch = "//" if c["code"] == "telesph" and c["support_in_spacings"] != MATCHED_SUPPORT \
            else ".." if c.get("precision_variant") else None
        ax.barh(y, m, xerr=err, capsize=3, color=colour, hatch=hatch, edgecolor="white")
        ax.text(m + err[1][0] + 0.01 * top, y, f"{m:.2f}", va="center", fontsize=8)
    ax.set_yticks(ys, [c["name"] for c in configs], fontsize=8)
    ax.set_xlabel("fluid particle-steps per second (millions)")
    ax.set_xlim(0, 1.15 * top)
    p = data["parameters"]
    reps = p["repeats"]
    counts = sorted({c["fluid_particles"] for c in configs if c["status"] == "measured"})
    fig.suptitle(f"3D dam break, {'/'.join(str(n) for n in counts)} fluid particles, "
                 f"{p['steps']} steps, fixed dt\nmedian of {reps} run{'s' if reps > 1 else ''}"
                 " in turns (bars: min-max)\nhatched: telesph at the paper's support 1.5 l, "
                 "dotted: float32, the rest at 2 l; PySPH: 2 force evaluations per step",
                 fontsize=9)
    fig.get_layout_engine().set(rect=(0.0, 0.04, 1.0, 0.96))  # room for the footer
    footer(fig, data)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=120)
    plt.close(fig)


def _fmt(value: float | None, width: int, digits: int) -> str:
    return f"{'n/a':>{width}}" if value is None else f"{value:>{width}.{digits}f}"


def table(data: dict) -> str:
    """The summary as a fixed-width text table (only numbers measured in this run)."""
    res = data["results"]
    w = max(len(c["name"]) for c in res["configs"]) + 2
    head = (f"{'configuration':<{w}}{'fluid':>7}{'wall':>7}{'nbrs':>6}{'Mpart-steps/s':>14}"
            f"{'(min-max)':>12}{'ms/step':>9}{'CPU/wall':>9}{'1st step s':>11}{'setup s':>9}"
            f"{'other cores':>12}")
    lines = [head, "-" * len(head)]
    for c in res["configs"]:
        if c["status"] != "measured":
            lines.append(f"{c['name']:<{w}}{c['status']}")
            continue
        spread = (f"{c['min_particle_steps_per_s'] / 1e6:.2f}-"
                  f"{c['max_particle_steps_per_s'] / 1e6:.2f}")
        lines.append(
            f"{c['name']:<{w}}{c['fluid_particles']:>7}{c['wall_particles']:>7}"
            f"{_fmt(c['median_fluid_neighbours'], 6, 1)}"
            f"{c['median_particle_steps_per_s'] / 1e6:>14.3f}{spread:>12}"
            f"{1e3 * c['median_s_per_step']:>9.2f}{c['median_cpu_utilisation']:>9.2f}"
            f"{c['median_first_step_s']:>11.3f}{c['median_setup_s']:>9.3f}"
            f"{_fmt(c['max_other_cores'], 12, 2)}")
    lines.append("")
    lines.append("telesph / reference (median throughput):")
    for r in res["ratios"]:
        per_eval = r.get("ratio_per_force_evaluation")
        lines.append(f"  {r['telesph']:<{w}} / {r['reference']:<{w}} "
                     + (f"{r['ratio']:6.2f}" if r["ratio"] is not None
                        else r["reference_status"])
                     + (f" (per force evaluation {per_eval:.2f})" if per_eval is not None
                        and per_eval != r["ratio"] else ""))
    lines.append("")
    lines.append(f"targets (telesph at support {MATCHED_SUPPORT:g} l, as the references):")
    for t in res["targets"]:
        verdict = ("PASS" if t["passed"] else "FAIL") if t["passed"] is not None \
            else t["status"]
        extra = (f" (at the paper's support {PAPER_SUPPORT:g} l: "
                 f"{t['ratio_at_paper_support']:.2f})"
                 if t.get("ratio_at_paper_support") is not None else "")
        if t.get("ratio_in_float32") is not None:
            extra += f" (telesph in float32: {t['ratio_in_float32']:.2f})"
        lines.append(f"  {t['target']}, {t['threads']} thread(s): "
                     + (f"{t['ratio']:.2f} -> " if t["ratio"] is not None else "")
                     + verdict + extra)
    sp = res.get("thread_speedup")
    if sp and sp["speed_up"] is not None:
        lines.append(f"  telesph boundary particles, {sp['threads'][0]} -> {sp['threads'][1]} "
                     f"threads: {sp['speed_up']:.2f} x -> "
                     f"{'PASS' if sp['passed'] else 'FAIL'} (>= {sp['goal']:g})")
    cold, warm = res["compile"], res["compile"]["warm_first_step_s_median"]
    lines.append("")
    lines.append(f"telesph first step, cold numba cache ({cold['config']}): "
                 f"{cold['cold_first_step_s']:.2f} s (setup {cold['cold_setup_s']:.2f} s, "
                 f"import {cold['cold_import_s']:.2f} s; other load "
                 f"{_fmt(cold['cold_other_cores'], 0, 2).strip()} cores); "
                 f"warm cache, median of all runs: {warm:.3f} s")
    pc = res.get("reference_compile", {}).get("PySPH")
    if pc:
        lines.append(f"PySPH set-up with an empty build cache (HOME): {pc['cold_setup_s']:.2f} s "
                     f"(other load {_fmt(pc['cold_other_cores'], 0, 2).strip()} cores); warm "
                     "median: see 'setup s'")
    lines.append("ms/step, CPU/wall, first step, setup: medians over repeats; nbrs: fluid "
                 "neighbours per fluid particle; other cores: the most CPU other processes "
                 "used during a repeat")
    busy = [c["name"] for c in res["configs"] if c["status"] == "measured"
            and c["max_other_cores"] is not None and c["max_other_cores"] > BUSY_CORES]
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


def _thread_name(t: int) -> str:
    return f"{t} thread{'s' if t > 1 else ''}"


def build_configs(geo: dict, probes: dict, mode: dict, thread_counts: list[int],
                  refs: dict) -> list[dict]:
    """Every configuration of the study: name, code, walls, threads, worker cfg and env."""
    def telesph(walls: str, t: int, support: float, kernel: str | None = None,
                precision: str | None = None) -> dict:
        name = (f"telesph {walls}, " + (f"{kernel.replace('_', ' ')}, " if kernel else "")
                + (f"{precision}, " if precision else ""))
        cfg = {"walls": walls, "threads": t, "spacing": geo["spacing"], "width": geo["width"],
               "tank": geo["tank"], "dt": probes[walls]["dt_s"], "steps": mode["steps"],
               "support_ratio": support, **({"kernel": kernel} if kernel else {}),
               **({"precision": precision} if precision else {})}
        return {"name": f"{name}support {support:g}l, {_thread_name(t)}", "code": "telesph",
                "walls": walls, "threads": t, "support": support, "kernel": kernel,
                "precision": precision, "cfg": cfg, "env": {}}

    # the defaults (the support SPlisHSPlasH has), then the paper's support and float32
    configs = [telesph(walls, t, MATCHED_SUPPORT) for walls in WALLS for t in thread_counts]
    configs += [telesph("particles", t, PAPER_SUPPORT) for t in thread_counts]
    configs += [telesph("particles", t, MATCHED_SUPPORT, precision="float32")
                for t in thread_counts]
    dt = probes["particles"]["dt_s"]
    preload = refs["pySPlisHSPlasH"].get("ld_preload")
    for t in thread_counts:
        configs.append({
            "name": f"pySPlisHSPlasH WCSPH akinci, support 2l, {_thread_name(t)}",
            "code": "pySPlisHSPlasH", "walls": "akinci", "threads": t,
            "support": MATCHED_SUPPORT,
            "cfg": {"spacing": geo["spacing"], "width": geo["width"], "tank": geo["tank"],
                    "cells": geo["cells"], "dt": dt, "steps": mode["steps"],
                    "warmup_steps": REF_WARMUP_STEPS, "threads": t,
                    "wall_gap": SPLASH_WALL_GAP,
                    "sound_speed": probes["particles"]["sound_speed_m_per_s"],
                    "viscosity": probes["particles"]["viscosity_m2_per_s"]},
            "env": splash_env(t, preload)})
    for hdx in (PYSPH_HDX, PYSPH_DEFAULT_HDX):
        for t in thread_counts:
            configs.append({
                "name": f"PySPH WCSPH dam_break_3d, support {2 * hdx:g}dx, {_thread_name(t)}",
                "code": "PySPH", "walls": "pysph_boundary_particles", "threads": t,
                "support": 2.0 * hdx,
                "cfg": {"target_fluid": probes["particles"]["fluid_particles"], "hdx": hdx,
                        "dt": dt, "steps": mode["steps"], "warmup_steps": REF_WARMUP_STEPS,
                        "threads": t},
                "env": {"OMP_NUM_THREADS": str(t)}})
    return configs


def run(out: Path, quick: bool) -> dict:
    """Measure, write ``OUT/throughput.json`` and ``OUT/throughput.png``; return the results."""
    import numba

    source_at_start = source_fingerprint()
    mode = MODES[bool(quick)]
    geo = geometry(mode["target_fluid"])
    all_threads = int(numba.config.NUMBA_NUM_THREADS)
    thread_counts = sorted({1, all_threads})
    retries = mode["busy_retries"]

    probes = {w: probe_scene(geo, w) for w in WALLS}
    fluid = probes[WALLS[0]]["fluid_particles"]
    if abs(fluid - mode["target_fluid"]) > mode["tolerance"] * mode["target_fluid"]:
        raise RuntimeError(f"{fluid} fluid particles, wanted {mode['target_fluid']} "
                           f"+- {100 * mode['tolerance']:.0f} %")
    refs = reference_status()
    for code, st in refs.items():
        print(f"{code}: " + (f"installed ({st['version']})" if st["installed"]
                             else "not installed (pip install '.[reference]')"), flush=True)
    if refs["pySPlisHSPlasH"]["installed"] and not refs["pySPlisHSPlasH"]["ld_preload"]:
        print(f"warning: no {GLDISPATCH} found; pySPlisHSPlasH may segfault on import")

    configs = build_configs(geo, probes, mode, thread_counts, refs)
    status = {c["name"]: ("not installed" if c["code"] in refs
                          and not refs[c["code"]]["installed"] else "measured")
              for c in configs}
    errors: dict[str, str] = {}

    parameters = {
        "scene": "scenes.dam_break(dim=3)",
        "spacing_m": geo["spacing"], "width_m": geo["width"], "tank_m": geo["tank"],
        "column_cells": [geo["cells"], geo["cells"], 2 * geo["cells"]],
        "target_fluid_particles": mode["target_fluid"], "tolerance": mode["tolerance"],
        "dt_safety": DT_SAFETY, "probes": probes,
        "steps": mode["steps"], "repeats": mode["repeats"],
        "warmup_steps": mode["warmup_steps"], "cold_steps": mode["cold_steps"],
        "reference_warmup_steps": REF_WARMUP_STEPS,
        "busy_cores": BUSY_CORES, "busy_retries": retries,
        "default_support": DEFAULT_SUPPORT, "paper_support": PAPER_SUPPORT,
        "matched_support": MATCHED_SUPPORT,
        "pysph_hdx": PYSPH_HDX,
        "targets": {"pySPlisHSPlasH": TARGET_SPLASH, "PySPH": TARGET_PYSPH,
                    "thread_speedup": TARGET_THREAD_SPEEDUP},
        "configs": {c["name"]: {"code": c["code"], "cfg": c["cfg"], "env": c["env"]}
                    for c in configs},
        "references": refs,
        "numba_num_threads": all_threads,
        # paths without the machine's folders (telesph.provenance.relative_to_repo)
        "numba_cache_dir": _recorded(os.environ.get("NUMBA_CACHE_DIR")),
        "python": relative_to_repo(sys.executable),
        "pythonpath": _recorded(os.environ.get("PYTHONPATH")),
    }

    # 1. Cold compile: an empty numba cache. The clamp config runs every kernel the
    #    particles config runs, plus the wall clamp.
    cold_c = next(c for c in configs if c["code"] == "telesph" and c["walls"] == "clamp"
                  and c["threads"] == all_threads and c["support"] == DEFAULT_SUPPORT)
    discarded = []
    for attempt in range(retries + 1):
        cold_dir = tempfile.mkdtemp(prefix="telesph-numba-cold-")
        try:
            cold = run_worker({**cold_c["cfg"], "steps": mode["cold_steps"]},
                              {"NUMBA_CACHE_DIR": cold_dir}, module=WORKERS["telesph"])
        finally:
            shutil.rmtree(cold_dir, ignore_errors=True)
        cold.update(role="cold", config=cold_c["name"], attempt=attempt)
        if not _redo_busy(cold, attempt, f"cold compile ({cold_c['name']}, empty "
                          "NUMBA_CACHE_DIR)", f"first step {cold['first_step_s']:.2f} s",
                          discarded, retries):
            break

    # 2. Warm-up: fill the caches (recompiles here if the sources changed); a reference
    #    code that fails here is recorded as failed and left out of the timed runs.
    warmups, ref_cold = [], {}

    def reference_failed(c: dict, exc: WorkerError) -> None:
        for other in configs:
            if other["code"] == c["code"]:
                status[other["name"]] = "failed"
        errors[c["code"]] = str(exc)[-3000:]
        print(f"  {c['code']} failed, left out: {str(exc).splitlines()[0]}", flush=True)

    if mode["reference_cold"] and status.get(next(c["name"] for c in configs
                                                  if c["code"] == "PySPH")) == "measured":
        c = next(c for c in configs if c["code"] == "PySPH" and c["threads"] == all_threads)
        for attempt in range(retries + 1):
            home = tempfile.mkdtemp(prefix="telesph-pysph-home-")
            try:
                r = run_worker({**c["cfg"], "steps": mode["cold_steps"]},
                               {**c["env"], "HOME": home}, module=WORKERS["PySPH"],
                               base_env=_base_env(c))
            except WorkerError as exc:
                reference_failed(c, exc)
                break
            finally:
                shutil.rmtree(home, ignore_errors=True)
            r.update(role="cold", config=c["name"], attempt=attempt)
            ref_cold["PySPH"] = r
            if not _redo_busy(r, attempt, f"cold build ({c['name']}, empty HOME)",
                              f"setup {r['setup_s']:.2f} s", discarded, retries):
                break
    warmed: set[tuple] = set()
    for c in configs:
        key = (c["code"], c["walls"])
        if key in warmed or status[c["name"]] != "measured":
            continue
        warmed.add(key)
        print(f"warm-up run ({c['name']}) ...", flush=True)
        cfg = {**c["cfg"], "steps": mode["warmup_steps"]}
        try:
            r = run_worker(cfg, c["env"], module=WORKERS[c["code"]], base_env=_base_env(c))
        except WorkerError as exc:
            if c["code"] == "telesph":
                raise
            reference_failed(c, exc)
            continue
        r.update(role="warmup", config=c["name"])
        warmups.append(r)
        if c["code"] == "PySPH":  # the spacing it chose for the fluid count: keep it
            for other in configs:
                if other["code"] == "PySPH" and other["cfg"]["hdx"] == c["cfg"]["hdx"]:
                    other["cfg"]["dx"] = r["dx_m"]
                    parameters["configs"][other["name"]]["cfg"] = other["cfg"]
            print(f"  PySPH dx = {r['dx_m']} m: {r['fluid_particles']} fluid particles",
                  flush=True)

    # 3. The measurement, configurations in turns.
    #    A busy run is redone (see _redo_busy), at most ``retries`` times.
    runs = []
    for rep in range(mode["repeats"]):
        for c in configs:
            if status[c["name"]] != "measured":
                continue
            for attempt in range(retries + 1):
                try:
                    r = run_worker(c["cfg"], c["env"], module=WORKERS[c["code"]],
                                   base_env=_base_env(c))
                except WorkerError as exc:
                    if c["code"] == "telesph":
                        raise
                    reference_failed(c, exc)
                    r = None
                    break
                r.update(role="timed", config=c["name"], repeat=rep, attempt=attempt)
                what = (f"{r['particle_steps_per_s'] / 1e6:8.3f} M particle-steps/s  "
                        f"({r['timed_s']:.2f} s for {r['steps']} steps)")
                if not _redo_busy(r, attempt, f"repeat {rep + 1}/{mode['repeats']}  "
                                  f"{c['name']:<52}", what, discarded, retries):
                    break
            if r is not None:
                runs.append(r)

    summaries = []
    for c in configs:
        mine = [r for r in runs if r["config"] == c["name"]]
        if status[c["name"]] == "measured" and mine:
            summaries.append(summarise(c, mine))
        else:
            summaries.append({**_base_entry(c), "status": status[c["name"]],
                              "median_particle_steps_per_s": None,
                              "error": errors.get(c["code"])})
    for s in summaries:
        if s["code"] == "telesph" and s["fluid_particles"] != probes[s["walls"]][
                "fluid_particles"]:
            raise RuntimeError(f"{s['name']}: worker built {s['fluid_particles']} fluid "
                               "particles, the parent scene had "
                               f"{probes[s['walls']]['fluid_particles']}")
    telesph_runs = [r for r in runs if r["config"] in
                    {c["name"] for c in configs if c["code"] == "telesph"}]
    compile_info = {
        "config": cold_c["name"],
        "cold_first_step_s": cold["first_step_s"],
        "cold_setup_s": cold["setup_s"],
        "cold_import_s": cold["import_s"],
        "cold_process_s": cold["process_s"],
        "cold_other_cores": cold["other_cores"],
        "warm_first_step_s_median": statistics.median(r["first_step_s"] for r in telesph_runs),
        "warm_first_step_s_min": min(r["first_step_s"] for r in telesph_runs),
        "warm_first_step_s_max": max(r["first_step_s"] for r in telesph_runs),
        "warmup_first_step_s": {r["config"]: r["first_step_s"] for r in warmups},
    }
    reference_compile = {code: {"config": r["config"], "cold_setup_s": r["setup_s"],
                                "cold_first_step_s": r["first_step_s"],
                                "cold_import_s": r["import_s"],
                                "cold_process_s": r["process_s"],
                                "cold_other_cores": r["other_cores"]}
                         for code, r in ref_cold.items()}
    rat = ratios(summaries)
    st = setups(summaries, runs, probes, geo)
    data = {
        **metadata(NAME, thread_counts, parameters, quick, source_at_start),
        "results": {"configs": summaries, "ratios": rat,
                    "targets": targets(rat, thread_counts),
                    "thread_speedup": thread_speedup(summaries, thread_counts),
                    "setups": st, "differences": differences(st, summaries),
                    "compile": compile_info, "reference_compile": reference_compile,
                    "reference_errors": errors,
                    "discarded_busy_runs": len(discarded),
                    "runs": [cold, *ref_cold.values(), *warmups, *runs, *discarded]},
    }
    json_path = write_json(out / f"{NAME}.json", data)
    png_path = out / f"{NAME}.png"
    plot(png_path, data)
    print(table(data))
    for s in summaries:
        for w in s.get("warnings", []):
            print(f"warning ({s['name']}): {w}")
    print(f"wrote {json_path}\nwrote {png_path}")
    return data
