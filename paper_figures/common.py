"""What every paper figure shares: running a shipped scene into a run directory,
reading its frames back, writing CSV series and provenance.

A figure's data come from its run directory only (``scene.toml``,
``run.json``, ``diagnostics.csv``, ``frames/*.vtu``), so what is plotted is
what ParaView shows when the frames are opened.
"""

from __future__ import annotations

import json
from pathlib import Path

import matplotlib
import numpy as np

matplotlib.use("Agg")

from telesph import provenance, scenefile  # noqa: E402
from telesph.provenance import atomic_write, write_json  # noqa: E402
from telesph.rundir import Frame, diagnostics, frames, run_info  # noqa: E402, F401
from telesph.runner import Run, RunResult  # noqa: E402

DEFAULT_OUT = Path(__file__).resolve().parent / "output"


def run_scene(scene: str, out: Path, sets: list[str] | tuple[str, ...] = (),
              threads: int | None = None) -> RunResult:
    """Run a shipped scene (or a file) with ``--set`` overrides into ``out`` (overwritten).

    Raises RuntimeError when the run does not complete (diverged or
    interrupted), naming the run directory.
    """
    sets = list(sets) + ([f"solver.threads={threads}"] if threads else [])
    sc = scenefile.load(scene, sets)
    result = Run(sc, out, source=scene, overrides=tuple(sets), overwrite=True,
                 quiet=True).execute()
    if result.status != "completed":
        raise RuntimeError(f"{scene}: run {result.status} ({result.error}); see {out}")
    return result


def write_csv(path: Path, columns: dict[str, np.ndarray], header: str = "") -> None:
    """Columns of equal length as CSV, with ``# `` comment lines of provenance first.

    The provenance line holds the commit and UTC time of :func:`telesph.provenance.record`;
    the file is written atomically.
    """
    names = list(columns)
    data = np.column_stack([np.asarray(columns[n], float) for n in names])
    record = provenance.record()
    prov = {key: record[key] for key in ("commit", "created_utc")}
    lines = [f"# {line}" for line in header.splitlines()] + [f"# {json.dumps(prov)}"]

    def write(tmp: Path) -> None:
        with open(tmp, "w") as f:
            f.write("\n".join(lines) + "\n" + ",".join(names) + "\n")
            np.savetxt(f, data, delimiter=",", fmt="%.9g")

    atomic_write(Path(path), write)


def read_csv(path: Path) -> dict[str, np.ndarray]:
    """A CSV written by :func:`write_csv` as columns (the ``# `` lines skipped)."""
    lines = [ln for ln in Path(path).read_text().splitlines() if not ln.startswith("#")]
    data = np.loadtxt(lines[1:], delimiter=",", ndmin=2)
    return {name: data[:, i] for i, name in enumerate(lines[0].split(","))}


def circles(ax, xy: np.ndarray, d: float, **kw):
    """Circles of diameter ``d`` in data units at ``xy`` (n, 2); kw go to EllipseCollection."""
    from matplotlib.collections import EllipseCollection

    n = len(xy)
    col = EllipseCollection(np.full(n, d), np.full(n, d), np.zeros(n), units="xy",
                            offsets=xy, offset_transform=ax.transData, **kw)
    ax.add_collection(col)
    return col


def save_small_png(fig, path: Path, dpi: int = 100) -> None:
    """Save at ``dpi`` with a 256-colour palette (a third of the bytes of full colour)."""
    from PIL import Image

    fig.set_dpi(dpi)
    fig.canvas.draw()
    rgb = Image.fromarray(np.asarray(fig.canvas.buffer_rgba())).convert("RGB")
    rgb.quantize(colors=256, method=Image.Quantize.MEDIANCUT).save(path, optimize=True)


def write_provenance(path: Path, extra: dict) -> None:
    """A JSON file with the commit, machine, versions, UTC time and the figure's own numbers."""
    write_json(Path(path), {**provenance.record(), **extra})


def story_check(value: float, tolerance: float) -> dict:
    """One check of a figure's story: passes when ``value <= tolerance`` (a check that a
    number is large is written on its negative)."""
    return {"value": float(value), "tolerance": float(tolerance),
            "passed": bool(value <= tolerance)}


def story_lines(checks: dict) -> list[str]:
    """A figure's story checks as caption lines."""
    missed = sum(not c["passed"] for c in checks.values())
    head = (f"Story checks ({len(checks) - missed} of {len(checks)} pass"
            + (f", {missed} MISS" if missed else "") + "; value <= tolerance passes):")
    return [head] + [f"  {name}: {c['value']:.3g} <= {c['tolerance']:g}: "
                     f"{'pass' if c['passed'] else 'MISS'}" for name, c in checks.items()]
