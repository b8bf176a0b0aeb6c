"""``python -m validation._dam_break_sensitivity [--out DIR] [--quick]``: the dam break front
vs choices, into ``DIR/dam_break_sensitivity.json`` (default ``validation/output``).

Runs :func:`validation.dam_break.front` (single-threaded) at a/l = 20 and 40
for each variant of :data:`VARIANTS` (walls, kernel and support, viscosity,
EOS) and prints the RMS error against Martin & Moyce for T <= 3 of the
furthest-particle front (the case's check) and of the clustered front
(particles with at least 3 fluid neighbours in the support), and Z at T = 3.
With PySPH installed, also PySPH's own dam break at a/l = 20
(:mod:`refcodes.pysph_dam_break_2d`) for its artificial viscosity alpha =
0.02, 0.1 (its default) and 0.3. Not part of the suite (about two
minutes); it backs the cause stated in :mod:`validation.dam_break`. ``--quick``: the
first two variants at a/l = 10, without PySPH (the tests' smoke run).
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

from telesph.profiles import PROFILES

from .common import provenance_block, write_json
from .dam_break import REFERENCE_WIDTH, T_MAX, G, experiment, front, rms_error

# The base the variants change: the paper's fluid keys, free-slip walls and the scene's
# nu = 1e-4 m^2/s (the defaults when the study was made; pinned so that the labels hold
# whatever the shipped defaults are). A variant's own keys replace the base's.
BASE = {k: v for k, v in PROFILES["paper"].items()
        if k.startswith(("solver.", "material."))}
VARIANTS: dict[str, dict] = {
    "base (free_slip, muller 1.5 l, linear, nu 1e-4)": {},
    "walls clamp": {"walls": "clamp"},
    "walls particles": {"walls": "particles"},
    "cubic_spline 2 l": {"kernel": "cubic_spline", "support_ratio": 2.0},
    "nu 0": {"material": {"viscosity": 0.0}},
    "nu 1e-3": {"material": {"viscosity": 1e-3}},
    "nu 1e-2": {"material": {"viscosity": 1e-2}},
    "tait gamma 7": {"material": {"eos": "tait", "gamma": 7.0}},
    "cubic_spline 2 l, particles, tait": {"walls": "particles", "kernel": "cubic_spline",
                                           "support_ratio": 2.0, "material": {"eos": "tait"}},
}
PYSPH_ALPHA = (0.02, 0.1, 0.3)
DEFAULT_OUT = Path(__file__).resolve().parent / "output"


def base_for(variant: dict) -> dict:
    """The :data:`BASE` keys a variant (``front``'s keywords) does not set itself."""
    own = {f"solver.{k}" for k in variant if k not in ("walls", "material")}
    own |= {f"material.{k}" for k in variant.get("material", {})}
    return {k: v for k, v in BASE.items() if k not in own}


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(prog="python -m validation._dam_break_sensitivity",
                                 description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, default=DEFAULT_OUT)
    ap.add_argument("--quick", action="store_true", help="two variants at a/l = 10, no PySPH")
    args = ap.parse_args(argv)
    variants = dict(list(VARIANTS.items())[:2]) if args.quick else VARIANTS
    resolutions = (10,) if args.quick else (20, 40)
    t_exp, z_exp = experiment()
    rows = []
    for name, kw in variants.items():
        for cells in resolutions:
            r = front(cells, threads=1, sets=base_for(kw), **kw)
            row = {"code": "telesph", "variant": name, "cells": cells,
                   "rms": rms_error(r["T"], r["Z"], t_exp, z_exp),
                   "rms_clustered": rms_error(r["T"], r["Z_clustered"], t_exp, z_exp),
                   "Z_T3": float(np.interp(3.0, r["T"], r["Z"]))}
            rows.append(row)
            print(f"telesph {name:<50} a/l = {cells}: RMS {row['rms']:.3f}, clustered "
                  f"{row['rms_clustered']:.3f}, Z(T = 3) {row['Z_T3']:.2f}", flush=True)
    from refcodes.workers import PYSPH_2D_WORKER, reference_status, run_worker

    if reference_status()["PySPH"]["installed"] and not args.quick:
        dx = REFERENCE_WIDTH / 20
        for alpha in PYSPH_ALPHA:
            cfg = {"dx": dx, "t_end": 1.05 * T_MAX / math.sqrt(2 * G / (REFERENCE_WIDTH + dx)),
                   "options": ["--alpha", alpha]}
            p = run_worker(cfg, {"OMP_NUM_THREADS": "1"}, module=PYSPH_2D_WORKER)
            c = p["lattice"]
            row = {"code": "PySPH", "variant": f"alpha {alpha}", "cells": 20,
                   "rms": rms_error(c["T"], c["Z"], t_exp, z_exp),
                   "rms_clustered": rms_error(c["T"], c["Z_clustered"], t_exp, z_exp),
                   "rms_nominal": rms_error(p["nominal"]["T"], p["nominal"]["Z"], t_exp, z_exp)}
            rows.append(row)
            print(f"PySPH alpha {alpha:<44} a/l = 20: RMS {row['rms']:.3f} (lattice width), "
                  f"clustered {row['rms_clustered']:.3f}, nominal 1 m {row['rms_nominal']:.3f}",
                  flush=True)
    args.out.mkdir(parents=True, exist_ok=True)
    write_json(args.out / "dam_break_sensitivity.json",
               {**provenance_block(), "threads": 1, "quick": args.quick,
                "parameters": {"base": BASE, "variants": variants, "cells": list(resolutions),
                               "pysph_alpha": [] if args.quick else list(PYSPH_ALPHA),
                               "t_max": T_MAX},
                "rows": rows})
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
