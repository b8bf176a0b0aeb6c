"""Fig. 5 (paper section 4.3): the jellyfish swims by pulsing its ring muscle.

The paper shows the bell, a two-layer telescopic membrane, contracting a
ring muscle at its margin in force pulses while water enters from a tap on
the right (t = 3-10 s) and from the left (t = 15-25 s); each pulse squeezes
water out of the bell's opening (a jet) and the bell strokes upward. Here the
muscle's force schedule is on top with the two taps' windows shaded, and
under it, measured on the frames of the run: the bell's height with that of
a control run whose muscle never pulls (``actuation[0].force=0.0``), the
bell's vertical velocity, and the jet under its opening; then snapshots of
a cross-section, the fluid splatted into an image of its vertical velocity
and the bell drawn as a smooth band through its two particle layers.

Full: ``jellyfish_2d`` as shipped (30 s, six pulses) into ``fig5/pulsed``,
the control into ``fig5/control``, and the 3D companion ``jellyfish_3d``
(20 s, five pulses) with its control into ``fig5/pulsed_3d`` and
``fig5/control_3d`` (a second figure, ``fig5_3d.png``). Quick: the 2D scene
to t = 14 s (two pulses and their recoveries) and its control, into
``fig5_quick/``; no 3D. The 2D runs write frames every 0.1 s, the 3D runs
every 0.2 s (the scenes' 0.5 s cannot resolve a 1 s pulse). Wall time on
one thread of a shared 2-core machine: full about 9 min (2D 1.7 + 1.5 min,
3D 3.2 + 2.6 min), quick about 1 min. ``render`` redraws a figure from run
directories already there, without running again.

Series (one row per frame, ``fig5_series.csv``; ``*_control`` from the
control run at the same frame times):

- ``force``: the muscle's force (N) on every muscle spring at the frame's
  time (``telesph.actuation.force_at``); positive contracts.
- ``height_*``: the bell's centre of mass, the mean height of its particles
  (m); ``apex_*`` / ``bottom_*``: its highest / lowest particle centre.
- ``velocity_*``: the mean vertical velocity of the bell's particles (m/s),
  i.e. that of its centre of mass.
- ``jet_velocity``: the mean vertical velocity (m/s) of the fluid particles
  under the bell's opening: horizontally within the margin (the ring of body
  particles farthest from the pole at t = 0, in 2D its two tips), vertically
  from 3 l below the margin's mean height to l above it. ``jet_peak``: the
  most negative vertical velocity there.
- ``opening``: the margin's diameter (2D: the distance between the tips).
- ``fluid_velocity``: the mean vertical velocity of all the fluid (m/s).
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
from matplotlib import pyplot as plt
from matplotlib.patches import Polygon, Rectangle
from scipy import ndimage

from telesph import scenefile
from telesph.actuation import force_at
from telesph.provenance import relative_to_repo

from .common import (
    Frame,
    circles,
    diagnostics,
    frames,
    read_csv,
    run_info,
    run_scene,
    save_small_png,
    story_check,
    story_lines,
    write_csv,
    write_provenance,
)

SCENE = "jellyfish_2d"
SCENE_3D = "jellyfish_3d"
THREADS = 1
FRAME_SET = "output.frame_interval=0.1"
FRAME_SET_3D = "output.frame_interval=0.2"  # 3D frames are 3.4x the 2D's bytes
CONTROL_SET = "actuation[0].force=0.0"
# Quick: two pulses (t = 6 and 10 s) and the 3 s after each; no third pulse
# starts at t = 14 s, the run's last frame.
QUICK_SETS = ("solver.t_end=14", "actuation[0].end=13")
JET_BELOW, JET_ABOVE = 3.0, 1.0  # the jet box, in fluid spacings l below / above the margin
AIR = "0.8"  # the snapshots' colour where there is no water

DEVIATIONS = """\
Parameters that differ from the paper, and why (from the scene files' headers):
- Two versions: fig5.png is 2D, a cross-section of the bell (jellyfish_2d: outer radius 7 l in
  a 64 x 30 l tank, 30 s); fig5_3d.png is a coarse 3D bell of revolution (jellyfish_3d: outer
  radius 3.5 l in a 16 x 16 x 20 l tank, 20 s, pulses every 3 s: about 17 ms a step on one
  core; the paper gives no sizes). A cross-section has no circumference to shorten, so the 2D
  ring muscle is the inner layer of the membrane over the margin half of the bell (from 42 deg
  off the pole to the margin at 100 deg): shortening it bends the two-layer membrane like a
  bimetal strip, the margins curl inward and the shrinking cavity pushes water out of the
  opening. In 3D the muscle is a real ring (the inner layer over the same part of the bell).
- k = 1e6 N/m, d = 1e4 N s/m (3D: 1e5 and 350) instead of the paper's k = 50 N/m, d = 10 N s/m:
  in the paper's units (l = 1 m, g = 6 m/s^2, rho = 1000 kg/m^3) the water at the bell's depth
  presses each body particle with about 4.5e4 N (3D: 1.5e4 N), which 50 N/m springs cannot
  hold; with these the layer spacing stays within 1 % at rest. d damps the fast spring modes
  (2D: damping ratio 0.43 for one spring; with d = 3000 the bell kept flapping after each
  pulse and shot to the surface; 3D: the largest d whose time-step limit is not below the
  springs').
- The muscle's force and pulse schedule are the scenes' own (docs/method.md 5 has no numbers for
  them): 4e5 N per spring (3D: 4e4 N; both 0.4 m x k), which contracts the muscle's springs by
  18-19 % on average, in 1 s pulses every 4 s from t = 6 s (3D: every 3 s from t = 5 s).
- Cubic spline kernel at support 2 l, not the paper's Mueller kernels at 1.5 l: at 1.5 l this
  fluid holds still like a granular solid and the force-0 control cannot sink (it rose
  0.19 m); the bell swims there too (+1.3 m over the pulses).
- The body model and fluid keys are the defaults (docs/body_models.md, docs/defaults.md):
  L^dens rest_volume_hybrid without body-body pressure, rest-volume summation, Tait,
  artificial viscosity 0.5; the parameters here were chosen before, with linear EOS, no
  artificial viscosity and mass summation.
- Sound speed derived (c = 10 sqrt(2 g H), H the tap height).
- Taps 2 m above the water at 1 m/s, 3 particles wide, in the paper's windows (right
  t = 3-10 s, left t = 15-25 s; in 3D the left one stops with the run at 20 s): taps 7 m above
  the water at 3 m/s kept the whole tank stirred.
- Gravity ramped over 2 s, body gap 0, clamp walls without wall particles: the water column
  settles by about 1 m (3D: 4 m) before the first pulse and the bell sinks with it.
- As in the paper: its units (l = 1 m, g = 6 m/s^2, rho = 1000 kg/m^3, nu = 0.3 m^2/s),
  specific gravity 1.1, h_spr = 4.1 (read as body spacings: 15.2 springs a particle in 2D,
  about 90 in 3D), a two-layer bell, the taps' windows.
Rendering: the paper rendered the fluid and the bell as POV-Ray metaballs and added B-spline
oral arms (rendered only; the model simulated here has none). Here a cross-section: the fluid
particles are splatted into a Gaussian-smoothed image (sigma 0.6 l) coloured by their vertical
velocity (blue: down, the jet; grey: no water; dashed: the box where the jet is measured), the
bell is a band through its two particle layers (in 3D: the body particles within one body
spacing of the section, splatted with sigma 0.6 body spacings and contoured at 0.3 of their
lattice's density, a metaball-like surface; the fluid's section is l thick)."""

QUICK_DEVIATIONS = """\
Quick version (a test of the story, not the figure): the full 2D scene and resolution, run to
t = 14 s (two pulses, at 6 and 10 s, each followed by 3 s without force; no pulse starts at
14 s), and its control; no 3D run (fig5_3d.png exists in the full version only)."""


# -- series -----------------------------------------------------------------

def _body_reference(f0: Frame, sc) -> dict:
    """The bell's particle ids and, at the first frame, their layer, angle and the margin ring."""
    dim = sc.dim
    body = f0.phase > 0
    ids = f0.fields["id"][body]
    order = np.argsort(ids)
    ids, x0 = ids[order], f0.points[body][order, :dim]
    c = np.asarray(sc.body[0].center, float)
    d = x0 - c
    r = np.linalg.norm(d, axis=1)
    polar = np.degrees(np.arccos(np.clip(d[:, -1] / r, -1.0, 1.0)))
    margin = polar >= polar.max() - 3.0
    outer = r > r.min() + 0.5 * (r.max() - r.min())
    signed = np.degrees(np.arctan2(d[:, 0], d[:, -1]))  # 2D: angle from the pole, x positive
    return {"ids": ids, "margin": margin, "outer": outer, "signed": signed}


def _body(f: Frame, ref: dict, dim: int) -> tuple[np.ndarray, np.ndarray]:
    """The bell's positions (n, dim) and velocities in the reference's id order."""
    body = f.phase > 0
    order = np.argsort(f.fields["id"][body])
    ids = f.fields["id"][body][order]
    if not np.array_equal(ids, ref["ids"]):
        raise ValueError(f"t = {f.t}: the bell's particle ids changed")
    return f.points[body][order, :dim], f.fields["velocity"][body][order, :dim]


def jet_box(xb: np.ndarray, ref: dict, l: float) -> tuple[np.ndarray, float, float]:
    """The margin's centre (horizontal), radius and mean height, for the jet box under it."""
    m = xb[ref["margin"]]
    centre = m[:, :-1].mean(0)
    radius = float(np.mean(np.linalg.norm(m[:, :-1] - centre, axis=1)))
    return centre, radius, float(m[:, -1].mean())


def series(run_dir: Path) -> tuple[dict[str, np.ndarray], list[Frame], object, dict]:
    """The figure's series from a run directory, its frames, its scene and the bell's reference."""
    sc = scenefile.load(str(Path(run_dir) / "scene.toml"))
    dim, l = sc.dim, sc.spacing
    act = sc.actuation[0]
    names = ("t", "force", "height", "apex", "bottom", "velocity", "jet_velocity", "jet_peak",
             "opening", "fluid_velocity")
    cols = {k: [] for k in names}
    fr = list(frames(run_dir))
    ref = _body_reference(fr[0], sc)
    for f in fr:
        xb, vb = _body(f, ref, dim)
        fluid = f.phase == 0
        xf, wf = f.points[fluid, :dim], f.fields["velocity"][fluid, dim - 1]
        centre, radius, zm = jet_box(xb, ref, l)
        inside = ((np.linalg.norm(xf[:, :-1] - centre, axis=1) <= radius)
                  & (xf[:, -1] >= zm - JET_BELOW * l) & (xf[:, -1] <= zm + JET_ABOVE * l))
        cols["t"].append(f.t)
        cols["force"].append(force_at(act, f.t))
        cols["height"].append(xb[:, -1].mean())
        cols["apex"].append(xb[:, -1].max())
        cols["bottom"].append(xb[:, -1].min())
        cols["velocity"].append(vb[:, -1].mean())
        cols["jet_velocity"].append(wf[inside].mean() if inside.any() else np.nan)
        cols["jet_peak"].append(wf[inside].min() if inside.any() else np.nan)
        cols["opening"].append(2.0 * radius)
        cols["fluid_velocity"].append(wf.mean())
    return {k: np.asarray(v, float) for k, v in cols.items()}, fr, sc, ref


def pulses(sc, t_end: float) -> list[tuple[float, float]]:
    """(start, end) of every pulse of the muscle's schedule that starts before t_end."""
    act = sc.actuation[0]
    out, t0 = [], act.start
    while t0 <= min(act.end, t_end - 1e-9):
        out.append((t0, t0 + act.duration))
        t0 += act.period
    return out


def pulse_numbers(s: dict[str, np.ndarray], control: dict[str, np.ndarray],
                  pl: list[tuple[float, float]], period: float) -> dict:
    """Per pulse: the stroke within it, the height kept until the next, the jet; and totals."""
    t, h = s["t"], s["height"]

    def at(x: float) -> int:
        return int(np.argmin(np.abs(t - x)))

    rows = []
    for k, (a, b) in enumerate(pl):
        during = (t >= a - 1e-6) & (t < b - 1e-6)
        nxt = pl[k + 1][0] if k + 1 < len(pl) else min(a + period, t[-1])
        rows.append({
            "start_s": a,
            "height_at_start_m": float(h[at(a)]),
            "stroke_m": float(h[during | (t == t[at(b)])].max() - h[at(a)]),
            "kept_m": float(h[at(nxt)] - h[at(a)]),
            "margin_rise_m": float(s["bottom"][during | (t == t[at(b)])].max()
                                   - s["bottom"][at(a)]),
            "apex_change_m": float(s["apex"][at(b)] - s["apex"][at(a)]),
            "apex_kept_m": float(s["apex"][at(nxt)] - s["apex"][at(a)]),
            "until_s": float(t[at(nxt)]),
            "bell_velocity_max_m_per_s": float(s["velocity"][during].max()),
            "bell_velocity_mean_m_per_s": float(s["velocity"][during].mean()),
            "jet_mean_min_m_per_s": float(np.nanmin(s["jet_velocity"][during])),
            "jet_peak_min_m_per_s": float(np.nanmin(s["jet_peak"][during])),
        })
    on = s["force"] > 0
    first = at(pl[0][0])
    quiet = (t >= pl[0][0] - 3.0) & (t < pl[0][0])
    return {
        "pulses": rows,
        "height_t0_m": float(h[0]),
        "height_first_pulse_m": float(h[first]),
        "height_final_m": float(h[-1]),
        "apex_first_pulse_m": float(s["apex"][first]),
        "apex_final_m": float(s["apex"][-1]),
        "control_height_first_pulse_m": float(control["height"][first]),
        "control_height_final_m": float(control["height"][-1]),
        "pulsed_minus_control_final_m": float(h[-1] - control["height"][-1]),
        "bell_velocity_mean_during_pulses": float(s["velocity"][on].mean()),
        "bell_velocity_mean_between_pulses": float(s["velocity"][~on & (t > pl[0][0])].mean()),
        "jet_mean_during_pulses": float(np.nanmean(s["jet_velocity"][on])),
        "jet_mean_between_pulses": float(np.nanmean(s["jet_velocity"][~on & (t > pl[0][0])])),
        "fluid_velocity_range_after_first_pulse": [float(s["fluid_velocity"][t >= pl[0][0]].min()),
                                                   float(s["fluid_velocity"][t >= pl[0][0]].max())],
        "fluid_velocity_range_3s_before": [float(s["fluid_velocity"][quiet].min()),
                                           float(s["fluid_velocity"][quiet].max())],
    }


def pulse_windows(force: np.ndarray) -> list[tuple[int, int]]:
    """(first, last) row of every run of rows with the muscle's force on."""
    on = (np.asarray(force) > 0).astype(int)
    edges = np.diff(np.concatenate([[0], on, [0]]))
    return list(zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1) - 1, strict=True))


