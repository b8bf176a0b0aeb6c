"""Scaling and memory: seconds per step and peak resident memory against particle count.

The 3D dam break of :mod:`benchmarks.throughput` (clamp walls, fixed dt of
0.9 x the CFL estimate at rest, no output) at about 10,000 to 1,000,000
fluid particles (the spacing is fixed, the column grows). Every point is a
fresh worker process (``benchmarks._throughput_worker``, run by
:func:`refcodes.workers.run_worker`), points in turns,
median of the repeats.

- ``scaling``: seconds per step at 1 thread and at every core, and the
  exponent b of a least-squares fit s/step = a N^b over the points from
  100,000 particles on (below that, fixed per-step costs of Python and thread
  launches flatten the curve; the fit over every point is reported too).
  Target: b <= 1.1.
- ``memory``: peak resident memory of the worker (``ru_maxrss``) after a few
  steps, float64 and float32, less the peak after the imports, per fluid
  particle; the marginal bytes per particle are the slope of a linear fit.
  Target: at most 1 KB per particle at 1,000,000 particles in float64, less
  in float32.

``--quick``: 2,000 and 8,000 particles, one repeat, 2 steps: a smoke test.
"""

from __future__ import annotations

import statistics
from pathlib import Path

import numpy as np

from refcodes.workers import run_worker

from .common import footer, metadata, source_fingerprint, write_json
from .throughput import DT_SAFETY, WORKERS, geometry, probe_scene

TARGETS_FULL = (10_000, 30_000, 100_000, 300_000, 1_000_000)
TARGETS_QUICK = (2_000, 8_000)
FIT_FROM = 100_000  # fluid particles: the fitted range starts here


def _steps(n: int, quick: bool) -> int:
    """Timed steps: about 3 million particle-steps, between 3 and 100."""
    return 2 if quick else int(min(100, max(3, round(3e6 / n))))


def _points(quick: bool, precisions: tuple[str, ...], threads: list[int], steps_of) -> list:
    points = []
    for target in TARGETS_QUICK if quick else TARGETS_FULL:
        geo = geometry(target)
        probe = probe_scene(geo, "clamp")
        for precision in precisions:
            for t in threads:
                points.append({"target": target, "walls": "clamp", "threads": t,
                               "spacing": geo["spacing"], "width": geo["width"],
                               "tank": geo["tank"], "dt": probe["dt_s"],
                               "steps": steps_of(probe["fluid_particles"]),
                               "precision": precision})
    return points


def _measure(points: list, repeats: int) -> list[dict]:
    """Every point ``repeats`` times, in turns; one summary dict per point.

    First one small run per precision fills the numba cache, so no measured
    run compiles (compilation would add time and LLVM's memory).
    """
    for precision in sorted({p["precision"] for p in points}):
        first = min((p for p in points if p["precision"] == precision),
                    key=lambda p: p["target"])
        run_worker({**first, "steps": 1}, module=WORKERS["telesph"])
    runs = {i: [] for i in range(len(points))}
    for rep in range(repeats):
        for i, cfg in enumerate(points):
            r = run_worker(cfg, module=WORKERS["telesph"])
            print(f"  repeat {rep + 1}/{repeats}  N = {r['fluid_particles']:>8}  "
                  f"{cfg['precision']}  {cfg['threads']} thread(s): "
                  f"{r['s_per_step'] * 1e3:9.2f} ms/step, peak RSS "
                  f"{r['peak_rss_bytes'] / 2**20:8.1f} MiB", flush=True)
            runs[i].append(r)
    out = []
    for i, cfg in enumerate(points):
        rs = runs[i]
        out.append({**{k: cfg[k] for k in ("threads", "precision", "steps")},
                    "fluid_particles": rs[0]["fluid_particles"],
                    "median_s_per_step": statistics.median(r["s_per_step"] for r in rs),
                    "median_setup_s": statistics.median(r["setup_s"] for r in rs),
                    "peak_rss_bytes": max(r["peak_rss_bytes"] for r in rs),
                    "peak_rss_after_import_bytes": min(r["peak_rss_after_import_bytes"]
                                                       for r in rs),
                    "max_other_cores": max((r["other_cores"] or 0.0) for r in rs),
                    "runs": rs})
    return out


def fit_exponent(n: np.ndarray, s: np.ndarray) -> float:
    """Least-squares b of log s = log a + b log n."""
    return float(np.polyfit(np.log(n), np.log(s), 1)[0])


