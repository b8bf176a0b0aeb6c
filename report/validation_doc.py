"""``docs/validation.md``: the validation table from ``validation/output/summary.json``.

Per case: its checks (value, reference, tolerance, pass or miss, the case's note), the
commit it ran at, its figure, and the case module's explanation of each known miss
(``MISSES`` in the case module: metric prefix -> text, with the script that backs it).
"""

from __future__ import annotations

from pathlib import Path

from validation import miss_reason
from validation import quick_tolerances as quick_rules
from validation.__main__ import CASES

from .common import DOCS, GENERATED, ROOT, fmt, load, provenance_line, rel, short, table

OUT = ROOT / "validation" / "output"
QUICK_PATH = quick_rules.PATH
SIZE_PATH = OUT / "archimedes_size.json"
STUDIES = (("body_models.md", "the body-model study: which telescopic-body model is the "
            "default, and why"), ("defaults.md", "the fluid-defaults study: which fluid "
                                   "keys are the defaults, and why"))


def markdown(out: Path = OUT, docs: Path = DOCS) -> str:
    """The document's text from ``out/summary.json``, with links from ``docs``."""
    summary = load(out / "summary.json")
    cases = summary["cases"]
    commits = sorted({c.get("commit") or summary.get("commit") for c in cases.values()})
    mode = "quick" if summary.get("quick") else "full"
    lines = [GENERATED, "", "# Validation", "",
             "`python -m validation` runs every case against its analytic or published answer "
             "(`--quick`: the coarse versions the tests run); each case writes its figure and "
             "JSON to `validation/output/` and its run directories under "
             "`validation/output/runs/`. This page is written from "
             f"[`summary.json`]({rel(out / 'summary.json', docs)}) ({mode} mode).", ""]
    if len(commits) == 1:
        lines += [f"Every case ran at {provenance_line(summary)}.", ""]
    else:
        lines += [f"**The cases ran at {len(commits)} different commits** (the summary "
                  "merges them); each case's commit is in its heading. Rerun "
                  "`python -m validation` to bring them to one.", ""]
    checks = summary["checks"]
    passed = sum(c["passed"] for c in checks)
    lines += [f"{passed} of {len(checks)} checks pass, {len(checks) - passed} miss.", ""]
    rows = []
    for name, c in cases.items():
        mine = [x for x in checks if x["case"] == name]
        rows.append([f"[{name}](#{name})", f"`{short(c.get('commit'))}`",
                     c.get("created_utc", "?"), sum(x["passed"] for x in mine),
                     sum(not x["passed"] for x in mine), fmt(c.get("wall_s"), 3),
                     fmt(c.get("particles"))])
    lines += table(["case", "commit", "date", "pass", "miss", "wall time (s)",
                    "particles (all runs)"], rows) + [""]
    jobs = max((c.get("jobs") or 1 for c in cases.values()), default=1)
    if jobs > 1:
        lines += [f"The runs went {jobs} at a time (`--jobs {jobs}`): a case's wall time is "
                  "the sum of its runs' wall times, each on its share of the cores.", ""]
    for name, c in cases.items():
        module = CASES[name]
        doc = (module.__doc__ or "").strip().split("\n\n")[0].replace("\n", " ")
        lines += [f"## {name}", "", doc, "",
                  f"Commit `{short(c.get('commit'))}`, {c.get('created_utc', '?')}. "
                  f"Figure: [{name}.png]({rel(out / f'{name}.png', docs)}); the case's "
                  f"text: `validation/{name}.py`.", ""]
        mine = [x for x in checks if x["case"] == name]
        lines += table(["check", "value", "reference", "tolerance", "result", "note"],
                       [[x["metric"], fmt(x["value"]), fmt(x["reference"]),
                         fmt(x["tolerance"]), "pass" if x["passed"] else "**miss**",
                         x.get("note", "")] for x in mine]) + [""]
        why = {}
        for x in mine:
            text = None if x["passed"] else miss_reason(name, x["metric"])
            if text:
                why.setdefault(text, []).append(x["metric"])
        if why:
            lines += ["Why the misses miss (from the case module):", ""]
            for text, metrics in why.items():
                lines += [f"- {', '.join(metrics)}: {text}"]
            lines += [""]
    lines += size_study(docs)
    lines += quick_tolerances(docs)
    lines += ["## Studies", ""] + [f"- [{f}]({f}): {what}." for f, what in STUDIES] + [""]
    return "\n".join(lines)


def quick_tolerances(docs: Path = DOCS, path: Path = QUICK_PATH) -> list[str]:
    """The section on the quick mode's tolerances, from ``path`` (none when it is absent)."""
    if not path.exists():
        return []
    data = load(path)
    lines = ["## Quick mode", "",
             "The tests run `python -m validation --quick`. " + quick_rules.RULE + " The "
             "tolerances come "
             f"from [`{path.name}`]({rel(path, docs)}), which "
             "`python -m validation.quick_tolerances` derives from the run directories of a "
             "full run; its runs ran at "
             + ", ".join(f"`{short(c)}`" for c in data["runs_commits"]) + ". Every other "
             "check keeps its full tolerance in quick mode.", ""]
    rows = [[metric, ", ".join(f"{s:g} m: {fmt(err)}" for s, err in e["series"]),
             fmt(e["order"], 3), f"{fmt(e['full_tolerance'])} at {e['full_spacing']:g} m",
             f"{fmt(e['quick_tolerance'])} at {e['quick_spacing']:g} m"]
            for metric, e in data["checks"].items()]
    return lines + table(["check", "full run, error by spacing", "order p", "full tolerance",
                          "quick tolerance"], rows) + [""]


def size_study(docs: Path = DOCS, path: Path = SIZE_PATH) -> list[str]:
    """The section on Archimedes (a) against the pinned box's size, from ``path``
    (``python -m validation._archimedes_size``; none when it is absent)."""
    if not path.exists():
        return []
    data = load(path)
    lines = ["## Archimedes (a) against the box's size", "",
             "`python -m validation._archimedes_size` runs part (a) of the archimedes case "
             "(the shipped body model, the full duration) for pinned boxes of several sides "
             "and splits the fluid force on the box at the run's last state into what the "
             "box particles' own pressure gives, what the fluid's pressure gives and the "
             f"viscous part (over rho0 g V). Results: [`{path.name}`]({rel(path, docs)}), "
             f"{provenance_line(data)}.", ""]
    rows = [[f"`{short(r.get('commit'))}` ({r.get('source', '?')})", f"{r['dim']}D",
             f"{r['side']:g} l",
             fmt(r["ratio"]), fmt(r["stderr"]),
             fmt(r["terms"]["body_term"]), fmt(r["terms"]["fluid_term"]),
             fmt(r["terms"]["viscous"]), fmt(r["terms"]["outer_layer_p_over_hydrostatic"]),
             fmt(r["particles"]), fmt(r["wall_s"], 3)] for r in data["rows"]]
    return lines + table(["run at", "dim", "side", "force / rho0 g V", "standard error",
                          "body term", "fluid term", "viscous", "outer layer p / hydrostatic",
                          "particles", "wall time (s)"], rows) + [""]


def generate(out: Path = OUT, docs: Path = DOCS) -> str:
    """The document from the summary in ``out``."""
    return markdown(out, docs)