def story(d: dict[str, np.ndarray]) -> dict:
    """The Fig. 5 story as checks (value <= tolerance passes) on the series columns (those of
    ``fig5_series.csv``): the bell strokes up in every pulse and keeps height over every
    cycle, ends above the control (force 0), which does not rise, and a jet leaves the
    opening during the pulses, none in the control."""
    t, v, h, f = d["t"], d["velocity_pulsed"], d["height_pulsed"], d["force"]
    hc, jet, jc = d["height_control"], d["jet_velocity"], d["jet_velocity_control"]
    on = f > 0
    wins = pulse_windows(f)
    first = int(np.flatnonzero(on)[0])
    after = t >= t[first]
    starts = [a for a, _ in wins] + [len(t) - 1]
    return {
        "at least two pulses: -pulses": story_check(-len(wins), -2),
        "same as the control until the first pulse: |height difference| (m)": story_check(
            abs(h[first] - hc[first]), 0.05),
        "moves up during pulses: -mean bell velocity (m/s)": story_check(-v[on].mean(), -0.3),
        "faster than between pulses: between - during (m/s)": story_check(
            v[~on & after].mean() - v[on].mean(), -0.3),
        "strokes up in every pulse: -smallest stroke (m)": story_check(
            -min(h[a:b + 2].max() - h[a] for a, b in wins), -0.4),
        "keeps height over every cycle: -smallest height kept (m)": story_check(
            -np.diff(h[starts]).min(), 0.0),
        "rises from the first pulse: -gain (m)": story_check(-(h[-1] - h[first]), -0.5),
        "ends above the control: -(pulsed - control) at the end (m)": story_check(
            -(h[-1] - hc[-1]), -0.5),
        "the control does not rise: its rise from the first pulse (m)": story_check(
            hc[-1] - hc[first], 0.1),
        "jet during pulses: mean fluid velocity under the opening (m/s)": story_check(
            jet[on].mean(), -0.3),
        "a jet in every pulse: largest of the pulses' lowest (m/s)": story_check(
            max(jet[a:b + 1].min() for a, b in wins), -0.6),
        "no jet in the control: -its mean under the opening (m/s)": story_check(
            -jc[on].mean(), 0.2),
    }


