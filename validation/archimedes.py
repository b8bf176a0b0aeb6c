"""Case 2: Archimedes' buoyancy, for a rigid-ish body and a telescopic one.

Paper units (l = 1 m fluid spacing, g = 6 m/s^2, rho0 = 1000 kg/m^3), 2D,
body spacing l_b = 0.5 l, stiff springs (k = 4e5 N/m, h_spr = 2.4), the
cubic spline at h = 2 l, boundary-particle walls, nu = 1.5 m^2/s. Each part
runs with both density formulations (docs/method.md 7.2: ``mass`` summation, the
paper's, with L^dens in body-fluid pairs, and ``volume``, rest-volume
summation, with the shipped body model, L^dens ``rest_volume_hybrid``).

(a) A 10 l x 10 l box (specific gravity 0.5) pinned at mid-depth of a settled
    tank. The vertical fluid force on it, sum_i m_i a_i over its particles
    (gravity is not applied to pinned particles; spring forces cancel in
    pairs), time-averaged over the last 12 s of 20 s (it fluctuates by about
    +-100 % from step to step; the standard error from 8 blocks is
    reported), against rho0 |g| V with V the box's area. Target within 5 %.
(b) A free 24 l x 12 l box of specific gravity 0.5 (wide enough to float
    upright: metacentric height > 0 needs width > 1.22 height), released
    with a draft of 0.4 of its height so that it has to settle. Draft =
    (free-surface level away from the box) - (bottom of the box), the bottom
    being the centroid's height minus half the box's height along its own
    axis; the tilt (principal axis) is reported. The release sets the tank
    sloshing (seiche period 2 L / sqrt(g D), about 11 s), so the draft is
    averaged over the last 22 s of 45 s. Target: 0.5 of the height within 5 %.
    The error falls with the box's size: a height of 6, 8 and 12 l gave
    draft ratios 0.928, 0.937 and 0.965 (volume summation), a constant
    excess buoyancy of about 0.2 l of depth, as if the fluid stood off the
    body by a fifth of a spacing: resolve the draft by at least 6 l.
(c) A free 6 l x 6 l box of specific gravity 0.7, fully submerged at rest,
    contracted uniformly by a factor s (``actuation.unit = "strain"``,
    eps = 1 - s, ramped over 1 s) and followed for 7 s more. It sinks when
    its centroid has moved down; the analytic threshold is 0.7 / s^2 = 1,
    s* = 0.837. The measured threshold is where the mean vertical velocity
    over t = 3-8 s changes sign, interpolated linearly between the swept s.
    For L^dens off, literal, body_fluid, rest_volume and rest_volume_hybrid
    (the last two with volume summation only; ``--quick``: the shipped
    rest_volume_hybrid and off), body-body pressure off and on (literal only with it on: without
    it, it is body_fluid bit for bit, and the scene check refuses it).
    Target |s_measured - s*| <= 0.03.
(a) and (b) also run in 3D (both densities; ``--quick``: volume only): a pinned 8 l cube
    in a 24 l x 24 l tank 20 l deep, over 40 s, and a free box 8 l high, 12 l x 12 l in
    plan, in a tank 6 l wider on each side and 12 l deep, over 24 s; the springs' damper is
    500 N s/m (:data:`DAMPER`), the sizes and times in :data:`SIZE` and :data:`T_END`.

Each run (:func:`runs`; its scene :func:`scene`) goes through
``telesph.runner.Run`` into ``DIR/runs/archimedes/NAME`` and is measured from
that run directory alone (:func:`measure_run`), from its frames, one every
:data:`FRAMES` seconds of simulated time (0.008 s in (a), with the particles'
acceleration and mass; 0.02 s in (b); 0.05 s in (c)): the averages and fits
above are over the frames in their windows.
"""

from __future__ import annotations

import itertools
import math
import sys
from pathlib import Path

import numpy as np

from telesph import Domain, FluidBlock, Material, Scene, Solver, Walls
from telesph.scene import Actuation, Body

from .common import within
from .hydrostatic import surface_height
from .runs import frames, params_of, particle_count, run_all, run_info, scene_of, with_sets

NAME = "archimedes"
G = 6.0
RHO0 = 1000.0
L = 1.0
LB = 0.5
DENSITIES = ("mass", "volume")



