"""The defaults study: candidate fluid settings through the shipped fluid scenes.

``python -m validation.defaults [--quick] [--out DIR] [--sets NAME ...]``

Each candidate set (:data:`SETS`: kernel and support, EOS, pressure force, density
summation, wall model and wall pressure, artificial viscosity) runs, as ``--set``
overrides, through the problems of :data:`PROBLEMS`, each the shipped scene at its
shipped resolution and length (``--quick``: coarser and shorter, for the tests):

- ``hydrostatic_2d``, ``hydrostatic_3d``: the relative L2 error of the pressure of the
  last frame against rho0 g (H - z) below the surface layer (what a user reading the
  last frame of ``telesph run hydrostatic_2d`` gets), at most :data:`L2_MAX`;
- ``dam_break_2d``: the surge front (furthest fluid particle + l/2, from the frames)
  against Martin & Moyce (1952, n^2 = 2) for T = t sqrt(2 g / a) <= 3, mean relative error
  at most :data:`FRONT_MEAN_MAX` and worst point at most :data:`FRONT_WORST_MAX`; the
  fastest fluid particle at every step (diagnostics every step) below
  :data:`JET_BOUND` sqrt(2 g H). A set without boundary particles runs it a second time
  with them (:data:`PARTICLE_WALLS`, the same targets);
- ``archimedes_b``: the floating box of ``validation.archimedes`` part (b), draft over
  half its height within :data:`DRAFT_TOL` of 1;
- ``dam_break_3d`` (full mode, the chosen set and the paper's only: 40,000 particles):
  its front against the same 2D data and the same speed bound.

Cost is the wall time of the runs' stepping (the sum of ``stage_seconds`` in their
run.json), measured one run at a time in this process. The default is the cheapest set
meeting every target of the 2D and 3D hydrostatic columns, the 2D dam break and the
floating box; sets within :data:`COST_TIE` of the cheapest count as equally cheap and
the one with the smallest worst target ratio (value / tolerance) among them wins. The
choice is reported as the best of the sets run. Results go to ``OUT/defaults.json``
(commit, machine, every set's keys and metrics), the table to ``OUT/defaults.md`` and
the dam-break fronts to ``OUT/defaults_front.png``; run directories under
``OUT/runs/defaults/SET/PROBLEM``.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

from telesph import profiles, scenefile

from . import archimedes, hydrostatic
from .common import provenance_block, write_json
from .dam_break import T_MAX, experiment
from .runs import diagnostics, execute, frames, run_info, set_items, set_resume, with_sets

NAME = "defaults"
DEFAULT_OUT = Path(__file__).resolve().parent / "output"
L2_MAX = 0.03
FRONT_MEAN_MAX, FRONT_WORST_MAX = 0.10, 0.15
JET_BOUND = 1.3  # x sqrt(2 g H)
DRAFT_TOL = 0.05
COST_TIE = 0.10
G = 9.81

_FAST = {"solver.kernel": "cubic_spline", "solver.support_ratio": 2.0,
         "solver.pressure_force": "consistent", "material.eos": "tait",
         "walls.model": "particles", "walls.pressure": "extrapolated"}
# name -> (keys, what it tests); "paper" is the paper profile's keys, every one of them
SETS: dict[str, tuple[dict, str]] = {
    "paper": (dict(profiles.PAPER_FLUID), "the paper's literal choices (profile paper)"),
    "cubic2_av0": ({**_FAST, "solver.density": "mass", "material.artificial_viscosity": 0.0},
                   "cubic spline 2 l, boundary particles, no artificial viscosity"),
    "cubic2_av03": ({**_FAST, "solver.density": "mass", "material.artificial_viscosity": 0.3},
                    "as cubic2_av05 with alpha 0.3"),
    "cubic2_av05": ({**_FAST, "solver.density": "mass", "material.artificial_viscosity": 0.5},
                    "cubic spline 2 l, Tait, consistent force, boundary particles with "
                    "extrapolated pressure, alpha 0.5"),
    "cubic2_av05_volume": ({**_FAST, "solver.density": "volume",
                            "material.artificial_viscosity": 0.5},
                           "as cubic2_av05 with rest-volume density summation"),
    "cubic2_av05_freeslip": ({**_FAST, "walls.model": "free_slip", "walls.pressure": "mirror",
                              "solver.density": "mass",
                              "material.artificial_viscosity": 0.5},
                             "as cubic2_av05 with free-slip walls (no wall particles)"),
    "cubic25_av05": ({**_FAST, "solver.support_ratio": 2.5, "solver.density": "mass",
                      "material.artificial_viscosity": 0.5},
                     "as cubic2_av05 at h = 2.5 l"),
}
# the boundary-particle walls a set without them also runs the 2D dam break with
PARTICLE_WALLS = {"walls.model": "particles", "walls.pressure": "extrapolated"}
PROBLEMS = ("hydrostatic_2d", "hydrostatic_3d", "dam_break_2d", "archimedes_b")
CHOICE_PROBLEMS = PROBLEMS


def _quick_keys(problem: str, quick: bool) -> dict:
    """The keys --quick changes (coarser, shorter), and the output every run needs."""
    out = {"output.diagnostics_every": 1}
    if problem.startswith("dam_break"):
        out["output.fields"] = ["velocity", "phase"]
        out["output.frame_interval"] = 0.005 if problem.endswith("2d") else 0.01
    if not quick:
        return out
    if problem == "hydrostatic_2d":
        out.update({"fluid[0].spacing": 0.1, "solver.t_end": 1.0})
    elif problem == "hydrostatic_3d":
        out.update({"fluid[0].spacing": 0.2, "solver.t_end": 0.5})
    elif problem == "dam_break_2d":
        out.update({"fluid[0].spacing": 0.04, "solver.t_end": 0.45})
    return out


def scene(problem: str, keys: dict, quick: bool):
    """The scene of ``problem`` with the set's ``keys`` (and --quick's) as overrides."""
    if problem == "archimedes_b":
        sc = archimedes.scene(quick, part="b", density=keys.get("solver.density", "mass"))
        return with_sets(sc, {**keys, "output.diagnostics_every": 1})
    name = problem.removesuffix("_particles")
    return scenefile.load(name, set_items({**keys, **_quick_keys(name, quick)}))


def _stepping_seconds(run_dir: Path) -> float:
    return float(sum(run_info(run_dir)["stage_seconds"].values()))


def front_errors(run_dir: Path) -> dict:
    """Martin & Moyce's comparison and the fastest particle of a dam-break run."""
    sc = scenefile.load(str(run_dir / "scene.toml"))
    block = sc.fluid[0]
    a, height = block.hi[0] - block.lo[0], block.hi[-1] - block.lo[-1]
    scale = math.sqrt(2 * G / a)
    T, Z = [], []
    for fr in frames(run_dir):
        x = fr.points[fr.phase == 0]
        T.append(fr.t * scale)
        Z.append((float(x[:, 0].max()) + 0.5 * sc.spacing) / a)
    te, ze = experiment()
    keep = te <= T_MAX
    rel = (np.interp(te[keep], T, Z) - ze[keep]) / ze[keep]
    d = diagnostics(run_dir)
    bound = JET_BOUND * math.sqrt(2 * G * height)
    over = np.flatnonzero(d["max_speed"] > bound)
    return {"front_mean": float(np.mean(np.abs(rel))), "front_worst": float(np.max(np.abs(rel))),
            "front_signed": rel.tolist(), "T": T, "Z": Z, "v_max": float(d["max_speed"].max()),
            "v_bound": bound, "steps_over_bound": int(len(over)), "steps": int(len(d["t"])),
            "first_over_t": float(d["t"][over[0]]) if len(over) else None}


