"""``docs/performance.md``: speed, scaling, memory, shared machine, profile, skin,
speed-accuracy trade, stability at the extremes and the ablation, from ``benchmarks/output/``.

Each section is one study's results file (``python -m benchmarks STUDY`` writes it), with
the commit, machine and date it came from; its tables show only numbers in that file.
"""

from __future__ import annotations

from pathlib import Path

from .common import DOCS, GENERATED, ROOT, fmt, load, provenance_line, rel, table

OUT = ROOT / "benchmarks" / "output"


def throughput(d: dict, out: Path) -> list[str]:
    from benchmarks.throughput import table as text

    return ["```", text(d), "```"]


def scaling(d: dict, out: Path) -> list[str]:
    r = d["results"]
    rows = [[p["threads"], p["fluid_particles"], fmt(1e3 * p["median_s_per_step"], 4)]
            for p in r["points"]]
    out = table(["threads", "fluid particles", "ms per step (median)"], rows) + [""]
    for threads, f in r["fits"].items():
        out.append(f"- {threads} thread(s): seconds per step ~ N^{f['exponent']:.3f} from "
                   f"{f['fit_from_particles']} particles on (all points: "
                   f"{f['exponent_all_points']:.3f}).")
    return out


def memory(d: dict, out: Path) -> list[str]:
    rows = [[prec, s["largest_particles"], fmt(s["bytes_per_particle_at_largest"], 4),
             fmt(s["marginal_bytes_per_particle"], 4)]
            for prec, s in d["results"]["summary"].items()]
    return table(["precision", "particles", "peak bytes per particle above the imports",
                  "marginal bytes per particle"], rows)


def shared(d: dict, out: Path) -> list[str]:
    rows = [[r["scene"], r["particles"], r["setup"], r["threads"],
             fmt(1e3 * r["median_s_per_step_quiet"], 3), fmt(1e3 * r["median_s_per_step_busy"], 3),
             fmt(r["kept"], 2), fmt(r["kept_of_best"], 2),
             "pass" if r["passed"] else "**miss**"] for r in d["results"]["rows"]]
    return table(["scene", "particles", "setup", "threads", "ms per step, quiet",
                  "ms per step, beside the busy process", "kept (of its own quiet speed)",
                  "kept (of the best quiet speed)", f"kept >= {d['parameters']['target_kept']:g}"],
                 rows)


def profile(d: dict, out: Path) -> list[str]:
    out = []
    for case in d["results"]:
        total = sum(case["stage_seconds"].values())
        out += [f"{case['label']}: {case['particles']} particles, {case['steps']} steps, "
                f"{case['threads']} thread(s), {fmt(1e3 * total / case['steps'], 3)} ms per "
                "step.", ""]
        rows = sorted(case["stage_seconds"].items(), key=lambda kv: -kv[1])
        out += table(["stage", "share of the step"],
                     [[k, f"{100 * v / total:.1f} %"] for k, v in rows]) + [""]
    return out


def skin(d: dict, out: Path) -> list[str]:
    out = []
    for state, pts in d["results"].items():
        if not isinstance(pts, list):
            continue
        out += [f"{state}:", ""]
        out += table(["skin (h)", "ms per step", "speed-up", "steps per list build",
                      "list entries per fluid particle"],
                     [[fmt(p["skin"]), fmt(1e3 * p["median_s_per_step"], 3),
                       fmt(p["speed_up"], 3), fmt(p["steps_per_build"], 3),
                       fmt(p["list_entries_per_fluid_particle"], 3)] for p in pts]) + [""]
    return out


def tradeoff(d: dict, out: Path) -> list[str]:
    out = []
    for name, prob in d["results"]["problems"].items():
        out += [f"{name}: {prob['error_metric']}; Pareto front: "
                f"{', '.join(prob['pareto_front'])}.", ""]
        pts = [p for p in d["results"]["points"] if p["problem"] == name]
        out += table(["point", "error", "stepping wall time (s)", "status"],
                     [[p["id"], fmt(p["error"]), fmt(p["wall_s"], 3), p["status"]]
                      for p in pts]) + [""]
    return out


def extremes(d: dict, out: Path) -> list[str]:
    r = d["results"]
    rows = []
    for m, t in r["targets"].items():
        fin = t["every_run_finite_or_stopped"]
        ada = t["adaptive_completes_what_fixed_below_estimate_completes"]
        rows.append([f"{m}: {r['models'][m]['description']}", fin["detail"],
                     "pass" if fin["passed"] else "**miss**",
                     f"{'pass' if ada['passed'] else '**miss**'} ({ada['detail']})"])
    return table(["body model", "runs", "no run non-finite", "adaptive dt completes what a "
                  "fixed dt below the estimate completes"], rows)


def ablation(_: dict, out: Path) -> list[str]:
    return (out / "ablation_membrane" / "ablation.md").read_text().rstrip("\n").split("\n")


# (study, results file, figure, title, renderer)
STUDIES = (
    ("throughput", "throughput.json", "throughput.png", "Throughput against the reference "
     "codes", throughput),
    ("scaling", "scaling.json", "scaling.png", "Scaling with the particle count", scaling),
    ("memory", "memory.json", "memory.png", "Memory per particle", memory),
    ("shared", "shared.json", "shared.png", "Speed on a shared machine", shared),
    ("profile", "profile.json", "profile.png", "Where the time goes", profile),
    ("skin", "skin.json", "skin.png", "Neighbour lists with a skin", skin),
    ("tradeoff", "tradeoff.json", "tradeoff.png", "The speed-accuracy trade", tradeoff),
    ("extremes", "extremes.json", "extremes.png", "Stability at the extremes", extremes),
    ("ablation", "ablation_membrane/sweep.json", "ablation_membrane/sweep.png",
     "Ablation: what L^dens buys on the membrane", ablation),
)


def _doc_of(study: str) -> str:
    """The first paragraph of the docstring of the module that runs ``study``."""
    import importlib

    from benchmarks.__main__ import STUDIES as RUNNERS

    text = importlib.import_module(RUNNERS[study].__module__).__doc__ or ""
    return text.strip().split("\n\n")[0].replace("\n", " ")


def markdown(out: Path = OUT, docs: Path = DOCS) -> str:
    """The document's text from the results in ``out``."""
    lines = [GENERATED, "", "# Performance", "",
             "`python -m benchmarks [STUDY|all]` runs the studies below (`--quick`: a smoke "
             "test, not a measurement) into `benchmarks/output/`. Numbers from a 2-core "
             "machine are noisy: compare ratios measured in one run, never absolute times "
             "across runs.", ""]
    for study, results, fig, title, render in STUDIES:
        lines += [f"## {title}", "", f"`python -m benchmarks {study}`: {_doc_of(study)}", ""]
        if not (out / results).exists():
            lines += ["Not measured yet.", ""]
            continue
        d = load(out / results)
        prov = d.get("provenance", d)
        quick = " (quick)" if d.get("quick") else ""
        lines += [f"Measured{quick} at {provenance_line(prov)}; results: "
                  f"[`{results}`]({rel(out / results, docs)})"
                  + (f", figure: [{Path(fig).name}]({rel(out / fig, docs)})"
                     if (out / fig).exists() else "") + ".", ""]
        lines += render(d, out) + [""]
    return "\n".join(lines)


def generate(out: Path = OUT, docs: Path = DOCS) -> str:
    """The document from the committed benchmark results."""
    return markdown(out, docs)
