"""Quick-mode tolerances, derived from the convergence series of a full validation run.

    python -m validation.quick_tolerances [--runs DIR] [--out FILE]

The quick mode runs the cases coarser, so a check whose error falls with the
particle spacing l cannot be held to the full tolerance there. Such a check
gets, in quick mode, the full tolerance carried to the quick spacing by the
order of convergence the full run measured:

    tol_quick = tol_full * (l_quick / l_full) ** p,

where p is the least-squares slope of log(error) against log(l) over the full
run's series (the checked configuration at every spacing the full run ran),
l_full the spacing of the full check and l_quick that of the quick one. The
quick check then asks as much of its resolution as the full check asks of its
own, by the measured rate. It does not credit anything else the quick mode
cuts (a shorter settling time, a smaller tank), and the quick spacing lies
outside the series (coarser than its coarsest point), so p is extrapolated.
Checks without a series keep the full tolerance.

A case takes part by defining ``convergence(measured) -> {metric: {"series":
[[l, error], ...], "full_spacing", "quick_spacing", "full_tolerance"}}`` over the
measurements of its full runs. This script reads those from the run directories
of a full run (``DIR/runs/CASE``) and writes :data:`PATH`, which the quick mode
reads; the file records the commit of the runs it came from.
"""

from __future__ import annotations

import argparse
import importlib
import json
import math
import sys
from pathlib import Path

import numpy as np

from .common import provenance_block, write_json

PATH = Path(__file__).resolve().parent / "output" / "quick_tolerances.json"
CASES = ("hydrostatic",)  # the cases with a convergence series
RULE = ("A check whose error falls with the particle spacing l is held, in quick mode, to "
        "its full tolerance carried to the quick spacing by the order of convergence the "
        "full run measured: tol_quick = tol_full (l_quick / l_full)^p, with p the "
        "least-squares slope of log(error) against log(l) over the full run's spacings. "
        "The quick spacing is coarser than any of them, so p is extrapolated; nothing else "
        "the quick mode cuts (settling time) is credited.")


def order(series: list[list[float]]) -> float:
    """Least-squares slope of log(error) against log(spacing): the observed order p."""
    ls, es = np.log([s[0] for s in series]), np.log([s[1] for s in series])
    if len(series) < 2 or np.ptp(ls) == 0:
        raise ValueError(f"a convergence order needs two spacings or more, got {series}")
    return float(np.polyfit(ls, es, 1)[0])


def derive(entry: dict) -> dict:
    """``entry`` (series, full/quick spacing, full tolerance) with the order and the quick
    tolerance added."""
    p = order(entry["series"])
    tol = entry["full_tolerance"] * (entry["quick_spacing"] / entry["full_spacing"]) ** p
    return {**entry, "order": p, "quick_tolerance": float(tol)}


def tolerance(metric: str, full: float, path: Path = PATH) -> float:
    """The quick tolerance of ``metric`` from :data:`PATH`, or ``full`` when it has none."""
    if not path.exists():
        return full
    entry = json.loads(path.read_text())["checks"].get(metric)
    return full if entry is None else float(entry["quick_tolerance"])


def from_runs(run_root: Path) -> dict:
    """The derived entries of every case in :data:`CASES`, from ``run_root/CASE``'s full runs."""
    checks = {}
    commits = set()
    for case in CASES:
        module = importlib.import_module(f"validation.{case}")
        measured = []
        for name, _ in module.runs(False):
            run_dir = run_root / case / name
            measured.append(module.measure_run(run_dir))
            commits.add(json.loads((run_dir / "run.json").read_text()).get("commit"))
        for metric, entry in module.convergence(measured).items():
            checks[metric] = {"case": case, **derive(entry)}
    return {"runs_commits": sorted(c for c in commits if c), "checks": checks}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m validation.quick_tolerances",
                                     description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--runs", type=Path, default=Path(__file__).resolve().parent
                        / "output" / "runs", help="the full run's run directories")
    parser.add_argument("--out", type=Path, default=PATH)
    args = parser.parse_args(argv)
    data = {**provenance_block(), **from_runs(args.runs)}
    write_json(args.out, data)
    for metric, e in data["checks"].items():
        pts = ", ".join(f"{s:g} m: {err:.4f}" for s, err in e["series"])
        print(f"{metric}: p = {e['order']:.3f} over {pts}; tolerance {e['full_tolerance']:g} "
              f"at {e['full_spacing']:g} m -> {e['quick_tolerance']:.4g} at "
              f"{e['quick_spacing']:g} m")
    return 0 if all(math.isfinite(e["quick_tolerance"]) for e in data["checks"].values()) else 1


if __name__ == "__main__":
    sys.exit(main())
