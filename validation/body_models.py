"""The body-model study: every candidate telescopic-body model through the same checks.

``python -m validation.body_models [--quick] [--out DIR] [--models NAME ...] [--render]
[--runs-from DIR ...]``

A body model is the set of keys that decide how a body meets the fluid and itself
(:data:`MODELS`): the density summation (``solver.density``), where L^dens acts
(``body.ldens``) and body-body SPH pressure (``body.body_pressure``); the paper's literal
reading is the paper profile's keys, every one of them. Every other fluid key is the
validated default (:data:`FLUID`: the body scenes pin older fluid keys in their files and
the study overrides them). Each model runs through the problems below, each measured from
its run directories alone:

- ``archimedes``: ``validation.archimedes`` parts (a) buoyant force on a pinned box and (b)
  draft of a floating box, within :data:`ARCH_TOL` of Archimedes; (c) the sink threshold of
  the contracted box within :data:`SINK_TOL` of sqrt(0.7), all 2D.
- ``archimedes_3d``: parts (a) and (b) in 3D (an 8 l cube; an 8 l high box 1.5 times as
  wide), the same targets.
- ``penetration``: every setting of ``validation.penetration`` (floor at -80 m), the model
  and its baseline, which differs from it in ``body.ldens = "off"`` alone. Targets: at most
  :data:`LEAK_MAX` leaked up to the design stretch, and where the baseline leaks more than
  :data:`OFF_LEAKS`, at most :data:`RATIO_MAX` times its largest leaked count.
- ``hanging``: the shipped ``membrane_2d`` with 1, 2 and 3 layers at its spring coefficient,
  the floor :data:`HANG_FLOOR` m down, so that nothing is below the membrane within twice
  its sag (checked: ``clearance``). Target: the 3-layer membrane leaks at most
  :data:`LEAK_MAX`; the 1- and 2-layer numbers are reported.
- ``extremes``: the map of ``benchmarks.extremes`` (k, d, nu, specific gravity 0.1-10,
  stretch 1-5; adaptive dt and fixed dt at :data:`EXTREMES_FACTORS` times the CFL estimate;
  without the cases of :data:`EXTREMES_SKIP`) with the model's keys. Targets: no run ends
  non-finite; the adaptive dt completes every case some fixed dt below the CFL estimate
  completes; the peak kinetic energy of no completed run above :data:`KE_MAX` times that of
  its base case, the same case and dt with the model's conventional counterpart
  (``ldens = "off"``, no body-body pressure): a heavy body falling carries more kinetic
  energy than the map's base case by physics, not by a run-away (the ratio to the map's
  base case is kept too).
- ``fig3``: the shipped ``telescopic_box_2d`` (the paper's Fig. 3 story), full length. Story
  (``paper_figures.fig3.story``): floats settled before the squeeze, sinks while squeezed, recovers
  once released, rides higher inflated than before the squeeze, floats settled again;
  tilt reported.

The chosen model is the one meeting every target (several: the fewest misses, then the
smallest worst value / tolerance), reported as the best of the models run. Results:
``OUT/body_models.json`` (commit, machine, every model's keys, metrics and checks),
``OUT/body_models.md`` (the table) and ``OUT/body_models.png``; run directories under
``OUT/runs/body_models/``. Each model's results are written to
``OUT/body_models_parts/MODEL.json`` as it finishes, so models can run in separate
processes (``--models A B`` in one, ``--models C`` in another, at one commit) and
``--assemble --models A B C`` builds the results from them. ``--quick``: the case
modules' quick settings, two extremes cases, a short Fig. 3 at twice the spacing; for the
tests. ``--runs-from DIR``: a finished run directory under DIR (a validation run's
``OUT/runs``) of the same resolved scene at the same commit is measured instead of running
the scene again: the shipped model's Archimedes scenes are the validation case's own.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

from paper_figures import fig3
from paper_figures.common import story_check
from telesph import profiles, scenefile
from telesph.provenance import git_commit, relative_to_repo
from telesph.scene import SceneError

from . import archimedes, penetration
from .common import provenance_block, write_json
from .runs import execute, run_info, set_items, set_resume, with_sets

NAME = "body_models"
DEFAULT_OUT = Path(__file__).resolve().parent / "output"
ARCH_TOL = 0.05
SINK_TOL = 0.03
LEAK_MAX = 0.001
OFF_LEAKS = 0.01
RATIO_MAX = 0.1
KE_MAX = 3.0
HANG_FLOOR = -250.0
HANG_LAYERS = (1, 2, 3)
# fixed dt / CFL estimate of the extremes map here: benchmarks.extremes's without 0.25 (0.5
# is below the estimate too; at d = 5e4 N s/m the 0.25 run alone is 550,000 steps)
EXTREMES_FACTORS = (0.5, 1.0, 2.0, 4.0)
# cases of the extremes map left out here: the damper-limited one (d = 5e4 N s/m, dt about
# 2e-5 s) is 650,000 steps a map, most of its time, and the damper acts the same in every
# body model (they differ in density and pressure); benchmarks.extremes maps it for the
# default
EXTREMES_SKIP = (("body[0].d", 5e4),)
SETTLED_M = fig3.SETTLED_M  # the Fig. 3 story's (paper_figures.fig3.story)

# the validated fluid defaults, which the body scenes' files still pin otherwise
FLUID = {"solver.kernel": "cubic_spline", "solver.support_ratio": 2.0,
         "solver.pressure_force": "consistent", "material.eos": "tait",
         "material.artificial_viscosity": 0.5}
# name -> (keys, what it is); "body.X" means key X of every body
def _body_model(density: str, ldens: str, body_pressure: bool) -> dict:
    """The keys of a body model: density summation, L^dens variant, body-body pressure."""
    return {"solver.density": density, "body.ldens": ldens,
            "body.body_pressure": body_pressure}


MODELS: dict[str, tuple[dict, str]] = {
    "rest_volume_hybrid": (_body_model("volume", "rest_volume_hybrid", False),
                           "designed here: the rest volume / L^dens where compressed (as "
                           "rest_volume), the threshold alone lowered where stretched (as "
                           "volume_body_fluid); no body-body pressure"),
    "rest_volume": (_body_model("volume", "rest_volume", False),
                    "volume summation, rest volume / L^dens in every density sum, no "
                    "body-body pressure"),
    "rest_volume_bp": (_body_model("volume", "rest_volume", True),
                       "as rest_volume with body-body pressure (telescopic_box_* until now)"),
    "volume_body_fluid": (_body_model("volume", "body_fluid", False),
                          "volume summation, L^dens in body-fluid pairs (the schema's body "
                          "default until now)"),
    "mass_body_fluid": (_body_model("mass", "body_fluid", False),
                        "mass summation, L^dens in body-fluid pairs (membrane_* and "
                        "jellyfish_* until now)"),
    "paper": (dict(profiles.PAPER), "the paper read literally (profile paper: mass "
              "summation, literal L^dens, body-body pressure, poly6/spiky at 1.5 l, linear "
              "EOS, clamp walls)"),
}


def model_keys(model: str) -> dict:
    """Every key a model's runs set: the fluid defaults, then the model's own."""
    return {**FLUID, **MODELS[model][0]}


def conventional(keys: dict) -> dict:
    """The model's conventional counterpart: L^dens off, no body-body pressure."""
    return {**keys, "body.ldens": "off", "body.body_pressure": False}