def measure(problem: str, run_dir: Path, quick: bool) -> dict:
    """The metrics of one run and its checks: {name: (value, tolerance)}."""
    if problem.startswith("hydrostatic"):
        m = hydrostatic.measure_run(run_dir, window=0.0)
        m = {k: m[k] for k in ("l2_error", "l2_error_interior", "slope_over_rho0_g", "H",
                               "particles", "steps")}
        checks = {"L2 pressure error": (m["l2_error"], L2_MAX)}
    elif problem.startswith("dam_break"):
        m = front_errors(run_dir)
        checks = {"front mean rel. error": (m["front_mean"], FRONT_MEAN_MAX),
                  "front worst rel. error": (m["front_worst"], FRONT_WORST_MAX),
                  "v_max / bound": (m["v_max"] / m["v_bound"], 1.0)}
    else:
        m = archimedes.floating_draft(run_dir, quick)
        m = {k: m[k] for k in ("ratio", "tilt_deg", "steps")}
        checks = {"|draft ratio - 1|": (abs(m["ratio"] - 1.0), DRAFT_TOL)}
    m["wall_s"] = _stepping_seconds(run_dir)
    m["checks"] = {k: {"value": v, "tolerance": t, "passed": bool(v <= t)}
                   for k, (v, t) in checks.items()}
    return m


def problems_of(keys: dict, base=PROBLEMS) -> list[str]:
    """The problems a set runs: a set without boundary particles also runs the 2D dam break
    with them."""
    out = list(base)
    if keys.get("walls.model") != "particles" and "dam_break_2d" in out:
        out.insert(out.index("dam_break_2d") + 1, "dam_break_2d_particles")
    return out


