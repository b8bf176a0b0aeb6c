"""``docs/paper_figures.md``: every paper figure with its caption and provenance.

The figures, captions and provenance files are what ``python -m paper_figures`` writes to
``paper_figures/output/``; this page shows each figure with its caption (which carries the
measured numbers and the story checks) and the commit it was made at.
"""

from __future__ import annotations

from pathlib import Path

from paper_figures import fig2, fig3, fig5
from paper_figures.common import read_csv

from .common import DOCS, GENERATED, ROOT, fmt, load, provenance_line, rel, table

OUT = ROOT / "paper_figures" / "output"
def _fig2(beside: Path, p: dict) -> dict:
    return fig2.story(p["models"])


def _fig3(beside: Path, p: dict) -> dict:
    return fig3.story(p["phases"], p.get("quick", False))


def _fig5(series: str):
    """The Fig. 5 story from ``series``, the CSV beside the provenance file."""
    return lambda beside, p: fig5.story(read_csv(beside / series))


# (title, figure, caption, provenance, the story from the committed data: a function of the
# provenance's folder and contents), paths under paper_figures/output
FIGURES = (
    ("Fig. 2, 3D: fluid on a rubber membrane, with and without L^dens", "fig2.png",
     "fig2_caption.txt", "fig2.json", _fig2),
    ("Fig. 2, 2D companion", "fig2_2d.png", "fig2_2d_caption.txt", "fig2_2d.json", _fig2),
    ("Fig. 3: the telescopic box squeezed and inflated", "fig3/fig3.png",
     "fig3/fig3_caption.txt", "fig3/fig3_provenance.json", _fig3),
    ("Fig. 5, 2D: the jellyfish", "fig5/fig5.png", "fig5/fig5_caption.txt",
     "fig5/fig5_provenance.json", _fig5("fig5_series.csv")),
    ("Fig. 5, 3D: the jellyfish", "fig5/fig5_3d.png", "fig5/fig5_3d_caption.txt",
     "fig5/fig5_3d_provenance.json", _fig5("fig5_3d_series.csv")),
)


def story_section(checks: dict, recorded: bool) -> list[str]:
    """The story checks as a table, with where they come from."""
    missed = [n for n, c in checks.items() if not c["passed"]]
    where = ("as the figure's script recorded them" if recorded else "computed by this "
             "page's generator from the committed data (the figure was made before its "
             "script recorded them)")
    lines = [f"Story checks ({len(checks) - len(missed)} of {len(checks)} pass"
             + (f", **{len(missed)} miss**" if missed else "") + f"; {where}):", ""]
    return lines + table(["check", "value", "tolerance (passes at or below)", "result"],
                         [[n, fmt(c["value"]), fmt(c["tolerance"]),
                           "pass" if c["passed"] else "**miss**"]
                          for n, c in checks.items()]) + [""]
TIMING = ("timing.md", "timing.json")


def _caption(path: Path) -> list[str]:
    """A caption file as Markdown: a paragraph per line, indented lines and lines starting
    with ``-`` as list items."""
    out: list[str] = []
    for line in path.read_text().rstrip("\n").split("\n"):
        item = line.startswith(("  ", "- "))
        if item:
            out.append("- " + line.strip().removeprefix("- "))
        else:
            if out and out[-1] != "":
                out.append("")
            out += [line, ""]
    return out


def markdown(out: Path = OUT, docs: Path = DOCS) -> str:
    """The document's text from the figure files in ``out``."""
    lines = [GENERATED, "", "# Paper figures", "",
             "`python -m paper_figures [fig2|fig3|fig5|timing|all]` remakes the figures of "
             "Hirato & Kawaguchi (2009) with the shipped scenes (`--quick`: short, coarse "
             "versions for the tests) into `paper_figures/output/`. Each caption below is the "
             "one the script wrote, with the numbers it measured and what differs from the "
             "paper.", ""]
    quick = (out / "fig3_quick").is_dir() and not (out / "fig3").is_dir()
    for title, fig, cap, prov, compute in FIGURES:
        if quick:  # a --quick run's folders (the 3D figures are not made there)
            fig, cap, prov = (x.replace("fig3/", "fig3_quick/").replace("fig5/", "fig5_quick/")
                              for x in (fig, cap, prov))
        lines += [f"## {title}", ""]
        if not (out / prov).exists():
            lines += ["Not made yet.", ""]
            continue
        p = load(out / prov)
        quick = " (quick)" if p.get("quick") else ""
        lines += [f"Made{quick} at {provenance_line(p)}; provenance: "
                  f"[`{prov}`]({rel(out / prov, docs)}).", "",
                  f"![{title}]({rel(out / fig, docs)})", ""]
        checks = p.get("story")
        lines += story_section(checks if checks is not None else compute((out / prov).parent, p),
                               checks is not None)
        lines += _caption(out / cap) + [""]
    md, js = TIMING
    lines += ["## Timing (paper Table 1)", ""]
    if (out / js).exists():
        lines += [f"Measured at {provenance_line(load(out / js))}.", ""]
        lines += (out / md).read_text().rstrip("\n").split("\n") + [""]
    else:
        lines += ["Not measured yet.", ""]
    return "\n".join(lines)


def generate(out: Path = OUT, docs: Path = DOCS) -> str:
    """The document from the committed figure files."""
    return markdown(out, docs)
