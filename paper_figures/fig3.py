"""Fig. 3 (paper section 4.2): the telescopic box squeezed and inflated in a tank.

The paper plots the force along every spring against time and shows the box
at eight numbered moments: it falls in and floats (1-2), is squeezed and
sinks (3-4), is released and recovers (5), is inflated and rises (6-7), and
is released and floats again (8). Here the force schedule is on top, and
under it, measured on the frames of the run: the box's centre-of-mass height
with its lowest and highest particle and the free-surface height, the box's
area relative to rest (2D), and its tilt; then snapshots at the eight
moments.

Full: ``telescopic_box_2d`` as shipped (88 s). Quick: the same scene at twice
the spacings (a quarter of the particles, double time step) with a stretched
schedule (see ``QUICK_SETS`` and the caption). The 3D companion
(``telescopic_box_3d``, 110 s, about half an hour on one thread) is not run
here; its header holds the story measured on it with :func:`story`.

Series (one row per frame, ``fig3_series.csv``):

- ``force``: the schedule's force (N) on every spring at the frame's time
  (``telesph.actuation.force_at``; its knots are frame times, so the plotted
  line is exact); positive contracts.
- ``com_height``: mean height of the body's particles (m); ``box_bottom`` /
  ``box_top``: its lowest / highest particle centre.
- ``volume_ratio``: the convex hull of the body's particle centres (area in
  2D, volume in 3D) over that at t = 0. Under a uniform contraction this is
  the ratio of the box's areas.
- ``free_surface``: over columns of width l farther than 2 l from the box's
  particles, the median of the highest fluid particle, plus l/2 (m).
- ``tilt_deg``: the box's rotation about its centroid (2D least-squares fit of
  its particles, matched by id, to their initial positions), degrees.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
from matplotlib import pyplot as plt
from matplotlib.colors import ListedColormap
from scipy.spatial import ConvexHull

from telesph import scenefile
from telesph.actuation import force_at
from telesph.provenance import relative_to_repo

from .common import (
    Frame,
    circles,
    diagnostics,
    frames,
    run_info,
    run_scene,
    save_small_png,
    story_check,
    story_lines,
    write_csv,
    write_provenance,
)

SCENE = "telescopic_box_2d"
THREADS = 1

# Quick: fluid spacing 2 m and body spacing 1 m; a spring's strain is F / (k r0),
# so the forces double with r0 for the same contraction. The squeeze starts
# at 20 s (not 8 s) so that the float has settled (under 1 m of bob), the
# inflation is held 16 s (not 8 s) so that the box reaches the surface, and
# it is 1.5 times the full version's (area 1.35, not 1.22) so that the
# inflated box rides higher by more than that bob.
QUICK_SETS = (
    "fluid[0].spacing=2.0",
    "body[0].spacing=1.0",
    "actuation[0].times=[0.0, 20.0, 22.0, 28.0, 30.0, 42.0, 44.0, 60.0, 62.0]",
    "actuation[0].forces=[0.0, 0.0, 3e5, 3e5, 0.0, 0.0, -1.2e5, -1.2e5, 0.0]",
    "solver.t_end=76",
)

WATER = ListedColormap(plt.get_cmap("Blues")(np.linspace(0.25, 1.0, 256)))

MOMENTS = ("falls in", "floats", "squeezed", "sunk", "released,\nrecovered", "inflated",
           "risen", "floats again")

DEVIATIONS = """\
Parameters that differ from the paper, and why (from the scene file's header):
- 2D, not the paper's 3D box (the 3D companion, telescopic_box_3d, is not run for this
  figure: about half an hour on one thread; its header holds the story measured on it).