def without_ldens(keys: dict) -> dict:
    """The baseline of a model: the same keys with L^dens off."""
    return {**keys, "body.ldens": "off"}


def expand(keys: dict, bodies: int) -> dict:
    """``body.X`` as ``body[i].X`` for each of ``bodies`` bodies; other keys as they are."""
    out = {}
    for k, v in keys.items():
        if k.startswith("body."):
            out.update({f"body[{i}].{k[5:]}": v for i in range(bodies)})
        else:
            out[k] = v
    return out


def keys_id(keys: dict) -> str:
    """A short stable name of a key set (runs of equal keys share a directory)."""
    return hashlib.sha1(json.dumps(keys, sort_keys=True).encode()).hexdigest()[:8]


def _finished(run_dir: Path) -> bool:
    return (run_dir / "run.json").exists() and run_info(run_dir)["status"] in (
        "completed", "diverged")


class Runner:
    """Runs a scene into ``root/PROBLEM/NAME_KEYSID`` once per key set in this process
    (models sharing a baseline share its runs); with ``fresh`` False a finished run
    directory already there is measured as it is. A run directory another process is
    writing is waited for, then measured. ``shared``: folders of other run directories
    (a validation run's ``OUT/runs``); a finished one there of the same resolved scene
    (scene.toml) at the same commit, run as its scene alone (``as_scene`` in its run.json:
    no state set before the first step, not cut short), is measured instead of running the
    scene again."""

    def __init__(self, out: Path, fresh: bool = True, done: set | None = None,
                 shared: list[Path] | tuple = ()):
        self.out = Path(out)  # the results file's folder
        self.root = self.out / "runs" / NAME
        self.fresh = fresh
        self.done = set() if done is None else done  # run directories run in this process
        self.shared = [Path(p) for p in shared]
        self._index: dict[str, Path] | None = None

    def _same_scene(self, sc) -> Path | None:
        """A finished run directory under ``shared`` of scene ``sc`` at this commit."""
        if not self.shared:
            return None
        if self._index is None:
            commit = git_commit()
            self._index = {}
            for folder in self.shared:
                for record in sorted(folder.rglob("run.json")):
                    d = record.parent
                    if not ((d / "scene.toml").exists() and _finished(d)):
                        continue
                    info = run_info(d)
                    # the scene's own run (no state set before the first step, not cut
                    # short), at this commit
                    if info.get("commit") == commit and info.get("as_scene"):
                        self._index.setdefault((d / "scene.toml").read_text(), d)
        return self._index.get(scenefile.dumps(sc))

    def run(self, problem: str, name: str, keys: dict, build, params: dict) -> Path:
        run_dir = self.root / problem / f"{name}_{keys_id(keys)}"
        if run_dir in self.done or (not self.fresh and _finished(run_dir)):
            return run_dir
        sc = build()
        same = self._same_scene(sc)
        if same is not None:
            print(f"{problem} / {run_dir.name}: the same scene ran in "
                  f"{relative_to_repo(same)}", flush=True)
            return same
        print(f"{problem} / {run_dir.name} ...", flush=True)
        while True:
            try:
                execute(sc, run_dir, case=NAME, params=params, require=False)
                break
            except SceneError as err:  # another process of the study is running it
                if "in use by" not in str(err):
                    raise
            time.sleep(10)
            if _finished(run_dir):
                break
        self.done.add(run_dir)
        return run_dir


