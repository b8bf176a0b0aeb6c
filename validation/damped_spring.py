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

Each run (:func:`runs`; its scene :func:`scene`) goes through
``telesph.runner.Run`` into ``DIR/runs/damped_spring/NAME`` and is measured
from that run directory alone (:func:`measure_run`). A scene builds its springs
at rest, so :func:`execute` sets the initial stretch on the built state before
the first step and records it in run.json (``validation.initial``). The
energies come from ``diagnostics.csv``, written every step (kinetic, spring;
the synchronised velocity of the single moving particle from its momentum,
``momentum_x / m``); the free end's displacement from the frames (every step
in the critically damped and overdamped runs, whose overshoot it measures,
every 10 steps elsewhere); the mass from the first frame, the spring, damper
and dt from scene.toml.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from scipy.linalg import expm

from telesph import Domain, Material, Scene, Simulation, Solver, Walls
from telesph.provenance import relative_to_repo
from telesph.scene import Body

from .common import at_most, within
from .runs import by_id, frames, params_of, scene_of, steps_table, with_sets
from .runs import execute as execute_run

NAME = "damped_spring"
# its runs set their initial stretch before the first step: never in the pool of
# ``python -m validation --jobs`` (validation.runs.run_pool), and never resumed
POOLED = False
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


def oscillator(n_moving: int = 1, zeta: float = 0.1, damper: str = "upwind",
               sets=None) -> dict:
    """Mass ``m`` (kg, the scene's mass rule: built once to read it), lowest period (s) and
    damper coefficient ``d`` (N s/m) for ``zeta`` of a single spring and mass."""
    probe = Simulation(with_sets(chain_scene(n_moving, 0.0, 1e-4, damper), sets))
    m = float(probe.particles["m"][probe.particles["phase"] == 1][0])
    return {"m": m, "period": lowest_period(n_moving, m), "d": 2.0 * zeta * math.sqrt(K * m)}


def lowest_period(n_moving: int, m: float) -> float:
    """The chain's lowest undamped period (s), ``n_moving`` masses ``m`` (kg)."""
    undamped = linear_system(np.full(n_moving, m), 0.0)[n_moving:, :n_moving]
    return 2 * math.pi / math.sqrt(np.min(np.abs(np.linalg.eigvals(undamped))))


def scene(quick: bool, n_moving: int = 1, zeta: float = 0.1, periods: float = 5,
          steps_per_period: int = 200, damper: str = "upwind", frame_steps: int = 10,
          sets=None) -> Scene:
    """The chain of one run: ``n_moving`` free particles, damping ratio ``zeta``, dt = T /
    ``steps_per_period``, run for ``periods`` periods (``solver.t_end`` = that many steps
    of dt), a diagnostics row every step (energies, momentum) and a frame (positions,
    mass, id) every ``frame_steps`` steps. Its springs are at rest as built: the run starts
    from the stretch :func:`execute` sets (a scene cannot hold it). ``sets``: more scene
    keys (``{"solver.precision": "float32"}``), as ``--set`` gives them.
    """
    osc = oscillator(n_moving, zeta, damper, sets)
    dt = osc["period"] / steps_per_period
    steps = int(round(periods * steps_per_period))
    sc = chain_scene(n_moving, osc["d"], dt, damper)
    sc.solver.t_end = max(steps, 1) * dt
    sc.output.frame_interval = frame_steps * dt
    sc.output.fields = ("mass", "phase", "id")
    sc.output.diagnostics_every = 1
    return with_sets(sc, sets)


def initial_state(sim: Simulation, orbit: bool = False) -> dict:
    """The stretch a run starts from, per particle in id order: x as built (m), the x
    displacements (m) and y velocities (m/s). Every spring of the chain stretched by
    AMP l_b / n along it; with ``orbit`` the one free end displaced AMP l_b and moving
    sideways at half the peak radial speed, which the upwind and exact dl/dt treat
    differently."""
    P = sim.particles
    order = np.argsort(P["pid"])
    pid = P["pid"][order]
    n_moving = len(pid) - 1
    dx, vy = np.zeros(len(pid)), np.zeros(len(pid))
    if orbit:
        period = lowest_period(1, float(P["m"][P["phase"] == 1][0]))
        free = np.flatnonzero(~P["pinned"][order])[0]
        dx[free] = AMP * LB
        vy[free] = 0.5 * AMP * LB * 2 * math.pi / period
    else:  # stretch every spring equally: displacement grows along the chain
        dx[:] = AMP * LB * np.arange(n_moving + 1) / n_moving
    return {"pid": pid.tolist(), "x0": P.x[order][:, 0].astype(float).tolist(),
            "dx": dx.tolist(), "vy": vy.tolist()}