# Why a check misses (metric prefix -> reason), carried into docs/validation.md.
MISSES = {
    "(a) volume": "the quick mode's 4 l box is too small and its 5 s too short: the fluid "
    "force on a pinned box falls short of rho0 g V on small boxes even when the tank has "
    "settled, by less the larger the box (the size study, 'Archimedes (a) against the box's "
    "size' below), and the artificial viscosity's drag of the still-settling fluid pulls the "
    "box down.",
    "(a) 3D volume": "the quick mode's 3 l cube over 4 s: too small (a settled 3 l cube falls "
    "short too: the size study below) and the 3D tank is still settling.",
    "(a) 3D mass": "mass summation buoys too much, as in 2D (see (a) mass).",
    "(b) 3D mass": "mass summation floats the box too high, as in 2D.",
    "(a) mass": "mass summation (the paper's) buoys too much: a body particle's mass "
    "counts in the fluid's density sum next to it; rest-volume summation does not "
    "(docs/method.md 7.2; the body-model study, docs/body_models.md, compares the two).",
    "(b) mass": "mass summation floats the box too high, for the reason of (a) mass.",
    "(c) volume, ldens off": "the conventional model (no L^dens) does not sink when "
    "squeezed: without the rescaled threshold its compressed particles push the fluid "
    "away as at rest, so its buoyancy barely falls; this is what the paper's method adds "
    "(docs/body_models.md).",
    "(c) mass, ldens off": "as (c) volume, ldens off: the conventional model never sinks.",
    "(c) ": "this L^dens variant's threshold is off the analytic one; the body-model "
    "study (docs/body_models.md) measures why the default differs.",
}


def tank(width: float, depth: float, body: Body, density: str, t_end: float,
         actuation: list | None = None, dim: int = 2) -> Scene:
    """A walled tank of fluid ``depth`` deep, ``width`` wide (both horizontal sides in 3D),
    with one body, m."""
    lo, hi = (0.0,) * dim, (width,) * (dim - 1)
    return Scene(dim=dim, domain=Domain(lo, hi + (1.6 * depth,)),
                 fluid=[FluidBlock(lo, hi + (depth,), L)], body=[body],
                 actuation=actuation or [], gravity=(0.0,) * (dim - 1) + (-G,),
                 walls=Walls(model="particles"),
                 material=Material(rest_density=RHO0, viscosity=1.5),
                 solver=Solver(kernel="cubic_spline", support_ratio=2.0, density=density,
                               t_end=t_end, threads=1),
                 name="archimedes")


# The springs' damper per dimension, N s/m. A 3D particle has about 58 springs within
# h_spr (2D: 18) and half the mass, so d = 2000 would cut the damper's time-step limit
# about 6x (a quick 3D run took dt = 2.8e-4 s); 500 gives about the 2D ratio of total
# damping to mass (464 against 288 1/s), as in telescopic_box_3d.
DAMPER = {2: 2000.0, 3: 500.0}


def box(lo, hi, sg: float, **kw) -> Body:
    """A box body of specific gravity ``sg`` between corners lo, hi (m), stiff springs."""
    return Body(shape="box", spacing=LB, lo=tuple(lo), hi=tuple(hi), specific_gravity=sg,
                k=4e5, d=DAMPER[len(lo)], h_spr=2.4, **kw)


# Per part: simulated time between frames (s) and the frame fields its measurement reads.
# Until these ran through run directories the parts sampled the state every 5 / 10 / 10
# steps (dt = 1.6e-3 s in --quick: every 0.008 / 0.016 / 0.022 s).
FRAMES = {"a": (0.008, ("acceleration", "mass", "phase")), "b": (0.02, ("phase",)),
          "c": (0.05, ("phase",))}
# (--quick, full) per part and dimension: simulated time (s), the box's side (a, c) or
# height (b) (m), the averaging window at the end (s). 3D is cut to what 2 cores run in
# an hour or two a run: an 8 l cube in (a); in (b) an 8 l high box (a draft of 4 l;
# 2D resolved it by 6 l, but a 12 l box is 4 times the particles), 1.5 times as wide
# (upright needs > 1.22), in a tank 6 l wider on each side and 1.5 heights deep.
# (a) in 3D was a 6 l cube until the size study (python -m validation._archimedes_size,
# its table in docs/validation.md): the force on a pinned box falls short by less the
# larger the box, in 2D and in 3D, and the 6 l cube missed the 5 % (its row is kept in
# validation/output/archimedes_size.json); an 8 l cube is the smallest side it ran that
# meets it.
# 3D (a), on the 6 l cube, ran 20 s first: the force over the last 12 s was 0.884 (volume
# summation, the hybrid) and 1.056 (mass, body_fluid) of rho0 g V, both still rising (by
# 0.009 and 0.004 per 2 s at the end, as the mean density error still fell): the 3D tank
# settles slower than the 2D one, so it runs 40 s (the 8 l cube's force still rose by
# 0.0014 per 2 s at 28-30 s; its last 12 s give the check).
T_END = {("a", 2): (5.0, 20.0), ("b", 2): (10.0, 45.0), ("c", 2): (6.0, 8.0),
         ("a", 3): (4.0, 40.0), ("b", 3): (5.0, 24.0)}
