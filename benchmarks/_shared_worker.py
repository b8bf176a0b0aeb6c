"""One timed run of a shipped scene in a fresh process (started by :mod:`benchmarks.shared`).

    python -m benchmarks._shared_worker '{"scene": "dam_break_2d", "threads": 2, "steps": 400}'

``threads`` (optional) overrides the scene's ``solver.threads``; the
environment (``OMP_WAIT_POLICY`` and the like) is the parent's choice. Runs
``warmup`` steps (kernel loading; default 3), then times ``steps`` steps
(``time.perf_counter``, wall clock) and prints one JSON line: seconds per
step, particles, the thread count in use, the threading layer and the wait
policy the OpenMP runtime was started with.
"""

from __future__ import annotations

import os
import sys
import time

from refcodes.common import worker_main


def measure(cfg: dict) -> dict:
    """Run the measurement described by ``cfg``; returns the result dict (units in names)."""
    import numba

    from telesph import Simulation, scenefile

    scene = scenefile.load(cfg["scene"])
    if cfg.get("threads") is not None:
        scene.solver.threads = int(cfg["threads"])
    sim = Simulation(scene)
    sim.run(steps=int(cfg.get("warmup", 3)))
    steps = int(cfg["steps"])
    cpu0 = time.process_time()
    t0 = time.perf_counter()
    sim.run(steps=steps)
    timed = time.perf_counter() - t0
    cpu = time.process_time() - cpu0
    try:
        layer = numba.threading_layer()
    except ValueError:
        layer = None
    return {"scene": cfg["scene"], "particles": int(sim.particles.n), "steps": steps,
            "threads": sim.threads, "threading_layer": layer,
            "omp_wait_policy": os.environ.get("OMP_WAIT_POLICY"),
            "gomp_spincount": os.environ.get("GOMP_SPINCOUNT"),
            "timed_s": timed, "cpu_s": cpu, "s_per_step": timed / steps}


def main(argv: list[str]) -> int:
    """The worker's entry point (see :func:`refcodes.common.worker_main`)."""
    return worker_main(measure, argv, __doc__)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