def execute(sc: Scene, out: Path, params: dict | None = None, orbit: bool = False,
            steps: int | None = None, **kw):
    """Run a chain scene into the run directory ``out`` from its :func:`initial_state`,
    set on the built state before the first step and recorded in run.json, for its
    ``solver.t_end / solver.dt`` steps (or ``steps``); returns the
    :class:`~telesph.runner.RunResult`. ``kw`` go to :func:`validation.runs.execute`."""
    record = {}

    def release(sim):
        init = initial_state(sim, orbit)
        rows = np.searchsorted(np.sort(sim.particles["pid"]), sim.particles["pid"])
        P = sim.particles
        P["x"][:, 0] = P.x[:, 0] + np.asarray(init["dx"])[rows]
        P["v"][:, 1] = np.where(np.asarray(init["vy"])[rows] != 0.0,
                                np.asarray(init["vy"])[rows], P.v[:, 1])
        record.update(init)

    steps = int(round(sc.solver.t_end / sc.solver.dt)) if steps is None else steps
    info = {"initial": record, "orbit": orbit}
    return execute_run(sc, out, case=NAME, params={**(params or {}), "orbit": orbit},
                       prepare=release, steps=steps, info=info, **kw)


def measure_run(run_dir: Path) -> dict:
    """One run's time series from its run directory (SI units): energies per step from
    diagnostics.csv, the free end's displacement per frame, and the exact solution from
    the run's own mass, spring, damper, dt and initial stretch."""
    run_dir = Path(run_dir)
    sc, rec = scene_of(run_dir), params_of(run_dir)
    body, dt = sc.body[0], sc.solver.dt
    d = steps_table(run_dir)
    first = next(frames(run_dir, t_max=0.0))
    order = by_id(first)
    moving = first.phase[order] > 0
    m = float(first.fields["mass"][order][moving][0])
    n_moving = int(moving.sum()) - 1  # one pinned end
    period = lowest_period(n_moving, m)
    init = rec["initial"]
    x_rest = np.asarray(init["x0"])
    a = linear_system(np.full(n_moving, m), body.d)
    y = np.concatenate([np.asarray(init["dx"])[1:], np.zeros(n_moving)])
    step_map = expm(a * dt)
    stiff = -a[n_moving:, :n_moving] * m / K
    e_ref, x_ref = [], []
    for s in range(len(d["step"])):  # over time steps
        if s:
            y = step_map @ y
        xr, vr = y[:n_moving], y[n_moving:]
        e_ref.append(0.5 * m * vr @ vr + 0.5 * K * xr @ stiff @ xr)
        x_ref.append(xr[-1])
    e_ref, x_ref = np.array(e_ref), np.array(x_ref)
    e_sim = d["kinetic"] + d["spring"]
    t_frames, x_end = [], []
    for fr in frames(run_dir):
        t_frames.append(fr.t)
        x_end.append(fr.points[by_id(fr)][-1, 0] - x_rest[-1])
    at = np.searchsorted(d["t"], np.array(t_frames) - 0.5 * dt)  # the step of each frame
    out = {"t": d["t"], "e_sim": e_sim, "e_ref": e_ref, "t_frames": np.array(t_frames),
           "x_end": np.array(x_end), "x_ref": x_ref[at], "e0": e_ref[0], "period": period,
           "dt": dt, "d": body.d, "m": m, "zeta": rec["params"].get("zeta"),
           "steps": int(d["step"][-1]), "run_dir": relative_to_repo(run_dir)}
    if n_moving == 1:
        # The stored v after step s is v_(s-1/2); v at t_s is the mean of v_(s-1/2) and
        # v_(s+1/2): the one moving particle's from the momentum column
        vel = d["momentum_x"] / m
        v_sync = 0.5 * (vel[:-1] + vel[1:])
        out["e_sync"] = 0.5 * m * v_sync**2 + d["spring"][:-1]
    return out


