"""The paper's timing table: mean wall time per step of the three experiments.

Each 3D scene as shipped (the default resolution) is built, stepped once
(compilation and the first neighbour search, not counted), then stepped
``STEPS`` more times with no output, in a fresh process per run at 1
thread and at every core, median of 3 runs in turns. The paper measured
0.28 s (membrane, 4.1), 0.12 s (box, 4.2) and 0.87 s (jellyfish, 4.3) per
step on an Intel Core2 6700 at 2.66 GHz and gave no particle counts.
``--quick``: the 2D scenes, 20 steps, one run each, all in one process.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np

from .common import write_csv, write_provenance

PAPER = {"membrane": 0.28, "telescopic_box": 0.12, "jellyfish": 0.87}  # s per step
STEPS = 200

_CHILD = """
import json, sys, time
from telesph import Simulation, scenefile, set_threads
for name, steps, threads in json.loads(sys.argv[1]):
    set_threads(threads)
    t0 = time.perf_counter()
    sim = Simulation(scenefile.load(name))
    t1 = time.perf_counter()
    sim.step()
    t2 = time.perf_counter()
    sim.run(steps=steps)
    t3 = time.perf_counter()
    P = sim.particles
    counts = {"fluid": int((P["phase"] == 0).sum()), "body": int((P["phase"] > 0).sum()),
              "wall": int((P["phase"] < 0).sum())}
    print(json.dumps({"setup_s": t1 - t0, "first_step_s": t2 - t1,
                      "per_step_s": (t3 - t2) / steps,
                      "sim_time_per_step_s": sim.t / sim.step_count, **counts}), flush=True)
"""


def measure_in_one_process(jobs: list[tuple[str, int, int]]) -> list[dict]:
    """Run each (scene, steps, threads) in turn in one fresh process: per job the setup,
    the first step and the mean seconds per step over ``steps``."""
    out = subprocess.run([sys.executable, "-c", _CHILD, json.dumps(jobs)],
                         capture_output=True, text=True, check=True)
    return [json.loads(line) for line in out.stdout.strip().splitlines()[-len(jobs):]]


def measure(scene: str, steps: int, threads: int) -> dict:
    """One fresh process: setup, first step, and mean seconds per step over ``steps``."""
    return measure_in_one_process([(scene, steps, threads)])[0]


def make(out: Path, quick: bool) -> list[Path]:
    """Measure, write ``timing.csv``/``timing.json`` and the Markdown table ``timing.md``."""
    from telesph.parallel import max_threads

    out = Path(out)
    dim, steps, repeats = (2, 20, 1) if quick else (3, STEPS, 3)
    thread_counts = sorted({1, max_threads()})
    if quick:  # one process for every run (its first run also pays the kernel loading)
        jobs = [(f"{name}_{dim}d", steps, n) for name in PAPER for n in thread_counts]
        done = iter(measure_in_one_process(jobs))
    rows = []
    for name in PAPER:
        scene = f"{name}_{dim}d"
        runs = {n: [] for n in thread_counts}
        for _ in range(repeats):  # in turns, so drifts of the machine hit every count alike
            for n in thread_counts:
                runs[n].append(next(done) if quick else measure(scene, steps, n))
        row = {"scene": scene, "paper_s": PAPER[name], **{k: runs[1][0][k] for k in
                                                          ("fluid", "body", "wall")}}
        for n in thread_counts:
            row[f"per_step_s_{n}t"] = float(np.median([r["per_step_s"] for r in runs[n]]))
            row[f"first_step_s_{n}t"] = float(np.median([r["first_step_s"] for r in runs[n]]))
        row["dt_s"] = runs[1][0]["sim_time_per_step_s"]
        rows.append(row)
    write_csv(out / "timing.csv", {k: [r[k] for r in rows] for k in rows[0] if k != "scene"},
              header="rows: " + ", ".join(r["scene"] for r in rows))
    write_provenance(out / "timing.json", {"quick": quick, "steps": steps, "repeats": repeats,
                                           "threads": thread_counts, "rows": rows})
    lines = ["| experiment | particles (fluid + body) | paper (s/step) | "
             + " | ".join(f"telesph, {n} thread{'s' if n > 1 else ''} (s/step)"
                          for n in thread_counts) + " |",
             "|---|---|---|" + "---|" * len(thread_counts)]
    for r in rows:
        lines.append(f"| {r['scene']} | {r['fluid']} + {r['body']} | {r['paper_s']:g} | "
                     + " | ".join(f"{r[f'per_step_s_{n}t']:.3g}" for n in thread_counts) + " |")
    (out / "timing.md").write_text("\n".join(lines) + "\n")
    return [out / "timing.csv", out / "timing.json", out / "timing.md"]
