"""Case 2: Archimedes' buoyancy, for a rigid-ish body and a telescopic one.

Paper units (l = 1 m fluid spacing, g = 6 m/s^2, rho0 = 1000 kg/m^3), 2D,
body spacing l_b = 0.5 l, stiff springs (k = 4e5 N/m, h_spr = 2.4), the
cubic spline at h = 2 l, boundary-particle walls, nu = 1.5 m^2/s. Each part
runs with both density formulations (METHOD.md 7.2: ``mass`` summation, the
paper's, and ``volume``, rest-volume summation).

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
    For L^dens off, literal, body_fluid and rest_volume (volume summation
    only), body-body pressure off and on. Target |s_measured - s*| <= 0.03.
"""

from __future__ import annotations

import itertools
import math

import numpy as np

from telesph import Domain, FluidBlock, Material, Scene, Simulation, Solver, Walls
from telesph.scene import Actuation, Body

from .common import Timer, within
from .hydrostatic import surface_height

NAME = "archimedes"
G = 6.0
RHO0 = 1000.0
L = 1.0
LB = 0.5
DENSITIES = ("mass", "volume")


def tank(width: float, depth: float, body: Body, density: str, t_end: float,
         actuation: list | None = None) -> Scene:
    """A walled tank of fluid ``depth`` deep, ``width`` wide, with one body, m."""
    return Scene(dim=2, domain=Domain((0.0, 0.0), (width, 1.6 * depth)),
                 fluid=[FluidBlock((0.0, 0.0), (width, depth), L)], body=[body],
                 actuation=actuation or [], gravity=(0.0, -G), walls=Walls(model="particles"),
                 material=Material(rest_density=RHO0, viscosity=1.5),
                 solver=Solver(kernel="cubic_spline", support_ratio=2.0, density=density,
                               t_end=t_end, threads=1),
                 name="archimedes")


def box(lo, hi, sg: float, **kw) -> Body:
    """A box body of specific gravity ``sg`` between corners lo, hi (m), stiff springs."""
    kw.setdefault("ldens", "body_fluid")
    return Body(shape="box", spacing=LB, lo=tuple(lo), hi=tuple(hi), specific_gravity=sg,
                k=4e5, d=2000.0, h_spr=2.4, **kw)


def _body(sim: Simulation) -> np.ndarray:
    return sim.particles["phase"] > 0


def fixed_force(density: str, quick: bool, side: float | None = None) -> dict:
    """(a): time-averaged vertical fluid force on a pinned, fully submerged box."""
    side = side or (4.0 if quick else 10.0)
    width, depth = 4 * side, 3 * side
    t_end, window = (5.0, 2.0) if quick else (20.0, 12.0)
    c = (width / 2, depth / 2)
    lo, hi = (c[0] - side / 2, c[1] - side / 2), (c[0] + side / 2, c[1] + side / 2)
    body = box(lo, hi, 0.5, pin="region", pin_lo=(lo[0] - 1, lo[1] - 1),
               pin_hi=(hi[0] + 1, hi[1] + 1))
    sim = Simulation(tank(width, depth, body, density, t_end))
    with Timer() as clock:
        sim.run(t_end=t_end - window)
        t, f = [], []
        while sim.t < t_end:
            sim.run(steps=5)
            sel = _body(sim)
            t.append(sim.t)
            f.append(float(np.sum(sim.particles["m"][sel] * sim.particles["a"][sel, 1])))
    ref = RHO0 * G * side * side
    # standard error of the mean from 8 consecutive blocks (the force is noisy and correlated)
    blocks = np.array([np.mean(b) for b in np.array_split(np.asarray(f), 8)]) / ref
    return {"density": density, "t": t, "force": f, "reference": ref,
            "ratio": float(np.mean(f) / ref), "stderr": float(blocks.std(ddof=1) / math.sqrt(8)),
            "particles": int(sim.particles.n), "steps": sim.step_count, "wall_s": clock.seconds}


def _axes(x: np.ndarray) -> tuple[np.ndarray, float]:
    """Centroid (2,) and tilt (deg, of the principal axis nearest horizontal)."""
    c = x.mean(axis=0)
    w, vec = np.linalg.eigh(np.cov((x - c).T))
    major = vec[:, np.argmax(w)]
    return c, math.degrees(math.atan2(major[1], major[0]) % math.pi)


def floating_draft(density: str, quick: bool, bh: float | None = None) -> dict:
    """(b): equilibrium draft of a free box of specific gravity 0.5 (2 bh x bh)."""
    bh = bh or (4.0 if quick else 12.0)
    bw = 2 * bh
    width, depth = 4 * bw, 3 * bh
    t_end, window = (10.0, 3.0) if quick else (45.0, 22.0)  # full: about two seiche periods
    bottom = depth - 0.4 * bh
    lo, hi = (width / 2 - bw / 2, bottom), (width / 2 + bw / 2, bottom + bh)
    sim = Simulation(tank(width, depth, box(lo, hi, 0.5), density, t_end))
    with Timer() as clock:
        t, draft, tilt = [], [], []
        while sim.t < t_end:
            sim.run(steps=10)
            P = sim.particles
            xb = P.x[_body(sim)][:, :2].astype(float)
            c, angle = _axes(xb)
            tilt_deg = min(angle, 180 - angle)
            xf = P.x[sim.fluid()][:, :2].astype(float)
            away = np.abs(xf[:, 0] - c[0]) > 0.5 * bw + 2 * L
            level = surface_height(xf[away], L)
            t.append(sim.t)
            draft.append(level - (c[1] - 0.5 * bh * math.cos(math.radians(tilt_deg))))
            tilt.append(tilt_deg)
    t, draft = np.array(t), np.array(draft)
    last = t > t_end - window
    return {"density": density, "t": t, "draft_over_height": draft / bh,
            "ratio": float(np.mean(draft[last]) / (0.5 * bh)),
            "tilt_deg": float(np.max(np.array(tilt)[last])), "particles": int(sim.particles.n),
            "steps": sim.step_count, "wall_s": clock.seconds}


