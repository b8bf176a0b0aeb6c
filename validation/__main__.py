"""``python -m validation [CASE ...] [--quick] [--out DIR] [--resume] [--merge] [--jobs N]``.

Runs the cases (default: all), writes ``DIR/CASE.png`` and ``DIR/CASE.json``
per case and ``DIR/summary.json``; a run of some cases keeps the other
cases' latest entries in ``summary.json`` (each case records its commit and
date), and refuses to when they come from another commit unless ``--merge``
is given. ``--resume`` continues a stopped run of the same commit: every run directory
it finished is kept and the one it was in continues from its last checkpoint, so a full
run longer than a sitting still comes from one commit. Prints this run's checks and exits
1 when one of them failed.

Every simulation of a case is a run of its ``scene(quick, ...)`` through
``telesph.runner.Run`` into a run directory ``DIR/runs/CASE/NAME``
(``scene.toml``, ``run.json``, ``diagnostics.csv``, ``frames/``), replaced on
the next run; the case's checks are what its ``measure`` reads from them, so
``measure`` can be rerun on the directories without running anything. ``--jobs N`` runs
the cases' simulations in N processes first, the costliest first, each with its share of
the cores (``validation.runs.run_pool``; results are the same bit for bit, threads do not
change them), then measures each case as above.
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import asdict
from pathlib import Path

import numpy as np

from . import archimedes, dam_break, damped_spring, hydrostatic, penetration
from .common import Timer, provenance_block, write_json
from .runs import run_pool, set_resume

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


def other_commits(summary: dict, old: dict, names: list[str]) -> dict[str, str]:
    """The cases of ``old`` not in ``names`` (same mode) whose commit differs from
    ``summary``'s: what keeping them would merge from another commit, case -> commit."""
    if old.get("quick") != summary["quick"]:
        return {}
    return {k: v.get("commit") for k, v in old["cases"].items()
            if k not in names and v.get("commit") != summary["commit"]}


def keep_others(summary: dict, old: dict, names: list[str]) -> None:
    """Copy into ``summary`` the entries of ``old`` for cases not in ``names`` (same mode)."""
    if old.get("quick") != summary["quick"]:
        return
    summary["cases"] = {k: v for k, v in old["cases"].items() if k not in names}
    summary["checks"] = [c for c in old["checks"] if c["case"] not in names]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m validation", description=__doc__)
    parser.add_argument("cases", nargs="*", help=f"cases (default: all): {', '.join(CASES)}")
    parser.add_argument("--quick", action="store_true", help="coarse versions, for the tests")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT)
    parser.add_argument("--resume", action="store_true",
                        help="continue what a stopped run of this commit left in DIR/runs: "
                        "finished runs are kept, a stopped one continues from its last "
                        "checkpoint (bitwise as if never stopped), the rest run")
    parser.add_argument("--merge", action="store_true",
                        help="keep the other cases' entries of DIR/summary.json even when they "
                        "come from another commit (the report then shows each case's commit)")
    parser.add_argument("--jobs", type=int, default=1, metavar="N",
                        help="run the simulations in N processes at once, each with its share "
                        "of the cores (default 1: one after the other)")
    args = parser.parse_args(argv)
    if args.jobs < 1:
        parser.error(f"--jobs {args.jobs}: at least 1")
    names = args.cases or list(CASES)
    unknown = [n for n in names if n not in CASES]
    if unknown:
        parser.error(f"unknown case {unknown[0]!r}: allowed {', '.join(CASES)}")
    args.out.mkdir(parents=True, exist_ok=True)
    set_resume(args.resume)
    summary = {**provenance_block(), "quick": args.quick, "cases": {}, "checks": []}
    previous = args.out / "summary.json"
    if previous.exists():
        old = json.loads(previous.read_text())
        stale = other_commits(summary, old, names)
        if stale and not args.merge:
            parser.error(f"{previous}: cases {', '.join(sorted(stale))} come from another "
                         f"commit ({', '.join(sorted({str(c)[:12] for c in stale.values()}))}) "
                         f"than this run ({str(summary['commit'])[:12]}); run every case, "
                         "or pass --merge to keep them beside this run's")
        keep_others(summary, old, names)
    pooled = {n: 0.0 for n in names}  # a case's runs' wall time in the pool (s)
    if args.jobs > 1:
        for name, _, wall in run_pool([CASES[n] for n in names], args.out, args.quick,
                                      args.jobs):
            pooled[name] += wall
    for name in names:
        case = CASES[name]
        with Timer() as clock:
            checks, series = case.run(args.out, args.quick)
        wall = clock.seconds + pooled[name]  # its runs' time, in the pool or here
        case.plot(series, args.out / f"{name}.png")
        write_json(args.out / f"{name}.json", _jsonable({"case": name, "quick": args.quick,
                                                          "wall_s": wall, "jobs": args.jobs,
                                                          "series": series}))
        summary["cases"][name] = {"wall_s": wall, "jobs": args.jobs,
                                  "particles": series.get("particles"),
                                  "runs": f"runs/{name}",  # relative to DIR
                                  "commit": summary["commit"],
                                  "created_utc": provenance_block()["created_utc"]}
        summary["checks"] += [asdict(c) for c in checks]
    order = list(CASES)
    summary["cases"] = {k: summary["cases"][k] for k in order if k in summary["cases"]}
    summary["checks"].sort(key=lambda c: order.index(c["case"]))  # stable: keeps each case's
    write_json(args.out / "summary.json", _jsonable(summary))
    current = [c for c in summary["checks"] if c["case"] in names]  # this run's cases only
    width = max(len(c["metric"]) for c in current)
    print(f"{'case':<14} {'metric':<{width}} {'value':>11} {'ref':>9} {'tol':>9}  result")
    for c in current:
        print(f"{c['case']:<14} {c['metric']:<{width}} {c['value']:>11.4g} "
              f"{c['reference']:>9.4g} {c['tolerance']:>9.4g}  "
              f"{'pass' if c['passed'] else 'FAIL'}")
    failed = [c for c in current if not c["passed"]]
    print(f"{len(current) - len(failed)} passed, {len(failed)} failed")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