def snapshot_indices(s: dict[str, np.ndarray], pl: list[tuple[float, float]],
                     period: float) -> list[tuple[int, str]]:
    """Frames to draw: start, first pulse (start, strongest jet, end, next), last pulse, end."""
    t = s["t"]

    def at(x: float) -> int:
        return int(np.argmin(np.abs(t - x)))

    def jet(a: float, b: float) -> int:
        sel = np.flatnonzero((t >= a) & (t < b))
        return int(sel[np.nanargmin(s["jet_velocity"][sel])])

    (a, b), (a2, b2) = pl[0], pl[-1]
    out = [(0, "start"), (at(a), "pulse 1 starts"), (jet(a, b), "pulse 1: jet"),
           (at(b), "pulse 1 ends"), (at(min(a + period, t[-1])), "before pulse 2"),
           (jet(a2, b2), f"pulse {len(pl)}: jet"), (len(t) - 1, "end")]
    return out


# -- drawing ----------------------------------------------------------------



def _section(f: Frame, dim: int, y0: float, half: float) -> np.ndarray:
    """Particles of a frame within ``half`` of the section y = y0 (3D), all in 2D."""
    if dim == 2:
        return np.ones(len(f.phase), bool)
    return np.abs(f.points[:, 1] - y0) <= half


