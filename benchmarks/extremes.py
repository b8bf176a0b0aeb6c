"""Stability at the extremes: does every run end finite, or stop with the divergence error?

Base case: ``benchmarks/scenes/extremes_box.toml`` (a small telescopic box
dropped into a pool), mapped with each body model of :data:`MODELS`: the
body defaults (L^dens ``rest_volume_hybrid``, no body-body pressure, the
body-model study's choice, docs/body_models.md) and ``rest_volume`` L^dens
with body-body pressure (the telescopic-box scenes' model until that study,
which runs away for heavy bodies). One key at a time is moved from the base: the spring
coefficient k over four decades, the damper d and the viscosity from zero to
very high, the specific gravity from 0.1 to 10, and the peak stretch from 1
to 5 (a strain actuation that expands the box to that size, ramped over a
second; nominal, the springs' equilibrium stretch). Every case runs with the
adaptive dt and with fixed dt = 0.25, 0.5, 1, 2 and 4 times the case's CFL
estimate at t = 0 (``Simulation.dt_estimate``: sound speed, viscosity, |g|,
springs and dampers), through :func:`telesph.sweep.run_sweep` (zipped, one
process per core).

Every run must end one of two ways: completed with a finite state, or
stopped by the divergence error (which leaves a finite last good state).
Targets, per model: no run ends otherwise (``silent`` or ``failed``), and the
adaptive dt completes every case that some fixed dt below the estimate
completes. Writes ``extremes.json`` (provenance, every run, the targets per
model) and ``extremes.png`` (one map per model: cases x dt, coloured by
outcome), with a sweep folder per model ``extremes_sweep_<model>/``
(``sweep.csv``; run directories not committed). ``--quick``: two cases,
three dt, 0.3 s, both models.
"""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from telesph import scenefile  # noqa: E402
from telesph.simulation import Simulation  # noqa: E402
from telesph.sweep import run_sweep  # noqa: E402

from .common import (  # noqa: E402
    footer,
    metadata,
    relative_to_repo,
    source_fingerprint,
    write_json,
)

SCENE = Path(__file__).resolve().parent / "scenes" / "extremes_box.toml"
BASE = {"body[0].k": 1e5, "body[0].d": 500.0, "material.viscosity": 0.1,
        "body[0].specific_gravity": 0.7, "stretch": 1.0}
CASES = ([("body[0].k", v) for v in (1e3, 1e4, 1e6, 1e7)]
         + [("body[0].d", v) for v in (0.0, 5e4)]
         + [("material.viscosity", v) for v in (0.0, 10.0)]
         + [("body[0].specific_gravity", v) for v in (0.1, 0.3, 1.0, 3.0, 10.0)]
         + [("stretch", v) for v in (2.0, 3.0, 5.0)])
FACTORS = (0.25, 0.5, 1.0, 2.0, 4.0)
QUICK_CASES = [("stretch", 5.0)]
QUICK_FACTORS = (0.5, 4.0)
# body model name -> (description, the --set items that select it on the base scene)
MODELS = {
    "defaults": ("body defaults: L^dens rest_volume_hybrid, no body-body pressure", ()),
    "rest_volume": ("rest-volume L^dens + body-body pressure (the telescopic box's until "
                    "the body-model study)",
                    ("body[0].ldens='rest_volume'", "body[0].body_pressure=true")),
}
OUTCOME_COLOURS = {"completed": "#4caf50", "diverged": "#ff9800", "silent": "#d32f2f",
                   "failed": "#616161"}


def case_sets(case: dict) -> list[str]:
    """The ``--set`` items of a case (stretch s: strain -(s - 1) ramped from 1 s to 2 s)."""
    sets = [f"{k}={v!r}" for k, v in case.items() if k != "stretch"]
    sets.append(f"actuation[0].forces=[0.0, 0.0, {-(case['stretch'] - 1.0)!r}]")
    return sets


def cfl_estimate(case: dict, model: str, model_sets=None) -> float:
    """The CFL time step of the case at t = 0 with a body model of :data:`MODELS` (or the
    ``--set`` items ``model_sets``), s."""
    sets = [*(MODELS[model][1] if model_sets is None else model_sets), *case_sets(case)]
    return Simulation(scenefile.load(str(SCENE), sets)).dt_estimate()