# -- archimedes --------------------------------------------------------------

def _buoyancy(runner: Runner, keys: dict, quick: bool, dim: int, out: dict,
              checks: dict) -> None:
    """Archimedes (a) and (b) in ``dim`` dimensions into ``out`` and ``checks``."""
    density = keys["solver.density"]
    tag = "" if dim == 2 else "3D "
    for part in ("a", "b"):
        name = part if dim == 2 else f"{part}3d"
        run_dir = runner.run("archimedes", name, keys, lambda p=part: with_sets(
            archimedes.scene(quick, part=p, density=density, dim=dim), expand(keys, 1)),
            {"part": part} if dim == 2 else {"part": part, "dim": dim})
        if run_info(run_dir)["status"] != "completed":
            checks[f"({part}) {tag}completed"] = _check(run_info(run_dir)["status"],
                                                        "completed")
            continue
        m = archimedes.measure_run(run_dir, quick)
        out[part] = {k: m[k] for k in ("ratio", "particles", "steps", "wall_s")
                     if k in m}
        if part == "a":
            out[part]["stderr"] = m["stderr"]
            checks[f"(a) {tag}|force / rho0 g V - 1|"] = _check(abs(m["ratio"] - 1.0),
                                                                ARCH_TOL)
        else:
            out[part]["tilt_deg"] = m["tilt_deg"]
            checks[f"(b) {tag}|draft / half height - 1|"] = _check(abs(m["ratio"] - 1.0),
                                                                   ARCH_TOL)


def archimedes_3d_problem(runner: Runner, keys: dict, quick: bool) -> dict:
    """Parts (a) and (b) of the Archimedes case in 3D with the model's keys."""
    out, checks = {}, {}
    _buoyancy(runner, keys, quick, 3, out, checks)
    out["checks"] = checks
    return out


def archimedes_problem(runner: Runner, keys: dict, quick: bool) -> dict:
    """Parts (a), (b), (c) of the Archimedes case with the model's keys, 2D."""
    density = keys["solver.density"]
    out, checks = {}, {}
    _buoyancy(runner, keys, quick, 2, out, checks)
    svals, vel = archimedes.s_values(quick), []
    for s in svals:
        run_dir = runner.run("archimedes", f"c_s{s:g}", keys, lambda s=s: with_sets(
            archimedes.scene(quick, part="c", density=density, s=s), expand(keys, 1)),
            {"part": "c", "s": s})
        ok = run_info(run_dir)["status"] == "completed"
        vel.append(archimedes.squeezed(run_dir, quick)["velocity"] if ok else math.nan)
    s_meas = archimedes.threshold(svals, vel)
    out["c"] = {"s": svals, "velocity": vel, "threshold": s_meas}
    err = abs(s_meas - archimedes.S_ANALYTIC) if np.isfinite(s_meas) else math.inf
    checks["(c) |sink threshold - sqrt(0.7)|"] = _check(err, SINK_TOL)
    out["checks"] = checks
    return out


# -- penetration and the hanging membrane -------------------------------------

def _membrane(runner: Runner, problem: str, s: dict, keys: dict, quick: bool, label: str,
              extra: dict | None = None) -> dict:
    """One membrane run (penetration's scene of setting ``s``) measured as that case does."""
    params = {**s, "variant": label}
    sets = {**expand(keys, 1), **(extra or {})}
    run_dir = runner.run(problem, penetration.dir_name(s, "x")[:-2], keys | (extra or {}),
                         lambda: penetration.scene(quick, s["layers"], s["spacing"], s["k"],
                                                   variant="off", sets=sets), params)
    r = penetration.measure_run(run_dir)
    keep = ("max_leaked", "max_frac", "final_leaked", "design_frac", "within_design",
            "peak_stretch", "lowest_body_y", "first_leak_stretch", "breach_stretch",
            "n_fluid", "wall_s", "diverged", "design")
    return {k: r[k] for k in keep} | {"t": r["t"].tolist(), "leaked": r["leaked"].tolist(),
                                       "run_dir": relative_to_repo(run_dir, runner.out)}