def fluid_image(f: Frame, sc, extent: tuple[float, float, float, float], y0: float,
                cell: float) -> np.ndarray:
    """The fluid's vertical velocity splatted on a grid (NaN where there is no water)."""
    dim, l = sc.dim, sc.spacing
    x0, x1, z0, z1 = extent
    sel = (f.phase == 0) & _section(f, dim, y0, 0.5 * l)
    xz = f.points[sel][:, [0, dim - 1]]
    w = f.fields["velocity"][sel, dim - 1]
    bins = (int(round((x1 - x0) / cell)), int(round((z1 - z0) / cell)))
    rng = ((x0, x1), (z0, z1))
    n, _, _ = np.histogram2d(xz[:, 0], xz[:, 1], bins=bins, range=rng)
    nw, _, _ = np.histogram2d(xz[:, 0], xz[:, 1], bins=bins, range=rng, weights=w)
    sigma = 0.6 * l / cell
    n = ndimage.gaussian_filter(n, sigma, mode="constant")
    nw = ndimage.gaussian_filter(nw, sigma, mode="constant")
    bulk = (cell / l) ** 2  # particles per cell in bulk water (the section is l thick in 3D)
    img = np.where(n > 0.35 * bulk, nw / np.maximum(n, 1e-12), np.nan)
    return img.T