SIZE = {("a", 2): (4.0, 10.0), ("b", 2): (4.0, 12.0), ("c", 2): (4.0, 6.0),
        ("a", 3): (3.0, 8.0), ("b", 3): (4.0, 8.0)}
WINDOW = {("a", 2): (2.0, 12.0), ("b", 2): (3.0, 22.0), ("c", 2): (5.0, 5.0),
          ("a", 3): (2.0, 12.0), ("b", 3): (2.0, 12.0)}
WIDTH_OVER_HEIGHT = {2: 2.0, 3: 1.5}  # part (b)'s box
MARGIN_3D = 6.0  # part (b), 3D: fluid beside the box on each side, m


def scene(quick: bool, part: str = "b", density: str = "volume", size: float | None = None,
          s: float = 0.85, ldens: str | None = None, body_pressure: bool = False,
          sets=None, dim: int = 2) -> Scene:
    """The tank of one run of part ``part`` (``"a"``, ``"b"`` or ``"c"``) with ``density``
    summation (``solver.density``), in ``dim`` dimensions ((a) and (b) only in 3D).

    (a): a pinned box (a cube in 3D), ``size`` = its side (m; default by :data:`SIZE`);
    (b): a free box of height ``size``, :data:`WIDTH_OVER_HEIGHT` times as wide (square in
    plan in 3D), released at a draft of 0.4 of its height; (c): a submerged box contracted
    by ``s`` (``actuation.unit = "strain"``) with ``ldens`` and ``body_pressure``
    (``body.ldens``, ``body.body_pressure``). Frames by :data:`FRAMES`. ``sets``: more scene
    keys (``{"solver.cfl": 0.3}``), as ``--set`` gives them.
    """
    if (part, dim) not in T_END:
        raise ValueError(f"part {part!r} in {dim}D: a or b (2D or 3D), c (2D)")
    if ldens is None:  # the shipped body model; it needs volume summation
        ldens = "body_fluid" if density == "mass" else Body.__dataclass_fields__["ldens"].default
    t_end = T_END[part, dim][0 if quick else 1]
    size = box_size(part, quick, size, dim)
    if part == "a":
        side = size
        width, depth = (4 * side, 3 * side) if dim == 2 else (3 * side, 2.5 * side)
        lo = (width / 2 - side / 2,) * (dim - 1) + (depth / 2 - side / 2,)
        hi = (width / 2 + side / 2,) * (dim - 1) + (depth / 2 + side / 2,)
        body = box(lo, hi, 0.5, ldens=ldens, pin="region",
                   pin_lo=tuple(v - 1 for v in lo), pin_hi=tuple(v + 1 for v in hi))
        sc = tank(width, depth, body, density, t_end, dim=dim)
    elif part == "b":
        bh = size
        bw = WIDTH_OVER_HEIGHT[dim] * bh
        width, depth = (4 * bw, 3 * bh) if dim == 2 else (bw + 2 * MARGIN_3D, 1.5 * bh)
        bottom = depth - 0.4 * bh
        lo = (width / 2 - bw / 2,) * (dim - 1) + (bottom,)
        hi = (width / 2 + bw / 2,) * (dim - 1) + (bottom + bh,)
        sc = tank(width, depth, box(lo, hi, 0.5, ldens=ldens), density, t_end, dim=dim)
    else:
        side = size
        width, depth = (16.0, 14.0) if quick else (24.0, 22.0)
        c = (width / 2, depth / 2)
        lo, hi = (c[0] - side / 2, c[1] - side / 2), (c[0] + side / 2, c[1] + side / 2)
        body = box(lo, hi, 0.7, ldens=ldens, body_pressure=body_pressure)
        act = Actuation(body=0, times=(0.0, 1.0), forces=(0.0, 1.0 - s), unit="strain")
        sc = tank(width, depth, body, density, t_end, [act])
    sc.output.frame_interval, sc.output.fields = FRAMES[part]
    return with_sets(sc, sets)


