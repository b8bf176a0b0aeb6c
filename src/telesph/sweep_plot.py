"""Plots of a sweep: each metric against each swept key, and the series over time.

``sweep.png``: one row per metric (those that differ between runs), one
column per swept key; in a panel the x axis is that key's values (numbers on
a numeric axis, anything else as categories in grid order) and there is one
line per combination of the other keys' values; repeats are drawn as their median, runs that did not
complete as crosses. ``sweep_series.png``: the leaked count and each body's
centre-of-mass height against time, one line per variant (first repeat).
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

MAX_LEGEND = 12  # more series than this are drawn unlabelled
# Metrics drawn when present and finite somewhere, in this order.
HEADLINE = ("leaked_peak", "leaked_final", "body1_com_z_final", "body1_com_z_min",
            "energy_final", "max_density_error_peak", "wall_s", "particle_steps_per_s")


def _numeric(values: list[str]) -> list[float] | None:
    try:
        return [float(v) for v in values]
    except ValueError:
        return None


def _varies(rows: list[dict], name: str) -> bool:
    """Whether the metric is finite somewhere and not the same in every run (else not drawn)."""
    vals = {r[name] for r in rows
            if isinstance(r.get(name), float | int) and math.isfinite(r[name])}
    return len(vals) > 1 or (len(vals) == 1 and len(rows) == 1)


def plot_sweep(out: Path, rows: list[dict], keys: list[str],
               metrics: tuple[str, ...] = HEADLINE) -> Path:
    """Draw ``out/sweep.png`` (and ``out/sweep_series.png`` when series exist)."""
    shown = [m for m in metrics if _varies(rows, m)] or ["wall_s"]
    values = {k: list(dict.fromkeys(str(r[k]) for r in rows)) for k in keys}
    fig, axes = plt.subplots(len(shown), len(keys), squeeze=False,
                             figsize=(4.2 * len(keys), 2.6 * len(shown)))
    for j, key in enumerate(keys):
        order = values[key]
        num = _numeric(order)
        xs = num if num is not None else list(range(len(order)))
        others = [k for k in keys if k != key]
        groups = list(dict.fromkeys(tuple(str(r[k]) for k in others) for r in rows))
        for i, metric in enumerate(shown):
            ax = axes[i][j]
            for g, combo in enumerate(groups):
                mine = [r for r in rows if tuple(str(r[k]) for k in others) == combo]
                px, py, bad = [], [], []
                for x, v in zip(xs, order, strict=True):
                    at = [r for r in mine if str(r[key]) == v]
                    ys = [r.get(metric) for r in at]
                    ys = [y for y in ys if isinstance(y, float | int) and math.isfinite(y)]
                    if ys:
                        px.append(x)
                        py.append(float(np.median(ys)))
                        bad.append(any(r["status"] != "completed" for r in at))
                label = ", ".join(f"{k}={c}" for k, c in zip(others, combo, strict=True))
                ax.plot(px, py, "o-", color=f"C{g % 10}", label=label or None, ms=4)
                for x, y, b in zip(px, py, bad, strict=True):
                    if b:
                        ax.plot([x], [y], "x", color="k", ms=8)
            if num is None:
                ax.set_xticks(xs, order, rotation=20, fontsize=8)
            if i == len(shown) - 1:
                ax.set_xlabel(key)
            if j == 0:
                ax.set_ylabel(metric, fontsize=9)
            ax.grid(alpha=0.3)
            ax.ticklabel_format(axis="y", useOffset=False)
            if i == 0 and len(groups) > 1:
                ax.legend(fontsize=7, title_fontsize=7)
    fig.suptitle(f"sweep of {len(rows)} runs (x: run did not complete)", fontsize=10)
    fig.tight_layout(rect=(0, 0, 1, 1 - 0.35 / fig.get_figheight()))
    path = Path(out) / "sweep.png"
    fig.savefig(path, dpi=100)
    plt.close(fig)
    plot_series(out, rows)
    return path


def _read_series(path: Path) -> dict[str, np.ndarray]:
    with open(path) as f:
        data = list(csv.reader(f))
    cols = data[0]
    arr = np.array([[float(c) if c else np.nan for c in row] for row in data[1:]], float)
    arr = arr.reshape(-1, len(cols))
    return {c: arr[:, i] for i, c in enumerate(cols)}


def plot_series(out: Path, rows: list[dict]) -> Path | None:
    """Draw ``out/sweep_series.png``: leaked count and body heights against time."""
    series = {}
    for r in rows:
        path = Path(out) / r["variant"] / "series.csv"
        if r.get("rep", 0) == 0 and path.exists():
            series[r["variant"]] = _read_series(path)
    names = [c for c in ("leaked", "body1_com_z") if any(
        c in s and np.isfinite(s[c]).any() for s in series.values())]
    if not names:
        return None
    fig, axes = plt.subplots(1, len(names), squeeze=False, figsize=(6 * len(names), 3.6))
    for ax, c in zip(axes[0], names, strict=True):
        for n, (variant, s) in enumerate(series.items()):
            if c in s:
                ax.plot(s["t"], s[c], color=f"C{n % 10}", label=variant, lw=1.2)
        ax.set_xlabel("t (s)")
        ax.set_ylabel({"leaked": "leaked fluid particles",
                       "body1_com_z": "body 1 centre-of-mass height (m)"}[c])
        ax.grid(alpha=0.3)
    if len(series) <= MAX_LEGEND:
        axes[0][0].legend(fontsize=7)
    else:
        axes[0][0].set_title(f"{len(series)} variants (too many to label: see sweep.csv)",
                             fontsize=8)
    fig.tight_layout()
    path = Path(out) / "sweep_series.png"
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path
