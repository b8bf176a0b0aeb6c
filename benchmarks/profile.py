"""Profile of one step: wall time per stage of the plan (paper step order).

Three runs: the 3D dam break of :mod:`benchmarks.throughput` (about 50,000
fluid particles) with clamp walls at the default support and with boundary
particles at 2 l (the throughput study's parity set-up), and
``telescopic_box_3d`` as shipped. Each
runs in a fresh process (``benchmarks._profile_worker``) at every core:
one step to load the kernels, then ``STEPS`` steps whose per-stage wall
times (``Simulation.stage_seconds``) are summed. Writes ``profile.json``
and ``profile.png`` (share of the step per stage), so that the next
optimisation goes where the time is. ``--quick``: 4,000 particles and the
2D box, 5 steps.
"""

from __future__ import annotations

from pathlib import Path

from refcodes.workers import run_worker

from .common import metadata, source_fingerprint, write_json
from .throughput import geometry, probe_scene

STEPS = 50
WORKER = "benchmarks._profile_worker"


def _worker(cfg: dict) -> dict:
    """One profile in a fresh process (refcodes.workers.run_worker; WorkerError on failure)."""
    return run_worker(cfg, module=WORKER, timeout_s=1800.0)


def run(out: Path, quick: bool) -> dict:
    """Profile both scenes; returns the results."""
    src = source_fingerprint()
    steps = 5 if quick else STEPS
    geo = geometry(4_000 if quick else 50_000)
    probe = probe_scene(geo, "clamp")
    dam = {"kind": "dam_break", "spacing": geo["spacing"], "width": geo["width"],
           "tank": geo["tank"], "dt": probe["dt_s"], "steps": steps}
    configs = [dam, {**dam, "walls": "particles", "support_ratio": 2.0},
               {"kind": "scene", "scene": "telescopic_box_2d" if quick else
                "telescopic_box_3d", "steps": steps}]
    results = []
    for cfg in configs:
        r = _worker(cfg)
        results.append(r)
        total = sum(r["stage_seconds"].values())
        print(f"{r['label']}: {1e3 * total / steps:.2f} ms/step over {steps} steps "
              f"({r['particles']} particles)")
        for name, sec in sorted(r["stage_seconds"].items(), key=lambda kv: -kv[1]):
            print(f"  {100 * sec / total:5.1f} %  {1e3 * sec / steps:8.3f} ms  {name}")
    data = {**metadata("profile", [r["threads"] for r in results], {"configs": configs},
                       quick, src), "results": results}
    write_json(out / "profile.json", data)
    _plot(out / "profile.png", data)
    return data


def _plot(path: Path, data: dict) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    res = data["results"]
    fig, axes = plt.subplots(1, len(res), figsize=(6.0 * len(res), 4.6))
    for ax, r in zip(axes, res, strict=True):
        names = list(r["stage_seconds"])
        ms = [1e3 * r["stage_seconds"][n] / r["steps"] for n in names]
        ax.barh(range(len(names)), ms, color="tab:blue")
        ax.set_yticks(range(len(names)), [n[:38] for n in names], fontsize=7)
        ax.invert_yaxis()
        ax.set_xlabel("ms per step")
        ax.set_title(f"{r['label']}\n{r['particles']} particles, {r['threads']} threads, "
                     f"{sum(ms):.2f} ms/step", fontsize=9)
    mach = data["machine"]
    fig.text(0.01, 0.01, f"{mach['cpu_model']}, {mach['cpu_usable']} cores; commit "
             f"{(data['commit'] or 'none')[:12]}" + ("; QUICK" if data["quick"] else ""),
             fontsize=7, color="0.4")
    fig.tight_layout(rect=(0, 0.04, 1, 1))
    fig.savefig(path, dpi=110)
    plt.close(fig)
