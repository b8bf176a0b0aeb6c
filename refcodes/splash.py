"""One pySPlisHSPlasH (WCSPH) throughput measurement in a fresh process.

    LD_PRELOAD=.../libGLdispatch.so.0 OMP_NUM_THREADS=N \\
        python -m refcodes.splash '{"spacing": 0.01, "width": 0.29, ...}'

Started by :mod:`benchmarks.throughput` (through :func:`refcodes.workers.run_worker`),
which sets ``LD_PRELOAD`` (without it the import segfaults: the wheel's
bundled GL libraries clash with the system's; :func:`refcodes.workers.splash_env`)
and ``OMP_NUM_THREADS``. The JSON argument gives ``spacing``,
``width``, ``tank`` (m) of telesph's ``scenes.dam_break(dim=3)``, ``dt`` (s,
fixed), ``steps`` (timed), ``warmup_steps`` (stepped before the timing
starts), ``sound_speed`` (m/s), ``viscosity`` (m^2/s, kinematic) and
optionally ``wall_gap`` (spacings, below) and ``cells`` (the column's sites
across, to check the fluid count).

The scene is written as a SPlisHSPlasH JSON file in a temporary folder:

- fluid: one block of the same lattice as telesph's (k x k x 2k sites at
  ``(i + 1/2) l`` from the tank's lower corner), ``particleRadius = l / 2``;
- walls: a box mesh sampled with Akinci et al. 2012 boundary particles
  (``boundaryHandlingMethod`` 0). The mesh is telesph's tank grown by
  ``wall_gap`` - 1/2 spacings on every side, so the boundary particles lie
  ``wall_gap`` l from the nearest fluid sites (telesph's first wall layer
  lies 1 l from them). The default ``WALL_GAP`` = 1.1 is where the Akinci
  layer gives the first fluid layer the rest density (fluid sum 850 +
  boundary 150 kg/m^3 for the cubic spline at support 2 l); at 1 l it adds
  214, the wall layer starts 6 % overdense and the start-up shock throws
  fluid up the walls at about 12 m/s within 100 steps;
- WCSPH (``simulationMethod`` 0), fixed dt (``cflMethod`` 0), its Tait EOS
  p = B ((max(rho, rho0) / rho0)^gamma - 1) with gamma = 1 and B = rho0 c^2:
  telesph's linear p = c^2 (rho - rho0) with negative pressure clamped to 0,
  the same c (SPlisHSPlasH's own WCSPH scene also uses gamma = 1; its default
  is B = 50 Pa, gamma = 7); standard viscosity ``viscosity`` (fluid and
  boundary); no XSPH, no output, ``maxEmitterParticles`` 0.

Headless SPlisHSPlasH builds its boundary only in ``runSimulation()``, so the
worker runs that and counts steps in a ``setTimeStepCB`` callback, which stops
the run (``STOP_AT``) after ``warmup_steps + steps`` steps. Timings (wall
clock, ``time.perf_counter``, s):

- ``import_s``: ``import pysplishsplash``;
- ``setup_s``: ``SimulatorBase.init`` + ``initSimulation`` (scene, fluid);
- ``first_step_s``: ``runSimulation()`` up to the first callback: boundary
  sampling, the Akinci boundary volumes and the first step (there is no JIT);
- ``timed_s``: from the callback after ``warmup_steps`` steps to the one
  ``steps`` steps later; ``step_s`` each of those steps.

Prints one JSON object on the last line of stdout (SPlisHSPlasH logs to
stdout too; a caller reads only the last line).
"""

from __future__ import annotations

import json
import os
import shutil
import sys
import tempfile
import time

from refcodes.common import neighbour_counts, package_version, peak_rss_bytes

WALL_GAP = 1.1  # boundary particles to the nearest fluid site, in spacings l (see above)
GAMMA = 1.0  # EOS exponent: 1 makes it telesph's linear p = c^2 (rho - rho0), clamped at 0


def box_obj(lo, hi) -> str:
    """A closed box mesh [lo, hi] (m) as Wavefront OBJ text: 8 vertices, 12 triangles."""
    (x0, y0, z0), (x1, y1, z1) = lo, hi
    v = [(x0, y0, z0), (x1, y0, z0), (x1, y1, z0), (x0, y1, z0),
         (x0, y0, z1), (x1, y0, z1), (x1, y1, z1), (x0, y1, z1)]
    quads = [(1, 4, 3, 2), (5, 6, 7, 8), (1, 2, 6, 5), (2, 3, 7, 6), (3, 4, 8, 7), (4, 1, 5, 8)]
    lines = [f"v {a:.9g} {b:.9g} {c:.9g}" for a, b, c in v]
    for a, b, c, d in quads:  # outward normals (counter-clockwise seen from outside)
        lines += [f"f {a} {b} {c}", f"f {a} {c} {d}"]
    return "\n".join(lines) + "\n"