def draw_bell(ax, xb: np.ndarray, ref: dict, sc, y0: float, cell: float,
              extent: tuple[float, float, float, float]) -> None:
    """The bell: 2D a band through its two layers; 3D its section splatted and contoured."""
    lb = sc.body[0].spacing
    face, edge = "#f4a259", "#8c3b0c"
    if sc.dim == 2:
        xz = xb[:, [0, -1]]
        outer = np.flatnonzero(ref["outer"])
        inner = np.flatnonzero(~ref["outer"])
        outer = outer[np.argsort(ref["signed"][outer])]
        inner = inner[np.argsort(ref["signed"][inner])]
        ax.add_patch(Polygon(np.vstack([xz[outer], xz[inner[::-1]]]), closed=True, fc=face,
                             ec=edge, lw=0.8, zorder=3))
        circles(ax, xz, lb, facecolors=face, edgecolors="none", zorder=3)
        return
    sel = np.abs(xb[:, 1] - y0) <= lb
    x0, x1, z0, z1 = extent
    bins = (int(round((x1 - x0) / cell)), int(round((z1 - z0) / cell)))
    n, xe, ze = np.histogram2d(xb[sel, 0], xb[sel, -1], bins=bins, range=((x0, x1), (z0, z1)))
    n = ndimage.gaussian_filter(n, 0.6 * lb / cell, mode="constant")
    # 0.3 of the particles per cell of a lattice of spacing lb seen through a slab 2 lb thick
    level = 0.3 * cell ** 2 * 2.0 / lb ** 2
    xc, zc = 0.5 * (xe[1:] + xe[:-1]), 0.5 * (ze[1:] + ze[:-1])
    ax.contourf(xc, zc, n.T, levels=[level, np.inf], colors=[face], zorder=3)
    ax.contour(xc, zc, n.T, levels=[level], colors=[edge], linewidths=0.8, zorder=3)