def box_size(part: str, quick: bool, size: float | None = None, dim: int = 2) -> float:
    """The box's side (a, c) or height (b) of a run, m: ``size``, else the mode's default."""
    return size or SIZE[part, dim][0 if quick else 1]


def _axes(x: np.ndarray) -> tuple[np.ndarray, float]:
    """Centroid (dim,) and tilt (deg) of a box wider than high: in 2D the angle of the
    principal axis nearest horizontal, in 3D that of the shortest axis from the vertical."""
    c = x.mean(axis=0)
    w, vec = np.linalg.eigh(np.cov((x - c).T))
    if x.shape[1] == 3:
        return c, math.degrees(math.acos(min(1.0, abs(vec[2, np.argmin(w)]))))
    major = vec[:, np.argmax(w)]
    angle = math.degrees(math.atan2(major[1], major[0]) % math.pi)
    return c, min(angle, 180 - angle)


def part_of(sc: Scene) -> str:
    """Which part a scene of the case is: ``"a"`` (pinned box), ``"c"`` (actuated), ``"b"``."""
    if sc.body[0].pin != "none":
        return "a"
    return "c" if sc.actuation else "b"


def _record(run_dir: Path, quick: bool) -> tuple[dict, Scene, float, float, float]:
    """The run's run.json, its scene, t_end, averaging window (s) and the box's side (a, c)
    or height (b) as built (m)."""
    sc = scene_of(run_dir)
    part = part_of(sc)
    b = sc.body[0]
    size = b.hi[-1] - b.lo[-1] if part == "b" else b.hi[0] - b.lo[0]
    window = WINDOW[part, sc.dim][0 if quick else 1]
    return run_info(run_dir), sc, sc.solver.t_end, window, size


def fixed_force(run_dir: Path, quick: bool) -> dict:
    """(a): time-averaged vertical fluid force on the pinned box, from the frames of the
    last window: sum of m a_z over its particles per frame, against rho0 |g| side^dim."""
    info, sc, t_end, window, side = _record(run_dir, quick)
    t, f = [], []
    for fr in frames(run_dir, t_min=t_end - window):
        sel = fr.phase > 0
        t.append(fr.t)
        f.append(float(np.sum(fr.fields["mass"][sel]
                              * fr.fields["acceleration"][sel, sc.dim - 1])))
    ref = RHO0 * G * side**sc.dim
    # standard error of the mean from 8 consecutive blocks (the force is noisy and correlated)
    blocks = np.array([np.mean(b) for b in np.array_split(np.asarray(f), 8)]) / ref
    return {"dim": sc.dim, "density": sc.solver.density, "t": t, "force": f, "reference": ref,
            "ratio": float(np.mean(f) / ref), "stderr": float(blocks.std(ddof=1) / math.sqrt(8)),
            "particles": particle_count(run_dir), "steps": info["steps"],
            "wall_s": info["wall_s"]}


def floating_draft(run_dir: Path, quick: bool) -> dict:
    """(b): draft of the free box of specific gravity 0.5 per frame, and its mean over the
    last window. The level is the fluid's surface more than 2 l outside the box's footprint
    (in 3D: outside it along x or y)."""
    info, sc, t_end, window, bh = _record(run_dir, quick)
    dim = sc.dim
    bw = sc.body[0].hi[0] - sc.body[0].lo[0]
    t, draft, tilt = [], [], []
    for fr in frames(run_dir, t_min=1e-12):  # every frame after the start
        x = fr.points[:, :dim].astype(float)
        xb = x[fr.phase > 0]
        c, tilt_deg = _axes(xb)
        xf = x[fr.phase == 0]
        away = np.max(np.abs(xf[:, :dim - 1] - c[:dim - 1]), axis=1) > 0.5 * bw + 2 * L
        level = surface_height(xf[away], L)
        t.append(fr.t)
        draft.append(level - (c[-1] - 0.5 * bh * math.cos(math.radians(tilt_deg))))
        tilt.append(tilt_deg)
    t, draft = np.array(t), np.array(draft)
    last = t > t_end - window
    return {"dim": dim, "density": sc.solver.density, "t": t,
            "draft_over_height": draft / bh,
            "ratio": float(np.mean(draft[last]) / (0.5 * bh)),
            "tilt_deg": float(np.max(np.array(tilt)[last])),
            "particles": particle_count(run_dir),
            "steps": info["steps"], "wall_s": info["wall_s"]}


