"""Case 5: 2D dam break against Martin & Moyce (1952).

A column a wide and 2a tall (n^2 = 2) collapses along a dry floor 6a long
(free-slip walls). The surge front (the furthest fluid particle plus half a
spacing) is written in Martin & Moyce's form Z = x / a against
T = t sqrt(2 g / a) and compared with their points for T <= 3, at two
resolutions. Tolerance (stated here): RMS of Z_sim - Z_exp at most 0.25
(about 10 % of the front position over that range; SPH dam breaks run ahead
of the experiment early on, where the gate's removal slowed the real one).
The fronts are written to ``DIR/dam_break_front.csv`` (code, a/l, T, Z,
Z_clustered). Unchecked, in each check's note: the RMS of the front of the particles with
at least :data:`NEIGHBOURS` fluid neighbours in the support (an isolated
droplet ahead does not count) and, in the full mode with PySPH installed,
that of PySPH's own 2D dam break at the same a/l (plotted dashed; its tank
is 4a long, so its front stops at the far wall at T ~ 2.9, after the last
point compared, T = 2.55).

Each run (:func:`runs`; its scene :func:`scene`) goes through
``telesph.runner.Run`` into ``DIR/runs/dam_break/NAME`` and its front is read
from its frames (:func:`measure_run`), one every :data:`FRAME_INTERVAL` =
0.002 s (T steps of 0.014; until then the front was sampled every 10 steps:
T steps of 0.028 and 0.014 at a/l = 10 and 20), from the first at T = 0.

Why the paper's fluid keys miss (measured with :mod:`validation._dam_break_sensitivity`,
whose base is the paper's fluid keys with free-slip walls; its numbers are in
``validation/output/dam_break_sensitivity.json``): the lead is not telesph's alone.
PySPH's example (Wendland quintic at 2 h = 2.6 dx, Tait gamma 7, c = 10 sqrt(2 g H),
artificial viscosity alpha = 0.1, four layers of boundary particles) runs ahead too, and
its finer run is further ahead as well. In both codes the front is set by the
dissipation: the RMS falls as PySPH's alpha or telesph's nu rises, and less of it (a
finer lattice) moves the front further ahead, towards the inviscid one. Water's own
viscosity at Martin & Moyce's scale (a = 57 mm, Re = sqrt(g a) a / nu ~ 4e4) cannot
slow the front: the fits at nu = 1e-2 (Re ~ 80) or alpha = 0.3 are numerical
dissipation standing in for what the model lacks (the literature names the gate's
removal and the floor's friction; not measured here). The validated defaults'
artificial viscosity (alpha = 0.5) is such a dissipation, and with it the case passes.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from telesph import scenes
from telesph.metrics import clustered_front
from telesph.provenance import relative_to_repo

from .common import at_most
from .runs import execute, frames, params_of, run_info, scene_of, with_sets

NAME = "dam_break"
A = 0.4  # column width, m
G = 9.81
T_MAX = 3.0
REFERENCE_WIDTH = 1.0  # PySPH dam_break_2d column width, m
# Why a check misses (metric prefix -> reason), carried into docs/validation.md.
MISSES = {
    "front RMS error": "the front runs ahead of Martin & Moyce's, as PySPH's does beside "
    "it; python -m validation._dam_break_sensitivity (validation/output/"
    "dam_break_sensitivity.json) shows the front is set by the dissipation in both codes, "
    "and the experiment's gate removal and floor friction are not modelled.",
}

NEIGHBOURS = 3  # fluid neighbours within the support radius for the clustered front
DATA = Path(__file__).resolve().parent / "data" / "martin_moyce_1952.csv"


def experiment() -> tuple[np.ndarray, np.ndarray]:
    """Martin & Moyce's (T, Z) points."""
    data = np.loadtxt(DATA, delimiter=",", comments="#", skiprows=6)
    return data[:, 0], data[:, 1]


FRAME_INTERVAL = 0.002  # s between frames, the front's samples: T steps of 0.0140


def scene(quick: bool, cells: int | None = None, walls: str = "free_slip",
          material: dict | None = None, sets=None, **solver):
    """The collapse with ``cells`` particles across the column (default 10 in --quick, 20),
    run to 1.05 x T_MAX in Martin & Moyce's time, a frame (positions, phase) every
    :data:`FRAME_INTERVAL`.

    ``walls``, ``material`` (Material fields) and ``solver`` (Solver fields)
    change the scene, for the sensitivity runs; the case runs the defaults.
    ``sets``: more scene keys (``{"solver.kernel": "wendland"}``), as ``--set`` gives them.
    """
    cells = cells or (10 if quick else 20)
    solver.setdefault("t_end", T_MAX / math.sqrt(2 * G / A) * 1.05)
    sc = scenes.dam_break(dim=2, spacing=A / cells, width=A, tank=6.0 * A, walls=walls,
                          **solver)
    for key, value in (material or {}).items():
        setattr(sc.material, key, value)
    sc.output.frame_interval = FRAME_INTERVAL
    sc.output.fields = ("phase",)
    return with_sets(sc, sets)


