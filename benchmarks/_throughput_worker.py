"""One telesph throughput measurement in a fresh process (started by :mod:`benchmarks.throughput`
and :mod:`benchmarks.scaling` through :func:`refcodes.workers.run_worker`).

    python -m benchmarks._throughput_worker '{"walls": "clamp", "threads": 1, ...}'

The JSON argument gives ``spacing``, ``width``, ``tank`` (m), ``walls``,
``threads``, ``dt`` (s, fixed) and ``steps``. The worker times, with
``time.perf_counter`` (wall clock, s):

- ``import_s``: ``import telesph`` (numba included);
- ``setup_s``: building the scene and the :class:`telesph.Simulation` (in a
  new process this includes numba's one-off start-up on its first dispatch,
  the lattice-mass kernel's);
- ``first_step_s``: the first ``sim.step()``, which compiles the numba kernels
  or loads them from the on-disk cache;
- ``timed_s``: the next ``steps`` steps, and each of them in ``step_s``;

and prints one JSON object on the last line of stdout. ``particle_steps_per_s``
is fluid particles x steps / ``timed_s``; ``peak_rss_bytes`` the process's
peak resident memory at the end (``peak_rss_after_import_bytes`` after the
imports); ``precision`` (optional in the JSON) picks float64 or float32,
``support_ratio`` (optional) the kernel support h / l (default the scene's);
``kernel`` (optional) the kernel family (default the scene's);
``cpu_s`` is the process CPU time (all threads, s) of the timed steps. Nothing is written to disk.
"""

from __future__ import annotations

import os
import sys
import time
import warnings

from refcodes.common import neighbour_counts, peak_rss_bytes, worker_main


def measure(cfg: dict) -> dict:
    """Run the measurement described by ``cfg``; returns the result dict (units in names)."""
    t0 = time.perf_counter()
    import numba

    import telesph
    from telesph import PHASE_FLUID, PHASE_WALL, Simulation, scenes

    import_s = time.perf_counter() - t0
    rss_import = peak_rss_bytes()
    from telesph.provenance import relative_to_repo  # imported with telesph already

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        t0 = time.perf_counter()
        scene = scenes.dam_break(dim=3, spacing=cfg["spacing"], width=cfg["width"],
                                 tank=cfg["tank"], walls=cfg["walls"], dt=cfg["dt"],
                                 threads=cfg["threads"],
                                 precision=cfg.get("precision", "float64"),
                                 **({"support_ratio": cfg["support_ratio"]}
                                    if cfg.get("support_ratio") else {}),
                                 **({"kernel": cfg["kernel"]} if cfg.get("kernel") else {}))
        sim = Simulation(scene)
        setup_s = time.perf_counter() - t0

        t0 = time.perf_counter()
        sim.step()
        first_step_s = time.perf_counter() - t0

        steps = int(cfg["steps"])
        step_s = []
        cpu0 = time.process_time()
        t_start = time.perf_counter()
        for _ in range(steps):
            t0 = time.perf_counter()
            sim.step()
            step_s.append(time.perf_counter() - t0)
        timed_s = time.perf_counter() - t_start
        cpu_s = time.process_time() - cpu0

    fluid = sim.particles.count(PHASE_FLUID)
    phase = sim.particles["phase"][:sim.particles.n]
    x = sim.particles.x[:sim.particles.n]
    support = scene.solver.support_ratio * cfg["spacing"]
    try:
        layer = numba.threading_layer()
    except ValueError:  # no parallel kernel ran
        layer = None
    cache = os.environ.get("NUMBA_CACHE_DIR")  # recorded without the machine's folders
    return {
        "walls": cfg["walls"],
        "threads_requested": cfg["threads"],
        "threads": sim.threads,
        "numba_threads": numba.get_num_threads(),
        "telesph_threads": telesph.get_threads(),
        "threading_layer": layer,
        "numba_cache_dir": None if cache is None else relative_to_repo(cache),
        "telesph_file": relative_to_repo(telesph.__file__),
        "fluid_particles": fluid,
        "wall_particles": sim.particles.count(PHASE_WALL),
        "dt_s": sim.dt,
        "steps": steps,
        "import_s": import_s,
        "setup_s": setup_s,
        "first_step_s": first_step_s,
        "timed_s": timed_s,
        "cpu_s": cpu_s,
        "step_s": step_s,
        "s_per_step": timed_s / steps,
        "particle_steps_per_s": fluid * steps / timed_s,
        "sim_time_s": sim.t,
        "v_max_m_per_s": sim.ctx.clock.v_max,
        "precision": scene.solver.precision,
        "kernel": scene.solver.kernel,
        "support_ratio": scene.solver.support_ratio,
        "support_radius_m": support,
        "neighbours_per_fluid_particle": neighbour_counts(x[phase == PHASE_FLUID],
                                                          x[phase == PHASE_WALL], support),
        "sound_speed_m_per_s": sim.k.sound_speed,
        "viscosity_m2_per_s": sim.k.nu,
        "peak_rss_after_import_bytes": rss_import,
        "peak_rss_bytes": peak_rss_bytes(),
        "warnings": [str(w.message) for w in caught],
    }


def main(argv: list[str]) -> int:
    """The telesph worker's entry point (see :func:`refcodes.common.worker_main`)."""
    return worker_main(measure, argv, __doc__)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
