"""The shipped example sweep: what L^dens buys on the membrane, for 1, 2 and 3 layers.

The same as

    telesph sweep membrane_2d --grid body[0].ldens=rest_volume_hybrid,off \\
        --grid body[0].layers=1,2,3 --out benchmarks/output/ablation_membrane

through the Python API (:func:`telesph.sweep.run_sweep`): the 2D membrane of
paper Fig. 2 as shipped (k = 2e5 N/m for every layer count, so fewer layers
make a softer membrane), with L^dens as shipped (rest_volume_hybrid, the
body default) or off (the conventional model; nothing else differs),
crossed with 1, 2 and 3 layers; six runs to t = 40 s, in a process pool
over the machine's cores. The sweep folder holds
``sweep.csv``, ``sweep.json`` (rows, grid, commit, machine), ``sweep.png``
and ``sweep_series.png``; this study adds ``ablation.md``, the README's
table. The run directories are rebuilt every time (a benchmark measures the
code as it is; ``telesph sweep`` itself would skip finished variants).
``--quick``: 1 and 2 layers to t = 1 s.
"""

from __future__ import annotations

import math
import shutil
from pathlib import Path

from telesph.sweep import run_sweep

SCENE = "membrane_2d"
GRID = {"body[0].ldens": ["rest_volume_hybrid", "off"], "body[0].layers": [1, 2, 3]}
QUICK_GRID = {"body[0].ldens": ["rest_volume_hybrid", "off"], "body[0].layers": [1, 2]}
# (column, heading, format, text for NaN)
COLUMNS = (("body[0].ldens", "L^dens", "{}", "-"), ("body[0].layers", "layers", "{}", "-"),
           ("status", "status", "{}", "-"), ("leaked_peak", "peak leaked", "{:.0f}", "-"),
           ("leaked_final", "final leaked", "{:.0f}", "-"),
           ("leaked_peak_fraction", "peak leaked / fluid", "{:.2%}", "-"),
           ("t_first_leak", "first leak (s)", "{:.1f}", "never"),
           ("t_on_floor", "on the floor from (s; no leak can show)", "{:.1f}", "never"),
           ("body1_com_z_min", "lowest membrane centre (m)", "{:.2f}", "-"),
           ("wall_s", "wall (s)", "{:.1f}", "-"))


def _fmt(fmt: str, nan: str, v) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return nan
    return fmt.format(v)


def markdown(rows: list[dict]) -> str:
    """The table of the README: one line per run."""
    lines = ["| " + " | ".join(c[1] for c in COLUMNS) + " |",
             "|" + "---|" * len(COLUMNS)]
    for r in rows:
        lines.append("| " + " | ".join(_fmt(fmt, nan, r.get(key)) for key, _, fmt, nan in COLUMNS)
                     + " |")
    return "\n".join(lines) + "\n"


def run(out: Path, quick: bool) -> dict:
    """Run the sweep afresh into ``out/ablation_membrane[_quick]``; returns its rows."""
    folder = Path(out) / ("ablation_membrane_quick" if quick else "ablation_membrane")
    for sub in folder.glob("*/"):
        if (sub / "run.json").exists():
            shutil.rmtree(sub)
    res = run_sweep(SCENE, QUICK_GRID if quick else GRID, folder,
                    t_end=1.0 if quick else None)
    commits = sorted({str(r.get("commit")) for r in res.rows})
    text = (f"Sweep of `{SCENE}` ({len(res.rows)} runs, commit {', '.join(commits)}; "
            f"leak: fluid more than half a fluid spacing below the membrane's bottom "
            f"layer, telesph.metrics.SheetLeakCounter):\n\n" + markdown(res.rows))
    (folder / "ablation.md").write_text(text)
    print(text)
    return {"rows": res.rows, "table": str(res.table), "plot": str(res.plot)}