def squeezed(run_dir: Path, quick: bool) -> dict:
    """(c): mean vertical velocity (m/s) of the submerged box contracted by s: the slope of
    its mean height over the frames of the last window."""
    info, sc, t_end, window, side = _record(run_dir, quick)
    t, z, area = [], [], []
    for fr in frames(run_dir):
        xb = fr.points[fr.phase > 0][:, :2].astype(float)
        t.append(fr.t)
        z.append(float(xb[:, 1].mean()))
        area.append(float(np.prod(np.ptp(xb, axis=0) + LB)))
    t, z = np.array(t), np.array(z)
    late = t >= t_end - window
    slope = float(np.polyfit(t[late], z[late], 1)[0])
    s = params_of(run_dir)["params"].get("s", 1.0 - sc.actuation[0].forces[-1])
    return {"s": s, "density": sc.solver.density, "ldens": sc.body[0].ldens,
            "body_pressure": sc.body[0].body_pressure,
            "t": t, "z": z - z[0], "velocity": slope,
            "area_ratio": float(np.mean(np.array(area)[late]) / side**2),
            "particles": particle_count(run_dir), "steps": info["steps"],
            "wall_s": info["wall_s"]}


def measure_run(run_dir: Path, quick: bool) -> dict:
    """The measurement of one run directory of the case, by its part (:func:`part_of`)."""
    part = part_of(scene_of(run_dir))
    return {"a": fixed_force, "b": floating_draft, "c": squeezed}[part](run_dir, quick)


def threshold(svals: list[float], vel: list[float]) -> float:
    """Largest s where the velocity turns from up (> 0, larger s) to down; NaN if none."""
    order = np.argsort(svals)[::-1]
    s = np.asarray(svals)[order]
    v = np.asarray(vel)[order]
    for k in range(len(s) - 1):
        if v[k] > 0 >= v[k + 1]:
            return float(s[k] + (s[k + 1] - s[k]) * v[k] / (v[k] - v[k + 1]))
    return float("nan")


def variants(quick: bool):
    """(density, ldens, body_pressure) combinations of part (c)."""
    if quick:
        return [("volume", "rest_volume_hybrid", False), ("volume", "off", False)]
    combos = []
    for density in DENSITIES:
        names = ("off", "literal", "body_fluid") + (
            ("rest_volume", "rest_volume_hybrid") if density == "volume" else ())
        # literal without body-body pressure is body_fluid (refused by the scene check)
        combos += [(density, n, bp) for n, bp in itertools.product(names, (False, True))
                   if not (n == "literal" and not bp)]
    return combos


def s_values(quick: bool) -> list[float]:
    """The contraction factors s swept in part (c)."""
    return ([0.95, 0.85, 0.75] if quick else
            [0.95, 0.9, 0.87, 0.85, 0.83, 0.81, 0.79, 0.77, 0.74, 0.7])


S_ANALYTIC = math.sqrt(0.7)


def runs(quick: bool) -> list[tuple[str, dict]]:
    """(run directory name, ``scene()`` keywords) of every run of the case, in order."""
    out = []
    for density in ("volume",) if quick else DENSITIES:
        out += [(f"a_{density}", {"part": "a", "density": density}),
                (f"b_{density}", {"part": "b", "density": density})]
    for density in ("volume",) if quick else DENSITIES:
        out += [(f"a3d_{density}", {"part": "a", "density": density, "dim": 3}),
                (f"b3d_{density}", {"part": "b", "density": density, "dim": 3})]
    for density, ldens, bp in variants(quick):
        out += [(f"c_{density}_{ldens}_bp{'on' if bp else 'off'}_s{s:g}",
                 {"part": "c", "density": density, "ldens": ldens, "body_pressure": bp,
                  "s": s}) for s in s_values(quick)]
    return out


def run(out, quick: bool) -> tuple[list, dict]:
    """Every run of :func:`runs` through a run directory under ``out/runs/archimedes``,
    then :func:`measure` on what they hold."""
    return run_all(sys.modules[__name__], out, quick)


