"""The points of the speed-accuracy study (``python -m benchmarks tradeoff``), run here.

The study (:mod:`benchmarks.tradeoff`) chooses the points (a problem, its scene keys
and resolution); this worker runs them, each the scene of its validation case
(``scene(quick, ..., sets=keys)``) through ``telesph.runner.Run`` into its own run
directory, measured from that directory by the case (``measure_run``). One worker
process runs every point of one problem, so that each code path is warmed up once
(20 steps of a run) before the points that use it are timed:

    python -m validation.tradeoff_points '{"problem": "hydrostatic", "quick": true,
        "out": DIR, "wall_cap_s": 20, "error_metric": "...",
        "points": [{"label": {...}, "sets": {...}, "resolution": 0.1}, ...]}'

prints ``{"points": [...]}`` as its last line (:func:`refcodes.common.worker_main`). The
study and the cases share no import: the study starts this worker by its module name.
"""

from __future__ import annotations

import contextlib
import math
import signal
import sys
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

from refcodes.common import worker_main
from refcodes.workers import system_busy_cpu_s
from telesph import Simulation

from . import archimedes, damped_spring, hydrostatic
from .runs import execute, particle_count, run_info, steps_table, with_sets


class _Stop(Exception):
    """Raised by the wall-time alarm to end a run early."""


# Why a point the wall-time cap stopped has no error (its status: "stopped: " and this).
CAP_MESSAGE = "passed the wall-time cap of {:g} s"


@contextlib.contextmanager
def _wall_cap(seconds: float) -> Iterator[None]:
    """While inside, raise :class:`_Stop` once ``seconds`` of wall time have passed (SIGALRM,
    main thread); the run it stops is left as it was and the point keeps no error."""
    if not math.isfinite(seconds):
        yield
        return

    def alarm(signum, frame):
        raise _Stop(CAP_MESSAGE.format(seconds))

    previous = signal.signal(signal.SIGALRM, alarm)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0.0)
        signal.signal(signal.SIGALRM, previous)


def _no_walls(sets: dict) -> dict:
    """The keys without the walls' (the spring has none)."""
    return {k: v for k, v in sets.items() if k != "walls.model"}


def _hydrostatic_scene(sets: dict, resolution: float, quick: bool) -> tuple:
    # width 1 m and mirrored wall pressure: the case's comparison columns
    sc = hydrostatic.scene(quick, dim=2, spacing=resolution, t_end=0.75 if quick else 3.0,
                           width=1.0, wall_pressure="mirror", sets=sets)
    return sc, {}


def _hydrostatic(run_dir: Path, quick: bool) -> dict:
    r = hydrostatic.measure_run(run_dir)
    return {"error": r["l2_error"],
            "detail": {k: r[k] for k in ("H", "l2_error_interior", "slope_over_rho0_g",
                                         "ke_over_mgH", "mean_density_error")}}


def _archimedes_scene(sets: dict, resolution: float, quick: bool) -> tuple:
    return archimedes.scene(quick, part="b", density=sets["solver.density"], size=resolution,
                            sets=sets), {}


def _archimedes(run_dir: Path, quick: bool) -> dict:
    r = archimedes.floating_draft(run_dir, quick)
    return {"error": abs(r["ratio"] - 1.0),
            "detail": {"draft_ratio": r["ratio"], "tilt_deg": r["tilt_deg"]}}


SPRING_ZETA, SPRING_PERIODS = 0.1, 5


def spring_steps_per_period(sets: dict) -> dict:
    """Steps per period of the spring at the solver's CFL estimate for ``sets``."""
    keys = _no_walls(sets)
    probe = damped_spring.oscillator(1, SPRING_ZETA, "upwind", keys)  # period and damper
    scene = with_sets(damped_spring.chain_scene(1, probe["d"], probe["period"] / 200,
                                                "upwind"), keys)
    # the estimate at the oscillator's peak speed and acceleration, so dt never passes it
    omega = 2 * math.pi / probe["period"]
    amp = damped_spring.AMP * damped_spring.LB
    limits = Simulation(scene).ctx.clock.limits(omega * amp, omega**2 * amp)
    steps = max(1, math.ceil(probe["period"] / limits["dt"]))  # dt <= the estimate
    return {"steps_per_period": steps, "dt_s": probe["period"] / steps,
            "cfl_estimate_s": limits["dt"],
            "limited_by": min((v, n) for n, v in limits.items() if n != "dt")[1]}


def _spring_scene(sets: dict, resolution: float | None, quick: bool) -> tuple:
    plan = spring_steps_per_period(sets)
    sc = damped_spring.scene(quick, n_moving=1, zeta=SPRING_ZETA, periods=SPRING_PERIODS,
                             steps_per_period=plan["steps_per_period"], sets=_no_walls(sets))
    return sc, plan


def _spring(run_dir: Path, quick: bool) -> dict:
    return {"error": damped_spring.energy_error(damped_spring.measure_run(run_dir)),
            "detail": {}}


def _spring_execute(sc, out: Path, params: dict, steps: int | None, after):
    return damped_spring.execute(sc, out, params, steps=steps, require=False, after=after)


def _execute(sc, out: Path, params: dict, steps: int | None, after):
    return execute(sc, out, case="tradeoff", params=params, steps=steps, require=False,
                   after=after)


def _last_limits(sim) -> dict:
    """The CFL limits (s) of a simulation's last step, at its max speed and acceleration."""
    clock = sim.ctx.clock
    return clock.limits(clock.v_max, clock.a_max)