def label(key: str, value: float) -> str:
    name = {"body[0].k": "k (N/m)", "body[0].d": "d (N s/m)", "material.viscosity": "nu (m2/s)",
            "body[0].specific_gravity": "specific gravity", "stretch": "peak stretch"}[key]
    return f"{name} = {value:g}"


def outcome(row: dict) -> str:
    """completed / diverged (stopped by the error, finite) / silent (non-finite) / failed."""
    finite = row.get("finite_state") == 1.0 and row.get("finite_diagnostics") == 1.0
    if row["status"] in ("completed", "diverged"):
        return row["status"] if finite else "silent"
    return "failed"


def run(out: Path, quick: bool) -> dict:
    """Run the map of every body model; returns the results written to ``extremes.json``."""
    src = source_fingerprint()
    factors = QUICK_FACTORS if quick else FACTORS
    t_end = 0.3 if quick else None
    points, targets, folders, threads = [], {}, {}, None
    for model in MODELS:
        mine, folder, threads = run_model(model, out, quick, factors, t_end)
        points += mine
        folders[model] = relative_to_repo(folder, out)
        targets[model] = check(mine)
    results = {"points": points, "targets": targets,
               "models": {m: {"description": d, "sets": list(s)} for m, (d, s) in MODELS.items()}}
    params = {"scene": str(SCENE.relative_to(SCENE.parents[2])), "base": BASE,
              "dt_factors": list(factors), "t_end": t_end or "scene's (3 s)",
              "sweep_folders": folders}
    data = {**metadata("extremes", threads, params, quick, src), "results": results}
    write_json(Path(out) / "extremes.json", data)
    plot(points, factors, Path(out) / "extremes.png", data)
    for model, model_targets in targets.items():
        for name, t in model_targets.items():
            print(f"{model}: {name}: {'pass' if t['passed'] else 'FAIL'} ({t['detail']})")
    return results


def run_model(model: str, out: Path, quick: bool, factors, t_end, sets=None, skip=()
              ) -> tuple[list, Path, int]:
    """Every case x dt of one body model through one sweep: (points, sweep folder, threads).

    ``sets``: the model's ``--set`` items (default ``MODELS[model]``'s; another study names
    its own models this way); ``skip``: (key, value) cases to leave out.
    """
    sets = MODELS[model][1] if sets is None else tuple(sets)
    cases = [(None, None)] + [c for c in (QUICK_CASES if quick else CASES) if c not in skip]
    points, grid = [], {k: [] for k in (*BASE, "solver.dt")}
    for key, value in cases:
        case = dict(BASE) if key is None else {**BASE, key: value}
        est = cfl_estimate(case, model, sets)
        for factor in (None, *factors):
            dt = 0.0 if factor is None else factor * est
            for k in BASE:
                grid[k].append(case[k])
            grid["solver.dt"].append(dt)
            points.append({"model": model, "case": "base" if key is None else label(key, value),
                           "key": key, "value": value, "dt_factor": factor,
                           "dt": dt, "cfl_estimate": est})
    # "stretch" is not a scene key: turn it into the actuation's forces
    stretch = grid.pop("stretch")
    grid["actuation[0].forces"] = [[0.0, 0.0, -(s - 1.0)] for s in stretch]
    folder = Path(out) / f"extremes_sweep_{model}{'_quick' if quick else ''}"
    if folder.exists():
        shutil.rmtree(folder)
    res = run_sweep(str(SCENE), grid, folder, sets=("solver.force_dt=true", *sets),
                    zipped=True, t_end=t_end, metrics=("cost", "state", "energy"))
    for p, row in zip(points, res.rows, strict=True):
        p.update(status=row["status"], outcome=outcome(row), error=row["error"],
                 t_reached=row.get("t_reached"), steps=row.get("steps"),
                 wall_s=row.get("wall_s"), kinetic_peak=row.get("kinetic_peak"),
                 variant=row["variant"])
    threads = json.loads((folder / "sweep.json").read_text())["threads_per_run"]
    return points, folder, threads


def kinetic_ratio(p: dict, points: list[dict]) -> float:
    """Peak kinetic energy of a run over the base case's at the same dt factor (NaN if unknown)."""
    base = next((q for q in points if q["case"] == "base" and q["dt_factor"] == p["dt_factor"]),
                None)
    try:
        return float(p["kinetic_peak"]) / float(base["kinetic_peak"])
    except (KeyError, TypeError, ValueError, ZeroDivisionError):
        return math.nan