def penetration_problem(runner: Runner, keys: dict, quick: bool) -> dict:
    """Every penetration setting with the model and with L^dens off (nothing else changed)."""
    base = without_ldens(keys)
    rows, checks = [], {}
    for s in penetration.settings_of(quick):
        cand = _membrane(runner, "penetration", s, keys, quick, "model")
        off = _membrane(runner, "penetration", s, base, quick, "ldens_off")
        name = penetration.label(s)
        ratio = cand["max_leaked"] / off["max_leaked"] if off["max_leaked"] else None
        rows.append({"setting": name, "model": cand, "ldens_off": off, "ratio": ratio})
        checks[f"{name}: leaked to design stretch"] = _check(cand["design_frac"], LEAK_MAX)
        if off["max_frac"] > OFF_LEAKS:
            checks[f"{name}: leaked / ldens off"] = _check(ratio, RATIO_MAX)
    return {"settings": rows, "checks": checks}


def hanging_problem(runner: Runner, keys: dict, quick: bool) -> dict:
    """membrane_2d with 1, 2, 3 layers, the floor far below (nothing below it)."""
    first = penetration.settings_of(quick)[0]
    k = first["k"] if quick else penetration.PAPER_K
    rows, checks = [], {}
    for layers in HANG_LAYERS:
        s = {"group": "hanging", "layers": layers, "spacing": 0.5, "k": k}
        r = _membrane(runner, "hanging", s, keys, quick, "model",
                      {"domain.lo": [0.0, HANG_FLOOR]})
        sag = 50.0 - r["lowest_body_y"]
        r["sag_m"] = sag
        r["sag_over_clearance"] = sag / max(r["lowest_body_y"] - HANG_FLOOR, 1e-9)
        rows.append({"layers": layers, **r})
        checks[f"{layers} layers: sag / clearance to the floor"] = _check(
            r["sag_over_clearance"], 0.5)
        if layers == 3:
            checks["3 layers: largest leaked fraction"] = _check(r["max_frac"], LEAK_MAX)
    return {"layers": rows, "checks": checks}


# -- extremes ------------------------------------------------------------------

def extremes_problem(runner: Runner, keys: dict, quick: bool, cache: dict) -> dict:
    """The extremes map with the model's keys and with its conventional counterpart."""
    from benchmarks import extremes

    def points_of(k: dict) -> list[dict]:
        kid = keys_id(k)
        if kid not in cache:
            factors = extremes.QUICK_FACTORS if quick else EXTREMES_FACTORS
            sets = tuple(set_items(expand(k, 1)))
            cache[kid] = extremes.run_model(kid, runner.root / "extremes", quick, factors,
                                            0.3 if quick else None, sets=sets,
                                            skip=EXTREMES_SKIP)[0]
        return cache[kid]

    mine, ref = points_of(keys), points_of(conventional(keys))
    targets = extremes.check(mine)
    worst, worst_case, rows = 0.0, None, []
    for p in mine:
        q = next(r for r in ref if r["case"] == p["case"] and r["dt_factor"] == p["dt_factor"])
        ratio = math.nan
        if p["outcome"] == "completed" and q.get("kinetic_peak"):
            ratio = float(p["kinetic_peak"]) / float(q["kinetic_peak"])
            if ratio > worst:
                worst, worst_case = ratio, f"{p['case']} dt x{p['dt_factor']}"
        rows.append({k: p.get(k) for k in ("case", "dt_factor", "outcome", "t_reached",
                                          "kinetic_peak", "error")}
                    | {"ke_over_conventional": ratio,
                       "ke_over_map_base": extremes.kinetic_ratio(p, mine),
                       "conventional_outcome": q["outcome"]})
    bad = targets["every_run_finite_or_stopped"]
    adapt = targets["adaptive_completes_what_fixed_below_estimate_completes"]
    checks = {"runs not finite or failed": _check(
                  bad["outcomes"]["silent"] + bad["outcomes"]["failed"], 0),
              "cases the adaptive dt misses": _check(len(adapt["cases_missed"]), 0),
              "peak kinetic energy / conventional": _check(worst, KE_MAX)}
    return {"points": rows, "outcomes": bad["outcomes"], "adaptive_missed":
            adapt["cases_missed"], "adaptive_detail": adapt["detail"],
            "worst_ke_case": worst_case, "checks": checks}


# -- Fig. 3 ------------------------------------------------------------------

def fig3_problem(runner: Runner, keys: dict, quick: bool) -> dict:
    """The shipped telescopic_box_2d (Fig. 3) with the model's keys, and its story."""
    sets = set_items(expand(keys, 1)) + (list(fig3.QUICK_SETS) if quick else [])
    run_dir = runner.run("fig3", "telescopic_box_2d", keys,
                         lambda: scenefile.load(fig3.SCENE, sets + ["solver.threads=1"]), {})
    info = run_info(run_dir)
    if info["status"] != "completed":
        return {"status": info["status"], "error": str(info.get("error")),
                "checks": {"completed": _check(info["status"], "completed")}}
    s, _, sc = fig3.series(run_dir)
    times = tuple(sc.actuation[0].times)
    numbers = fig3.phase_numbers(s, times)
    return {"status": "completed", "t": s["t"].tolist(), "com_height": s["com_height"].tolist(),
            "free_surface": s["free_surface"].tolist(), "numbers": numbers,
            "tilt_max_deg": float(np.max(np.abs(s["tilt_deg"]))),
            "wall_s": info["wall_s"], "checks": fig3.story(numbers)}