def scene_dict(cfg: dict, mesh_file: str) -> dict:
    """The SPlisHSPlasH scene for ``cfg`` (see the module docstring)."""
    l, w, tank = cfg["spacing"], cfg["width"], cfg["tank"]
    rho0 = 1000.0
    n_total = int(cfg["warmup_steps"]) + int(cfg["steps"])
    return {
        "Configuration": {
            "particleRadius": 0.5 * l,
            "simulationMethod": 0,  # WCSPH
            "boundaryHandlingMethod": 0,  # Akinci et al. 2012 boundary particles
            "gravitation": [0.0, 0.0, -9.81],
            "cflMethod": 0,  # fixed time step
            "timeStepSize": cfg["dt"],
            # a safety stop: the callback stops the run after n_total steps
            "stopAt": (n_total + 3) * cfg["dt"],
            "enableZSort": True,
            "WCSPH": {"stiffness": rho0 * cfg["sound_speed"] ** 2 / GAMMA, "exponent": GAMMA},
        },
        "Materials": [{
            "id": "Fluid",
            "density0": rho0,
            "maxEmitterParticles": 0,
            "viscosityMethod": 1,  # standard
            "Standard viscosity": {"viscosity": cfg["viscosity"],
                                   "viscosityBoundary": cfg["viscosity"]},
        }],
        "RigidBodies": [{
            "geometryFile": mesh_file,
            "translation": [0.0, 0.0, 0.0],
            "scale": [1.0, 1.0, 1.0],
            "isDynamic": False,
            "isWall": True,
            "mapInvert": True,
            "mapThickness": 0.0,
            "mapResolution": [20, 20, 20],
        }],
        # SPlisHSPlasH fills [start, end] with sites start + 2 r (i + 1): this
        # puts them at (i + 1/2) l, telesph's lattice
        "FluidBlocks": [{
            "denseMode": 0,
            "start": [-0.5 * l, -0.5 * l, -0.5 * l],
            "end": [w + 0.5 * l, w + 0.5 * l, 2.0 * w + 0.5 * l],
        }],
        "_tank_m": [tank, w, 2.5 * w],
    }


