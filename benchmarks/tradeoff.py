"""Speed-accuracy trade-off: error against wall time over the knobs users turn.

Three problems, each a run of its validation case's own scene and measured
by the case's own reading of the run directory (no new physics here):

- ``hydrostatic``: :func:`validation.hydrostatic.scene` and
  :func:`~validation.hydrostatic.measure_run`, the 2D column (1 m deep, 1 m
  wide), relative L2 error of the time-averaged pressure against
  rho0 g (H - z) below the surface layer;
- ``archimedes``: :func:`validation.archimedes.scene` (part b) and
  :func:`~validation.archimedes.floating_draft`, the free 2D box of specific
  gravity 0.5 (2 bh x bh, paper units), error |draft / (0.5 bh) - 1| of the
  draft averaged over the case's window;
- ``damped_spring``: :func:`validation.damped_spring.scene`,
  :func:`~validation.damped_spring.measure_run` and
  :func:`~validation.damped_spring.energy_error`, one mass on a spring-damper
  (zeta = 0.1, 5 periods), error max |E - E_exact| / E0.

Knobs, one at a time around a centre (every other key at the centre's value):
the validation case's own setup where it has one (``validated``: the
column's boundary particles, Tait EOS, consistent force, cubic spline at
2 l; the box's tank with volume summation), else the shipped default.
resolution (the column's spacing; the box height in fluid spacings, the tank
growing with it; none for the spring, which has no spatial resolution),
``solver.cfl`` (for the spring, whose case steps a fixed dt, the dt is the
solver's own CFL estimate at rest for that factor), ``solver.support_ratio``,
``material.eos`` and ``solver.precision`` (kernel support and EOS do not act
on the fluid-less spring, so it sweeps cfl and precision only). Plus the
presets ``default`` (the scene schema's shipped defaults) and ``paper`` (the
paper's choices, :data:`PAPER`), marked on the plot with ``validated``.
Every point runs at one thread (``solver.threads = 1``).

How the keys reach the scenes: a point's keys are the ``sets`` override of
the case's ``scene(quick, ...)`` (``--set``'s own parsing and validation,
:func:`validation.runs.with_sets`); the scene runs through
``telesph.runner.Run`` into ``OUT/runs/tradeoff/PROBLEM/POINT`` and the case
measures that run directory. Wall time is the run's own record of its
stepping: the sum of ``stage_seconds`` in its run.json (scene set-up, the
frames and diagnostics it writes and the measurement are left out; run.json's
``wall_s`` is the run loop with its outputs), after a warm-up of each code
path (problem, precision, EOS, kernel, pressure force, walls: 20 steps of a
run) in the worker process of its problem, so no point pays for numba's compilation or cache
loading; steps, particles and the last dt come from the run directory too,
the limit that set the last dt (``dt_limited_by``, not in the directory) from
the run's simulation as it ended. A point that diverges (run.json status
``diverged``) or passes the wall-time cap (an alarm that stops the run; its
``wall_s`` is then the time until the stop) is kept with its status and no
error. The errors are those of the cases' frame sampling (a frame every
0.01 s in the column's last 0.25 s, every 0.02 s for the box): until the
points ran through run directories they were sampled every 10 steps, so a
point's samples moved with its dt (its cfl, its resolution).

The Pareto front of a problem: the points that no other point beats in both
error and wall time. Writes ``tradeoff.json`` and ``tradeoff.png`` (one panel
per problem, error against wall time, log-log). ``--quick``: tiny sizes,
short runs, one value per knob besides the default: a smoke test.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

from refcodes.workers import run_worker
from telesph.profiles import PROFILES, SOURCES
from telesph.scene import Material, Solver, Walls

from .common import footer, metadata, source_fingerprint, write_json

KNOBS = ("resolution", "cfl", "support_ratio", "eos", "precision")
KNOB_KEYS = {"cfl": "solver.cfl", "support_ratio": "solver.support_ratio",
             "eos": "material.eos", "precision": "solver.precision"}
PRESET_KEYS = ("solver.kernel", "solver.support_ratio", "solver.pressure_force",
               "solver.density", "material.eos", "walls.model", "solver.cfl",
               "solver.precision")
_SECTIONS = {"solver": Solver(), "material": Material(), "walls": Walls()}
# The shipped defaults: whatever the scene schema gives a key nobody set.
DEFAULT = {k: getattr(_SECTIONS[k.split(".")[0]], k.split(".")[1]) for k in PRESET_KEYS}
# The paper's choices (docs/method.md), those of telesph.profiles' paper profile among
# the preset keys (its body keys are left out); the paper gives no time step and no precision.
PAPER = {k: v for k, v in PROFILES["paper"].items() if k in PRESET_KEYS}
PAPER_SOURCES = {
    **{k: SOURCES["paper"][k] for k in PAPER},
    "walls.model": SOURCES["paper"]["walls.model"] + "; only where the case has walls",
    "solver.cfl": "not given by the paper (docs/method.md 7.8): the default",
    "solver.precision": "not given by the paper: the default",
}
# The validation cases' own setups (validation/hydrostatic.py TARGET, validation/archimedes.py
# tank + volume summation, its better density formulation): the centres of the knob sweeps.
# The column's is h = 2 l, the case's setting when this study first ran; the study's
# support_ratio sweep is what moved the 2D case to 2.5 l.
VALIDATED_COLUMN = {"walls.model": "particles", "material.eos": "tait",
                    "solver.pressure_force": "consistent", "solver.kernel": "cubic_spline",
                    "solver.support_ratio": 2.0}
VALIDATED_BOX = {"walls.model": "particles", "solver.kernel": "cubic_spline",
                 "solver.support_ratio": 2.0, "solver.density": "volume"}
THREADS = 1
POINTS_WORKER = "validation.tradeoff_points"  # runs a problem's points (by module name)
WORKER_TIMEOUT_S = 6 * 3600.0
COLOURS = {"resolution": "C0", "cfl": "C1", "support_ratio": "C2", "eos": "C3",
           "precision": "C4"}


@dataclass
class Problem:
    """One problem: what it measures and what its knobs sweep (full, quick); its points run
    in :mod:`validation.tradeoff_points`, by name."""

    name: str
    error_metric: str
    short: str  # the error's name on the plot
    resolution_meaning: str | None
    resolution: tuple  # (full default, full others, quick default, quick others)
    values: dict  # knob -> (full values, quick values), the default excluded
    has_walls: bool
    not_applicable: dict = field(default_factory=dict)
    has_body: bool = True
    # the validation case's own setup, the centre of the knob sweeps (None: the default)
    validated: dict | None = None

    def default_resolution(self, quick: bool):
        return self.resolution[2 if quick else 0]

    def sweep(self, knob: str, quick: bool) -> tuple:
        if knob == "resolution":
            return self.resolution[3 if quick else 1]
        return self.values[knob][1 if quick else 0]


PROBLEMS = (
    Problem("hydrostatic",
            "relative L2 pressure error below the surface layer (validation.hydrostatic)",
            "L2 pressure error",
            "fluid spacing l (m); 2D column 1 m deep, t_end 3 s (quick 0.75 s)",
            (0.05, (0.1, 0.025, 0.0125), 0.1, (0.2,)),
            {"cfl": ((0.1, 0.2, 0.8, 1.0), (0.8,)),
             "support_ratio": ((1.25, 1.5, 2.5, 3.0), (1.5,)),
             "eos": (("linear",), ("linear",)), "precision": (("float32",), ("float32",))},
            has_walls=True, validated=VALIDATED_COLUMN, has_body=False),
    Problem("archimedes",
            "|draft / (0.5 box height) - 1| (validation.archimedes part b)",
            "|draft / (bh / 2) - 1|",
            "box height bh in fluid spacings (tank 8 bh x 3 bh deep); 45 s, window 22 s "
            "(quick 10 s, window 3 s)",
            (6.0, (4.0, 8.0, 12.0), 3.0, (2.0,)),
            {"cfl": ((0.1, 0.2, 0.8, 1.0), (0.8,)),
             "support_ratio": ((1.25, 1.5, 2.5, 3.0), (1.5,)),
             "eos": (("tait",), ("tait",)), "precision": (("float32",), ("float32",))},
            has_walls=True, validated=VALIDATED_BOX),
    Problem("damped_spring",
            "max |E - E_exact| / E0 over 5 periods, zeta 0.1 (validation.damped_spring)",
            "max |E - E_exact| / E0",
            None, (None, (), None, ()),
            {"cfl": ((0.1, 0.2, 0.8, 1.0), (0.8,)), "precision": (("float32",), ("float32",))},
            has_walls=False,
            not_applicable={"resolution": "one mass on one spring: no spatial resolution "
                                          "(its time resolution is the cfl knob)",
                            "support_ratio": "no fluid: the kernel support acts on nothing",
                            "eos": "no fluid: the equation of state acts on nothing"}),
)


# -- running -----------------------------------------------------------------

def _keys(problem: Problem, base: dict, knob: str | None = None, value=None) -> dict:
    """The scene keys of a point: ``base`` over the defaults, one knob changed, one thread."""
    sets = {**DEFAULT, **base}
    if not problem.has_walls:
        del sets["walls.model"]
    if knob in KNOB_KEYS:
        sets[KNOB_KEYS[knob]] = value
    if problem.has_body and sets.get("solver.density") == "mass":
        # the shipped L^dens needs volume summation; with mass summation a body takes the
        # best mass-summation model of the body-model study (docs/body_models.md)
        sets["body[0].ldens"] = "body_fluid"
    return {**sets, "solver.threads": THREADS}


def _run_points(problem: Problem, quick: bool, wall_cap_s: float, out: Path) -> dict:
    """Every point of ``problem``, run by its validation case in one worker process
    (:mod:`validation.tradeoff_points`: warm-ups, runs into ``out/PROBLEM/POINT``,
    measurement from the run directories); prints one line per point. Returns the
    worker's result: ``points`` and the ``setup`` of its problems."""
    cfg = {"problem": problem.name, "quick": quick, "out": str(out), "wall_cap_s": wall_cap_s,
           "error_metric": problem.error_metric,
           "points": [{"label": label, "sets": sets, "resolution": resolution}
                      for label, sets, resolution in _points(problem, quick)]}
    result = run_worker(cfg, module=POINTS_WORKER, timeout_s=WORKER_TIMEOUT_S)
    for point in result["points"]:
        err = "-" if point["error"] is None else f"{point['error']:.4g}"
        status = point["status"]
        print(f"  {problem.name:13s} {point['id']:28s} error {err:>10s}  "
              f"{point['wall_s']:8.3f} s stepping, {point['steps']:6d} steps, "
              f"{point['particles']:5d} particles"
              + ("" if status == "ok" else f"  [{status[:80]}]"), flush=True)
    return result