@dataclass
class RunProblem:
    """How a problem's point runs: its case's scene, run and measurement."""

    name: str
    # (keys, resolution, quick) -> (the case's scene with the keys, detail known before it runs)
    scene: Callable[[dict, float | None, bool], tuple]
    # (run directory, quick) -> {"error": ..., "detail": {...}}, from the run directory only
    measure: Callable[[Path, bool], dict]
    warm_resolution: float | None  # the coarsest: the warm-up runs it for a few steps
    # (scene, run directory, params, steps, after) -> RunResult: runs it as its case does
    execute: Callable = _execute


PROBLEMS = {p.name: p for p in (
    RunProblem("hydrostatic", _hydrostatic_scene, _hydrostatic, warm_resolution=0.2),
    RunProblem("archimedes", _archimedes_scene, _archimedes, warm_resolution=2.0),
    RunProblem("damped_spring", _spring_scene, _spring, warm_resolution=None,
               execute=_spring_execute),
)}


def _signature(problem: RunProblem, sets: dict) -> tuple:
    """What selects compiled code: a new signature needs a warm-up."""
    return (problem.name, sets["solver.precision"], sets["material.eos"],
            sets["solver.kernel"], sets["solver.pressure_force"], sets.get("walls.model"),
            sets["solver.density"])


def _run(problem: RunProblem, sets: dict, resolution, quick: bool, out: Path, wall_cap_s: float,
         steps: int | None = None) -> tuple[dict, dict, str]:
    """Run one point's scene into ``out`` and measure it there: (result, the CFL limits of
    its last step (none when it was stopped), status)."""
    sc, plan = problem.scene(sets, resolution, quick)
    params = {"problem": problem.name, "resolution": resolution, "sets": sets}
    status = "ok"
    result: dict = {"error": None, "detail": dict(plan)}
    limits: dict = {}
    try:
        with _wall_cap(wall_cap_s):
            run = problem.execute(sc, out, params, steps,
                                  lambda sim: limits.update(_last_limits(sim)))
    except _Stop as err:
        status = f"stopped: {err}"
    else:
        if run.status != "completed":
            status = f"{run.status}: {run.error}"
        elif steps is None:
            measured = problem.measure(out, quick)
            result = {"error": measured["error"], "detail": {**plan, **measured["detail"]}}
    if status == "ok" and steps is None and not (
            result["error"] is not None and math.isfinite(result["error"])):
        status = "non-finite error"
        result["error"] = None
    return result, limits, status


def measure_point(problem: RunProblem, quick: bool, warmed: set, label: dict, sets: dict,
                  resolution, wall_cap_s: float, out: Path, error_metric: str) -> dict:
    """Warm up the point's code path if new (20 steps of a run), then run it into
    ``out/PROBLEM/POINT`` and read its error and timing from there; one point dict."""
    sig = _signature(problem, sets)
    if sig not in warmed:
        _run(problem, sets, problem.warm_resolution, True, out / problem.name / "_warm-up",
             math.inf, steps=20)
        warmed.add(sig)
    run_dir = out / problem.name / label["id"]
    busy0, cpu0, t0 = system_busy_cpu_s(), time.process_time(), time.perf_counter()
    result, limits, status = _run(problem, sets, resolution, quick, run_dir, wall_cap_s)
    elapsed = time.perf_counter() - t0
    busy1, cpu1 = system_busy_cpu_s(), time.process_time()
    other = (None if busy0 is None or busy1 is None or elapsed <= 0
             else max(0.0, (busy1 - busy0 - (cpu1 - cpu0)) / elapsed))
    info = run_info(run_dir)  # a stopped run's still says "running", with its start
    stopped = status.startswith("stopped")
    rows = steps_table(run_dir)
    point = {"problem": problem.name, **label, "resolution": resolution,
             "set": {k: v for k, v in sets.items()}, "error_metric": error_metric,
             "error": result["error"], "status": status,
             # stepping as the run recorded it (a stopped run recorded none: until the stop)
             "wall_s": elapsed if stopped else sum(info["stage_seconds"].values()),
             "wall_total_s": elapsed, "other_cores_busy": other,
             "steps": int(rows["step"][-1]) if stopped and len(rows["step"]) else info["steps"],
             "particles": particle_count(run_dir),
             "fluid_particles": int(info["particles"]["fluid"]),
             "dt_last_s": float(rows["dt"][-1]) if len(rows["dt"]) else None,
             "dt_limited_by": (min((v, n) for n, v in limits.items() if n != "dt")[1]
                               if limits else None),
             "detail": result["detail"]}
    return point


def run_points(cfg: dict) -> dict:
    """Every point of ``cfg["points"]`` of one problem, in order: ``{"points": [...],
    "setup": {...}}`` (the setup: the constants of the problems, for the study's record)."""
    problem = PROBLEMS[cfg["problem"]]
    warmed: set = set()
    out = Path(cfg["out"])
    wall_cap_s = float(cfg["wall_cap_s"])
    points = [measure_point(problem, bool(cfg["quick"]), warmed, p["label"], p["sets"],
                            p["resolution"], wall_cap_s, out, cfg["error_metric"])
              for p in cfg["points"]]
    return {"points": points,
            "setup": {"spring": {"zeta": SPRING_ZETA, "periods": SPRING_PERIODS}}}


if __name__ == "__main__":
    sys.exit(worker_main(run_points, sys.argv[1:], __doc__))
