"""Case 1: a water column at rest, pressure against rho0 g (H - z).

A column 1 m deep fills a walled tank (1 m wide in 2D, 0.5 m x 0.5 m in 3D,
:data:`WIDTH`) and settles under gravity. H is the measured free-surface
height (the median over columns of the highest particle, plus half a
spacing). Reported in 2D for each wall model (the paper's clamp, boundary
particles), each equation of state (linear, Tait) and each pressure-force
form (the paper's, which needs about twice the pressure, and the consistent
one), with the cubic spline at h = 2.5 l (:data:`RATIO`), plus the paper's
own preset (poly6/spiky at 1.5 l, clamp walls, linear EOS, its force form):
the relative L2 pressure error below the surface layer (one support radius),
the density variation, and whether the column settled (kinetic energy under
1e-4 m g H).

Target (checked): boundary particles whose pressure is extrapolated from
the fluid (``walls.pressure = "extrapolated"``, :data:`WALL_PRESSURE`; the
combinations above use the mirrored one) + Tait + consistent force, error at
most 3 % and settled, in 2D (at the finest of three spacings, 0.05, 0.025
and 0.0125 m) and 3D (at the finer of 0.05 and 0.025 m); the coarser
spacings are reported in the check's note, and the target at the other
support radius is run for comparison.

Each run (:func:`runs`; its scene :func:`scene`) goes through
``telesph.runner.Run`` into ``DIR/runs/hydrostatic/NAME`` and is measured from
that run directory alone (:func:`measure_run`): the pressure is the mean over
the frames of the last :data:`WINDOW` (one every :data:`FRAME_INTERVAL`),
positions and density those of the last frame (the final state), the kinetic
energy the last row of ``diagnostics.csv``.
"""

from __future__ import annotations

import itertools
import sys
from pathlib import Path

import numpy as np

from telesph import Scene, scenes
from telesph.provenance import relative_to_repo

from .common import at_most
from .quick_tolerances import tolerance as quick_tolerance
from .runs import by_id, frames, run_all, run_info, scene_of, steps_table, with_sets

NAME = "hydrostatic"
G = 9.81
TARGET = ("particles", "tait", "consistent")
# Support radius of the cubic spline over the spacing, per dimension. 2.5, not 2.0: at
# h = 2 l the settled packing keeps a per-particle pressure scatter that does not fall with
# resolution (2D, mirrored wall pressure: L2 error 11.9 / 6.8 / 6.5 % at 0.05 / 0.025 /
# 0.0125 m; 3D, extrapolated wall pressure, 0.5 m tank: 9.2 / 8.4 % at 0.05 / 0.025 m),
# at h = 2.5 l it converges
# (2D: `python -m benchmarks tradeoff` found it; 3D: 5.0 / 2.6 %). With mirrored wall
# pressure 3D at 2.5 l was worse than at 2 l (12.8 % against 9.4 % at 0.05 m, 1 m tank).
# The other radius is run for comparison.
RATIO = {2: 2.5, 3: 2.5}
OTHER_RATIO = {2: 2.0, 3: 2.0}
# Wall-particle pressure of the target. In 3D the mirrored wall pressure (Akinci) leaves
# the column 4-8 % too steep (fitted dp/dz 1.075 / 1.040 rho0 g at h = 2 l, 0.05 / 0.025 m,
# 0.5 m tank) and the error at 8.7-9.8 % (h = 2 l: 9.1 / 8.7 % at 0.05 / 0.025 m; h = 2.5 l,
# 0.025 m: 9.8 %); the extrapolated one (Adami et al. 2012) brings the slope to 1.00-1.02
# and, at h = 2.5 l, the error to 5.0 / 2.6 % at 0.05 / 0.025 m (at h = 2 l: 9.2 / 8.4 %,
# the settled packing's scatter). In 2D, at h = 2.5 l, it lowers the error from 6.5 / 2.2 /
# 0.65 % to 2.5 / 1.3 / 0.57 % at 0.05 / 0.025 / 0.0125 m.
WALL_PRESSURE = "extrapolated"
L2_TOLERANCE = 0.03  # the full check's bound on the L2 pressure error
QUICK_SPACING = 0.1  # m, the quick mode's spacing (2D and 3D)
# Tank width per dimension (m): 3D at 0.025 m in a 1 m tank would be 64k particles.
WIDTH = {2: 1.0, 3: 0.5}
# The measured pressure is the mean over the frames of the last WINDOW (s) of a run, written
# every FRAME_INTERVAL (s): 26 frames (until the runs went through run directories the last
# 0.25 s were sampled every 10 steps: every 0.009 s, 28 samples, at 0.1 m in --quick).
WINDOW = 0.25
FRAME_INTERVAL = 0.01