def pareto_front(points: list[dict]) -> list[int]:
    """Indices of the points that no other point beats in both error and wall time.

    q dominates p when it is no worse in either and better in one; points
    without an error (diverged, stopped) take no part. Sorted by wall time.
    """
    ok = [i for i, p in enumerate(points) if p["error"] is not None]

    def dominates(q: dict, p: dict) -> bool:
        return (q["error"] <= p["error"] and q["wall_s"] <= p["wall_s"]
                and (q["error"] < p["error"] or q["wall_s"] < p["wall_s"]))

    front = [i for i in ok if not any(dominates(points[j], points[i]) for j in ok)]
    return sorted(front, key=lambda i: (points[i]["wall_s"], points[i]["error"]))


def _points(problem: Problem, quick: bool) -> list[tuple[dict, dict, object]]:
    """(label, scene keys, resolution) of every point of ``problem``, the presets first."""
    res0 = problem.default_resolution(quick)
    out = [({"id": "default", "preset": "default", "knob": None, "value": None},
            _keys(problem, DEFAULT), res0),
           ({"id": "paper", "preset": "paper", "knob": None, "value": None},
            _keys(problem, PAPER), res0)]
    centre = problem.validated or DEFAULT
    if problem.validated:
        out.append(({"id": "validated", "preset": "validated", "knob": None, "value": None},
                    _keys(problem, centre), res0))
    for knob in KNOBS:
        if knob in problem.not_applicable:
            continue
        for value in problem.sweep(knob, quick):
            out.append(({"id": f"{knob}={value}", "preset": None, "knob": knob, "value": value},
                        _keys(problem, centre, knob, value),
                        value if knob == "resolution" else res0))
    return out