def measure(run_dir: Path, quick: bool) -> tuple[list, dict]:
    """Parts (a)-(c) from the case's folder of run directories (one per entry of
    :func:`runs`); checks per density formulation and L^dens variant."""
    checks, series = [], {"fixed": [], "float": [], "squeeze": []}
    done = {name: measure_run(Path(run_dir) / name, quick) for name, _ in runs(quick)}
    for dim, tag in ((2, ""), (3, "3d")):
        for density in ("volume",) if quick else DENSITIES:
            where = f"{density}" if dim == 2 else f"3D {density}"
            r = done[f"a{tag}_{density}"]
            series["fixed"].append(r)
            checks.append(within(NAME, f"(a) {where}: fluid force / (rho0 g V)", r["ratio"],
                                 1.0, 0.05, note=f"standard error of the mean {r['stderr']:.3f}",
                                 params={k: r[k] for k in ("particles", "steps", "wall_s")}))
            r = done[f"b{tag}_{density}"]
            series["float"].append(r)
            checks.append(within(NAME, f"(b) {where}: draft / (0.5 height), s.g. 0.5",
                                 r["ratio"], 1.0, 0.05, note=f"max tilt {r['tilt_deg']:.2f} deg",
                                 params={k: r[k] for k in ("particles", "steps", "wall_s")}))
    svals = s_values(quick)
    thresholds = []
    for density, ldens, bp in variants(quick):
        runs_ = [done[f"c_{density}_{ldens}_bp{'on' if bp else 'off'}_s{s:g}"] for s in svals]
        series["squeeze"] += runs_
        s_meas = threshold(svals, [r["velocity"] for r in runs_])
        label = f"{density}, ldens {ldens}, body pressure {'on' if bp else 'off'}"
        thresholds.append({"density": density, "ldens": ldens, "body_pressure": bp,
                           "threshold": s_meas})
        value = s_meas if np.isfinite(s_meas) else (1.0 if runs_[0]["velocity"] <= 0 else 0.0)
        checks.append(within(NAME, f"(c) {label}: sink threshold s", value, S_ANALYTIC, 0.03,
                             note="no sign change in the sweep" if not np.isfinite(s_meas)
                             else "", params={"s": svals, "velocities": [r["velocity"]
                                                                          for r in runs_]}))
    series["thresholds"] = thresholds
    series["particles"] = sum(r["particles"] for part in ("fixed", "float", "squeeze")
                              for r in series[part])
    return checks, series


def plot(series: dict, path) -> None:
    """(a) force history, (b) draft history, (c) velocity against s per variant."""
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(15, 4.5))
    ax = axes[0]
    for r in series["fixed"]:
        ax.plot(r["t"], np.asarray(r["force"]) / r["reference"], label=f"{r.get('dim', 2)}D, "
                f"{r['density']} summation (mean {r['ratio']:.3f})")
    ax.axhline(1.0, color="k", lw=1, label="rho0 g V")
    ax.axhspan(0.95, 1.05, color="0.9", zorder=0)
    ax.set(xlabel="t (s)", ylabel="vertical fluid force / (rho0 g V)",
           title="(a) pinned box, fully submerged")
    ax.legend(fontsize=8)
    ax = axes[1]
    for r in series["float"]:
        ax.plot(r["t"], r["draft_over_height"], label=f"{r.get('dim', 2)}D, {r['density']} "
                f"summation (draft ratio {r['ratio']:.3f})")
    ax.axhline(0.5, color="k", lw=1, label="analytic: 0.5 height")
    ax.set(xlabel="t (s)", ylabel="draft / box height", title="(b) free box, s.g. 0.5")
    ax.legend(fontsize=8)
    ax = axes[2]
    runs = series["squeeze"]
    keys = sorted({(r["density"], r["ldens"], r["body_pressure"]) for r in runs})
    for n, key in enumerate(keys):
        sel = sorted((r for r in runs if (r["density"], r["ldens"], r["body_pressure"]) == key),
                     key=lambda r: r["s"])
        ax.plot([r["s"] for r in sel], [r["velocity"] for r in sel], "o-" if key[2] else "s--",
                color=f"C{n % 10}", ms=4, lw=1,
                label=f"{key[0]}, {key[1]}, bb {'on' if key[2] else 'off'}")
    ax.axvline(S_ANALYTIC, color="k", lw=1, label="analytic 0.7 / s^2 = 1")
    ax.axhline(0.0, color="0.5", lw=0.8)
    ax.set(xlabel="contraction factor s", ylabel="mean vertical velocity (m/s)",
           title="(c) telescopic box, s.g. 0.7: up > 0 floats")
    ax.legend(fontsize=6, ncol=2)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