def surface_height(x: np.ndarray, spacing: float) -> float:
    """Median over columns (width one spacing) of the highest particle, + spacing/2."""
    key = np.floor(x[:, :-1] / spacing).astype(np.int64)
    _, column = np.unique(key, axis=0, return_inverse=True)
    column = column.reshape(-1)
    tops = np.full(column.max() + 1, -np.inf)
    np.maximum.at(tops, column, x[:, -1])
    return float(np.median(tops)) + 0.5 * spacing



# Why a check misses (metric prefix -> reason), carried into docs/validation.md. None misses
# today: the quick mode holds the L2 error to the full tolerance carried to its spacing by
# the measured order (validation/quick_tolerances.py).
MISSES: dict[str, str] = {}


def scene(quick: bool, dim: int = 2, walls: str = TARGET[0], eos: str = TARGET[1],
          form: str = TARGET[2], kernel: str = "cubic_spline", ratio: float | None = None,
          spacing: float | None = None, t_end: float | None = None, width: float | None = None,
          wall_pressure: str = WALL_PRESSURE, sets=None) -> Scene:
    """One column, 1 m deep and ``width`` m wide, settled to ``t_end``; by default the
    checked target (:data:`TARGET`, ``walls.pressure`` :data:`WALL_PRESSURE`, cubic spline
    at :data:`RATIO`, :data:`WIDTH`) at the mode's coarsest spacing and length.

    ``wall_pressure`` is ``walls.pressure`` (wall particles only). Frames every
    :data:`FRAME_INTERVAL` with the pressure, density, mass, phase and id: the measured
    pressure is their mean over the last :data:`WINDOW`. ``sets``: more scene keys
    (``{"solver.cfl": 0.3}``), as ``--set`` gives them.
    """
    spacing = spacing or (QUICK_SPACING if quick else 0.05)
    t_end = t_end or ((1.5 if dim == 2 else 1.0) if quick else 3.0)
    sc = scenes.hydrostatic(dim=dim, spacing=spacing, width=WIDTH[dim] if width is None
                            else width, walls=walls, kernel=kernel,
                            support_ratio=RATIO[dim] if ratio is None else ratio,
                            pressure_force=form, t_end=t_end)
    sc.material.eos = eos
    sc.walls.pressure = wall_pressure
    sc.output.frame_interval = FRAME_INTERVAL
    sc.output.fields = ("pressure", "density", "mass", "phase", "id")
    return with_sets(sc, sets)


