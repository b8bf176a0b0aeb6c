"""``python -m validation._archimedes_size [--out DIR] [--runs DIM:SIDE ...] [--resume]
[--measure]``:
Archimedes (a) against the pinned box's size, and where its fluid force comes from.

Part (a) of :mod:`validation.archimedes` (a pinned box of specific gravity 0.5 at
mid-depth, the shipped body model, its full duration and averaging window) for boxes of
several sides (:data:`RUNS`: ``DIM:SIDE`` in fluid spacings l). Each run goes into
``DIR/runs/archimedes_size/aDIMd_SIDE`` through :func:`validation.runs.execute` (with
``--resume``, a run stopped at this commit continues from its checkpoint, a finished one
is kept) and is measured with
:func:`validation.archimedes.fixed_force`. At the run's last state the vertical fluid
force on the box is split (:func:`decompose`) into

- ``body_term``: what the box particles' own pressure gives (the p_i / rho_i^2 half of
  each body-fluid pair of the consistent pressure force: the fluid's pressures set to 0),
- ``fluid_term``: what the fluid's pressure gives (the p_j / rho_j^2 half: the box's
  pressures set to 0); the force is linear in the pressures, so the two add up to
  ``pressure``, the pressure force alone,
- ``viscous``: the viscosity and artificial viscosity,

all over rho0 g V, with the box's outer layer's pressure over the hydrostatic pressure
at its height (fitted on the fluid away from the box). Not part of the suite: a 3D run
takes an hour or more on 2 cores. Results: ``DIR/archimedes_size.json`` (commit,
machine, one row per finished run with the commit it ran at); ``--measure`` only
measures what is finished. A finished run directory of the same scene made by another
study may be put in a run's place (each row records the commit and the module that made
its run).
"""

from __future__ import annotations

import argparse
import glob
import sys
from pathlib import Path

import numpy as np

from . import archimedes
from .common import provenance_block, write_json
from .runs import execute, run_info, set_resume

NAME = "archimedes_size"
DEFAULT_OUT = Path(__file__).resolve().parent / "output"
RUNS = ("2:4", "2:6", "2:8", "2:10", "2:16", "2:24", "3:3", "3:6", "3:8")


def parse_run(text: str) -> tuple[int, float]:
    """``"DIM:SIDE"`` -> (dim, side in m: the case's fluid spacing l is 1 m); dim 2 or 3."""
    try:
        dim, side = text.split(":")
        dim, side = int(dim), float(side)
    except ValueError:
        raise SystemExit(f"--runs {text!r}: expected DIM:SIDE, e.g. 3:6") from None
    if dim not in (2, 3) or side <= 0:
        raise SystemExit(f"--runs {text!r}: DIM is 2 or 3, SIDE > 0 (fluid spacings)")
    return dim, side


def run_dir(out: Path, dim: int, side: float) -> Path:
    """The run directory of one box under ``out``."""
    return Path(out) / "runs" / NAME / f"a{dim}d_{side:g}"


