"""One PySPH (WCSPH scheme) throughput measurement in a fresh process.

    OMP_NUM_THREADS=N python -m refcodes.pysph_dam_break_3d '{"target_fluid": 48778, ...}'

Started by :mod:`benchmarks.throughput` (through :func:`refcodes.workers.run_worker`).
Runs PySPH's own example ``pysph.examples.dam_break_3d`` (the SPHERIC / Kleefsman et
al. 3D dam break: a 3.22 x 1 x 1 m tank, a 1.228 x 1 x 0.55 m column and an
obstacle; its geometry, not telesph's) through the Application API with the options
``--dx DX --hdx HDX --openmp --timestep DT --no-adaptive-timestep --n-damp 0
--max-steps N --disable-output -q``. The JSON argument gives
``target_fluid`` (fluid count to match), ``dx`` (m, optional: when missing
the worker picks the spacing whose fluid count is nearest ``target_fluid``,
before any timing), ``hdx`` (h / dx; the kernel support is 2 h), ``dt`` (s),
``steps`` (timed), ``warmup_steps`` and ``threads`` (the caller sets
``OMP_NUM_THREADS``).

PySPH's integrator (``EPECIntegrator``) evaluates the forces twice per step;
``particle_steps_per_s`` is per full step (``force_evaluations_per_step``
says so). Timings (wall clock, ``time.perf_counter``, s):

- ``import_s``: importing the example (PySPH, compyle, Cython runtime);
- ``setup_s``: ``Application.setup()``: particles, equations, neighbour
  search and the generated Cython extension, compiled on the first run or
  loaded from ``~/.pysph/source`` (the parent measures a cold compile by
  giving this process an empty ``HOME``); ``create_particles_s`` is the
  particle part of it;
- ``first_step_s``: the first step (to the first ``post_step`` callback);
- ``timed_s``: from the ``post_step`` after ``warmup_steps`` steps to the one
  ``steps`` steps later; ``step_s`` each of those steps.

Prints one JSON object on the last line of stdout.
"""

from __future__ import annotations

import os
import shutil
import sys
import tempfile
import time

from refcodes.common import (
    neighbour_counts,
    package_version,
    peak_rss_bytes,
    recorded_argv,
    worker_main,
)

FLUID_VOLUME_M3 = 1.228 * 1.0 * 0.55  # dam_break_3d's column


def fluid_count(dx: float, hdx: float) -> tuple[int, int, int]:
    """Fluid, boundary and obstacle particle counts of dam_break_3d at spacing ``dx`` (m)."""
    import contextlib
    import io

    from pysph.examples._db_geometry import DamBreak3DGeometry

    geom = DamBreak3DGeometry(dx=dx, nboundary_layers=1, hdx=hdx, rho0=1000.0)
    with contextlib.redirect_stdout(io.StringIO()):
        fluid, boundary, obstacle = geom.create_particles()
    return (fluid.get_number_of_particles(), boundary.get_number_of_particles(),
            obstacle.get_number_of_particles())


def choose_dx(target: int, hdx: float) -> dict:
    """The spacing (m) within +-6 % of the volume estimate whose fluid count is nearest ``target``.

    The example's lattice (``numpy.mgrid`` with a 0.1 dx margin) makes the
    count jump irregularly with dx, so candidates are tried in 0.5 % steps.
    """
    dx0 = (FLUID_VOLUME_M3 / target) ** (1.0 / 3.0)
    best = None
    for k in range(-12, 13):
        dx = round(dx0 * (1.0 + 0.005 * k), 6)
        n = fluid_count(dx, hdx)
        if best is None or abs(n[0] - target) < abs(best["fluid"] - target):
            best = {"dx": dx, "fluid": n[0], "boundary": n[1], "obstacle": n[2]}
    return best