def measure_run(run_dir: Path, window: float = WINDOW) -> dict:
    """Metrics and profile of one settled column, from its run directory: the pressure
    averaged over the frames of the last ``window`` seconds (0: the last frame alone),
    positions and density of the last frame (the final state), its kinetic energy from
    the last row of diagnostics (NaN when the frames carry no mass)."""
    run_dir = Path(run_dir)
    sc, info = scene_of(run_dir), run_info(run_dir)
    t_end = sc.solver.t_end
    window = list(frames(run_dir, t_min=(1 - 1e-9) * t_end - window))
    samples = [f.fields["pressure"][by_id(f)].astype(float) for f in window]
    last = window[-1]
    order = by_id(last)
    fluid = (last.phase == 0)[order]
    p = np.mean(samples, axis=0)[fluid]  # time-averaged over the last WINDOW
    x = last.points[order][fluid][:, :sc.dim].astype(float)
    rho = last.fields["density"][order][fluid].astype(float)
    spacing, h = sc.spacing, sc.support
    H = surface_height(x, spacing)
    z = x[:, -1]
    below = z < H - h
    rho0 = sc.material.rest_density
    ref = rho0 * G * (H - z)
    err = float(np.sqrt(np.sum((p[below] - ref[below]) ** 2) / np.sum(ref[below] ** 2)))
    walls_hi = np.asarray(sc.domain.hi[:-1]) - h  # side walls, per horizontal axis
    inner = below & (z > h) & np.all((x[:, :-1] > h) & (x[:, :-1] < walls_hi), axis=1)
    err_inner = (float(np.sqrt(np.sum((p[inner] - ref[inner]) ** 2) / np.sum(ref[inner] ** 2)))
                 if inner.any() else float("nan"))  # none in a tank under 2 h wide (--quick)
    slope = float(-np.polyfit(z[below], p[below], 1)[0] / (rho0 * G))
    mass = (float(last.fields["mass"][order][fluid].sum()) if "mass" in last.fields
            else float("nan"))
    kinetic = float(steps_table(run_dir)["kinetic"][-1])
    return {"dim": sc.dim, "walls": sc.walls.model, "eos": sc.material.eos,
            "form": sc.solver.pressure_force, "kernel": sc.solver.kernel,
            "ratio": sc.solver.support_ratio, "spacing": spacing,
            "width": sc.domain.hi[0] - sc.domain.lo[0], "wall_pressure": sc.walls.pressure,
            "H": H, "l2_error": err,
            "l2_error_interior": err_inner, "slope_over_rho0_g": slope,
            "density_variation": float((rho[below].max() - rho[below].min()) / rho0),
            "mean_density_error": float(np.mean(np.abs(rho[below] / rho0 - 1))),
            "ke_over_mgH": kinetic / (mass * G * H), "samples": len(samples),
            "particles": int(fluid.sum()), "steps": info["steps"], "wall_s": info["wall_s"],
            "run_dir": relative_to_repo(run_dir), "z": z.tolist(), "p": p.tolist(),
            "p_ref_slope": rho0 * G}


def runs(quick: bool) -> list[tuple[str, dict]]:
    """(run directory name, ``scene()`` keywords) of every run of the case, in order: every
    combination in 2D (two in --quick), the paper's preset, the target by spacing in 2D and
    3D, the target at the other support radius."""
    spacing2, spacing3 = (QUICK_SPACING,) * 2 if quick else (0.05, 0.05)
    # the target again, finer (the finest is the checked run)
    finer = {2: [] if quick else [0.025, 0.0125], 3: [] if quick else [0.025]}
    out = []
    combos = itertools.product(("clamp", "particles"), ("linear", "tait"),
                               ("paper", "consistent"))
    if quick:
        combos = [TARGET, ("clamp", "linear", "consistent")]
    for walls, eos, form in combos:
        out.append((f"2d_{walls}_{eos}_{form}", {
            "dim": 2, "walls": walls, "eos": eos, "form": form, "ratio": RATIO[2],
            "spacing": spacing2, "width": 1.0, "wall_pressure": "mirror"}))
    if not quick:
        out.append(("2d_paper_preset", {
            "dim": 2, "walls": "clamp", "eos": "linear", "form": "paper", "kernel": "muller",
            "ratio": 1.5, "spacing": spacing2, "width": 1.0, "wall_pressure": "mirror"}))
    for dim, spacings in ((2, [spacing2] + finer[2]), (3, [spacing3] + finer[3])):
        for spacing in spacings:
            out.append((f"{dim}d_target_{spacing:g}", {"dim": dim, "spacing": spacing}))
    if not quick:  # the other support radius, for comparison (not checked)
        for dim, spacing in ((2, spacing2), (3, spacing3)):
            out.append((f"{dim}d_target_{spacing:g}_h{OTHER_RATIO[dim]:g}", {
                "dim": dim, "spacing": spacing, "ratio": OTHER_RATIO[dim]}))
    return out


def run(out, quick: bool) -> tuple[list, dict]:
    """Every run of :func:`runs` through a run directory under ``out/runs/hydrostatic``,
    then :func:`measure` on what they hold."""
    return run_all(sys.modules[__name__], out, quick)


def _is_target(q: dict) -> bool:
    """Whether a measured run is the checked configuration (at any spacing or support)."""
    return ((q["walls"], q["eos"], q["form"]) == TARGET and q["kernel"] == "cubic_spline"
            and q["wall_pressure"] == WALL_PRESSURE)