- The body model and fluid keys are the defaults (docs/body_models.md, docs/defaults.md):
  L^dens "rest_volume_hybrid" without body-body pressure, rest-volume summation, cubic
  spline at h = 2 l, Tait, artificial viscosity 0.5. With the paper's poly6/spiky at 1.5 l
  and mass summation the squeezed box keeps nearly its rest buoyancy (the fluid pushed up
  with about 1.8x Archimedes' force) and never sinks.
- The schedule leaves the box 20 s to settle before the squeeze and 26 s to recover
  before the inflation (the body-model study: squeezed at 8 s and inflated at 30 s, the
  float had not settled and the inflated box had not yet risen above its float).
- nu = 1.5 m^2/s (the 2D prototype's), c = 190 m/s (10 sqrt(2 g D)); the paper gives neither.
- k = 4e5 N/m, d = 2000 N s/m instead of the paper's k = 10 N/m, d = 15 N s/m, which cannot
  hold the box's shape against the water pressure (up to 1.8e5 Pa) in the paper's units
  (l = 1 m, g = 6 m/s^2, rho = 1000 kg/m^3); the forces (+1.5e5 N to squeeze, -4e4 N to
  inflate) are set for these springs to reach areas of about 0.36 and 1.22 of rest.
- The squeeze is released before the box lands: a box resting flat on the floor has no
  water under it in SPH and stays there (suction).
- h_spr = 2.4 body spacings (the paper's 2.4 l_avr read as the body's spacing, docs/method.md 7.7).
- The box is free to rotate. An upright square of specific gravity 0.7 is unstable in 2D
  (docs/method.md 9), and it tips once it floats at the surface for a while (see the tilt panel):
  the paper's story does not depend on it, but the tipped box floats a little higher."""

QUICK_DEVIATIONS = """\
Quick version (a test of the story, not the figure): fluid spacing 2 m and body spacing 1 m
(a quarter of the particles, twice the time step), spring forces doubled (a spring's strain is
F / (k r0) and r0 doubled); the squeeze starts at 20 s instead of 8 s so that the float has
settled, the inflation is held 16 s instead of 8 s so that the box reaches the surface, and it
is 1.5x the full version's (area about 1.35) so that the ride-higher margin stands clear of
the box's bob; 76 s in all."""


# -- series -----------------------------------------------------------------

def free_surface(f: Frame, l: float, dim: int, margin: float = 2.0) -> float:
    """Median over columns of width l away from the body of the highest fluid particle + l/2."""
    z = dim - 1
    fluid, body = f.phase == 0, f.phase > 0
    xf = f.points[fluid, :dim - 1]
    zf = f.points[fluid, z]
    xb = f.points[body, :dim - 1]
    away = np.all((xf < xb.min(0) - margin * l) | (xf > xb.max(0) + margin * l), axis=1)
    cols = np.floor(xf[away] / l).astype(np.int64)
    if len(cols) == 0:
        return float("nan")
    keys, inverse = np.unique(cols, axis=0, return_inverse=True)
    top = np.full(len(keys), -np.inf)
    np.maximum.at(top, inverse.ravel(), zf[away])
    return float(np.median(top) + 0.5 * l)


def tilt_deg(x: np.ndarray, x0: np.ndarray) -> float:
    """2D rotation (degrees, counter-clockwise) that best maps x0 - centroid onto x - centroid."""
    r = x[:, :2] - x[:, :2].mean(0)
    r0 = x0[:, :2] - x0[:, :2].mean(0)
    cross = np.sum(r0[:, 0] * r[:, 1] - r0[:, 1] * r[:, 0])
    dot = np.sum(r0 * r)
    return float(np.degrees(np.arctan2(cross, dot)))


def series(run_dir: Path) -> tuple[dict[str, np.ndarray], list[Frame], object]:
    """The figure's series from a run directory, its frames, and its scene."""
    sc = scenefile.load(str(Path(run_dir) / "scene.toml"))
    dim, l = sc.dim, sc.spacing
    act = sc.actuation[0]
    cols = {k: [] for k in ("t", "force", "com_height", "volume_ratio", "free_surface",
                            "box_bottom", "box_top", "tilt_deg")}
    fr = list(frames(run_dir))
    x0 = hull0 = None
    for f in fr:
        body = f.phase > 0
        order = np.argsort(f.fields["id"][body])
        xb = f.points[body][order, :dim]
        if x0 is None:
            x0, hull0 = xb, ConvexHull(xb).volume
        cols["t"].append(f.t)
        cols["force"].append(force_at(act, f.t))
        cols["com_height"].append(xb[:, -1].mean())
        cols["volume_ratio"].append(ConvexHull(xb).volume / hull0)
        cols["free_surface"].append(free_surface(f, l, dim))
        cols["box_bottom"].append(xb[:, -1].min())
        cols["box_top"].append(xb[:, -1].max())
        cols["tilt_deg"].append(tilt_deg(xb, x0) if dim == 2 else float("nan"))
    return {k: np.asarray(v, float) for k, v in cols.items()}, fr, sc


def risen_index(s: dict[str, np.ndarray], times: tuple[float, ...], within: float = 0.5) -> int:
    """The first frame, once fully inflated, within ``within`` m of the inflated box's highest."""
    t, h = s["t"], s["com_height"]
    inflated = np.flatnonzero((t >= times[6] - 0.05) & (t <= times[8]))
    return int(inflated[np.argmax(h[inflated] >= h[inflated].max() - within)])


def moments(s: dict[str, np.ndarray], times: tuple[float, ...]) -> list[int]:
    """Frame indices of the eight numbered moments, from the schedule's knots.

    1 the box's centre first at or below the free surface (falls in); 2 the
    squeeze starts (floats); 3 fully squeezed; 4 end of the squeeze (sunk);
    5 released and back to size; 6 fully inflated; 7 risen: first within
    0.5 m of its highest while inflated; 8 the end of the run (floats again).
    """
    t = s["t"]

    def at(x: float) -> int:
        return int(np.argmin(np.abs(t - x)))

    below = np.flatnonzero(s["com_height"] <= s["free_surface"])
    first = int(below[0]) if len(below) else at(0.5 * times[1])
    risen = risen_index(s, times)
    return [first, at(times[1]), at(times[2]), at(times[3]), at(times[4]), at(times[6]),
            risen, len(t) - 1]


def phase_numbers(s: dict[str, np.ndarray], times: tuple[float, ...]) -> dict:
    """Centre height (mean and range), centre minus free surface, area and tilt per phase."""
    t, h = s["t"], s["com_height"]
    during = np.flatnonzero((t >= times[2]) & (t <= times[5]))
    low = float(t[during[np.argmin(h[during])]])
    windows = {
        "float before squeeze": (times[1] - 4.0, times[1]),
        "squeezed, end of hold": (times[3], times[3]),
        "lowest after release": (low, low),
        "end of recovery": (times[5], times[5]),
        "inflated, end of hold": (times[7] - 4.0, times[7]),
        "final float": (t[-1] - 4.0, t[-1]),
    }
    out = {}
    for name, (a, b) in windows.items():
        sel = np.flatnonzero((t >= a - 0.05) & (t <= b + 0.05))
        out[name] = {
            "t": [round(float(t[sel[0]]), 1), round(float(t[sel[-1]]), 1)],
            "com_height_m": float(np.mean(h[sel])),
            "com_height_range_m": [float(h[sel].min()), float(h[sel].max())],
            "com_minus_surface_m": float(np.mean(h[sel] - s["free_surface"][sel])),
            "volume_ratio": float(np.mean(s["volume_ratio"][sel])),
            "tilt_deg": float(np.mean(s["tilt_deg"][sel])),
        }
    t_risen = float(t[risen_index(s, times)])

    def speed(a: float, b: float) -> float:
        sel = (t >= a - 0.05) & (t <= b + 0.05)
        return float(np.polyfit(t[sel], h[sel], 1)[0])

    out["speeds_m_per_s"] = {"sinking, squeezed": speed(times[2], times[3]),
                             "rising, released": speed(low, times[5]),
                             "rising, inflated": speed(times[6], t_risen)}
    out["risen_t_s"] = t_risen
    return out


# The story's tolerances. A float has settled when its centre moves less than SETTLED_M
# over 4 s; the squeezed box must sink SINK_DEPTH below its float (full: half the box's
# side; quick, at twice the spacings, the box sinks less in the same 6 s: 3 m, as the
# quick figure's test asked before this check moved here).
SETTLED_M = 0.5
SINK_DEPTH = {False: 5.0, True: 3.0}


def story(numbers: dict, quick: bool = False, sink_depth: float | None = None) -> dict:
    """The Fig. 3 story as checks (values <= tolerance pass) from :func:`phase_numbers`:
    floats settled before the squeeze, sinks while squeezed, recovers once released, rides
    higher inflated than either float, floats settled again. ``sink_depth`` (m): how far
    the box must sink (default :data:`SINK_DEPTH`, for the shipped 2D box)."""
    pre, final = numbers["float before squeeze"], numbers["final float"]
    infl, low = numbers["inflated, end of hold"], numbers["lowest after release"]
    speeds = numbers["speeds_m_per_s"]
    depth = SINK_DEPTH[quick] if sink_depth is None else sink_depth

    def spread(w):
        return w["com_height_range_m"][1] - w["com_height_range_m"][0]

    return {"floats settled before the squeeze: centre's range over 4 s (m)": story_check(
                spread(pre), SETTLED_M),
            "sinks while squeezed: centre's speed (m/s)": story_check(speeds["sinking, squeezed"],
                                                                 0.0),
            "sinks: lowest centre after release - float centre (m)": story_check(
                low["com_height_m"] - pre["com_height_m"], -depth),
            "recovers once released: -centre's speed (m/s)": story_check(
                -speeds["rising, released"], 0.0),
            "rides higher inflated: higher float centre - inflated centre (m)": story_check(
                max(pre["com_height_m"], final["com_height_m"]) - infl["com_height_m"], 0.0),
            "floats settled again: centre's range over 4 s (m)": story_check(spread(final),
                                                                        SETTLED_M),
            "floats again: depth of the centre below the surface (m)": story_check(
                -final["com_minus_surface_m"], depth)}


# -- drawing ----------------------------------------------------------------



def draw(path: Path, s: dict[str, np.ndarray], fr: list[Frame], sc, idx: list[int],
         title: str) -> None:
    """Time series over four panels and the eight snapshots in a row under them."""
    t = s["t"]
    fig = plt.figure(figsize=(16, 12.6))
    grid = fig.add_gridspec(5, 8, height_ratios=[0.8, 1.35, 0.7, 0.6, 2.6], hspace=0.32,
                            wspace=0.06, left=0.065, right=0.94, top=0.94, bottom=0.035)
    axes = [fig.add_subplot(grid[0, :])]
    axes += [fig.add_subplot(grid[i, :], sharex=axes[0]) for i in (1, 2, 3)]
    a_f, a_h, a_v, a_t = axes
    a_f.plot(t, s["force"] / 1e3, color="k", lw=1.5)
    a_f.axhline(0.0, color="0.6", lw=0.8)
    fmin, fmax = min(0.0, s["force"].min() / 1e3), max(0.0, s["force"].max() / 1e3)
    a_f.set_ylim(fmin - 0.3 * (fmax - fmin), fmax + 0.3 * (fmax - fmin))
    a_f.set_ylabel("force per\nspring (kN)")
    times, forces = sc.actuation[0].times, sc.actuation[0].forces
    for k in range(1, len(times) - 1):
        if forces[k] != 0.0 and forces[k] == forces[k + 1]:
            word = "squeeze (contract)" if forces[k] > 0 else "inflate (expand)"
            a_f.text(0.5 * (times[k] + times[k + 1]), forces[k] / 1e3, f" {word} ",
                     ha="center", va="bottom" if forces[k] > 0 else "top", fontsize=8)
    fig.text(0.065, 0.992, title, fontsize=11, va="top")
    body = sc.body[0]
    fig.text(0.065, 0.974, f"Differs from the paper (why: fig3_caption.txt): 2D; cubic spline at "
             f"h = {sc.solver.support_ratio:g} l, rest-volume summation, L^dens {body.ldens}; "
             f"k = {body.k:.2g} N/m, d = {body.d:.2g} N s/m, forces {max(forces):+.2g} / "
             f"{min(forces):+.2g} N; squeeze released before landing; the box is free to tip.",
             fontsize=8.5, va="top", color="0.25")
    a_h.fill_between(t, s["box_bottom"], s["box_top"], color="tab:orange", alpha=0.25, lw=0,
                     label="box: lowest to highest particle")
    a_h.plot(t, s["com_height"], color="tab:orange", lw=2, label="box centre of mass")
    a_h.plot(t, s["free_surface"], color="tab:blue", lw=1.5, label="free surface")
    a_h.axhline(0.0, color="k", lw=1.0)
    a_h.set_ylabel("height (m)")
    a_h.set_ylim(-1.0, sc.domain.hi[-1])
    a_h.legend(loc="lower left", fontsize=8, ncol=3, framealpha=0.9)
    a_v.plot(t, s["volume_ratio"], color="tab:green", lw=1.5)
    a_v.axhline(1.0, color="0.6", lw=0.8)
    a_v.set_ylabel("area / rest\n(convex hull)" if sc.dim == 2 else "volume / rest")
    a_t.plot(t, s["tilt_deg"], color="tab:purple", lw=1.5)
    a_t.axhline(0.0, color="0.6", lw=0.8)
    a_t.set_ylabel("tilt (deg)")
    a_t.set_xlabel("t (s)")
    a_t.set_xlim(t[0], t[-1])
    for ax in axes:
        ax.grid(alpha=0.3)
        if ax is not a_t:
            ax.tick_params(labelbottom=False)
        for i in idx:
            ax.axvline(t[i], color="0.35", ls=":", lw=1.0)
    top = a_f.get_ylim()[1]
    for n, i in enumerate(idx, 1):
        a_f.text(t[i], top, str(n), ha="center", va="bottom", fontsize=9, fontweight="bold",
                 bbox=dict(boxstyle="circle,pad=0.15", fc="white", ec="0.35"))

    l, lb = sc.spacing, sc.body[0].spacing
    speeds = [np.linalg.norm(fr[i].fields["velocity"][fr[i].phase == 0], axis=1) for i in idx]
    vmax = max(1.0, float(np.percentile(np.concatenate(speeds), 99)))
    cx = 0.5 * (sc.domain.lo[0] + sc.domain.hi[0])
    half = 15.0
    for n, i in enumerate(idx):
        ax = fig.add_subplot(grid[4, n])
        f = fr[i]
        fl, bd = f.phase == 0, f.phase > 0
        col = circles(ax, f.points[fl, :2], l, cmap=WATER, lw=0)
        col.set_array(speeds[n])
        col.set_clim(0.0, vmax)
        circles(ax, f.points[bd, :2], lb, facecolors="tab:orange", edgecolors="saddlebrown",
                 linewidths=0.3)
        ax.axhline(s["free_surface"][i], color="tab:blue", lw=0.6, ls="--")
        ax.set_xlim(cx - half, cx + half)
        ax.set_ylim(sc.domain.lo[1], sc.domain.hi[1])
        ax.set_aspect("equal")
        ax.set_facecolor("0.97")
        ax.tick_params(labelsize=7)
        if n:
            ax.tick_params(labelleft=False)
        else:
            ax.set_ylabel("height (m)")
        ax.set_title(f"{n + 1}  {MOMENTS[n]}\nt = {t[i]:.1f} s", fontsize=9)
        ax.set_xlabel(f"x (m), area {s['volume_ratio'][i]:.2f}", fontsize=8)
    cax = fig.add_axes([0.948, 0.035, 0.008, 0.3])
    fig.colorbar(col, cax=cax, label="fluid speed (m/s)")
    save_small_png(fig, path)
    plt.close(fig)


# -- the figure -------------------------------------------------------------

def caption(quick: bool, sc, numbers: dict, wall_s: float, dt: np.ndarray,
            particles: dict, checks: dict | None = None) -> str:
    """The figure's caption: what is plotted, the measured numbers, and the deviations."""
    body = sc.body[0]
    n_fluid = particles.get("fluid", 0)
    n_body = particles.get("moving", 0) - n_fluid
    lines = [
        f"Fig. 3 (paper section 4.2), telescopic box, {sc.dim}D{' (quick)' if quick else ''}: "
        f"scene {SCENE}, a {sc.fluid[0].hi[0]:g} m x {sc.fluid[0].hi[-1]:g} m tank of water "
        f"(fluid spacing l = {sc.spacing:g} m, {n_fluid} particles), a "
        f"{body.hi[0] - body.lo[0]:g} m box of specific gravity {body.specific_gravity:g} "
        f"({n_body} particles at {body.spacing:g} m), its bottom dropped from "
        f"{body.lo[-1]:g} m.",
        "Top: the force along every spring (positive contracts), the paper's plot. Then the "
        "box's centre-of-mass height (mean of its particles; band: its lowest to highest "
        "particle) with the free surface (median over columns 2 l clear of the box of the "
        "highest fluid particle, + l/2); the box's area relative to rest (convex hull of its "
        "particle centres); its tilt (least-squares rotation). Dotted: the eight numbered "
        "moments, drawn below (fluid coloured by speed, particles at their initial diameter; "
        "the middle 30 m of the tank).",
        "Measured (centre height, centre minus free surface, area):",
    ]
    for name, v in numbers.items():
        if name in ("speeds_m_per_s", "risen_t_s"):
            continue
        lo, hi = v["com_height_range_m"]
        when = f"{v['t'][0]:g}-{v['t'][1]:g}" if v["t"][1] > v["t"][0] else f"{v['t'][0]:g}"
        spread = f" ({lo:.1f}-{hi:.1f})" if hi - lo > 0.05 else ""
        lines.append(f"  {name} (t = {when} s): {v['com_height_m']:.1f} m{spread}, "
                     f"{v['com_minus_surface_m']:+.1f} m, {v['volume_ratio']:.2f}, "
                     f"tilt {v['tilt_deg']:.0f} deg")
    lo, hi = numbers["float before squeeze"]["com_height_range_m"]
    if hi - lo > 1.5:
        lines.append(f"The squeeze starts before the box has settled after its fall: its centre "
                     f"still moves over {lo:.1f}-{hi:.1f} m in the 4 s before.")
    v = numbers["speeds_m_per_s"]
    lines.append(f"Vertical speed of the centre (linear fits): {v['sinking, squeezed']:+.2f} m/s "
                 f"squeezed, {v['rising, released']:+.2f} m/s released, "
                 f"{v['rising, inflated']:+.2f} m/s inflated (until within 0.5 m of its highest).")
    if checks is not None:
        lines += story_lines(checks)
    lines.append(f"Time step {dt.min():.2g}-{dt.max():.2g} s (CFL); wall time {wall_s:.0f} s "
                 f"on 1 thread.")
    lines.append(DEVIATIONS)
    if quick:
        lines.append(QUICK_DEVIATIONS)
    return "\n".join(lines) + "\n"


def make(out: Path, quick: bool) -> list[Path]:
    """Run the scene into ``out/fig3[_quick]/run`` and write the figure, CSV, caption, JSON."""
    d = Path(out) / ("fig3_quick" if quick else "fig3")
    d.mkdir(parents=True, exist_ok=True)
    sets = list(QUICK_SETS) if quick else []
    run_dir = d / "run"
    start = time.perf_counter()
    result = run_scene(SCENE, run_dir, sets, threads=THREADS)
    wall_run = time.perf_counter() - start

    s, fr, sc = series(run_dir)
    times = sc.actuation[0].times
    idx = moments(s, times)
    numbers = phase_numbers(s, times)
    dt = diagnostics(run_dir)["dt"][1:]
    info = run_info(run_dir)
    checks = story(numbers, quick)
    text = caption(quick, sc, numbers, result.wall_s, dt, info.get("particles", {}), checks)

    csv_path = d / "fig3_series.csv"
    write_csv(csv_path, s, header=f"Fig. 3 series, one row per frame of {run_dir.name}/ "
              f"(scene {SCENE}{', quick' if quick else ''}); units: s, N, m, 1, m, m, m, deg")
    png = d / "fig3.png"
    title = (f"Fig. 3: telescopic box, {sc.dim}D{' (quick)' if quick else ''}, "
             f"{SCENE}: force schedule, height, area, tilt; snapshots at the numbered moments")
    draw(png, s, fr, sc, idx, title)
    cap = d / "fig3_caption.txt"
    cap.write_text(text)
    prov = d / "fig3_provenance.json"
    write_provenance(prov, {
        "figure": "fig3", "quick": quick, "scene": SCENE, "overrides": sets,
        "run_dir": relative_to_repo(run_dir, d), "run_wall_s": result.wall_s,
        "make_run_wall_s": wall_run, "steps": result.steps, "threads": info.get("threads"),
        "particles": info.get("particles"), "dt_min_s": float(dt.min()),
        "dt_max_s": float(dt.max()), "schedule": {"times": list(times),
                                                   "forces": list(sc.actuation[0].forces)},
        "moments": {f"{n} {MOMENTS[n - 1]}".replace("\n", " "): float(s["t"][i])
                    for n, i in enumerate(idx, 1)},
        "phases": numbers, "story": checks, "caption": text,
    })
    return [png, csv_path, cap, prov, run_dir]