def measure(cfg: dict) -> dict:
    """Run the measurement described by ``cfg``; returns the result dict (units in names)."""
    t0 = time.perf_counter()
    import numpy as np
    from compyle.config import get_config
    from pysph.examples.dam_break_3d import DamBreak3D

    import_s = time.perf_counter() - t0
    rss_import = peak_rss_bytes()

    hdx = float(cfg.get("hdx", 1.3))
    chosen = None
    dx = cfg.get("dx")
    if not dx:
        chosen = choose_dx(int(cfg["target_fluid"]), hdx)
        dx = chosen["dx"]
    warm, steps = int(cfg["warmup_steps"]), int(cfg["steps"])
    n_total = warm + steps
    stamps: list[float] = []
    cpu: dict[int, float] = {}
    times: dict[str, float] = {}

    class Bench(DamBreak3D):
        def create_particles(self):
            t = time.perf_counter()
            out = super().create_particles()
            times["create_particles_s"] = time.perf_counter() - t
            return out

        def post_step(self, solver):
            stamps.append(time.perf_counter())
            if len(stamps) in (warm, n_total):
                cpu[len(stamps)] = time.process_time()

    folder = tempfile.mkdtemp(prefix="telesph-pysph-")
    try:
        argv = ["--dx", repr(dx), "--hdx", repr(hdx), "--openmp", "--timestep", repr(cfg["dt"]),
                "--no-adaptive-timestep", "--n-damp", "0", "--max-steps", str(n_total),
                "--disable-output", "-q", "--directory", os.path.join(folder, "out")]
        app = Bench()
        t0 = time.perf_counter()
        app.setup(argv)
        setup_s = time.perf_counter() - t0
        cpu[0] = time.process_time()
        t_run = time.perf_counter()
        app.solver.solve(False)
        solver, scheme = app.solver, app.scheme
        arrays = {pa.name: pa for pa in app.particles}
        fluid = arrays["fluid"]
        n = fluid.get_number_of_particles()
        xf = np.column_stack([fluid.x, fluid.y, fluid.z])
        xw = np.concatenate([np.column_stack([a.x, a.y, a.z]) for name, a in arrays.items()
                             if name != "fluid"])
        h = float(np.median(fluid.h))
        support = float(solver.kernel.radius_scale) * h
        speed = np.sqrt(fluid.u ** 2 + fluid.v ** 2 + fluid.w ** 2)
        info = {
            "kernel": type(solver.kernel).__name__,
            "integrator": type(solver.integrator).__name__,
            "dt_s": float(solver.dt), "sim_time_s": float(solver.t), "count": int(solver.count),
            "c0": float(scheme.c0), "gamma": float(scheme.gamma), "alpha": float(scheme.alpha),
            "beta": float(scheme.beta), "hg_correction": bool(scheme.hg_correction),
            "tensile_correction": bool(scheme.tensile_correction),
            "update_h": bool(scheme.update_h), "delta_sph": bool(scheme.delta_sph),
            "summation_density": bool(getattr(scheme, "summation_density", False)),
            "openmp": bool(get_config().use_openmp),
            "precision": "float64",  # the Cython (CPU) backend always uses double
        }
        wall_counts = {name: a.get_number_of_particles() for name, a in arrays.items()
                       if name != "fluid"}
    finally:
        shutil.rmtree(folder, ignore_errors=True)

    if len(stamps) < n_total:
        raise RuntimeError(f"PySPH stopped after {len(stamps)} of {n_total} steps")
    timed_s = stamps[n_total - 1] - stamps[warm - 1] if warm > 0 else stamps[n_total - 1] - t_run
    step_s = ([b - a for a, b in zip(stamps[warm - 1:n_total - 1], stamps[warm:n_total],
                                     strict=True)] if warm > 0 else [])
    b = info["c0"] ** 2 * 1000.0 / info["gamma"]
    return {
        "code": "PySPH",
        "version": package_version("pysph"),
        "method": f"WCSPHScheme, {info['integrator']} (its dam_break_3d example)",
        "walls": "pysph_boundary_particles",
        "threads_requested": cfg["threads"],
        "threads": int(os.environ.get("OMP_NUM_THREADS", "0")) or os.cpu_count(),
        "omp_num_threads": os.environ.get("OMP_NUM_THREADS"),
        "threading_layer": "openmp" if info["openmp"] else None,
        "fluid_particles": n,
        "wall_particles": int(sum(wall_counts.values())),
        "wall_particles_by_array": wall_counts,
        "dx_m": dx,
        "dx_search": chosen,
        "hdx": hdx,
        "argv": recorded_argv(argv, folder),
        "dt_s": info["dt_s"],
        "steps": steps,
        "warmup_steps": warm,
        "force_evaluations_per_step": 2,
        "import_s": import_s,
        "setup_s": setup_s,
        "create_particles_s": times.get("create_particles_s"),
        "first_step_s": stamps[0] - t_run,
        "timed_s": timed_s,
        "cpu_s": cpu[n_total] - cpu[warm] if warm > 0 else cpu[n_total] - cpu[0],
        "step_s": step_s,
        "s_per_step": timed_s / steps,
        "particle_steps_per_s": n * steps / timed_s,
        "sim_time_s": info["sim_time_s"],
        "v_max_m_per_s": float(speed.max()) if n else 0.0,
        "precision": info["precision"],
        "kernel": info["kernel"],
        "smoothing_length_m": h,
        "support_radius_m": support,
        "support_in_spacings": support / dx,
        "spacing_m": dx,
        "eos": f"tait: p = B ((rho/rho0)^{info['gamma']:g} - 1), B = rho0 c0^2 / gamma "
               f"= {b:.6g} Pa; density by the continuity equation",
        "sound_speed_m_per_s": info["c0"],
        "scheme": info,
        "neighbours_per_fluid_particle": neighbour_counts(xf, xw, support),
        "peak_rss_after_import_bytes": rss_import,
        "peak_rss_bytes": peak_rss_bytes(),
        "warnings": [],
    }


def main(argv: list[str]) -> int:
    """The PySPH worker's entry point (see :func:`refcodes.common.worker_main`)."""
    return worker_main(measure, argv, __doc__)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