def convergence(measured: list[dict]) -> dict:
    """The L2 pressure error of the target by spacing, per dimension, from the full runs'
    measurements (:func:`measure_run`): the series that carry the full tolerance to the
    quick spacing (:mod:`validation.quick_tolerances`)."""
    out = {}
    for dim in (2, 3):
        series = sorted([q["spacing"], q["l2_error"]] for q in measured
                        if q["dim"] == dim and _is_target(q) and q["ratio"] == RATIO[dim])
        out[f"{dim}D particles+tait+consistent: L2 pressure error"] = {
            "series": series, "full_spacing": series[0][0], "quick_spacing": QUICK_SPACING,
            "full_tolerance": L2_TOLERANCE}
    return out


def measure(run_dir: Path, quick: bool) -> tuple[list, dict]:
    """The checks on the target and the series to plot, from the case's folder of run
    directories (one per entry of :func:`runs`, each read by :func:`measure_run`)."""
    spacing2, spacing3 = (QUICK_SPACING,) * 2 if quick else (0.05, 0.05)
    finer = {2: [] if quick else [0.025, 0.0125], 3: [] if quick else [0.025]}
    runs_ = [measure_run(Path(run_dir) / name) for name, _ in runs(quick)]
    checks = []
    checked = {2: min(finer[2] + [spacing2]), 3: min(finer[3] + [spacing3])}

    for r in runs_:
        if _is_target(r) and r["ratio"] == RATIO[r["dim"]] and r["spacing"] == checked[r["dim"]]:
            params = {k: r[k] for k in ("dim", "spacing", "ratio", "width", "wall_pressure",
                                        "particles", "steps", "wall_s")}

            def trend(ratio, dim=r["dim"]):
                return ", ".join(f"{q['spacing']:g} m: {q['l2_error']:.4f}" for q in runs_
                                 if q["dim"] == dim and _is_target(q) and q["ratio"] == ratio)
            ratio, other = RATIO[r["dim"]], OTHER_RATIO[r["dim"]]
            compare = trend(other)
            metric = f"{r['dim']}D particles+tait+consistent: L2 pressure error"
            tol = quick_tolerance(metric, L2_TOLERANCE) if quick else L2_TOLERANCE
            scaled = (f"; quick tolerance {tol:.4g}: {L2_TOLERANCE:g} carried from the full "
                      "run's finest spacing by its order of convergence "
                      "(validation/quick_tolerances.py)" if tol != L2_TOLERANCE else "")
            checks.append(at_most(NAME, metric, r["l2_error"], tol, params=params,
                                  note=f"per particle, time-averaged over {r['samples']} "
                                  f"frames, cubic spline at h = "
                                  f"{ratio:g} l, {r['wall_pressure']} wall pressure, "
                                  f"{r['width']:g} m tank; by spacing: {trend(ratio)}"
                                  + (f" (at h = {other:g} l: {compare})" if compare else "")
                                  + f"; away from the walls: {r['l2_error_interior']:.4f}; "
                                  f"fitted dp/dz = {r['slope_over_rho0_g']:.4f} rho0 g"
                                  + scaled))
            checks.append(at_most(NAME, f"{r['dim']}D particles+tait+consistent: KE / (m g H)",
                                  r["ke_over_mgH"], 1e-4, params=params))
    return checks, {"runs": runs_, "particles": sum(r["particles"] for r in runs_)}


def plot(series: dict, path) -> None:
    """Pressure against depth for every run, with rho0 g (H - z)."""
    import matplotlib.pyplot as plt

    runs = series["runs"]
    cols = 4
    rows = int(np.ceil(len(runs) / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(3.2 * cols, 3.0 * rows), squeeze=False)
    for ax, r in zip(axes.flat, runs, strict=False):
        z, p = np.array(r["z"]), np.array(r["p"])
        depth = r["H"] - z
        ax.plot(p / 1e3, depth, ".", ms=2, color="C0")
        d = np.linspace(0, depth.max(), 10)
        ax.plot(r["p_ref_slope"] * d / 1e3, d, "k-", lw=1)
        ax.invert_yaxis()
        walls = r["walls"] + (" (extrap.)" if r.get("wall_pressure") == "extrapolated" else "")
        ax.set_title(f"{r['dim']}D {walls}, {r['eos']}, {r['form']}\n{r['kernel']} "
                     f"{r['ratio']:g}l: err {100 * r['l2_error']:.1f} %", fontsize=8)
        ax.set_xlabel("p (kPa)")
        ax.set_ylabel("depth H - z (m)")
    for ax in list(axes.flat)[len(runs):]:
        ax.axis("off")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