def run_set(name: str, out: Path, quick: bool, problems=PROBLEMS) -> dict:
    """Every problem of set ``name``: its metrics, checks and wall time."""
    keys = SETS[name][0]
    result = {"keys": keys, "about": SETS[name][1], "problems": {}}
    for problem in problems_of(keys, problems):
        k = {**keys, **PARTICLE_WALLS} if problem.endswith("_particles") else keys
        sc = scene(problem, k, quick)
        run_dir = out / "runs" / NAME / name / problem
        print(f"{name} / {problem} ...", flush=True)
        execute(sc, run_dir, case=NAME, params={"set": name, "problem": problem}, require=False)
        status = run_info(run_dir)["status"]
        if status != "completed":
            result["problems"][problem] = {"status": status, "checks": {
                "completed": {"value": status, "tolerance": "completed", "passed": False}},
                "wall_s": _stepping_seconds(run_dir)}
            continue
        result["problems"][problem] = {"status": status, **measure(problem, run_dir, quick)}
    return result


def summary(result: dict, problems=CHOICE_PROBLEMS) -> dict:
    """A set's pass/fail over ``problems``, its cost (s) and its worst target ratio."""
    rows = [(p, r) for p, r in result["problems"].items()
            if p.removesuffix("_particles") in problems]
    ratios = [c["value"] / c["tolerance"] if isinstance(c["value"], float) else math.inf
              for _, r in rows for c in r["checks"].values()]
    return {"passed": all(c["passed"] for _, r in rows for c in r["checks"].values()),
            "wall_s": float(sum(r["wall_s"] for _, r in rows)), "worst_ratio": max(ratios)}


def choose(results: dict) -> str | None:
    """The cheapest set meeting every target (ties within COST_TIE: the most accurate)."""
    passing = {n: summary(r) for n, r in results.items() if summary(r)["passed"]}
    if not passing:
        return None
    cheapest = min(s["wall_s"] for s in passing.values())
    tied = [n for n, s in passing.items() if s["wall_s"] <= (1 + COST_TIE) * cheapest]
    return min(tied, key=lambda n: passing[n]["worst_ratio"])