# -- the study ------------------------------------------------------------------

PROBLEMS = ("archimedes", "archimedes_3d", "penetration", "hanging", "extremes", "fig3")


def _check(value, tolerance) -> dict:
    """A check dict: passes when value <= tolerance (or equals a string tolerance)."""
    if isinstance(tolerance, str):
        return {"value": value, "tolerance": tolerance, "passed": value == tolerance}
    if value is None:
        return {"value": None, "tolerance": float(tolerance), "passed": False}
    return story_check(value, tolerance)


def run_model(model: str, out: Path, quick: bool, problems=PROBLEMS, cache=None,
              fresh: bool = True, shared=()) -> dict:
    """Every problem of one model: its metrics and checks (``shared``: see :class:`Runner`)."""
    keys = model_keys(model)
    cache = {} if cache is None else cache
    runner = Runner(out, fresh, cache.setdefault("run_dirs", set()), shared)
    res = {"keys": keys, "about": MODELS[model][1], "problems": {}}
    for problem in problems:
        if problem == "extremes":
            res["problems"][problem] = extremes_problem(runner, keys, quick, cache)
        else:
            fn = {"archimedes": archimedes_problem, "archimedes_3d": archimedes_3d_problem,
                  "penetration": penetration_problem,
                  "hanging": hanging_problem, "fig3": fig3_problem}[problem]
            res["problems"][problem] = fn(runner, keys, quick)
    return res


def summary(result: dict) -> dict:
    """A model's misses, worst value / tolerance and pass over every problem it ran."""
    checks = [c for r in result["problems"].values() for c in r["checks"].values()]
    ratios = []
    for c in checks:
        if isinstance(c["tolerance"], str) or c["value"] is None:
            ratios.append(0.0 if c["passed"] else math.inf)
        elif c["tolerance"] > 0:
            ratios.append(c["value"] / c["tolerance"])
        else:
            ratios.append(0.0 if c["passed"] else math.inf)
    misses = sum(not c["passed"] for c in checks)
    return {"passed": misses == 0, "misses": misses, "checks": len(checks),
            "worst_ratio": max(ratios, default=0.0)}


def save_part(path: Path, result: dict, prov: dict) -> None:
    """A model's results file: its problems, each with the provenance of its run; problems
    of an earlier file that this run did not run are kept."""
    part = json.loads(path.read_text()) if path.exists() else {"keys": result["keys"],
                                                               "problems": {}}
    if part["keys"] != result["keys"]:
        part = {"keys": result["keys"], "problems": {}}
    part["about"] = result["about"]
    for name, r in result["problems"].items():
        part["problems"][name] = {"provenance": prov, "result": r}
    write_json(path, part)


def _part_of_document(doc: dict, model: str) -> dict | None:
    """Model ``model``'s problems in a results document, as a part file holds them: each
    problem with the commit the document records for it and the document's date."""
    if model not in doc["models"]:
        return None
    r = doc["models"][model]
    return {"keys": r["keys"], "about": r["about"], "problems": {
        name: {"provenance": {"commit": doc["commits"][name],
                              "created_utc": doc["provenance"]["created_utc"]},
               "result": res} for name, res in r["problems"].items()}}


def assemble(folders: list[Path], models: list[str]) -> tuple[dict, dict]:
    """Every model's problems from its files in ``folders`` (the newest run of each
    problem), and the commit each problem ran at; refuses a problem whose models ran at
    different commits."""
    results, by_problem = {}, {}
    for m in models:
        res = None
        for folder in folders:
            if Path(folder).is_file():  # a results document (body_models.json) as a source
                part = _part_of_document(json.loads(Path(folder).read_text()), m)
                if part is None:
                    continue
            else:
                path = Path(folder) / f"{m}.json"
                if not path.exists():
                    continue
                part = json.loads(path.read_text())
            if "result" in part:  # one run's file: every problem with that run's provenance
                part = {**part["result"], "problems": {
                    k: {"provenance": part["provenance"], "result": r}
                    for k, r in part["result"]["problems"].items()}}
            if res is None:
                res = {"keys": part["keys"], "about": part["about"], "problems": {}}
            for name, r in part["problems"].items():
                old = res["problems"].get(name)
                if old is None or r["provenance"]["created_utc"] > old["provenance"][
                        "created_utc"]:
                    res["problems"][name] = r
        if res is None:
            raise SystemExit(f"{m}: no results in {', '.join(map(str, folders))}")
        for name, r in res["problems"].items():
            by_problem.setdefault(name, set()).add(r["provenance"]["commit"])
        res["problems"] = {k: res["problems"][k]["result"] for k in PROBLEMS
                           if k in res["problems"]}
        results[m] = res
    mixed = {p: sorted(c) for p, c in by_problem.items() if len(c) > 1}
    if mixed:
        raise SystemExit(f"problems whose models ran at different commits: {mixed}; run them "
                         "again at one")
    return results, {p: next(iter(c)) for p, c in by_problem.items()}