def measure_run(run_dir: Path) -> dict:
    """The (T, Z) series of one run, from its frames: ``Z`` is the furthest fluid particle
    plus half a spacing, ``Z_clustered`` the furthest one with at least :data:`NEIGHBOURS`
    fluid neighbours within the support radius, plus half a spacing."""
    sc, info, rec = scene_of(run_dir), run_info(run_dir), params_of(run_dir)
    spacing, h = sc.spacing, sc.support
    scale = math.sqrt(2 * G / A)
    T, Z, Zc = [], [], []
    for fr in frames(run_dir):
        x = fr.points[fr.phase == 0][:, :2]
        T.append(fr.t * scale)
        Z.append((x[:, 0].max() + 0.5 * spacing) / A)
        Zc.append((clustered_front(x, h, NEIGHBOURS) + 0.5 * spacing) / A)
    return {"cells": rec["params"]["cells"], "spacing": spacing, "T": np.array(T),
            "Z": np.array(Z), "Z_clustered": np.array(Zc),
            "particles": int(info["particles"]["fluid"]), "steps": info["steps"],
            "wall_s": info["wall_s"], "run_dir": relative_to_repo(run_dir)}


def front(cells: int, walls: str = "free_slip", material: dict | None = None,
          out: Path | None = None, sets: dict | None = None, **solver) -> dict:
    """Run the collapse (:func:`scene`, ``sets`` its scene keys) into the run directory
    ``out`` (default a temporary one, removed) and return its (T, Z) series
    (:func:`measure_run`)."""
    import tempfile

    sc = scene(False, cells, walls, material, sets, **solver)
    params = {"cells": cells, "walls": walls, "material": material or {}, "sets": sets or {},
              **solver}
    if out is not None:
        execute(sc, Path(out), case=NAME, params=params)
        return measure_run(Path(out))
    with tempfile.TemporaryDirectory(prefix="dam_break_") as tmp:
        execute(sc, Path(tmp), case=NAME, params=params)
        r = measure_run(Path(tmp))
    r["run_dir"] = None
    return r


def rms_error(T, Z, t_exp: np.ndarray, z_exp: np.ndarray) -> float:
    """RMS of Z(T) interpolated at the experiment's T <= T_MAX minus its Z."""
    keep = t_exp <= T_MAX
    return float(np.sqrt(np.mean((np.interp(t_exp[keep], T, Z) - z_exp[keep]) ** 2)))


def reference(cells_list) -> dict:
    """PySPH's own 2D dam break at a/l = ``cells`` (its 1 m column, dx = 1 m / cells).

    Run by :mod:`refcodes.pysph_dam_break_2d` in a subprocess, single-threaded;
    ``{"skipped": why}`` when PySPH is not installed. Unchecked: its RMS errors
    go into the checks' notes and its fronts into the plot.
    """
    from refcodes.workers import PYSPH_2D_WORKER, WorkerError, reference_status, run_worker

    if not reference_status()["PySPH"]["installed"]:
        return {"skipped": "PySPH is not installed (pip install -e .[reference])"}
    t_exp, z_exp = experiment()
    runs = []
    for cells in cells_list:
        dx = REFERENCE_WIDTH / cells
        cfg = {"dx": dx, "t_end": 1.05 * T_MAX / math.sqrt(2 * G / (REFERENCE_WIDTH + dx))}
        try:
            r = run_worker(cfg, {"OMP_NUM_THREADS": "1"}, module=PYSPH_2D_WORKER)
        except WorkerError as exc:
            return {"skipped": f"PySPH failed at a/l = {cells}: {str(exc)[:300]}"}
        r["cells"] = cells
        for conv in ("lattice", "nominal"):
            c = r[conv]
            c["rms"] = rms_error(c["T"], c["Z"], t_exp, z_exp)
            c["rms_clustered"] = rms_error(c["T"], c["Z_clustered"], t_exp, z_exp)
        runs.append(r)
    return {"code": "PySPH", "runs": runs}


def reference_note(ref: dict, cells: int) -> str:
    """The reference code's RMS errors at a/l = ``cells`` for a check's note."""
    if "skipped" in ref:
        return f"no reference run: {ref['skipped']}"
    r = next(r for r in ref["runs"] if r["cells"] == cells)
    return (f"PySPH dam_break_2d at a/l = {cells} (unchecked): RMS {r['lattice']['rms']:.3f} "
            f"over its lattice width {r['lattice_width_m']:.4g} m, "
            f"{r['nominal']['rms']:.3f} over its nominal 1 m")