def table(doc: dict) -> str:
    """The markdown table of a results document."""
    problems = list(dict.fromkeys(p for r in doc["sets"].values() for p in r["problems"]))
    head = ["set", *problems, "wall time (s)", "all targets"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for name, r in doc["sets"].items():
        s = summary(r)
        cells = [f"**{name}**" if name == doc["chosen"] else name]
        for p in problems:
            row = r["problems"].get(p)
            if row is None:
                cells.append("")
                continue
            cells.append("<br>".join(
                f"{k} {_fmt(c['value'])} {'ok' if c['passed'] else 'MISS'}"
                for k, c in row["checks"].items()))
        cells += [f"{s['wall_s']:.1f}", "yes" if s["passed"] else "no"]
        lines.append("| " + " | ".join(cells) + " |")
    keys = sorted({k for r in doc["sets"].values() for k in r["keys"]})
    lines += ["", "| set | " + " | ".join(keys) + " |", "|" + "---|" * (len(keys) + 1)]
    for name, r in doc["sets"].items():
        lines.append(f"| {name} | " + " | ".join(str(r["keys"].get(k, "")) for k in keys)
                     + " |")
    return "\n".join(lines) + "\n"


def _fmt(v) -> str:
    return f"{v:.3g}" if isinstance(v, float) else str(v)


def plot_fronts(doc: dict, path: Path) -> None:
    """Every set's 2D dam-break front (and with boundary particles) against the experiment."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    te, ze = experiment()
    fig, ax = plt.subplots(figsize=(6.4, 4.4))
    for name, r in doc["sets"].items():
        for p in ("dam_break_2d", "dam_break_2d_particles", "dam_break_3d"):
            row = r["problems"].get(p)
            if row and "T" in row:
                label = name + {"dam_break_2d": "", "dam_break_2d_particles": " (particles)",
                                "dam_break_3d": " (3D)"}[p]
                ax.plot(row["T"], row["Z"], lw=2.2 if name == doc["chosen"] else 1.0,
                        ls="--" if p == "dam_break_3d" else "-", label=label)
    keep = te <= 4.5
    ax.plot(te[keep], ze[keep], "ko", label="Martin & Moyce 1952")
    ax.axvline(T_MAX, color="0.7", lw=0.8)
    ax.set_xlim(0, 4.5)
    ax.set_ylim(0.8, 5)
    ax.set_xlabel("T = t sqrt(2g/a)")
    ax.set_ylabel("Z = x / a")
    ax.set_title(f"dam_break_2d surge front (chosen: {doc['chosen']})")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def docs_page(doc: dict, figure: str) -> str:
    """docs/defaults.md: the rule, the choice and the table, from a results document."""
    prov = doc["provenance"]
    chosen = doc["chosen"]
    lines = [
        "# The defaults and the paper profile",
        "",
        "Generated by `python -m report docs` from `validation/output/defaults.json`"
        f" (commit {prov['commit']}, {prov['machine']['cpu_model']} with "
        f"{prov['machine']['cpu_usable']} usable cores, started {prov['created_utc']}); do "
        "not edit by hand.",
        "",
        "Each candidate set of fluid keys ran, as `--set` overrides, through the shipped "
        "`hydrostatic_2d`, `hydrostatic_3d` and `dam_break_2d` scenes at their shipped "
        "resolution and length and through the floating box of `validation/archimedes.py` "
        f"(b). Targets: the last frame's L2 pressure error at most {L2_MAX:g}; the dam-break "
        f"front's mean relative error against Martin & Moyce (T <= {T_MAX:g}) at most "
        f"{FRONT_MEAN_MAX:g} and its worst point at most {FRONT_WORST_MAX:g}; the fastest "
        f"fluid particle at every step below {JET_BOUND:g} sqrt(2 g H); the floating box's "
        f"draft within {DRAFT_TOL:g} of half its height. A set without boundary particles "
        "runs the dam break with them too (`dam_break_2d_particles`). The shipped "
        "`dam_break_3d` runs for the chosen set and the paper's only (its front against the "
        "same 2D data, the same speed bound); it does not enter the choice. Wall time: the "
        "stepping of every run (the sum of its run.json `stage_seconds`), one run at a time "
        "on this machine.",
        "",
        f"The default is the cheapest set meeting every target (sets within {COST_TIE:.0%} "
        "of the cheapest count as equal; the smallest worst value / tolerance wins): "
        f"**{chosen}**, the best of the {len(doc['sets'])} sets run. The paper's literal "
        "choices are one switch away: `telesph run SCENE --profile paper` (or "
        "`profile = \"paper\"` in a scene file) sets every key the paper fixes that the "
        "scene does not set itself, and `telesph show SCENE --profile paper` lists them.",
        "",
        table(doc),
        f"![dam-break fronts]({figure})",
        "",
    ]
    return "\n".join(lines)


def write_outputs(doc: dict, out: Path, stem: str) -> None:
    """The table and the fronts' plot of a results document; prints the table.
    (docs/defaults.md is :func:`docs_page`'s, written by ``python -m report docs``: a study
    writes only under its output folder, so the checkout stays clean for the next study.)"""
    (out / f"{stem}.md").write_text(table(doc))
    plot_fronts(doc, out / f"{stem}_front.png")
    print(table(doc))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m validation.defaults", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true", help="coarse and short, for tests")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT)
    parser.add_argument("--sets", nargs="*", default=list(SETS), help="sets to run")
    parser.add_argument("--no-3d", action="store_true", help="skip the 3D dam break")
    parser.add_argument("--resume", action="store_true", help="continue what a stopped run "
                        "of this commit left in OUT/runs (python -m validation --resume)")
    parser.add_argument("--render", action="store_true", help="run nothing: write the table, "
                        "plot and docs page again from OUT/defaults.json")
    args = parser.parse_args(argv)
    if args.render:
        import json

        doc = json.loads((args.out / "defaults.json").read_text())
        write_outputs(doc, args.out, "defaults")
        return 0 if doc["chosen"] else 1
    unknown = [s for s in args.sets if s not in SETS]
    if unknown:
        parser.error(f"unknown set(s) {unknown}; allowed: {', '.join(SETS)}")
    args.out.mkdir(parents=True, exist_ok=True)
    set_resume(args.resume)
    prov = provenance_block()  # the commit and tree the runs start from
    results = {name: run_set(name, args.out, args.quick) for name in args.sets}
    chosen = choose(results)
    if not args.quick and not args.no_3d:
        for name in dict.fromkeys([n for n in (chosen, "paper") if n in results]):
            results[name]["problems"].update(
                run_set(name, args.out, False, problems=("dam_break_3d",))["problems"])
    doc = {"study": NAME, "quick": args.quick, "provenance": prov,
           "targets": {"L2_MAX": L2_MAX, "FRONT_MEAN_MAX": FRONT_MEAN_MAX,
                       "FRONT_WORST_MAX": FRONT_WORST_MAX, "JET_BOUND": JET_BOUND,
                       "DRAFT_TOL": DRAFT_TOL, "COST_TIE": COST_TIE},
           "choice_problems": list(CHOICE_PROBLEMS), "chosen": chosen,
           "chosen_keys": results[chosen]["keys"] if chosen else None,
           "summary": {n: summary(r) for n, r in results.items()}, "sets": results}
    stem = "defaults_quick" if args.quick else "defaults"
    write_json(args.out / f"{stem}.json", doc)
    write_outputs(doc, args.out, stem)
    print(f"chosen: {chosen} (the cheapest of {len(results)} sets meeting every target)")
    return 0 if chosen else 1


if __name__ == "__main__":
    sys.exit(main())