def best(results: dict) -> str:
    """The model with the fewest misses, then the smallest worst value / tolerance."""
    return min(results, key=lambda n: (summary(results[n])["misses"],
                                       summary(results[n])["worst_ratio"]))


def choose(results: dict) -> str | None:
    """The model meeting every target (several: the smallest worst value / tolerance)."""
    passing = [n for n, r in results.items() if summary(r)["passed"]]
    if not passing:
        return None
    return min(passing, key=lambda n: summary(results[n])["worst_ratio"])


def _cell(text: str) -> str:
    """Text for a markdown table cell (its pipes escaped)."""
    return text.replace("|", "\\|")


def _fmt(v) -> str:
    if v is None:
        return "-"
    return f"{v:.3g}" if isinstance(v, float) else str(v)


def reported_of(problem: str, r: dict) -> dict:
    """The numbers a problem reports besides its checks (from its stored results)."""
    if problem == "hanging":
        return {f"{x['layers']} layers: largest leaked fraction, peak mean stretch":
                f"{x['max_frac']:.3g}, {x['peak_stretch']:.3g}"
                + (", diverged" if x["diverged"] else "") for x in r["layers"]}
    if problem == "penetration":
        return {"settings diverged": ", ".join(
            x["setting"] for x in r["settings"] if x["model"]["diverged"]) or "none"}
    if problem == "fig3" and r.get("status") == "completed":
        n = r["numbers"]
        return {"largest tilt (deg)": f"{r['tilt_max_deg']:.3g}",
                "centre: float / squeezed / inflated / final float (m)": " / ".join(
                    f"{n[k]['com_height_m']:.3g}" for k in (
                        "float before squeeze", "squeezed, end of hold",
                        "inflated, end of hold", "final float"))}
    if problem == "extremes":
        done = [x for x in r["points"] if x["outcome"] == "completed"
                and np.isfinite(x["ke_over_map_base"])]
        top = max(done, key=lambda x: x["ke_over_map_base"], default=None)
        return {"outcomes": ", ".join(f"{n} {o}" for o, n in r["outcomes"].items()),
                "largest peak kinetic energy / conventional at": str(r["worst_ke_case"]),
                "largest peak kinetic energy / the map's base case": "-" if top is None else
                f"{top['ke_over_map_base']:.3g} ({top['case']}, dt x{top['dt_factor']})"}
    return {}


def table(doc: dict) -> str:
    """The markdown table of a results document: a row per check, a column per model."""
    models = list(doc["models"])
    lines = ["| problem | check | " + " | ".join(
        f"**{m}**" if m == doc["chosen"] else m for m in models) + " |",
             "|" + "---|" * (len(models) + 2)]
    rows = {}
    for m in models:
        for p, r in doc["models"][m]["problems"].items():
            for name in r["checks"]:
                rows.setdefault((p, name), None)
    for p, name in rows:
        cells = []
        for m in models:
            c = doc["models"][m]["problems"].get(p, {}).get("checks", {}).get(name)
            cells.append("" if c is None else
                         f"{_fmt(c['value'])} {'ok' if c['passed'] else 'MISS'} "
                         f"(<= {_fmt(c['tolerance'])})")
        lines.append(f"| {p} | {_cell(name)} | " + " | ".join(cells) + " |")
    reported = {m: {p: reported_of(p, r) for p, r in doc["models"][m]["problems"].items()}
                for m in models}
    names = {(p, n): None for m in models for p, d in reported[m].items() for n in d}
    for p, name in names:
        cells = [str(reported[m].get(p, {}).get(name, "")) for m in models]
        lines.append(f"| {p} | {_cell(name)} (reported) | " + " | ".join(cells) + " |")
    s = {m: summary(doc["models"][m]) for m in models}
    lines.append("| all | misses / checks | " + " | ".join(
        f"{s[m]['misses']} / {s[m]['checks']}" for m in models) + " |")
    lines += ["", "| model | keys (besides the fluid defaults) | what it is |", "|---|---|---|"]
    for m in models:
        own = {k: v for k, v in doc["models"][m]["keys"].items() if k not in FLUID
               or doc["models"][m]["keys"][k] != FLUID.get(k)}
        lines.append(f"| {m} | " + ", ".join(f"`{k} = {json.dumps(v)}`" for k, v in own.items())
                     + f" | {doc['models'][m]['about']} |")
    return "\n".join(lines) + "\n"


