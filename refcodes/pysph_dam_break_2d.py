"""PySPH's own 2D dam break, its surge front Z(T) in a fresh process.

    OMP_NUM_THREADS=1 python -m refcodes.pysph_dam_break_2d '{"dx": 0.05, "t_end": 0.72}'

Started by :mod:`validation.dam_break` and :mod:`validation._dam_break_sensitivity`
(through :func:`refcodes.workers.run_worker`).
Runs PySPH's example ``pysph.examples.dam_break_2d`` (its default scheme, in
its own geometry: a column 1 x 2 m, ``int(1 / dx) + 1`` x ``int(2 / dx) + 1``
particles at ``dx (i + 1)`` from the inner layer of a 4 x 4 m tank of four
boundary-particle layers at x = 0 and y = 0) through the Application API
with the options ``--dx DX --tf T_END --disable-output -q``, single process
(no ``--openmp``). One fix: the example gives every particle h = 1.3 x 0.03 m
and mass 1000 x 0.03^2 kg, its module's default spacing, whatever ``--dx``
says (at ``--dx 0.025`` it segfaulted here before t = 0.72 s); here they are
h = hdx dx and m = rho0 dx^2, as the example's dt and scheme already are.
The JSON argument gives ``dx`` (m), ``t_end`` (s) and
optionally ``options`` (more of the example's command-line options, e.g.
``["--alpha", "0.02"]``), ``every`` (steps between front samples, default 10) and
``neighbours`` (the support-radius count, below).

The front is taken as :mod:`validation.dam_break` takes telesph's: the
furthest fluid particle plus half a spacing. Its origin and column width are
reported both ways (``x_front_m`` is the furthest particle, m):

- nominal: Z = (x_front + dx/2) / 1 m, T = t sqrt(2 g / 1 m) (the example's
  column width and its wall line x = 0);
- lattice: the column's particles fill [dx/2, (n + 1/2) dx] (n particles
  across, one spacing from the wall layer), so its width is a = n dx and
  Z = (x_front + dx/2 - dx/2) / a, T = t sqrt(2 g / a): telesph's convention,
  whose n particles fill [0, n l].

``x_front_clustered_m`` is the furthest particle with at least ``neighbours``
(default 3) other fluid particles within the support radius 2 h (an
isolated droplet ahead of the front does not count;
:func:`telesph.metrics.clustered_front`, as for telesph's front).

Prints one JSON object on the last line of stdout.
"""

from __future__ import annotations

import contextlib
import io
import os
import shutil
import sys
import tempfile
import time

from refcodes.common import package_version, recorded_argv, worker_main

G = 9.81
RHO0 = 1000.0  # the example's rest density, kg/m^3


def front_app(every: int, neighbours: int):
    """The example's application, recording the front every ``every`` steps."""
    import numpy as np
    from pysph.examples.dam_break_2d import DamBreak2D

    from telesph.metrics import clustered_front

    class Front(DamBreak2D):
        t: list[float]
        front: list[float]
        front_clustered: list[float]

        def create_particles(self):
            # the example sets h and m from its module's dx = 0.03 whatever --dx says
            # (h = 1.3 x 0.03 m, m = 1000 x 0.03^2 kg): set them from --dx, as its dt is
            arrays = super().create_particles()
            for pa in arrays:
                pa.h[:] = self.h
                pa.m[:] = RHO0 * self.dx ** 2
            return arrays

        def sample(self, solver):
            fluid = self.particles[0]
            radius = float(solver.kernel.radius_scale) * float(np.median(fluid.h))
            self.t.append(float(solver.t))
            self.front.append(float(fluid.x.max()))
            self.front_clustered.append(
                clustered_front(np.column_stack([fluid.x, fluid.y]), radius, neighbours))

        def post_step(self, solver):
            if solver.count % every == 0 and solver.t > self.t[-1]:
                self.sample(solver)

    app = Front()
    app.t, app.front, app.front_clustered = [], [], []
    return app


