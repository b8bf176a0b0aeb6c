"""``python -m report [all|docs|check] [--quick] [--out DIR] [--resume] [--jobs N]``.

- ``all`` (default): regenerate every result at the current commit, then the documents:
  ``python -m validation`` (every case), ``python -m validation.quick_tolerances`` (the
  quick mode's tolerances, from the full runs), the two studies behind the validation's
  explanations, ``python -m validation._dam_break_sensitivity`` (minutes) and
  ``python -m validation._archimedes_size`` (nine runs of part (a), about five hours on
  2 cores; it has no quick form, so ``--quick`` leaves it out), ``python -m validation.defaults``,
  ``python -m validation.body_models``, ``python -m paper_figures all`` and
  ``python -m benchmarks all``, each in its own process, in that order; then ``docs``.
  The body-model study measures the validation's run directories of the same scenes
  instead of running them again (``--runs-from``); ``--jobs N`` runs the validation's
  simulations N at a time (``python -m validation --jobs``).
  With ``--quick`` (the tests' coarse versions) the results and documents go to ``--out``
  (default: a fresh temporary folder), never over the committed ones.
- ``docs``: write ``docs/validation.md``, ``docs/paper_figures.md``,
  ``docs/performance.md``, ``docs/defaults.md`` and ``docs/body_models.md`` from the result
  files already there, and the README's options table from the scene schema. The studies
  write only under their output folders (a tracked file changed elsewhere would mark the
  checkout dirty, and every later run of ``all`` would record another commit).
- ``check``: exit 1 naming every committed document that differs from what ``docs`` would
  write (the test suite runs this).
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
from pathlib import Path

from . import figures_doc, performance_doc, readme, studies_doc, validation_doc
from .common import DOCS, ROOT

VALIDATION_OUT = ROOT / "validation" / "output"  # where the full validation writes

DOCUMENTS = {"validation.md": validation_doc.generate, "paper_figures.md": figures_doc.generate,
             "performance.md": performance_doc.generate, "defaults.md": studies_doc.defaults_page,
             "body_models.md": studies_doc.body_models_page}
SOURCES = {"validation.md": "validation", "paper_figures.md": "paper_figures",
           "performance.md": "benchmarks", "defaults.md": "validation",
           "body_models.md": "validation"}  # a --quick run's subfolders of --out


def commands(quick: bool, out: Path | None, resume: bool = False,
             jobs: int = 1) -> list[list[str]]:
    """The command lines that regenerate every result, in order (``resume``: the
    validation and its studies continue a stopped run of this commit, ``--resume``;
    ``jobs``: the validation's simulations at once)."""
    q = ["--quick"] if quick else []

    def to(sub: str) -> list[str]:
        return ["--out", str(out / sub)] if out else []

    derive = [] if quick else [["-m", "validation.quick_tolerances"]]  # from the full runs
    again = ["--resume"] if resume else []
    pool = ["--jobs", str(jobs)] if jobs > 1 else []
    shared = ["--runs-from", str((out / "validation" if out else VALIDATION_OUT) / "runs")]
    size = [] if quick else [["-m", "validation._archimedes_size", *again]]  # no quick form
    return [["-m", "validation", *q, *again, *pool, *to("validation")], *derive,
            ["-m", "validation._dam_break_sensitivity", *q, *to("validation")], *size,
            ["-m", "validation.defaults", *q, *again, *to("validation")],
            ["-m", "validation.body_models", *q, *again, *shared, *to("validation")],
            ["-m", "paper_figures", "all", *q, *to("paper_figures")],
            ["-m", "benchmarks", "all", *q, *to("benchmarks")]]


def documents(results: Path | None = None, folder: Path = DOCS) -> dict[str, str]:
    """Every generated document's text, by file name, for ``folder``: from the committed
    results, or from ``results/{validation,paper_figures,benchmarks}`` (a --quick run's)."""
    out = {}
    for name, fn in DOCUMENTS.items():
        src = None if results is None else results / SOURCES[name]
        out[name] = fn(docs=folder) if src is None else fn(src, folder)
    return out


def write_docs(results: Path | None = None, folder: Path = DOCS) -> list[Path]:
    """Write the documents into ``folder``."""
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for name, text in documents(results, folder).items():
        (folder / name).write_text(text)
        paths.append(folder / name)
    return paths


def stale(folder: Path = DOCS) -> list[str]:
    """The documents (paths from the repository root) in ``folder`` that differ from what
    the result files give, and ``README.md`` if its generated block differs from the
    schema's."""
    bad = [name for name, text in documents().items()
           if not (folder / name).exists() or (folder / name).read_text() != text]
    text = readme.README.read_text()
    return [f"docs/{n}" for n in bad] + (["README.md"] if readme.refresh(text) != text else [])


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m report", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("what", nargs="?", default="all", choices=("all", "docs", "check"))
    parser.add_argument("--quick", action="store_true", help="coarse results into --out")
    parser.add_argument("--out", type=Path, default=None, help="results folder of --quick")
    parser.add_argument("--resume", action="store_true", help="all: the validation and its "
                        "studies keep what a stopped run of this commit finished "
                        "(python -m validation --resume); paper figures and benchmarks run "
                        "again")
    parser.add_argument("--jobs", type=int, default=1, metavar="N", help="all: the "
                        "validation's simulations N at a time (python -m validation --jobs)")
    args = parser.parse_args(argv)
    if args.what == "check":
        bad = stale()
        for name in bad:
            print(f"{name} differs from what `python -m report docs` writes from the "
                  "committed results and the schema")
        return 1 if bad else 0
    if args.what == "all":
        out = args.out
        if args.quick and out is None:
            out = Path(tempfile.mkdtemp(prefix="telesph-report-"))
        if out is not None and not args.quick:
            parser.error("--out is for --quick; the full results go where they are committed")
        for cmd in commands(args.quick, out, args.resume, args.jobs):
            print("==", "python", " ".join(cmd), flush=True)
            rc = subprocess.call([sys.executable, *cmd], cwd=ROOT)
            if rc not in (0, 1):  # 1: a check missed, which the documents show
                print(f"`python {' '.join(cmd)}` failed (exit {rc})", file=sys.stderr)
                return rc
        if args.quick:
            for p in write_docs(out, out / "docs"):
                print(p)
            print(f"quick results and documents in {out}; the committed ones are left as "
                  "they are")
            return 0
    for p in write_docs():
        print(p.relative_to(ROOT))
    readme.README.write_text(readme.refresh(readme.README.read_text()))
    print(readme.README.relative_to(ROOT))
    return 0


if __name__ == "__main__":
    sys.exit(main())