def runs(quick: bool) -> list[tuple[str, dict]]:
    """(run directory name, ``scene()`` keywords) of the case's runs: two resolutions."""
    return [(f"a_over_l_{cells}", {"cells": cells}) for cells in ((10, 20) if quick
                                                                   else (20, 40))]


def run(out, quick: bool) -> tuple[list, dict]:
    """Two resolutions through run directories under ``out/runs/dam_break``, then
    :func:`measure`: RMS front error for T <= 3 against the experiment.

    In the full mode PySPH's own dam break runs at the same two a/l, when it
    is installed (about a minute), for comparison (unchecked).
    """
    resolutions = [params["cells"] for _, params in runs(quick)]
    ref = ({"skipped": "the reference code runs only in the full mode"} if quick
           else reference(resolutions))
    root = Path(out) / "runs" / NAME
    for name, params in runs(quick):
        execute(scene(quick, **params), root / name, case=NAME, params=params)
    checks, series = measure(root, quick, ref)
    write_fronts(Path(out) / f"{NAME}_front.csv", series["runs"], ref)
    return checks, series


def measure(run_dir: Path, quick: bool, ref: dict | None = None) -> tuple[list, dict]:
    """The checks and the series to plot, from the case's folder of run directories (one
    per entry of :func:`runs`, each read by :func:`measure_run`); ``ref``: the reference
    code's runs (:func:`reference`), for the notes and the plot."""
    ref = ref or {"skipped": "no reference run given"}
    t_exp, z_exp = experiment()
    runs_, checks = [], []
    for name, params in runs(quick):
        r = measure_run(Path(run_dir) / name)
        cells = params["cells"]
        r["rms"] = rms_error(r["T"], r["Z"], t_exp, z_exp)
        r["rms_clustered"] = rms_error(r["T"], r["Z_clustered"], t_exp, z_exp)
        runs_.append(r)
        note = (f"front of the particles with at least {NEIGHBOURS} fluid neighbours in the "
                f"support (unchecked): RMS {r['rms_clustered']:.3f}; {reference_note(ref, cells)}")
        checks.append(at_most(NAME, f"front RMS error Z, T <= 3, a/l = {cells}", r["rms"], 0.25,
                              note=note,
                              params={k: r[k] for k in ("spacing", "particles", "steps",
                                                        "wall_s")}))
    return checks, {"runs": runs_, "experiment": {"T": t_exp, "Z": z_exp}, "reference": ref,
                    "particles": sum(r["particles"] for r in runs_)}


def write_fronts(path: Path, runs: list[dict], ref: dict) -> None:
    """The surge fronts as CSV in Martin & Moyce's form: one row per (code, a/l, sample)
    with T, Z (furthest particle) and Z_clustered (>= NEIGHBOURS neighbours)."""
    import csv

    rows = [("telesph", r["cells"], T, Z, Zc)
            for r in runs for T, Z, Zc in zip(r["T"], r["Z"], r["Z_clustered"], strict=True)]
    for r in ref.get("runs", []):
        c = r["lattice"]
        rows += [("PySPH", r["cells"], T, Z, Zc)
                 for T, Z, Zc in zip(c["T"], c["Z"], c["Z_clustered"], strict=True)]
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".csv.tmp")
    with open(tmp, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["code", "a_over_l", "T", "Z", "Z_clustered"])
        w.writerows((code, cells, f"{T:.6g}", f"{Z:.6g}", f"{Zc:.6g}")
                    for code, cells, T, Z, Zc in rows)
    tmp.replace(path)


def plot(series: dict, path) -> None:
    """Z against T for each resolution with Martin & Moyce's points (and PySPH's fronts)."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5.5, 4))
    e = series["experiment"]
    ax.plot(e["T"], e["Z"], "ks", ms=5, mfc="none", label="Martin & Moyce (1952)")
    ref = {r["cells"]: r for r in series.get("reference", {}).get("runs", [])}
    for k, r in enumerate(series["runs"]):
        colour = f"C{k}"
        ax.plot(r["T"], r["Z"], "-", color=colour,
                label=f"telesph a/l = {r['cells']} (RMS {r['rms']:.2f})")
        p = ref.get(r["cells"])
        if p is not None:
            c = p["lattice"]
            ax.plot(c["T"], c["Z"], "--", color=colour,
                    label=f"PySPH a/l = {r['cells']} (RMS {c['rms']:.2f})")
    ax.set_xlim(0, 3.5)
    ax.set_ylim(1, 5)
    ax.set_xlabel("T = t sqrt(2g/a)")
    ax.set_ylabel("Z = x / a")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