def measure(cfg: dict) -> dict:
    """Run the measurement described by ``cfg``; returns the result dict (units in names)."""
    import numpy as np

    t0 = time.perf_counter()
    import pysplishsplash as sph

    import_s = time.perf_counter() - t0
    rss_import = peak_rss_bytes()

    l, w, tank = cfg["spacing"], cfg["width"], cfg["tank"]
    warm, steps = int(cfg["warmup_steps"]), int(cfg["steps"])
    n_total = warm + steps
    folder = tempfile.mkdtemp(prefix="telesph-splash-")
    try:
        mesh = os.path.join(folder, "tank.obj")
        grow = (float(cfg.get("wall_gap", WALL_GAP)) - 0.5) * l  # fluid sits l/2 inside
        with open(mesh, "w", encoding="ascii") as f:
            f.write(box_obj((-grow,) * 3, (tank + grow, w + grow, 2.5 * w + grow)))
        scene = scene_dict(cfg, mesh)
        scene.pop("_tank_m")
        scene_file = os.path.join(folder, "dam_break_3d.json")
        with open(scene_file, "w", encoding="utf-8") as f:
            json.dump(scene, f, indent=1)

        t0 = time.perf_counter()
        base = sph.Exec.SimulatorBase()
        base.init(sceneFile=scene_file, programName="telesph-benchmark", useCache=False,
                  outputDir=os.path.join(folder, "out"), initialPause=False, useGui=False,
                  stopAt=scene["Configuration"]["stopAt"])
        base.initSimulation()
        setup_s = time.perf_counter() - t0

        tm = sph.TimeManager.getCurrent()
        stamps: list[float] = []
        cpu: dict[int, float] = {}

        def on_step() -> None:
            stamps.append(time.perf_counter())
            k = len(stamps)
            if k in (warm, n_total):
                cpu[k] = time.process_time()
            if k >= n_total:  # stop before the next step (STOP_AT < t ends the loop)
                base.setValueFloat(base.STOP_AT, 1e-12)

        base.setTimeStepCB(on_step)
        cpu[0] = time.process_time()
        t_run = time.perf_counter()
        base.runSimulation()

        sim = sph.Simulation.getCurrent()
        fm = sim.getFluidModel(0)
        n = fm.numActiveParticles()
        bm = sim.getBoundaryModel(0)
        nb = bm.numberOfParticles()
        raw = np.array(fm.getFieldBuffer("position"), copy=True)
        precision = str(raw.dtype)  # read from its arrays (its Real type), not assumed
        x = raw[:n].astype(float)
        v = np.array(fm.getFieldBuffer("velocity"), copy=True)[:n].astype(float)
        xb = np.array([bm.getPosition(i) for i in range(nb)], dtype=float)
        own_nb = np.array([[sim.numberOfNeighbors(0, 0, i), sim.numberOfNeighbors(0, 1, i)]
                           for i in range(n)], dtype=float).mean(axis=0)
        support = float(sim.getSupportRadius())
        ts = sim.getTimeStep()
        stiffness = ts.getValueFloat(sph.TimeStepWCSPH.STIFFNESS)
        exponent = ts.getValueFloat(sph.TimeStepWCSPH.EXPONENT)
        kernel = int(sim.getValueInt(sim.KERNEL_METHOD))
        kernel_names = {sim.ENUM_KERNEL_CUBIC: "cubic_spline",
                        sim.ENUM_KERNEL_PRECOMPUTED_CUBIC: "cubic_spline (precomputed table)",
                        sim.ENUM_KERNEL_WENDLANDQUINTICC2: "wendland_quintic_c2",
                        sim.ENUM_KERNEL_POLY6: "poly6", sim.ENUM_KERNEL_SPIKY: "spiky"}
        dt = float(tm.getTimeStepSize())
        t_end = float(tm.getTime())
    finally:
        shutil.rmtree(folder, ignore_errors=True)

    if len(stamps) < n_total:
        raise RuntimeError(f"SPlisHSPlasH stopped after {len(stamps)} of {n_total} steps")
    timed_s = stamps[n_total - 1] - stamps[warm - 1] if warm > 0 else stamps[n_total - 1] - t_run
    step_s = [b - a for a, b in zip(stamps[warm - 1:n_total - 1], stamps[warm:n_total],
                                     strict=True)] if warm > 0 else []
    expected = cfg["cells"] ** 2 * 2 * cfg["cells"] if cfg.get("cells") else None
    warnings = []
    if expected is not None and n != expected:
        warnings.append(f"{n} fluid particles, telesph's lattice has {expected}")
    counts = neighbour_counts(x, xb, support)
    return {
        "code": "pySPlisHSPlasH",
        "version": package_version("pysplishsplash"),
        "method": "WCSPH (simulationMethod 0)",
        "walls": "akinci",
        "wall_gap_spacings": float(cfg.get("wall_gap", WALL_GAP)),
        "threads_requested": cfg["threads"],
        "threads": int(os.environ.get("OMP_NUM_THREADS", "0")) or os.cpu_count(),
        "omp_num_threads": os.environ.get("OMP_NUM_THREADS"),
        "threading_layer": "openmp",
        "ld_preload": os.environ.get("LD_PRELOAD"),
        "fluid_particles": n,
        "wall_particles": nb,
        "dt_s": dt,
        "steps": steps,
        "warmup_steps": warm,
        "force_evaluations_per_step": 1,
        "import_s": import_s,
        "setup_s": setup_s,
        "first_step_s": stamps[0] - t_run,
        "first_step_includes": "boundary sampling, Akinci boundary volumes, first step",
        "timed_s": timed_s,
        "cpu_s": cpu[n_total] - cpu[warm] if warm > 0 else cpu[n_total] - cpu[0],
        "step_s": step_s,
        "s_per_step": timed_s / steps,
        "particle_steps_per_s": n * steps / timed_s,
        "sim_time_s": t_end,
        "v_max_m_per_s": float(np.sqrt((v ** 2).sum(axis=1)).max()) if n else 0.0,
        "precision": precision,
        "kernel": kernel_names.get(kernel, f"enum {kernel}"),
        "support_radius_m": support,
        "support_in_spacings": support / l,
        "spacing_m": l,
        "stiffness_Pa": stiffness,
        "eos": (f"linear: p = B (max(rho, rho0)/rho0 - 1) = c^2 max(rho - rho0, 0), "
                f"B = rho0 c^2 = {stiffness:.6g} Pa" if exponent == 1.0 else
                f"tait: p = B ((max(rho, rho0)/rho0)^{exponent:g} - 1), B = {stiffness:.6g} Pa"),
        "sound_speed_m_per_s": (exponent * stiffness / 1000.0) ** 0.5,
        "neighbours_per_fluid_particle": counts,
        "neighbours_reported_by_code": {"fluid": float(own_nb[0]), "wall": float(own_nb[1])},
        "fluid_x_min_m": x.min(axis=0).tolist() if n else None,
        "fluid_x_max_m": x.max(axis=0).tolist() if n else None,
        "peak_rss_after_import_bytes": rss_import,
        "peak_rss_bytes": peak_rss_bytes(),
        "warnings": warnings,
    }


def main(argv: list[str]) -> int:
    """Parse the JSON config in ``argv[0]``, measure, print the result as one JSON line."""
    if len(argv) != 1:
        print(__doc__, file=sys.stderr)
        return 2
    result = measure(json.loads(argv[0]))
    sys.stdout.flush()
    sys.stdout.write("\n" + json.dumps(result) + "\n")
    sys.stdout.flush()
    # leave without the library's exit-time cleanup: nothing may print after the result
    os._exit(0)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
