"""``python -m validation [CASE ...] [--quick] [--out DIR]``."""

from __future__ import annotations

import argparse
import sys
from dataclasses import asdict
from pathlib import Path

import numpy as np

from . import archimedes, dam_break, damped_spring, hydrostatic, penetration
from .common import Timer, provenance_block, write_json

CASES = {"hydrostatic": hydrostatic, "archimedes": archimedes, "penetration": penetration,
         "damped_spring": damped_spring, "dam_break": dam_break}
DEFAULT_OUT = Path(__file__).resolve().parent / "output"


def _jsonable(obj):
    if isinstance(obj, dict):
        return {k: _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    return obj


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m validation", description=__doc__)
    parser.add_argument("cases", nargs="*", help=f"cases (default: all): {', '.join(CASES)}")
    parser.add_argument("--quick", action="store_true", help="coarse versions, for the tests")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT)
    args = parser.parse_args(argv)
    names = args.cases or list(CASES)
    unknown = [n for n in names if n not in CASES]
    if unknown:
        parser.error(f"unknown case {unknown[0]!r}: allowed {', '.join(CASES)}")
    args.out.mkdir(parents=True, exist_ok=True)
    summary = {**provenance_block(), "quick": args.quick, "cases": {}, "checks": []}
    for name in names:
        case = CASES[name]
        with Timer() as clock:
            checks, series = case.run(args.out, args.quick)
        case.plot(series, args.out / f"{name}.png")
        write_json(args.out / f"{name}.json", _jsonable({"case": name, "quick": args.quick,
                                                          "wall_s": clock.seconds,
                                                          "series": series}))
        summary["cases"][name] = {"wall_s": clock.seconds,
                                  "particles": series.get("particles")}
        summary["checks"] += [asdict(c) for c in checks]
    write_json(args.out / "summary.json", _jsonable(summary))
    width = max(len(c["metric"]) for c in summary["checks"])
    print(f"{'case':<14} {'metric':<{width}} {'value':>11} {'ref':>9} {'tol':>9}  result")
    for c in summary["checks"]:
        print(f"{c['case']:<14} {c['metric']:<{width}} {c['value']:>11.4g} "
              f"{c['reference']:>9.4g} {c['tolerance']:>9.4g}  "
              f"{'pass' if c['passed'] else 'FAIL'}")
    failed = [c for c in summary["checks"] if not c["passed"]]
    print(f"{len(summary['checks']) - len(failed)} passed, {len(failed)} failed")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
