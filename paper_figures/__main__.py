"""``python -m paper_figures [fig2|fig3|fig5|timing|all] [--quick] [--out DIR]``."""

from __future__ import annotations

import argparse
import importlib
import sys
from pathlib import Path

from .common import DEFAULT_OUT

FIGURES = ("fig2", "fig3", "fig5", "timing")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m paper_figures", description=__doc__)
    parser.add_argument("figures", nargs="*", help=f"figures (default: all): {', '.join(FIGURES)}")
    parser.add_argument("--quick", action="store_true", help="coarse, short versions (tests)")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT)
    args = parser.parse_args(argv)
    names = [n for n in args.figures if n != "all"] or list(FIGURES)
    unknown = [n for n in names if n not in FIGURES]
    if unknown:
        parser.error(f"unknown figure {unknown[0]!r}: allowed {', '.join(FIGURES)}, all")
    args.out.mkdir(parents=True, exist_ok=True)
    for name in names:
        module = importlib.import_module(f"paper_figures.{name}")
        paths = module.make(args.out, args.quick)
        for p in paths:
            print(p)
    return 0


if __name__ == "__main__":
    sys.exit(main())