def _knob_table(problem: Problem, quick: bool) -> dict:
    """Per swept knob: its scene key, its default and the other values swept."""
    table = {}
    for knob in KNOBS:
        if knob not in problem.not_applicable:
            centre = {**DEFAULT, **(problem.validated or {})}
            default = (problem.default_resolution(quick) if knob == "resolution"
                       else centre[KNOB_KEYS[knob]])
            table[knob] = {"key": KNOB_KEYS.get(knob), "default": default,
                           "values": list(problem.sweep(knob, quick))}
    return table


def run(out: Path, quick: bool) -> dict:
    """Sweep every knob of every problem; write ``tradeoff.json`` and ``tradeoff.png`` (and
    a run directory per point under ``out/runs/tradeoff/PROBLEM``)."""
    src = source_fingerprint()
    # a point's wall-time cap: a safety net for a point that would run for hours, not a
    # budget; the quick one 60 s (20 s stopped 6 of 8 quick Archimedes points in a run beside
    # three other busy processes on 2 cores)
    wall_cap_s = 60.0 if quick else 240.0
    root = Path(out) / "runs" / "tradeoff"
    points, problems, setup = [], {}, {}
    t_start = time.perf_counter()
    for problem in PROBLEMS:
        result = _run_points(problem, quick, wall_cap_s, root)
        own, setup = result["points"], result["setup"]
        points += own
        front = pareto_front(own)
        problems[problem.name] = {
            "error_metric": problem.error_metric,
            "error_label": problem.short,
            "resolution": problem.resolution_meaning,
            "default_resolution": problem.default_resolution(quick),
            "knobs": _knob_table(problem, quick),
            "centre": "validated" if problem.validated else "default",
            "validated": problem.validated,
            "not_applicable": problem.not_applicable,
            "pareto_front": [own[i]["id"] for i in front]}
        print(f"  {problem.name}: Pareto front {', '.join(own[i]['id'] for i in front)}",
              flush=True)
    params = {"knobs": list(KNOBS), "knob_keys": KNOB_KEYS, "default": DEFAULT, "paper": PAPER,
              "paper_sources": PAPER_SOURCES, "threads": THREADS, "wall_cap_s": wall_cap_s,
              "spring": setup["spring"],
              "wall_time": "the run's stepping as its run.json records it (the sum of its "
                           "stage_seconds), after a warm-up of its code path in the worker process "
                           "of its problem (validation.tradeoff_points); "
                           "the run directories are under runs/tradeoff",
              "study_wall_s": time.perf_counter() - t_start}
    data = {**metadata("tradeoff", THREADS, params, quick, src),
            "results": {"problems": problems, "points": points}}
    write_json(out / "tradeoff.json", data)
    plot(out / "tradeoff.png", data)
    return data