def draw(path: Path, s: dict, c: dict, fr: list[Frame], fc: list[Frame], sc, ref: dict,
         pl: list[tuple[float, float]], snaps: list[tuple[int, str]], title: str) -> None:
    """Time series over four panels and a row of snapshots (the last: the control's end)."""
    t = s["t"]
    n_snap = len(snaps) + 1
    fig = plt.figure(figsize=(16, 11.6))
    grid = fig.add_gridspec(5, n_snap, height_ratios=[0.6, 1.1, 0.8, 0.8, 2.5], hspace=0.3,
                            wspace=0.05, left=0.06, right=0.93, top=0.94, bottom=0.04)
    axes = [fig.add_subplot(grid[0, :])]
    axes += [fig.add_subplot(grid[i, :], sharex=axes[0]) for i in (1, 2, 3)]
    a_f, a_h, a_v, a_j = axes
    tt = np.linspace(0.0, t[-1], int(t[-1] / 0.005) + 1)
    act = sc.actuation[0]
    ff = np.array([force_at(act, x) for x in tt]) / 1e3
    a_f.fill_between(tt, 0.0, ff, color="tab:red", alpha=0.35, lw=0, step="post")
    a_f.plot(tt, ff, color="tab:red", lw=1.2)
    a_f.set_ylim(-0.1 * act.force / 1e3, 1.45 * act.force / 1e3)
    a_f.set_ylabel("muscle force\nper spring (kN)")
    tap_colours = ("tab:cyan", "tab:olive")
    for k, tap in enumerate(sc.tap):
        side = "right" if tap.velocity[0] < 0 else "left"
        end = min(tap.end, t[-1])
        if tap.start >= t[-1]:
            continue
        for ax in axes:
            ax.axvspan(tap.start, end, color=tap_colours[k % 2], alpha=0.12, lw=0)
        a_f.text(tap.start + 0.1, 1.22 * act.force / 1e3,
                 f"tap {k + 1} ({side}), t = {tap.start:g}-{tap.end:g} s", ha="left",
                 va="center", fontsize=8, color="0.2")
    a_f.set_title(title, fontsize=11, loc="left", pad=30)
    for a, b in pl:
        for ax in axes[1:]:
            ax.axvspan(a, b, color="tab:red", alpha=0.08, lw=0)
    a_h.plot(t, s["apex"], color="tab:orange", lw=1.0, alpha=0.7, label="pulsed: apex")
    a_h.plot(t, c["apex"], color="0.45", lw=1.0, ls=":", label="control: apex")
    a_h.plot(t, s["height"], color="tab:orange", lw=2.2, label="pulsed: centre of mass")
    a_h.plot(t, c["height"], color="0.3", lw=1.6, ls="--",
             label="control (force 0): centre of mass")
    a_h.set_ylabel("bell's height (m)")
    a_h.legend(loc="upper left", fontsize=8, ncol=2, framealpha=0.9)
    lo = min(s["height"].min(), c["height"].min())
    hi = max(s["apex"].max(), c["apex"].max())
    a_h.set_ylim(lo - 0.3, hi + 0.35 * (hi - lo))
    gap = s["height"][-1] - c["height"][-1]
    a_h.annotate(f"{gap:+.2f} m", xy=(t[-1], s["height"][-1]), xytext=(-4, 0),
                 textcoords="offset points", ha="right", va="bottom", fontsize=9,
                 color="tab:orange", fontweight="bold")
    a_v.plot(t, s["velocity"], color="tab:orange", lw=1.5, label="bell, pulsed")
    a_v.plot(t, c["velocity"], color="0.3", lw=1.0, ls="--", label="control")
    a_v.axhline(0.0, color="0.6", lw=0.8)
    a_v.set_ylabel("bell's vertical\nvelocity (m/s)")
    a_v.legend(loc="upper left", fontsize=8, ncol=2, framealpha=0.9)
    a_j.plot(t, s["jet_velocity"], color="tab:blue", lw=1.5,
             label="pulsed: mean of the fluid under the opening")
    a_j.plot(t, s["jet_peak"], color="tab:blue", lw=0.8, alpha=0.5, label="pulsed: its minimum")
    a_j.plot(t, c["jet_velocity"], color="0.3", lw=1.0, ls="--", label="control: mean")
    a_j.axhline(0.0, color="0.6", lw=0.8)
    a_j.set_ylabel("jet: fluid vertical\nvelocity (m/s)")
    a_j.legend(loc="lower left", fontsize=8, ncol=3, framealpha=0.9)
    a_j.set_xlabel("t (s)")
    a_j.set_xlim(0.0, t[-1])
    for ax in axes:
        ax.grid(alpha=0.3)
        if ax is not a_j:
            ax.tick_params(labelbottom=False)
        for i, _ in snaps:
            ax.axvline(t[i], color="0.35", ls=":", lw=1.0)
    top, last, row = a_f.get_ylim()[1], -np.inf, 0
    for n, (i, _) in enumerate(snaps, 1):
        row = 1 - row if t[i] - last < 0.025 * t[-1] else 0  # lift a number that would overlap
        last = t[i]
        a_f.annotate(str(n), (t[i], top), xytext=(0, 15 * row), textcoords="offset points",
                     ha="center", va="bottom", fontsize=9, fontweight="bold",
                     bbox=dict(boxstyle="circle,pad=0.15", fc="white", ec="0.35"),
                     annotation_clip=False)

    # snapshots: a window around the tank's middle, the whole water column
    l = sc.spacing
    dom_lo, dom_hi = sc.domain.lo, sc.domain.hi
    cx = 0.5 * (dom_lo[0] + dom_hi[0])
    cy = 0.5 * (dom_lo[1] + dom_hi[1]) if sc.dim == 3 else 0.0
    half = 11.0 if sc.dim == 2 else 0.5 * (dom_hi[0] - dom_lo[0])
    ztop = max(f.points[f.phase == 0, sc.dim - 1].max() for f in (fr[0], fr[-1])) + l
    extent = (cx - half, cx + half, dom_lo[-1], ztop)
    cell = 0.25 * l
    panels = [(fr[i], f"{n + 1}  {word}", s["opening"][i]) for n, (i, word) in enumerate(snaps)]
    panels.append((fc[-1], f"{n_snap}  control (force 0):\nend", c["opening"][-1]))
    imgs = [fluid_image(f, sc, extent, cy, cell) for f, _, _ in panels]
    vmax = 1.5
    h_ref = s["height"][snaps[1][0]]  # the centre of mass at the first pulse
    for n, ((f, label, opening), img) in enumerate(zip(panels, imgs, strict=True)):
        ax = fig.add_subplot(grid[4, n])
        ax.set_facecolor(AIR)
        im = ax.imshow(img, origin="lower", extent=extent, cmap="RdBu_r", vmin=-vmax,
                       vmax=vmax, interpolation="bilinear", zorder=1)
        xb, _ = _body(f, ref, sc.dim)
        draw_bell(ax, xb, ref, sc, cy, cell, extent)
        ax.axhline(h_ref, color="k", lw=0.6, ls=":", zorder=4)
        ax.plot(xb[:, 0].mean(), xb[:, -1].mean(), marker="+", color="k", ms=8, mew=1.5,
                zorder=5)
        centre, radius, zm = jet_box(xb, ref, l)
        ax.add_patch(Rectangle((centre[0] - radius, zm - JET_BELOW * l), 2.0 * radius,
                               (JET_BELOW + JET_ABOVE) * l, fill=False, ec="k", lw=0.8,
                               ls="--", zorder=4))
        ax.set_xlim(extent[0], extent[1])
        ax.set_ylim(extent[2], extent[3])
        ax.set_aspect("equal")
        ax.tick_params(labelsize=7)
        if n:
            ax.tick_params(labelleft=False)
        else:
            ax.set_ylabel("height (m)")
        ax.set_title(f"{label}\nt = {f.t:.1f} s", fontsize=9)
        ax.set_xlabel(f"x (m); opening {opening:.1f} m", fontsize=8)
    cax = fig.add_axes([0.94, 0.04, 0.008, 0.3])
    fig.colorbar(im, cax=cax, label="fluid vertical velocity (m/s)", extend="both")
    save_small_png(fig, path)
    plt.close(fig)


# -- the figure -------------------------------------------------------------

def _sci(x: float) -> str:
    """4e5 for 400000.0, 350 for 350.0."""
    return f"{x:.3g}".replace("e+0", "e").replace("e+", "e")


