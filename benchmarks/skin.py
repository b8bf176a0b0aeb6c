"""Neighbour lists with a skin (``solver.skin``): what keeping the lists buys, and when.

The 3D dam break of :mod:`benchmarks.throughput` with boundary particles at
support 2 l, one thread, fixed dt. Two states: at rest (t = 0) and in
motion (after ``T_MOTION`` s of collapse, run here with skin 0). From each,
every skin of :data:`SKINS` steps ``STEPS`` steps in turns (``CHUNK`` at a
time, so that the machine's drift hits all alike); reported per state and
skin: the median seconds per step, the speed-up over skin 0, the steps per
list build and the list entries per fluid particle. The lists are exact at
any skin (tests/test_skin.py), so this is a pure speed trade: a larger skin
keeps the lists longer but makes every density and force sum longer. Skin 0,
the default, runs the pair lists (each pair once: :mod:`telesph.pair_scan`),
a skin the full lists, so the entries per particle of skin 0 count each pair
about once and a skin's twice.
Writes ``skin.json`` and ``skin.png``. ``--quick``: 4,000 particles, a few
steps.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from .common import footer, metadata, source_fingerprint, write_json
from .throughput import geometry, probe_scene

SKINS = (0.0, 0.05, 0.1, 0.2)
T_MOTION = 0.15  # s of collapse before the "in motion" state
STEPS = 60
CHUNK = 10


def _scene(geo: dict, dt: float, skin: float):
    from telesph import scenes

    return scenes.dam_break(dim=3, spacing=geo["spacing"], width=geo["width"], tank=geo["tank"],
                            walls="particles", dt=dt, support_ratio=2.0, threads=1, skin=skin)


def measure(geo: dict, dt: float, state: dict, steps: int, chunk: int) -> list[dict]:
    """Every skin from ``state``, in turns: one row per skin."""
    from telesph import PHASE_FLUID, Simulation

    sims = {}
    for skin in SKINS:
        sim = Simulation(_scene(geo, dt, skin))
        sim.set_state(dict(state))
        sim.run(steps=2)  # the first build, kernels loaded
        sims[skin] = sim
    builds0 = {skin: sim.ctx.lists.builds for skin, sim in sims.items()}
    seconds = {skin: [] for skin in SKINS}
    for _ in range(max(steps // chunk, 1)):
        for skin, sim in sims.items():
            t0 = time.perf_counter()
            sim.run(steps=chunk)
            seconds[skin].append((time.perf_counter() - t0) / chunk)
    base = float(np.median(seconds[0.0]))
    rows = []
    for skin, sim in sims.items():
        P = sim.particles
        fluid = P.count(PHASE_FLUID)
        s = float(np.median(seconds[skin]))
        built = sim.ctx.lists.builds - builds0[skin]
        timed = chunk * len(seconds[skin])
        rows.append({"skin": skin, "median_s_per_step": s, "speed_up": base / s,
                     "steps_per_build": timed / built if built else None, "builds": built,
                     "timed_steps": timed,
                     "list_entries_per_fluid_particle": sim.ctx.lists.entries() / fluid,
                     "v_max_m_per_s": float(np.linalg.norm(P.v, axis=1).max())})
    return rows


def run(out: Path, quick: bool) -> dict:
    """Both states, every skin; returns the results written to ``skin.json``."""
    from telesph import Simulation

    src = source_fingerprint()
    geo = geometry(4_000 if quick else 50_000)
    dt = probe_scene(geo, "particles")["dt_s"]
    steps, chunk = (4, 2) if quick else (STEPS, CHUNK)
    t_motion = 20 * dt if quick else T_MOTION
    start = Simulation(_scene(geo, dt, 0.0))
    states = {"at rest": start.get_state()}
    start.run(t_end=t_motion)
    states[f"in motion (t = {start.t:.3g} s)"] = start.get_state()
    results = {}
    for name, state in states.items():
        results[name] = measure(geo, dt, state, steps, chunk)
        for r in results[name]:
            per = "never rebuilt" if r["steps_per_build"] is None else (
                f"{r['steps_per_build']:.1f} steps per build")
            print(f"{name}: skin {r['skin']:g}: {1e3 * r['median_s_per_step']:.2f} ms/step, "
                  f"x{r['speed_up']:.2f}, {per}, "
                  f"{r['list_entries_per_fluid_particle']:.1f} list entries per fluid particle")
    params = {"geometry": geo, "dt_s": dt, "walls": "particles", "support_ratio": 2.0,
              "skins": list(SKINS), "steps": steps, "chunk": chunk, "t_motion_s": t_motion,
              "fluid_particles": int(start.fluid().sum())}
    data = {**metadata("skin", 1, params, quick, src), "results": results}
    write_json(out / "skin.json", data)
    _plot(out / "skin.png", data)
    return data


def _plot(path: Path, data: dict) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.0, 3.6))
    states = list(data["results"])
    width = 0.8 / len(states)
    for k, name in enumerate(states):
        rows = data["results"][name]
        x = np.arange(len(rows)) + (k - (len(states) - 1) / 2) * width
        ax.bar(x, [r["speed_up"] for r in rows], width, label=name)
    ax.axhline(1.0, color="k", lw=0.8)
    ax.set_xticks(np.arange(len(SKINS)), [f"skin {s:g} h" for s in SKINS])
    ax.set_ylabel("speed-up over skin 0 (same state)")
    ax.set_title(f"neighbour-list skin, 3D dam break, "
                 f"{data['parameters']['fluid_particles']:,} fluid particles, 1 thread",
                 fontsize=9)
    ax.legend(fontsize=8)
    fig.tight_layout(rect=(0, 0.05, 1, 1))
    footer(fig, data)
    fig.savefig(path, dpi=110)
    plt.close(fig)
