"""``python -m validation.report [SUMMARY]``: the summary table in Markdown (for the README).

Reads a ``summary.json`` written by ``python -m validation`` (default
``validation/output/summary.json``) and prints its checks, the commit,
machine and date it came from, and the wall time and particle count of
each case, so the README quotes numbers computed by that run only.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

DEFAULT = Path(__file__).resolve().parent / "output" / "summary.json"


def markdown(summary: dict) -> str:
    """The Markdown text of one summary."""
    m = summary.get("machine", {})
    quick = ", --quick" if summary.get("quick") else ""
    lines = [f"Latest run: commit `{summary.get('commit', '?')[:7]}`, "
             f"{summary.get('created_utc', '?')}, {m.get('cpu_model', '?')} "
             f"({m.get('cpu_count', '?')} CPUs){quick}.", "",
             "| case | metric | value | reference | tolerance | result |",
             "|---|---|---|---|---|---|"]
    for c in summary["checks"]:
        lines.append(f"| {c['case']} | {c['metric']} | {c['value']:.4g} | {c['reference']:.4g} "
                     f"| {c['tolerance']:.4g} | {'pass' if c['passed'] else '**FAIL**'} |")
    passed = sum(c["passed"] for c in summary["checks"])
    lines += ["", f"{passed} passed, {len(summary['checks']) - passed} failed.", "",
              "| case | wall time (s) | particles (summed over its runs) | commit | date |",
              "|---|---|---|---|---|"]
    for name, c in summary["cases"].items():
        lines.append(f"| {name} | {c['wall_s']:.0f} | {c.get('particles')} | "
                     f"`{str(c.get('commit', summary.get('commit')))[:7]}` | "
                     f"{c.get('created_utc', summary.get('created_utc'))} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    path = Path(args[0]) if args else DEFAULT
    sys.stdout.write(markdown(json.loads(path.read_text())))
    return 0


if __name__ == "__main__":
    sys.exit(main())