def check(points: list[dict]) -> dict:
    """The two targets, with the runs that miss them.

    A miss names the peak kinetic energy of the fixed-dt runs that completed, over the
    base case's: a completed run can still have run away (at specific gravity 3 the
    body-body pressure of the rest-volume L^dens pumps energy in at every dt, and
    whether a run passes the speed bound before t_end is chance).
    """
    bad = [p for p in points if p["outcome"] in ("silent", "failed")]
    misses, notes = [], []
    for case in dict.fromkeys(p["case"] for p in points):
        mine = [p for p in points if p["case"] == case]
        adaptive = next(p for p in mine if p["dt_factor"] is None)
        below = [p for p in mine if p["dt_factor"] is not None and p["dt_factor"] < 1.0
                 and p["outcome"] == "completed"]
        if below and adaptive["outcome"] != "completed":
            misses.append(case)
            notes.append(case + " (completed at " + ", ".join(
                f"{p['dt_factor']:g} x CFL, peak kinetic energy {kinetic_ratio(p, points):.3g}"
                " x the base's" for p in below) + ")")
    counts = {o: sum(p["outcome"] == o for p in points) for o in OUTCOME_COLOURS}
    return {
        "every_run_finite_or_stopped": {
            "passed": not bad, "runs": len(points), "outcomes": counts,
            "detail": f"{len(points)} runs: " + ", ".join(f"{n} {o}" for o, n in counts.items())
                      + ("" if not bad else "; not allowed: " + "; ".join(
                          f"{p['case']} dt x{p['dt_factor']}: {p['outcome']}" for p in bad))},
        "adaptive_completes_what_fixed_below_estimate_completes": {
            "passed": not misses, "cases_missed": misses,
            "detail": "every case" if not misses else "missed: " + "; ".join(notes)},
    }


def plot(points: list[dict], factors, path: Path, data: dict) -> None:
    """The stability maps, one panel per body model: a row per case, a column per dt."""
    models = list(dict.fromkeys(p["model"] for p in points))
    cases = list(dict.fromkeys(p["case"] for p in points))
    cols = [None, *factors]
    fig, axes = plt.subplots(1, len(models), squeeze=False,
                             figsize=(1.0 + (1.2 + 1.3 * len(cols)) * len(models),
                                      1.2 + 0.38 * len(cases)))
    for ax, model in zip(axes[0], models, strict=True):
        _map(ax, [p for p in points if p["model"] == model], cases, cols)
        ax.set_title(MODELS[model][0], fontsize=9)
    for ax in axes[0][1:]:
        ax.set_yticks([])
    handles = [plt.Rectangle((0, 0), 1, 1, color=c) for c in OUTCOME_COLOURS.values()]
    fig.legend(handles, ["completed, finite", "stopped by the divergence error",
                         "non-finite, not stopped", "failed otherwise"], fontsize=7,
               loc="lower center", ncol=4, bbox_to_anchor=(0.5, 0.04))
    fig.suptitle("extremes: outcome of every run (fixed dt as a multiple of the CFL estimate "
                 "at t = 0)", fontsize=10)
    fig.tight_layout(rect=(0, 0.09, 1, 1))
    footer(fig, data)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _map(ax, points: list[dict], cases: list[str], cols: list) -> None:
    """One model's map on ``ax``: a coloured cell per (case, dt) with its end."""
    for i, case in enumerate(cases):
        for j, f in enumerate(cols):
            p = next(q for q in points if q["case"] == case and q["dt_factor"] == f)
            ax.add_patch(plt.Rectangle((j, i), 0.95, 0.9, color=OUTCOME_COLOURS[p["outcome"]]))
            text = ("done" if p["outcome"] == "completed"
                    else f"stop t={p['t_reached']:.2g}" if p["outcome"] == "diverged"
                    else p["outcome"])
            ax.text(j + 0.47, i + 0.45, text, ha="center", va="center", fontsize=7)
    ax.set_xlim(0, len(cols))
    ax.set_ylim(len(cases), 0)
    ax.set_xticks(np.arange(len(cols)) + 0.47,
                  ["adaptive"] + [f"{f:g} x" for f in cols[1:]], fontsize=8)
    ax.set_yticks(np.arange(len(cases)) + 0.45, cases, fontsize=8)
    ax.tick_params(length=0)
    for sp in ax.spines.values():
        sp.set_visible(False)