def run_scaling(out: Path, quick: bool) -> dict:
    """Measure seconds per step against N; write ``scaling.json`` and ``scaling.png``."""
    import numba

    src = source_fingerprint()
    threads = sorted({1, int(numba.config.NUMBA_NUM_THREADS)})
    repeats = 1 if quick else 3
    points = _measure(_points(quick, ("float64",), threads, lambda n: _steps(n, quick)),
                      repeats)
    fits = {}
    for t in threads:
        sel = [p for p in points if p["threads"] == t]
        n = np.array([p["fluid_particles"] for p in sel], float)
        s = np.array([p["median_s_per_step"] for p in sel])
        big = n >= (FIT_FROM if not quick else 0)
        fits[t] = {"exponent": fit_exponent(n[big], s[big]) if big.sum() >= 2 else None,
                   "exponent_all_points": fit_exponent(n, s),
                   "fit_from_particles": FIT_FROM if not quick else 0}
    params = {"targets": list(TARGETS_QUICK if quick else TARGETS_FULL), "repeats": repeats,
              "dt_safety": DT_SAFETY, "walls": "clamp", "scene": "scenes.dam_break(dim=3)"}
    data = {**metadata("scaling", threads, params, quick, src),
            "results": {"points": points, "fits": {str(k): v for k, v in fits.items()}}}
    write_json(out / "scaling.json", data)
    _plot_scaling(out / "scaling.png", data)
    for t, f in fits.items():
        exp = "n/a" if f["exponent"] is None else f"{f['exponent']:.3f}"
        print(f"scaling, {t} thread(s): exponent {exp} (from {f['fit_from_particles']} "
              f"particles), {f['exponent_all_points']:.3f} over every point")
    return data


def run_memory(out: Path, quick: bool) -> dict:
    """Measure peak resident memory against N (float64, float32); ``memory.json``/``.png``."""
    import numba

    src = source_fingerprint()
    threads = [int(numba.config.NUMBA_NUM_THREADS)]
    points = _measure(_points(quick, ("float64", "float32"), threads, lambda n: 2), 1)
    summary = {}
    for precision in ("float64", "float32"):
        sel = [p for p in points if p["precision"] == precision]
        n = np.array([p["fluid_particles"] for p in sel], float)
        extra = np.array([p["peak_rss_bytes"] - p["peak_rss_after_import_bytes"] for p in sel],
                         float)
        slope = float(np.polyfit(n, extra, 1)[0])
        summary[precision] = {"bytes_per_particle_at_largest": float(extra[-1] / n[-1]),
                              "largest_particles": int(n[-1]),
                              "marginal_bytes_per_particle": slope}
    params = {"targets": list(TARGETS_QUICK if quick else TARGETS_FULL), "steps": 2,
              "walls": "clamp", "scene": "scenes.dam_break(dim=3)"}
    data = {**metadata("memory", threads, params, quick, src),
            "results": {"points": points, "summary": summary}}
    write_json(out / "memory.json", data)
    _plot_memory(out / "memory.png", data)
    for precision, s in summary.items():
        print(f"memory, {precision}: {s['bytes_per_particle_at_largest']:.0f} B per particle "
              f"at {s['largest_particles']} (marginal {s['marginal_bytes_per_particle']:.0f} B)")
    return data


def _plot_scaling(path: Path, data: dict) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.4))
    pts = data["results"]["points"]
    for t in sorted({p["threads"] for p in pts}):
        sel = [p for p in pts if p["threads"] == t]
        n = np.array([p["fluid_particles"] for p in sel], float)
        s = np.array([p["median_s_per_step"] for p in sel])
        f = data["results"]["fits"][str(t)]
        label = f"{t} thread{'s' if t > 1 else ''}"
        if f["exponent"] is not None:
            label += f": s/step ~ N^{f['exponent']:.2f}"
        ax.loglog(n, s, "o-", label=label)
    n = np.array([p["fluid_particles"] for p in pts], float)
    ref = np.array([n.min(), n.max()])
    s0 = min(p["median_s_per_step"] for p in pts if p["fluid_particles"] == n.max())
    ax.loglog(ref, s0 * ref / ref[1], "k:", lw=1, label="linear")
    ax.set(xlabel="fluid particles N", ylabel="wall seconds per step",
           title="3D dam break, clamp walls: cost per step")
    ax.legend(fontsize=8)
    fig.tight_layout(rect=(0, 0.04, 1, 1))
    footer(fig, data)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _plot_memory(path: Path, data: dict) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.4))
    pts = data["results"]["points"]
    for precision in ("float64", "float32"):
        sel = [p for p in pts if p["precision"] == precision]
        n = np.array([p["fluid_particles"] for p in sel], float)
        b = np.array([p["peak_rss_bytes"] - p["peak_rss_after_import_bytes"] for p in sel])
        s = data["results"]["summary"][precision]
        ax.semilogx(n, b / n, "o-", label=f"{precision}: {s['bytes_per_particle_at_largest']:.0f}"
                    f" B at {s['largest_particles']}")
    ax.axhline(1024, color="k", ls=":", lw=1, label="target 1 KB")
    ax.set(xlabel="fluid particles N", ylabel="peak RSS above the imports / N (bytes)",
           title="3D dam break: memory per particle")
    ax.set_ylim(bottom=0)
    ax.legend(fontsize=8)
    fig.tight_layout(rect=(0, 0.04, 1, 1))
    footer(fig, data)
    fig.savefig(path, dpi=110)
    plt.close(fig)