def caption(quick: bool, sc, scene: str, numbers: dict, wall: dict, particles: dict,
            dt: np.ndarray, checks: dict | None = None) -> str:
    """The figure's caption: what is plotted, the measured numbers, and the deviations."""
    body = sc.body[0]
    n_fluid = particles.get("fluid", 0)
    n_body = particles.get("moving", 0) - n_fluid
    act = sc.actuation[0]
    p = numbers["pulses"]
    lines = [
        f"Fig. 5 (paper section 4.3), jellyfish, {sc.dim}D{' (quick)' if quick else ''}: scene "
        f"{scene}, a bell (two-layer cap of {body.cap_angle:g} deg, outer radius "
        f"{body.radius:g} m, {n_body} particles at {body.spacing:g} m, specific gravity "
        f"{body.specific_gravity:g}) in a tank of water (fluid spacing l = {sc.spacing:g} m, "
        f"{n_fluid} particles at the start). Its ring muscle contracts with "
        f"{_sci(act.force)} N per spring for {act.duration:g} s every {act.period:g} s from "
        f"t = {act.start:g} s ({len(p)} pulses); the control run is the same scene with force 0.",
        "Top: the muscle's force (the two taps' windows shaded). Then the bell's centre of mass "
        "(mean height of its particles) and apex (its highest particle), and the "
        "control's; the bell's vertical velocity (its particles' mean); the jet: the vertical "
        f"velocity of the fluid under the opening (between the margins, from {JET_BELOW:g} l "
        f"below the margins' mean height to {JET_ABOVE:g} l above; mean and minimum). Pulses "
        "are shaded red. Dotted: the numbered snapshots below (a cross-section: fluid "
        "splatted and coloured by vertical velocity, the bell in orange, + its centre of mass, "
        "dotted line: its height at the first pulse).",
        f"Measured: the bell's centre is at {numbers['height_t0_m']:.2f} m at t = 0 and "
        f"{numbers['height_first_pulse_m']:.2f} m at the first pulse (the column settles), "
        f"{numbers['height_final_m']:.2f} m at the end (apex "
        f"{numbers['apex_first_pulse_m']:.1f} -> {numbers['apex_final_m']:.1f} m); the "
        f"control's goes {numbers['control_height_first_pulse_m']:.2f} -> "
        f"{numbers['control_height_final_m']:.2f} m. Pulsed minus control at the end: "
        f"{numbers['pulsed_minus_control_final_m']:+.2f} m.",
        "Per pulse (start: centre at the start, stroke = highest centre within the pulse minus "
        "that, kept = centre at the next pulse minus that; the lowest particle's rise within "
        "the pulse (the margins curl up and in) and the apex's change by the pulse's end and "
        "by the next pulse; the bell's peak velocity; the jet's most negative mean / minimum):",
    ]
    for k, r in enumerate(p, 1):
        lines.append(f"  {k} (t = {r['start_s']:g} s): {r['height_at_start_m']:.2f} m, stroke "
                     f"{r['stroke_m']:+.2f} m, kept {r['kept_m']:+.2f} m (to "
                     f"{r['until_s']:.1f} s); margins {r['margin_rise_m']:+.1f} m, apex "
                     f"{r['apex_change_m']:+.1f} / {r['apex_kept_m']:+.1f} m; bell "
                     f"{r['bell_velocity_max_m_per_s']:+.2f} m/s, "
                     f"jet {r['jet_mean_min_m_per_s']:+.2f} / {r['jet_peak_min_m_per_s']:+.2f} "
                     "m/s")
    lines.append(f"Mean vertical velocity of the bell during pulses "
                 f"{numbers['bell_velocity_mean_during_pulses']:+.2f} m/s, between them "
                 f"{numbers['bell_velocity_mean_between_pulses']:+.2f} m/s; of the fluid under "
                 f"the opening {numbers['jet_mean_during_pulses']:+.2f} and "
                 f"{numbers['jet_mean_between_pulses']:+.2f} m/s.")
    lo, hi = numbers["fluid_velocity_range_after_first_pulse"]
    qlo, qhi = numbers["fluid_velocity_range_3s_before"]
    lines.append(f"The whole water column also oscillates up and down (it has since it settled, "
                 f"and each step of the muscle's force kicks it): the mean vertical velocity of "
                 f"all the fluid spans {lo:+.2f} to {hi:+.2f} m/s from the first pulse on "
                 f"({qlo:+.2f} to {qhi:+.2f} m/s in the 3 s before it); that is the tank-wide "
                 "red or blue in some snapshots.")
    if checks is not None:
        lines += story_lines(checks)
    lines.append(f"Time step {dt.min():.2g}-{dt.max():.2g} s; wall time "
                 f"{wall['pulsed']:.0f} s (pulsed) and {wall['control']:.0f} s (control) on 1 "
                 "thread.")
    lines.append(DEVIATIONS)
    if quick:
        lines.append(QUICK_DEVIATIONS)
    return "\n".join(lines) + "\n"