def plot(doc: dict, path: Path) -> None:
    """(a) Archimedes (c) velocities, (b) penetration leaks, (c) hanging leaks, (d) Fig. 3."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(13, 9))
    models = list(doc["models"])
    ax = axes[0, 0]
    for n, m in enumerate(models):
        c = doc["models"][m]["problems"].get("archimedes", {}).get("c")
        if c:
            ax.plot(c["s"], c["velocity"], "o-", color=f"C{n}", ms=3,
                    label=f"{m} (s* = {_fmt(c['threshold'])})")
    ax.axvline(archimedes.S_ANALYTIC, color="k", lw=0.8, label="analytic sqrt(0.7)")
    ax.axhline(0, color="0.6", lw=0.6)
    ax.set(xlabel="contraction factor s", ylabel="mean vertical velocity (m/s)",
           title="(a) Archimedes (c): contracted box, s.g. 0.7")
    ax.legend(fontsize=7)
    ax = axes[0, 1]
    width = 0.8 / max(1, len(models))
    names = None
    for n, m in enumerate(models):
        pen = doc["models"][m]["problems"].get("penetration")
        if not pen:
            continue
        names = [r["setting"] for r in pen["settings"]]
        xs = np.arange(len(names)) + (n - (len(models) - 1) / 2) * width
        ax.bar(xs, [100 * r["model"]["max_frac"] for r in pen["settings"]], width,
               color=f"C{n}", label=f"{m}")
        ax.scatter(xs, [100 * r["ldens_off"]["max_frac"] for r in pen["settings"]],
                   marker="_", color="k", s=60)
    if names:
        ax.set_xticks(np.arange(len(names)), [s.replace(" k=", "\nk=") for s in names],
                      fontsize=6)
    ax.set_yscale("symlog", linthresh=0.1)
    ax.axhline(100 * LEAK_MAX, color="0.5", ls=":", lw=0.8)
    ax.set(ylabel="largest leaked fraction (%)",
           title="(b) penetration: model (bars), its L^dens-off baseline (black ticks)")
    ax.legend(fontsize=7)
    ax = axes[1, 0]
    for n, m in enumerate(models):
        h = doc["models"][m]["problems"].get("hanging")
        if not h:
            continue
        for r in h["layers"]:
            ax.plot(r["t"], 100 * np.asarray(r["leaked"]) / r["n_fluid"], color=f"C{n}",
                    ls=("-", "--", ":")[r["layers"] - 1] if r["layers"] <= 3 else "-",
                    label=f"{m}, {r['layers']} layer(s)")
    ax.set_yscale("symlog", linthresh=0.1)
    ax.set(xlabel="t (s)", ylabel="leaked fluid (%)",
           title=f"(c) free-hanging membrane (floor at {HANG_FLOOR:g} m)")
    ax.legend(fontsize=6, ncol=2)
    ax = axes[1, 1]
    for n, m in enumerate(models):
        f = doc["models"][m]["problems"].get("fig3")
        if f and f.get("status") == "completed":
            ax.plot(f["t"], f["com_height"], color=f"C{n}", label=m)
            ax.plot(f["t"], f["free_surface"], color=f"C{n}", lw=0.5, ls=":")
    ax.set(xlabel="t (s)", ylabel="box centre height (m; dotted: free surface)",
           title="(d) Fig. 3 story, telescopic_box_2d")
    ax.legend(fontsize=7)
    prov = doc["provenance"]
    commits = sorted({c[:7] for c in doc.get("commits", {}).values()}) or [prov["commit"][:7]]
    fig.suptitle(f"body-model study (chosen: {doc['chosen']}), commits {', '.join(commits)}",
                 fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def not_run(doc: dict) -> list[str]:
    """A paragraph naming, per problem, the models that did not run it (empty if none)."""
    missing = {p: [m for m, r in doc["models"].items() if p not in r["problems"]]
               for p in PROBLEMS}
    parts = [f"`{p}` by {', '.join(ms)}" for p, ms in missing.items() if ms]
    if not parts:
        return []
    return ["Not run: " + "; ".join(parts) + ". A model's misses count only the problems it "
            "ran (3D runs take over an hour a model on 2 cores).", ""]


def docs_page(doc: dict, figure: str) -> str:
    """docs/body_models.md: the problems, the rule, the choice and the table."""
    prov = doc["provenance"]
    commits = doc.get("commits", {})
    ran = "; ".join(f"{p}: {c}" for p, c in commits.items()) or prov["commit"]
    chosen = doc["chosen"]
    choice = (f"**{chosen}**, the best of the {len(doc['models'])} models run" if chosen else
              "none: no model met every target; the fewest misses (then the smallest worst "
              f"value / tolerance) is **{doc['best']}**")
    lines = [
        "# The body models",
        "",
        "Generated by `python -m report docs` from "
        "`validation/output/body_models.json` (commits by problem: " + ran + "; "
        f"{prov['machine']['cpu_model']} with {prov['machine']['cpu_usable']} usable cores); "
        "do not edit by hand.",
        "",
        "Every candidate body model (the density summation, where L^dens acts, body-body "
        "pressure; the fluid keys are the validated defaults) through the same problems: "
        "Archimedes (a) buoyant force on a pinned box and (b) draft of a floating box within "
        f"{ARCH_TOL:g}, (c) the sink threshold of a contracted box within {SINK_TOL:g} of "
        "sqrt(0.7); every penetration setting of `validation/penetration.py` with the model "
        f"and its baseline with `ldens = \"off\"` (nothing else changed): at most "
        f"{LEAK_MAX:.1%} leaked up to the design stretch, and at most {RATIO_MAX:g} x the "
        f"baseline's largest leak where it leaks more than {OFF_LEAKS:.0%}; the shipped "
        f"membrane with 1, 2 and 3 layers hanging free (floor at {HANG_FLOOR:g} m), the "
        f"3-layer one at most {LEAK_MAX:.1%} leaked; the extremes map of "
        "`benchmarks/extremes.py` (no run non-finite, the adaptive dt completes what a "
        f"fixed dt below the CFL estimate completes, peak kinetic energy at most {KE_MAX:g} x "
        "that of the same case with the model's conventional counterpart); the Fig. 3 story "
        "on the shipped `telescopic_box_2d`; Archimedes (a) and (b) in 3D (`archimedes_3d`).",
        "",
        *not_run(doc),
        f"Rule: the model meeting every target; several: the smallest worst value / "
        f"tolerance. Chosen: {choice}. Each run directory's run.json holds the commit it "
        "ran at; a problem's commit above is the one its models were measured at.",
        "",
        table(doc),
        f"![body-model study]({figure})",
        "",
    ]
    return "\n".join(lines)


def write_outputs(doc: dict, out: Path, stem: str) -> None:
    """The table and the figure of a results document; prints the table. (docs/body_models.md
    is :func:`docs_page`'s, written by ``python -m report docs``.)"""
    (out / f"{stem}.md").write_text(table(doc))
    plot(doc, out / f"{stem}.png")
    print(table(doc))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m validation.body_models", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true", help="small and short, for tests")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT)
    parser.add_argument("--models", nargs="*", default=list(MODELS), help="models to run")
    parser.add_argument("--problems", nargs="*", default=list(PROBLEMS), help="problems to run")
    parser.add_argument("--reuse", action="store_true", help="measure run directories already "
                        "there (completed or diverged) instead of running them again")
    parser.add_argument("--resume", action="store_true", help="continue what a stopped run "
                        "of this commit left in OUT/runs (python -m validation --resume)")
    parser.add_argument("--runs-from", nargs="*", type=Path, default=[], metavar="DIR",
                        help="folders of other run directories (a validation run's OUT/runs): "
                        "a finished run there of the same resolved scene at this commit is "
                        "measured instead of run again")
    parser.add_argument("--assemble", action="store_true", help="run nothing: build the "
                        "results from the models' files in OUT/body_models_parts (written "
                        "by runs of --models in separate processes)")
    parser.add_argument("--parts", nargs="*", type=Path, default=[], help="more folders of "
                        "models' files to assemble from (another --out's body_models_parts), "
                        "or results documents (a committed body_models.json): the newest "
                        "run of each problem is taken")
    parser.add_argument("--render", action="store_true", help="run nothing: write the table "
                        "and figure again from OUT/body_models.json")
    args = parser.parse_args(argv)
    stem = "body_models_quick" if args.quick else "body_models"
    if args.render:
        doc = json.loads((args.out / f"{stem}.json").read_text())
        write_outputs(doc, args.out, stem)
        return 0 if doc["chosen"] else 1
    bad = [m for m in args.models if m not in MODELS] + [
        p for p in args.problems if p not in PROBLEMS]
    if bad:
        parser.error(f"unknown {bad}; models: {', '.join(MODELS)}; problems: "
                     f"{', '.join(PROBLEMS)}")
    set_resume(args.resume)
    parts = args.out / f"{stem}_parts"
    parts.mkdir(parents=True, exist_ok=True)
    prov = provenance_block()
    cache: dict = {}
    if not args.assemble:
        for m in args.models:
            res = run_model(m, args.out, args.quick, args.problems, cache, not args.reuse,
                            args.runs_from)
            save_part(parts / f"{m}.json", res, prov)
    results, commits = assemble([parts, *args.parts], args.models)
    prov = {**prov, "commit": "; ".join(sorted(set(commits.values())))}
    chosen = choose(results)
    doc = {"study": NAME, "quick": args.quick, "provenance": prov, "problems": args.problems,
           "targets": {"ARCH_TOL": ARCH_TOL, "SINK_TOL": SINK_TOL, "LEAK_MAX": LEAK_MAX,
                       "OFF_LEAKS": OFF_LEAKS, "RATIO_MAX": RATIO_MAX, "KE_MAX": KE_MAX,
                       "SETTLED_M": SETTLED_M},
           "fluid": FLUID, "chosen": chosen, "best": best(results), "commits": commits,
           "summary": {m: summary(r) for m, r in results.items()}, "models": results}
    write_json(args.out / f"{stem}.json", doc)
    write_outputs(doc, args.out, stem)
    if chosen:
        print(f"chosen: {chosen}, meeting every target (the best of {len(results)} models)")
    else:
        print(f"no model met every target; the best of {len(results)}: {doc['best']}")
    return 0 if chosen else 1


if __name__ == "__main__":
    sys.exit(main())