def plot(path: Path, data: dict) -> None:
    """One panel per problem: error against stepping wall time, Pareto front, presets."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    res = data["results"]
    names = list(res["problems"])
    fig, axes = plt.subplots(1, len(names), figsize=(5.6 * len(names), 4.8), squeeze=False)
    for ax, name in zip(axes[0], names, strict=True):
        pts = [p for p in res["points"] if p["problem"] == name]
        ok = [p for p in pts if p["error"] is not None]
        floor = min((p["error"] for p in ok if p["error"] > 0), default=1e-12)
        def y(p, floor=floor):  # a zero error sits at the panel's floor
            return max(p["error"], 0.5 * floor)
        for knob in KNOBS:
            sel = [p for p in ok if p["knob"] == knob]
            if sel:
                ax.scatter([p["wall_s"] for p in sel], [y(p) for p in sel], s=28,
                           color=COLOURS[knob], label=knob, zorder=3)
                for p in sel:
                    ax.annotate(f"{p['value']}", (p["wall_s"], y(p)), fontsize=6,
                                xytext=(3, 3), textcoords="offset points", color=COLOURS[knob])
        front = [next(p for p in pts if p["id"] == i)
                 for i in res["problems"][name]["pareto_front"]]
        if front:  # each front point holds until the next, faster-to-better one
            xs = [p["wall_s"] for p in front]
            ys = [y(p) for p in front]
            ax.plot(xs + [max(p["wall_s"] for p in ok) * 1.3], ys + ys[-1:], "k-", lw=1,
                    drawstyle="steps-post", label="Pareto front", zorder=2)
            ax.scatter(xs, ys, s=70, facecolor="none", edgecolor="k", lw=0.8, zorder=2)
        for preset, marker, offset in (("default", "*", (6, -12)), ("paper", "D", (-30, 8)),
                                       ("validated", "s", (6, 6))):
            p = next((q for q in pts if q["preset"] == preset), None)
            if p is None or p["error"] is None:
                continue
            ax.scatter([p["wall_s"]], [y(p)], s=160 if marker == "*" else 70, marker=marker,
                       facecolor="none" if marker == "D" else "gold", edgecolor="k",
                       label=preset, zorder=4)
            ax.annotate(preset, (p["wall_s"], y(p)), fontsize=8, xytext=offset,
                        textcoords="offset points", weight="bold")
        failed = [p for p in pts if p["error"] is None]
        if failed:
            ax.text(0.02, 0.02, "no error (diverged or stopped): "
                    + ", ".join(p["id"] for p in failed), transform=ax.transAxes,
                    fontsize=7, color="C3")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set(xlabel="wall time, stepping (s, 1 thread)",
               ylabel=f"error: {res['problems'][name]['error_label']}", title=name)
        ax.legend(fontsize=7, loc="best")
    fig.tight_layout(rect=(0, 0.04, 1, 1))
    footer(fig, data)
    fig.savefig(path, dpi=110)
    plt.close(fig)