def decompose(path: Path) -> dict:
    """The vertical fluid force on the pinned box at the run's last checkpoint, by term
    (module docstring), over rho0 g V; the outer layer's pressure / hydrostatic."""
    from telesph import fluid
    from telesph.runner import load_checkpoint
    from telesph.simulation import Simulation

    from .runs import scene_of

    sc = scene_of(path)
    sim = Simulation(sc)
    last = sorted(glob.glob(str(path / "checkpoints" / "*.npz")))[-1]
    sim.set_state(load_checkpoint(Path(last)))
    sim.compute_forces()
    ctx = sim.ctx
    A, k, L, S, n = ctx.particles.arrays, ctx.k, ctx.lists, ctx.scratch, ctx.particles.n
    phase, dim = A["phase"][:n], sc.dim
    body = phase > 0
    b = sc.body[0]
    side = b.hi[0] - b.lo[0]
    ref = archimedes.RHO0 * archimedes.G * side**dim

    def force(p, mu, av) -> float:
        a = np.zeros_like(A["a"])
        fluid.pressure_viscosity_acceleration(
            A["x"], A["v"], A["m"], A["rho"], p, A["p_bb"], A["phase"], n, L.start, L.index,
            k.kc, k.pressure_form, mu, av, ctx.scene.walls.viscosity, L.wall_lists,
            ctx.body_pressure, S.q, S.q_bb, a)
        return float(np.sum(A["m"][:n][body] * a[:n][body, dim - 1])) / ref

    total = force(A["p"], k.mu, k.av)
    pressure = force(A["p"], 0.0, 0.0)
    p_body, p_fluid = A["p"].copy(), A["p"].copy()
    p_body[:n][phase == 0] = 0.0
    p_fluid[:n][body] = 0.0
    x = A["x"][:n, :dim]
    centre = x[body].mean(axis=0)
    away = (phase == 0) & (np.max(np.abs(x[:, :dim - 1] - centre[:dim - 1]), axis=1)
                           > side / 2 + 2 * sc.spacing)
    z = x[:, -1]
    mid = away & (z > 2 * sc.spacing) & (z < z[away].max() - 2 * sc.spacing)
    slope, icpt = np.polyfit(z[mid], A["p"][:n][mid], 1)
    lo, hi = np.asarray(b.lo), np.asarray(b.hi)
    inward = np.min(np.minimum(x[body] - lo, hi - x[body]), axis=1)
    outer = inward < b.spacing
    hydro = slope * x[body][outer, -1] + icpt
    return {"t": sim.t, "total": total, "pressure": pressure,
            "body_term": force(p_body, 0.0, 0.0), "fluid_term": force(p_fluid, 0.0, 0.0),
            "viscous": total - pressure,
            "gradient_over_rho0_g": float(-slope / (archimedes.RHO0 * archimedes.G)),
            "outer_layer_p_over_hydrostatic": float(np.mean(A["p"][:n][body][outer] / hydro))}


def measure(out: Path, runs) -> list[dict]:
    """One row per finished run of ``runs`` ((dim, side) pairs)."""
    rows = []
    for dim, side in runs:
        path = run_dir(out, dim, side)
        if not (path / "run.json").exists():
            continue
        info = run_info(path)
        if info.get("status") != "completed":
            continue
        r = archimedes.fixed_force(path, quick=False)
        rows.append({"dim": dim, "side": side, "commit": info.get("commit"),
                     "source": info.get("source"),
                     "ratio": r["ratio"], "stderr": r["stderr"],
                     "particles": r["particles"], "steps": r["steps"], "wall_s": r["wall_s"],
                     "terms": decompose(path)})
        t = rows[-1]["terms"]
        print(f"{dim}D side {side:g} l: force / rho0 g V {r['ratio']:.4f} "
              f"(+- {r['stderr']:.4f}); body term {t['body_term']:.3f}, fluid term "
              f"{t['fluid_term']:.3f}, viscous {t['viscous']:.4f}; outer layer p / "
              f"hydrostatic {t['outer_layer_p_over_hydrostatic']:.3f}", flush=True)
    return rows


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(prog="python -m validation._archimedes_size",
                                 description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, default=DEFAULT_OUT)
    ap.add_argument("--runs", nargs="+", default=list(RUNS), metavar="DIM:SIDE")
    ap.add_argument("--resume", action="store_true",
                    help="continue the runs a stopped study of this commit left")
    ap.add_argument("--measure", action="store_true", help="measure finished runs only")
    args = ap.parse_args(argv)
    set_resume(args.resume)
    runs = [parse_run(r) for r in args.runs]
    if not args.measure:
        for dim, side in runs:
            params = {"part": "a", "dim": dim, "size": side}
            execute(archimedes.scene(False, **params), run_dir(args.out, dim, side),
                    case=NAME, params=params)
    rows = measure(args.out, runs)
    write_json(Path(args.out) / f"{NAME}.json",
               {**provenance_block(), "runs": [f"{d}:{s:g}" for d, s in runs], "rows": rows})
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