def energy_error(r: dict) -> float:
    """max |E_sim - E_exact| / E0 over the run."""
    return float(np.max(np.abs(r["e_sim"] - r["e_ref"])) / r["e0"])


LEVELS = (100, 200, 400)  # steps per period of the convergence runs


def runs(quick: bool) -> list[tuple[str, dict]]:
    """(run directory name, ``scene()`` keywords and ``orbit``) of every run, in order."""
    out = [(f"underdamped_{damper}", {"zeta": 0.1, "periods": 5, "damper": damper})
           for damper in ("upwind", "exact")]
    out += [(f"orbit_{damper}", {"zeta": 0.1, "periods": 5, "damper": damper, "orbit": True})
            for damper in ("upwind", "exact")]
    # the overshoot is read at every step
    out += [(label, {"zeta": zeta, "periods": 3, "frame_steps": 1})
            for zeta, label in ((1.0, "critical"), (2.0, "overdamped"))]
    out.append(("undamped", {"zeta": 0.0, "periods": 20 if quick else 100}))
    out += [(f"convergence_{n}", {"zeta": 0.1, "periods": 5, "steps_per_period": n})
            for n in LEVELS]
    out.append(("chain", {"n_moving": 3, "zeta": 0.1, "periods": 5}))
    return out


def run(out, quick: bool) -> tuple[list, dict]:
    """Every run of :func:`runs` through a run directory under ``out/runs/damped_spring``,
    then :func:`measure` on what they hold."""
    root = Path(out) / "runs" / NAME
    for name, params in runs(quick):
        kw = {k: v for k, v in params.items() if k != "orbit"}
        execute(scene(quick, **kw), root / name, params=kw, orbit=params.get("orbit", False))
    return measure(root, quick)


def measure(run_dir: Path, quick: bool) -> tuple[list, dict]:
    """The checks and the series to plot, from the case's folder of run directories (one
    per entry of :func:`runs`, each read by :func:`measure_run`)."""
    root = Path(run_dir)
    checks, series = [], {}
    under = {}
    for damper in ("upwind", "exact"):
        r = measure_run(root / f"underdamped_{damper}")
        under[damper] = r
        checks.append(at_most(NAME, f"underdamped energy error, 5 periods, {damper} dl",
                              energy_error(r), 0.02, params={"zeta": 0.1, "dt": "T/200"}))
    diff = float(np.max(np.abs(under["upwind"]["e_sim"] - under["exact"]["e_sim"]))
                 / under["exact"]["e0"])
    checks.append(at_most(NAME, "upwind vs exact dl, along the spring: energy difference / E0",
                          diff, 1e-12, note="identical for collinear motion"))
    # energy after each step (the release itself excluded)
    e_up, e_ex = (measure_run(root / f"orbit_{damper}")["e_sim"][1:]
                  for damper in ("upwind", "exact"))
    series["orbit"] = {"upwind": e_up, "exact": e_ex}
    checks.append(at_most(NAME, "upwind vs exact dl, with sideways motion: energy diff / E0",
                          float(np.max(np.abs(e_up - e_ex)) / e_ex[0]), 0.02,
                          note="the paper's upwind estimate against the projected rate"))
    series["underdamped"] = under["upwind"]
    for zeta, label in ((1.0, "critical"), (2.0, "overdamped")):
        r = measure_run(root / label)
        series[label] = r
        overshoot = max(0.0, -float(np.min(r["x_end"]))) / (AMP * LB)
        checks.append(at_most(NAME, f"{label}: overshoot / initial stretch", overshoot, 0.01,
                              params={"zeta": zeta}))
        checks.append(at_most(NAME, f"{label}: energy error", energy_error(r), 0.02))
    periods = 20 if quick else 100
    r = measure_run(root / "undamped")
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
    errs = [energy_error(measure_run(root / f"convergence_{n}")) for n in LEVELS]
    orders = [math.log(errs[i] / errs[i + 1], 2) for i in range(len(LEVELS) - 1)]
    series["convergence"] = {"steps_per_period": list(LEVELS), "energy_error": errs}
    checks.append(within(NAME, "observed order of convergence in dt (energy)",
                         float(np.mean(orders)), 1.0, 0.3,
                         note="symplectic Euler is first order",
                         params={"errors": errs, "orders": orders}))
    r = measure_run(root / "chain")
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