def figure(d: Path, scene: str, sets: list[str], tag: str, quick: bool) -> tuple[list[Path],
                                                                                 dict]:
    """Run ``scene`` pulsed and as the control into ``d``, and write its figure and data."""
    suffix = "" if tag == "" else f"_{tag}"
    wall = {}
    for name, extra in (("pulsed", []), ("control", [CONTROL_SET])):
        start = time.perf_counter()
        run_scene(scene, d / f"{name}{suffix}", sets + extra, threads=THREADS)
        wall[name] = time.perf_counter() - start
    return render(d, scene, sets, tag, quick, wall)


def render(d: Path, scene: str, sets: list[str], tag: str, quick: bool,
           wall: dict | None = None) -> tuple[list[Path], dict]:
    """Write the figure, CSV, caption and JSON from the run directories already in ``d``.

    ``wall``: the wall time (s) of making each run; default: the runs' own (run.json).
    Lets the figure be redrawn without running again.
    """
    suffix = "" if tag == "" else f"_{tag}"
    runs = {name: (d / f"{name}{suffix}", run_info(d / f"{name}{suffix}"))
            for name in ("pulsed", "control")}
    if wall is None:
        wall = {name: info["wall_s"] for name, (_, info) in runs.items()}
    s, fr, sc, ref = series(runs["pulsed"][0])
    c, fc, _, _ = series(runs["control"][0])
    if len(c["t"]) != len(s["t"]) or not np.allclose(c["t"], s["t"], atol=1e-6):
        raise RuntimeError(f"{scene}: the control's frames are not at the pulsed run's times")
    pl = pulses(sc, s["t"][-1])
    act = sc.actuation[0]
    numbers = pulse_numbers(s, c, pl, act.period)
    snaps = snapshot_indices(s, pl, act.period)
    dt = diagnostics(runs["pulsed"][0])["dt"][1:]
    info = runs["pulsed"][1]
    stem = f"fig5{suffix}"
    cols = {"t": s["t"], "force": s["force"], "height_pulsed": s["height"],
            "velocity_pulsed": s["velocity"], "jet_velocity": s["jet_velocity"],
            "height_control": c["height"], "apex_pulsed": s["apex"],
            "bottom_pulsed": s["bottom"], "jet_peak": s["jet_peak"],
            "opening_pulsed": s["opening"], "velocity_control": c["velocity"],
            "jet_velocity_control": c["jet_velocity"], "apex_control": c["apex"],
            "fluid_velocity_pulsed": s["fluid_velocity"]}
    csv_path = d / f"{stem}_series.csv"
    write_csv(csv_path, cols, header=(
        f"Fig. 5 series, one row per frame of pulsed{suffix}/ and control{suffix}/ (scene "
        f"{scene}{', quick' if quick else ''}); units: s, N, m, m/s, m/s, m, m, m, m/s, m, m/s, "
        "m/s, m, m/s"))
    checks = story(read_csv(csv_path))  # on the CSV as written, so that it can be rechecked
    text = caption(quick, sc, scene, numbers, wall, info.get("particles", {}), dt, checks)
    png = d / f"{stem}.png"
    title = (f"Fig. 5: jellyfish, {sc.dim}D{' (quick)' if quick else ''}, {scene}: muscle force "
             "and taps, the bell's height (pulsed vs force 0), its velocity, the jet; "
             "snapshots")
    draw(png, s, c, fr, fc, sc, ref, pl, snaps, title)
    cap = d / f"{stem}_caption.txt"
    cap.write_text(text)
    prov = d / f"{stem}_provenance.json"
    write_provenance(prov, {
        "figure": stem, "quick": quick, "scene": scene, "overrides": sets,
        "control_overrides": sets + [CONTROL_SET],
        "run_dirs": {k: relative_to_repo(v[0], d) for k, v in runs.items()},
        "run_wall_s": {k: v[1]["wall_s"] for k, v in runs.items()}, "make_run_wall_s": wall,
        "steps": {k: v[1]["steps"] for k, v in runs.items()}, "threads": info.get("threads"),
        "particles": info.get("particles"), "dt_min_s": float(dt.min()),
        "dt_max_s": float(dt.max()),
        "schedule": {"force_N": act.force, "start_s": act.start, "period_s": act.period,
                     "duration_s": act.duration, "end_s": act.end, "pulses": pl},
        "taps": [{"position": list(tp.position), "velocity": list(tp.velocity),
                  "radius": tp.radius, "start_s": tp.start, "end_s": tp.end} for tp in sc.tap],
        "snapshots": {f"{n} {w}": float(s["t"][i]) for n, (i, w) in enumerate(snaps, 1)},
        "numbers": numbers, "story": checks, "caption": text,
    })
    return [png, csv_path, cap, prov, runs["pulsed"][0], runs["control"][0]], numbers


def make(out: Path, quick: bool) -> list[Path]:
    """Write Fig. 5 (and in full its 3D companion) under ``out/fig5[_quick]``."""
    d = Path(out) / ("fig5_quick" if quick else "fig5")
    d.mkdir(parents=True, exist_ok=True)
    sets = [FRAME_SET] + (list(QUICK_SETS) if quick else [])
    paths, _ = figure(d, SCENE, sets, "", quick)
    if not quick:
        more, _ = figure(d, SCENE_3D, [FRAME_SET_3D], "3d", quick)
        paths += more
    return paths
