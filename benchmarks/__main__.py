"""Command line: ``python -m benchmarks [study|all] [--quick] [--out DIR]``."""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable
from pathlib import Path

from . import ablation, extremes, profile, scaling, shared, skin, throughput, tradeoff

# name -> ``run(out: Path, quick: bool) -> dict``; add new studies here.
STUDIES: dict[str, Callable[[Path, bool], dict]] = {
    "throughput": throughput.run,
    "scaling": scaling.run_scaling,
    "memory": scaling.run_memory,
    "shared": shared.run,
    "profile": profile.run,
    "skin": skin.run,
    "tradeoff": tradeoff.run,
    "extremes": extremes.run,
    "ablation": ablation.run,
}

DEFAULT_OUT = Path(__file__).resolve().parent / "output"


def main(argv: list[str] | None = None) -> int:
    """Run the chosen studies; returns the process exit status."""
    parser = argparse.ArgumentParser(prog="python -m benchmarks", description=__doc__)
    parser.add_argument("study", nargs="?", default="all", choices=[*STUDIES, "all"],
                        help="study to run (default: all)")
    parser.add_argument("--quick", action="store_true",
                        help="small problem, one repeat: a smoke test, not a measurement")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT,
                        help=f"output folder (default: {DEFAULT_OUT})")
    args = parser.parse_args(argv)
    names = list(STUDIES) if args.study == "all" else [args.study]
    out = args.out.resolve()
    out.mkdir(parents=True, exist_ok=True)
    for name in names:
        print(f"== {name}{' (quick)' if args.quick else ''} -> {out}", flush=True)
        t0 = time.perf_counter()
        STUDIES[name](out, args.quick)
        print(f"== {name} done in {time.perf_counter() - t0:.1f} s", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
