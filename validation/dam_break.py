"""Case 5: 2D dam break against Martin & Moyce (1952).

A column a wide and 2a tall (n^2 = 2) collapses along a dry floor 6a long
(free-slip walls). The surge front (the furthest fluid particle plus half a
spacing) is written in Martin & Moyce's form Z = x / a against
T = t sqrt(2 g / a) and compared with their points for T <= 3, at two
resolutions. Tolerance (stated here): RMS of Z_sim - Z_exp at most 0.25
(about 10 % of the front position over that range; SPH dam breaks run ahead
of the experiment early on, where the gate's removal slowed the real one).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from telesph import Simulation, scenes

from .common import Timer, at_most

NAME = "dam_break"
A = 0.4  # column width, m
G = 9.81
T_MAX = 3.0
DATA = Path(__file__).resolve().parent / "data" / "martin_moyce_1952.csv"


def experiment() -> tuple[np.ndarray, np.ndarray]:
    """Martin & Moyce's (T, Z) points."""
    data = np.loadtxt(DATA, delimiter=",", comments="#", skiprows=6)
    return data[:, 0], data[:, 1]


def front(cells: int) -> dict:
    """Run the collapse with ``cells`` particles across the column; (T, Z) series."""
    spacing = A / cells
    sc = scenes.dam_break(dim=2, spacing=spacing, width=A, tank=6.0 * A, walls="free_slip")
    sim = Simulation(sc)
    scale = math.sqrt(2 * G / A)
    t_end = T_MAX / scale * 1.05
    T, Z = [0.0], [1.0]
    with Timer() as clock:
        while sim.t < t_end:
            sim.run(steps=10)
            x = sim.particles.x[sim.fluid()][:, 0]
            T.append(sim.t * scale)
            Z.append((x.max() + 0.5 * spacing) / A)
    return {"cells": cells, "spacing": spacing, "T": np.array(T), "Z": np.array(Z),
            "particles": int(sim.fluid().sum()), "steps": sim.step_count,
            "wall_s": clock.seconds}


def run(out, quick: bool) -> tuple[list, dict]:
    """Two resolutions; RMS front error for T <= 3 against the experiment."""
    t_exp, z_exp = experiment()
    keep = t_exp <= T_MAX
    runs, checks = [], []
    for cells in ((10, 20) if quick else (20, 40)):
        r = front(cells)
        z_sim = np.interp(t_exp[keep], r["T"], r["Z"])
        r["rms"] = float(np.sqrt(np.mean((z_sim - z_exp[keep]) ** 2)))
        runs.append(r)
        checks.append(at_most(NAME, f"front RMS error Z, T <= 3, a/l = {cells}", r["rms"], 0.25,
                              params={k: r[k] for k in ("spacing", "particles", "steps",
                                                        "wall_s")}))
    return checks, {"runs": runs, "experiment": {"T": t_exp, "Z": z_exp},
                    "particles": sum(r["particles"] for r in runs)}


def plot(series: dict, path) -> None:
    """Z against T for each resolution with Martin & Moyce's points."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5.5, 4))
    e = series["experiment"]
    ax.plot(e["T"], e["Z"], "ks", ms=5, mfc="none", label="Martin & Moyce (1952)")
    for r in series["runs"]:
        ax.plot(r["T"], r["Z"], "-", label=f"telesph a/l = {r['cells']} (RMS {r['rms']:.2f})")
    ax.set_xlim(0, 3.5)
    ax.set_ylim(1, 5)
    ax.set_xlabel("T = t sqrt(2g/a)")
    ax.set_ylabel("Z = x / a")
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