def measure(cfg: dict) -> dict:
    """Run the example to ``t_end``; the front every ``every`` steps (see the module docstring)."""
    import numpy as np

    dx = float(cfg["dx"])
    app = front_app(int(cfg.get("every", 10)), int(cfg.get("neighbours", 3)))
    folder = tempfile.mkdtemp(prefix="telesph-pysph-db-")
    argv = ["--dx", repr(dx), "--tf", repr(float(cfg["t_end"])), "--disable-output", "-q",
            "--directory", os.path.join(folder, "out")]
    argv += [str(a) for a in cfg.get("options", [])]
    try:
        t0 = time.perf_counter()
        with contextlib.redirect_stdout(io.StringIO()):
            app.setup(argv)
        setup_s = time.perf_counter() - t0
        solver, scheme = app.solver, app.scheme.scheme  # the chooser's chosen scheme
        fluid, boundary = app.particles[0], app.particles[1]
        app.sample(solver)  # the initial front (t = 0)
        x_first = float(np.min(fluid.x))
        n_across = int(np.sum(np.isclose(fluid.y, fluid.y.min())))
        n_up = int(np.sum(np.isclose(fluid.x, fluid.x.min())))
        info = {"kernel": type(solver.kernel).__name__,
                "integrator": type(solver.integrator).__name__,
                "c0": float(scheme.c0), "gamma": float(scheme.gamma),
                "alpha": float(scheme.alpha), "beta": float(scheme.beta),
                "hg_correction": bool(scheme.hg_correction),
                "tensile_correction": bool(scheme.tensile_correction),
                "update_h": bool(scheme.update_h), "delta_sph": bool(scheme.delta_sph),
                "hdx": float(app.hdx), "h0_m": float(fluid.h[0]),
                "support_radius_m": float(solver.kernel.radius_scale) * float(fluid.h[0]),
                "adaptive_timestep": bool(solver.adaptive_timestep), "dt0_s": float(solver.dt)}
        t0 = time.perf_counter()
        with contextlib.redirect_stdout(io.StringIO()):
            solver.solve(False)
        run_s = time.perf_counter() - t0
        info["h_end_median_m"] = float(np.median(fluid.h))  # update_h: hdx (m / rho)^(1/2)
    finally:
        shutil.rmtree(folder, ignore_errors=True)

    t_arr = np.array(app.t)
    x_f, x_c = np.array(app.front), np.array(app.front_clustered)
    width = n_across * dx  # the lattice width (see the module docstring)
    origin = x_first - 0.5 * dx
    return {
        "code": "PySPH",
        "version": package_version("pysph"),
        "example": "pysph.examples.dam_break_2d (scheme wcsph)",
        "argv": recorded_argv(argv, folder),
        "dx_m": dx,
        "fluid_particles": int(fluid.get_number_of_particles()),
        "boundary_particles": int(boundary.get_number_of_particles()),
        "column_particles": [n_across, n_up],
        "first_column_x_m": x_first,
        "lattice_width_m": width,
        "steps": int(solver.count),
        "sim_time_s": float(solver.t),
        "setup_s": setup_s,
        "run_s": run_s,
        "scheme": info,
        "eos": f"tait: p = B ((rho/rho0)^{info['gamma']:g} - 1), B = rho0 c0^2 / gamma, "
               f"c0 = {info['c0']:.4g} m/s = 10 sqrt(2 g H), H = 2 m",
        "t_s": t_arr.tolist(),
        "x_front_m": x_f.tolist(),
        "x_front_clustered_m": x_c.tolist(),
        "nominal": {"T": (t_arr * np.sqrt(2 * G / 1.0)).tolist(),
                    "Z": ((x_f + 0.5 * dx) / 1.0).tolist(),
                    "Z_clustered": ((x_c + 0.5 * dx) / 1.0).tolist()},
        "lattice": {"T": (t_arr * np.sqrt(2 * G / width)).tolist(),
                    "Z": ((x_f + 0.5 * dx - origin) / width).tolist(),
                    "Z_clustered": ((x_c + 0.5 * dx - origin) / width).tolist()},
    }


def main(argv: list[str]) -> int:
    """The worker's entry point (see :func:`refcodes.common.worker_main`)."""
    return worker_main(measure, argv, __doc__)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