def squeezed(s: float, density: str, ldens: str, body_pressure: bool, quick: bool) -> dict:
    """(c): mean vertical velocity (m/s) of a submerged box of s.g. 0.7 contracted by s."""
    width, depth, side = (16.0, 14.0, 4.0) if quick else (24.0, 22.0, 6.0)
    t_end = 6.0 if quick else 8.0
    c = (width / 2, depth / 2)
    lo, hi = (c[0] - side / 2, c[1] - side / 2), (c[0] + side / 2, c[1] + side / 2)
    body = box(lo, hi, 0.7, ldens=ldens, body_pressure=body_pressure)
    act = Actuation(body=0, times=(0.0, 1.0), forces=(0.0, 1.0 - s), unit="strain")
    sim = Simulation(tank(width, depth, body, density, t_end, [act]))
    with Timer() as clock:
        t, z, area = [], [], []
        while sim.t < t_end:
            sim.run(steps=10)
            xb = sim.particles.x[_body(sim)][:, :2].astype(float)
            t.append(sim.t)
            z.append(float(xb[:, 1].mean()))
            area.append(float(np.prod(np.ptp(xb, axis=0) + LB)))
    t, z = np.array(t), np.array(z)
    late = t >= t_end - 5.0
    slope = float(np.polyfit(t[late], z[late], 1)[0])
    return {"s": s, "density": density, "ldens": ldens, "body_pressure": body_pressure,
            "t": t, "z": z - z[0], "velocity": slope,
            "area_ratio": float(np.mean(np.array(area)[late]) / side**2),
            "particles": int(sim.particles.n), "steps": sim.step_count,
            "wall_s": clock.seconds}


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
        return [("volume", "rest_volume", True), ("volume", "off", False)]
    combos = []
    for density in DENSITIES:
        names = ("off", "literal", "body_fluid") + (("rest_volume",) if density == "volume"
                                                    else ())
        combos += [(density, n, bp) for n, bp in itertools.product(names, (False, True))]
    return combos


S_ANALYTIC = math.sqrt(0.7)


def run(out, quick: bool) -> tuple[list, dict]:
    """Parts (a)-(c); checks per density formulation and L^dens variant."""
    checks, series = [], {"fixed": [], "float": [], "squeeze": []}
    densities = ("volume",) if quick else DENSITIES
    for density in densities:
        r = fixed_force(density, quick)
        series["fixed"].append(r)
        checks.append(within(NAME, f"(a) {density}: fluid force / (rho0 g V)", r["ratio"], 1.0,
                             0.05, note=f"standard error of the mean {r['stderr']:.3f}",
                             params={k: r[k] for k in ("particles", "steps", "wall_s")}))
        r = floating_draft(density, quick)
        series["float"].append(r)
        checks.append(within(NAME, f"(b) {density}: draft / (0.5 height), s.g. 0.5", r["ratio"],
                             1.0, 0.05, note=f"max tilt {r['tilt_deg']:.2f} deg",
                             params={k: r[k] for k in ("particles", "steps", "wall_s")}))
    svals = ([0.95, 0.85, 0.75] if quick else
             [0.95, 0.9, 0.87, 0.85, 0.83, 0.81, 0.79, 0.77, 0.74, 0.7])
    thresholds = []
    for density, ldens, bp in variants(quick):
        runs = [squeezed(s, density, ldens, bp, quick) for s in svals]
        series["squeeze"] += runs
        s_meas = threshold(svals, [r["velocity"] for r in runs])
        label = f"{density}, ldens {ldens}, body pressure {'on' if bp else 'off'}"
        thresholds.append({"density": density, "ldens": ldens, "body_pressure": bp,
                           "threshold": s_meas})
        value = s_meas if np.isfinite(s_meas) else (1.0 if runs[0]["velocity"] <= 0 else 0.0)
        checks.append(within(NAME, f"(c) {label}: sink threshold s", value, S_ANALYTIC, 0.03,
                             note="no sign change in the sweep" if not np.isfinite(s_meas)
                             else "", params={"s": svals, "velocities": [r["velocity"]
                                                                           for r in runs]}))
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
        ax.plot(r["t"], np.asarray(r["force"]) / r["reference"], label=f"{r['density']} "
                f"summation (mean {r['ratio']:.3f})")
    ax.axhline(1.0, color="k", lw=1, label="rho0 g V")
    ax.axhspan(0.95, 1.05, color="0.9", zorder=0)
    ax.set(xlabel="t (s)", ylabel="vertical fluid force / (rho0 g V)",
           title="(a) pinned box, fully submerged")
    ax.legend(fontsize=8)
    ax = axes[1]
    for r in series["float"]:
        ax.plot(r["t"], r["draft_over_height"], label=f"{r['density']} summation "
                f"(draft ratio {r['ratio']:.3f})")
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
