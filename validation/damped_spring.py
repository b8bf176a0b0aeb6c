"""Case 4: energy of damped springs against the analytic linear oscillator.

One particle on a spring-damper to a pinned particle, and a chain of three
on nearest-neighbour springs from a pinned end, displaced along the chain
and released. Collinear motion keeps the springs exactly linear, so the
reference is the exact solution of M x'' = -K x - D x' (matrix exponential).
No fluid, no gravity, no viscosity: only the spring stage acts.

Symplectic Euler stores x_n with v_(n-1/2): it is leapfrog with
staggered velocities, so the energy of the stored pair oscillates by about
omega dt / 2 (1.6 % at T/200) while the energy at synchronised velocities
(v_(n-1/2) + v_(n+1/2)) / 2 is second-order. The d = 0 check uses the
synchronised energy and reports the staggered one in its note; every other
energy error is of the stored pair.

Checks (dt = T/200 unless said): the underdamped energy within 2 % of the
analytic one over 5 periods (the paper's upwind dl and the exact rate);
no overshoot when critically damped or overdamped; with d = 0 the energy
error bounded within 1 % over 100 periods (20 in --quick); the observed
order of convergence in dt; the chain within 2 % over 5 periods.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.linalg import expm

from telesph import Domain, Material, Scene, Simulation, Solver, Walls
from telesph.scene import Body

from .common import at_most, within

NAME = "damped_spring"
LB = 0.05  # body spacing, m
K = 1000.0  # N/m
AMP = 0.2  # initial stretch, in body spacings


def chain_scene(n_moving: int, d: float, dt: float, damper: str) -> Scene:
    """A row of n_moving + 1 particles along x, the first pinned, springs to neighbours.

    Serial kernels: for a handful of particles the thread launches cost more
    than the work (results are bitwise the same either way).
    """
    body = Body(shape="box", spacing=LB, lo=(0.0, 0.0), hi=((n_moving + 1) * LB, LB), k=K, d=d,
                h_spr=1.5, damper=damper, pin="region", pin_lo=(-0.01, -0.01),
                pin_hi=(0.5 * LB, LB))
    return Scene(dim=2, domain=Domain((-1.0, -1.0), (1.0, 1.0)), body=[body],
                 gravity=(0.0, 0.0), walls=Walls(model="none"),
                 material=Material(viscosity=0.0, sound_speed=10.0),
                 solver=Solver(spacing=0.1, dt=dt, t_end=1.0, serial=True), name="chain")


def linear_system(masses: np.ndarray, d: float) -> np.ndarray:
    """State matrix of the chain (pinned at its left end), state = (x, v)."""
    n = len(masses)
    stiff = np.zeros((n, n))
    for i in range(n):
        stiff[i, i] = 2.0 if i < n - 1 else 1.0
        if i > 0:
            stiff[i, i - 1] = stiff[i - 1, i] = -1.0
    minv = np.diag(1.0 / masses)
    a = np.zeros((2 * n, 2 * n))
    a[:n, n:] = np.eye(n)
    a[n:, :n] = -K * minv @ stiff
    a[n:, n:] = -d * minv @ stiff
    return a


def simulate(n_moving: int, zeta: float, periods: float, steps_per_period: int,
             damper: str = "upwind") -> dict:
    """Run the chain and its exact solution; returns the time series (SI units)."""
    # the mass comes from the scene's mass rule: build once to read it
    probe = Simulation(chain_scene(n_moving, 0.0, 1e-4, damper))
    m = float(probe.particles["m"][probe.particles["phase"] == 1][0])
    undamped = linear_system(np.full(n_moving, m), 0.0)[n_moving:, :n_moving]
    period = 2 * math.pi / math.sqrt(np.min(np.abs(np.linalg.eigvals(undamped))))
    d = 2.0 * zeta * math.sqrt(K * m)  # zeta of a single spring and mass
    dt = period / steps_per_period
    sim = Simulation(chain_scene(n_moving, d, dt, damper))
    P = sim.particles
    order = np.argsort(P["pid"])
    x_rest = P.x[order][:, 0].copy()
    # stretch every spring equally: displacement grows along the chain
    disp = AMP * LB * np.arange(n_moving + 1) / n_moving
    P["x"][order, 0] = x_rest + disp
    x0 = disp[1:]
    a = linear_system(np.full(n_moving, m), d)
    y0 = np.concatenate([x0, np.zeros(n_moving)])
    steps = int(round(periods * steps_per_period))
    t, e_sim, e_ref, x_end, x_ref, vel, pot = [], [], [], [], [], [], []
    step_map = expm(a * dt)
    y = y0.copy()
    stiff = -a[n_moving:, :n_moving] * m / K
    for s in range(steps + 1):
        if s:
            sim.step()
            y = step_map @ y
        order = np.argsort(P["pid"])
        t.append(sim.t)
        e_sim.append(sim.kinetic_energy() + sim.spring_energy())
        vel.append(P.v[order][1:, 0].astype(float))
        pot.append(sim.spring_energy())
        xr, vr = y[:n_moving], y[n_moving:]
        e_ref.append(0.5 * m * vr @ vr + 0.5 * K * xr @ stiff @ xr)
        x_end.append(P.x[order][-1, 0] - x_rest[-1])
        x_ref.append(xr[-1])
    e_sim, e_ref = np.array(e_sim), np.array(e_ref)
    # The stored v after step s is v_(s-1/2); v at t_s is the mean of v_(s-1/2) and v_(s+1/2)
    vel = np.array(vel)
    v_sync = 0.5 * (vel[:-1] + vel[1:])
    e_sync = 0.5 * m * np.sum(v_sync**2, axis=1) + np.array(pot[:-1])
    return {"t": np.array(t), "e_sim": e_sim, "e_sync": e_sync, "e_ref": e_ref,
            "x_end": np.array(x_end), "x_ref": np.array(x_ref), "e0": e_ref[0],
            "period": period, "dt": dt, "d": d, "m": m, "zeta": zeta}


def orbiting(damper: str, steps_per_period: int = 200, periods: float = 5) -> np.ndarray:
    """Energy history of one damped spring whose free end also moves sideways.

    Upwind and exact dl/dt agree exactly for motion along the spring; a
    transverse velocity (half the peak radial one) shows where they differ.
    """
    r = simulate(1, 0.1, 0, steps_per_period, damper)  # for m and T only
    sim = Simulation(chain_scene(1, r["d"], r["period"] / steps_per_period, damper))
    P = sim.particles
    free = np.flatnonzero(~P["pinned"])[0]
    P["x"][free, 0] += AMP * LB
    P["v"][free, 1] = 0.5 * AMP * LB * 2 * math.pi / r["period"]
    energy = []
    for _ in range(int(periods * steps_per_period)):
        sim.step()
        energy.append(sim.kinetic_energy() + sim.spring_energy())
    return np.array(energy)


def energy_error(r: dict) -> float:
    """max |E_sim - E_exact| / E0 over the run."""
    return float(np.max(np.abs(r["e_sim"] - r["e_ref"])) / r["e0"])


def run(out, quick: bool) -> tuple[list, dict]:
    """Run the case; returns (checks, series to plot and save)."""
    checks, series = [], {}
    under = {}
    for damper in ("upwind", "exact"):
        r = simulate(1, 0.1, 5, 200, damper)
        under[damper] = r
        checks.append(at_most(NAME, f"underdamped energy error, 5 periods, {damper} dl",
                              energy_error(r), 0.02, params={"zeta": 0.1, "dt": "T/200"}))
    diff = float(np.max(np.abs(under["upwind"]["e_sim"] - under["exact"]["e_sim"]))
                 / under["exact"]["e0"])
    checks.append(at_most(NAME, "upwind vs exact dl, along the spring: energy difference / E0",
                          diff, 1e-12, note="identical for collinear motion"))
    e_up, e_ex = orbiting("upwind"), orbiting("exact")
    series["orbit"] = {"upwind": e_up, "exact": e_ex}
    checks.append(at_most(NAME, "upwind vs exact dl, with sideways motion: energy diff / E0",
                          float(np.max(np.abs(e_up - e_ex)) / e_ex[0]), 0.02,
                          note="the paper's upwind estimate against the projected rate"))
    series["underdamped"] = under["upwind"]
    for zeta, label in ((1.0, "critical"), (2.0, "overdamped")):
        r = simulate(1, zeta, 3, 200)
        series[label] = r
        overshoot = max(0.0, -float(np.min(r["x_end"]))) / (AMP * LB)
        checks.append(at_most(NAME, f"{label}: overshoot / initial stretch", overshoot, 0.01,
                              params={"zeta": zeta}))
        checks.append(at_most(NAME, f"{label}: energy error", energy_error(r), 0.02))
    periods = 20 if quick else 100
    r = simulate(1, 0.0, periods, 200)
    series["undamped"] = r
    drift = abs(float(np.mean(r["e_sim"][-200:]) - np.mean(r["e_sim"][:200]))) / r["e0"]
    staggered = float(np.max(np.abs(r["e_sim"] - r["e0"])) / r["e0"])
    checks.append(at_most(NAME, f"d = 0: energy error over {periods} periods",
                          float(np.max(np.abs(r["e_sync"] - r["e0"])) / r["e0"]), 0.01,
                          note="E(x_n, v_n) with v_n = (v_(n-1/2) + v_(n+1/2)) / 2, the "
                          "leapfrog reading of symplectic Euler; with the stored staggered "
                          f"v_(n-1/2) the error is {staggered:.4f} (about omega dt / 2)"))
    checks.append(at_most(NAME, f"d = 0: drift of the period-mean energy over {periods} periods",
                          drift, 0.001))
    levels = [100, 200, 400]
    errs = [energy_error(simulate(1, 0.1, 5, n)) for n in levels]
    orders = [math.log(errs[i] / errs[i + 1], 2) for i in range(len(levels) - 1)]
    series["convergence"] = {"steps_per_period": levels, "energy_error": errs}
    checks.append(within(NAME, "observed order of convergence in dt (energy)",
                         float(np.mean(orders)), 1.0, 0.3,
                         note="symplectic Euler is first order",
                         params={"errors": errs, "orders": orders}))
    r = simulate(3, 0.1, 5, 200)
    series["chain"] = r
    checks.append(at_most(NAME, "chain of 3: energy error, 5 periods", energy_error(r), 0.02))
    return checks, series


def plot(series: dict, path) -> None:
    """Energy against time with the analytic curves, and the convergence panel."""
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 3, figsize=(12, 6.5))
    panels = ["underdamped", "critical", "overdamped", "undamped", "chain"]
    for ax, key in zip(axes.flat, panels, strict=False):
        r = series[key]
        t = r["t"] / r["period"]
        ax.plot(t, r["e_ref"] / r["e0"], "k-", lw=1.2, label="analytic")
        ax.plot(t, r["e_sim"] / r["e0"], "C1--", lw=1.0, label="telesph")
        if key == "undamped":
            ax.plot(t[:-1], np.asarray(r["e_sync"]) / r["e0"], "C2-", lw=1.0,
                    label="telesph, synchronised v")
            ax.legend(fontsize=7)
        else:
            ax.set_yscale("log")
        ax.set_title(f"{key} (zeta = {r['zeta']:g})")
        ax.set_xlabel("t / T")
        ax.set_ylabel("E / E0")
    axes.flat[0].legend()
    ax = axes.flat[5]
    c = series["convergence"]
    dts = 1.0 / np.array(c["steps_per_period"])
    ax.loglog(dts, c["energy_error"], "o-", label="max |E - E_exact| / E0")
    ax.loglog(dts, c["energy_error"][0] * dts / dts[0], "k:", label="first order")
    ax.set_xlabel("dt / T")
    ax.legend()
    ax.set_title("convergence (zeta = 0.1)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
