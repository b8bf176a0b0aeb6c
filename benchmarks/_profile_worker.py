"""One step profile in a fresh process (started by :mod:`benchmarks.profile`).

    python -m benchmarks._profile_worker '{"kind": "dam_break", ...}'

``kind`` is ``dam_break`` (with ``spacing``, ``width``, ``tank`` in m, a
fixed ``dt`` in s and optionally ``walls`` and ``support_ratio``) or
``scene`` (a shipped scene by ``scene`` name). Runs
one step (kernel loading), then ``steps`` steps, and prints one JSON line:
the per-stage wall seconds summed over those steps, the thread count and
the particle count.
"""

from __future__ import annotations

import json
import sys


def main(argv: list[str]) -> int:
    cfg = json.loads(argv[0])
    from telesph import Simulation, scenefile, scenes

    if cfg["kind"] == "dam_break":
        walls = cfg.get("walls", "clamp")
        extra = {"support_ratio": cfg["support_ratio"]} if cfg.get("support_ratio") else {}
        scene = scenes.dam_break(dim=3, spacing=cfg["spacing"], width=cfg["width"],
                                 tank=cfg["tank"], walls=walls, dt=cfg["dt"], **extra)
        label = (f"3D dam break, {'clamp walls' if walls == 'clamp' else 'boundary particles'}"
                 + (f", support {cfg['support_ratio']:g} l" if extra else ""))
    else:
        scene = scenefile.load(cfg["scene"])
        label = cfg["scene"]
    sim = Simulation(scene)
    sim.step()
    sim.stage_seconds = dict.fromkeys(sim.stage_seconds, 0.0)
    sim.run(steps=int(cfg["steps"]))
    out = {"label": label, "steps": int(cfg["steps"]), "threads": sim.threads,
           "particles": int(sim.particles.n), "stage_seconds": sim.stage_seconds}
    sys.stdout.write("\n" + json.dumps(out) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
