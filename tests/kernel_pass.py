"""Every built-in scene and option family, a few steps each: the kernel pass.

Runs every built-in scene and every option family that selects a different
code path (kernel family, density, wall model and wall pressure, EOS,
pressure force, body models and shapes, taps, actuation, precision,
neighbour skin; each threaded and serial) for a few steps through
:class:`telesph.runner.Run` (so diagnostics, frames, checkpoints and a
resume are exercised too), and records for each case its status, a hash of
its final checkpoint and how many kernels this process compiled or loaded
from numba's disk cache. One test uses it
(``test_reliability.py::test_bounds_checked_pass_and_its_cached_kernels_run_bitwise_as_compiled``):
two processes started with ``NUMBA_BOUNDSCHECK=1`` (numba checks no bounds by
default, so an out-of-bounds index corrupts memory silently) on one fresh
cache folder, the first compiling every kernel, the second loading them all
from disk, must complete every case and end every case bitwise equal; the
flag keys the cache folder (:mod:`telesph.numba_cache`), so these kernels
never mix with the production build's.

    [NUMBA_BOUNDSCHECK=1] python tests/kernel_pass.py OUT.json [--only SUBSTRING]

Exits 1 when a case did not complete.
"""

from __future__ import annotations

import json
import os
import sys
import tempfile
import traceback
from pathlib import Path

import numpy as np

STEPS = 4

# Particle walls, a frame, a diagnostics row and a checkpoint every step or two.
SETTINGS = """
[walls]
model = "particles"
[solver]
t_end = 1.0
[output]
frame_interval = 1e-4
diagnostics_every = 1
checkpoint_every = 2
"""

# A small tank with a body, a tap emitting from t = 0 (ids issued after the bodies are
# built) and an actuation: the paths where arrays sized at build time meet growing ids.
PROBE_2D = """
name = "probe_2d"
dim = 2
[domain]
lo = [0.0, 0.0]
hi = [0.6, 0.6]
[[fluid]]
lo = [0.0, 0.0]
hi = [0.6, 0.25]
spacing = 0.05
[[body]]
shape = "box"
lo = [0.2, 0.3]
hi = [0.4, 0.4]
spacing = 0.025
specific_gravity = 0.5
k = 1e4
d = 10.0
[[actuation]]
body = 0
times = [0.0, 1.0]
forces = [0.0, 10.0]
[[tap]]
position = [0.5, 0.5]
velocity = [-1.0, 0.0]
radius = 0.05
start = 0.0
end = 1.0
""" + SETTINGS

PROBE_3D = """
name = "probe_3d"
dim = 3
[domain]
lo = [0.0, 0.0, 0.0]
hi = [0.4, 0.4, 0.4]
[[fluid]]
lo = [0.0, 0.0, 0.0]
hi = [0.4, 0.4, 0.15]
spacing = 0.05
[[body]]
shape = "sphere"
center = [0.2, 0.2, 0.27]
radius = 0.06
spacing = 0.025
specific_gravity = 0.5
k = 1e4
d = 10.0
[[tap]]
position = [0.35, 0.2, 0.35]
velocity = [-1.0, 0.0, 0.0]
radius = 0.05
start = 0.0
end = 1.0
""" + SETTINGS

# Option families: each a set of overrides on a probe scene, one code path each.
FAMILIES: list[tuple[str, tuple[str, ...]]] = [
    ("probe as given", ()),
    ("kernel muller", ("solver.kernel=muller",)),
    ("kernel cubic_spline", ("solver.kernel=cubic_spline", "solver.support_ratio=2")),
    ("kernel wendland", ("solver.kernel=wendland", "solver.support_ratio=2")),
    ("density volume", ("solver.density=volume",)),
    ("eos tait, negative pressure", ("material.eos=tait", "material.clamp_negative=false")),
    ("pressure force paper", ("solver.pressure_force=paper",)),
    ("viscosity", ("material.viscosity=1e-3",)),
    ("walls clamp", ("walls.model=clamp",)),
    ("walls free_slip", ("walls.model=free_slip",)),
    ("walls none", ("walls.model=none",)),
    ("walls particles extrapolated", ("walls.pressure=extrapolated",)),
    ("walls particles akinci, 1 layer, no backstop", ("walls.volume=akinci", "walls.layers=1",
                                                     "walls.backstop=false",
                                                     "walls.viscosity=false")),
    ("ldens off", ("body[0].ldens=off",)),
    ("ldens literal + body pressure", ("body[0].ldens=literal", "body[0].body_pressure=true")),
    ("ldens rest_volume + body pressure", ("solver.density=volume", "body[0].ldens=rest_volume",
                                           "body[0].body_pressure=true")),
    ("damper exact, no collisions", ("body[0].damper=exact", "body[0].collisions=false")),
    ("mass spacing, h_spr of fluid", ("material.mass=spacing", "body[0].h_spr_of=fluid")),
    ("gravity ramp", ("gravity_ramp=0.5",)),
    ("fixed dt", ("solver.dt=2e-5",)),
    ("skin", ("solver.skin=0.3",)),
    ("float32", ("solver.precision=float32",)),
]

FAMILIES_2D_ONLY: list[tuple[str, tuple[str, ...]]] = [
    ("body sphere", ("body[0].shape=sphere", "body[0].center=[0.3, 0.35]", "body[0].radius=0.05")),
    ("body shell", ("body[0].shape=shell", "body[0].center=[0.3, 0.4]", "body[0].radius=0.1",
                    "body[0].layers=2")),
    ("body cap, rim pinned", ("body[0].shape=cap", "body[0].center=[0.3, 0.3]",
                              "body[0].radius=0.1", "body[0].layers=2", "body[0].pin=rim")),
    ("body sheet, rim pinned", ("body[0].shape=sheet", "body[0].center=[0.3, 0.35]",
                                "body[0].size=[0.6, 0.0]", "body[0].layers=2",
                                "body[0].pin=rim")),
    ("body region pinned", ("body[0].pin=region", "body[0].pin_lo=[0.2, 0.3]",
                            "body[0].pin_hi=[0.25, 0.4]")),
    ("actuation strain, pulses", ("actuation[0].schedule=pulses", "actuation[0].unit=strain",
                                  "actuation[0].force=0.1", "actuation[0].period=1e-4",
                                  "actuation[0].duration=5e-5")),
]


def probe_cases(tmp: Path) -> list[tuple[str, str, tuple[str, ...]]]:
    """(name, scene file, overrides) for the option families on both probes."""
    paths = {}
    for name, text in (("2d", PROBE_2D), ("3d", PROBE_3D)):
        paths[name] = tmp / f"probe_{name}.toml"
        paths[name].write_text(text)
    points = tmp / "body_points.vtu"
    _write_points(points)
    two_bodies = tmp / "probe_2d_two_bodies.toml"
    two_bodies.write_text(PROBE_2D + '\n[[body]]\nshape = "points"\nspacing = 0.025\nfile = "'
                          + str(points) + '"\nspecific_gravity = 2.0\nk = 1e4\n'
                          + '\n[[fluid]]\nlo = [0.0, 0.45]\nhi = [0.1, 0.6]\nspacing = 0.04\n')
    cases = []
    for label, sets in FAMILIES:
        cases.append((f"2d {label}", str(paths["2d"]), sets))
        cases.append((f"3d {label}", str(paths["3d"]), sets))
    cases += [(f"2d {label}", str(paths["2d"]), sets) for label, sets in FAMILIES_2D_ONLY]
    cases.append(("2d two bodies (points file) and two fluid spacings", str(two_bodies), ()))
    return cases


def _write_points(path: Path) -> None:
    import meshio

    g = np.arange(4) * 0.025
    pts = np.array([[0.45 + a, 0.3 + b, 0.0] for a in g for b in g])
    meshio.write(str(path), meshio.Mesh(pts, [("vertex", np.arange(len(pts))[:, None])]))


def builtin_cases() -> list[tuple[str, str, tuple[str, ...]]]:
    from telesph import scenefile

    return [(f"built-in {name}", name, ()) for name in scenefile.builtin_names()]


def run_case(scene: str, sets: tuple[str, ...], serial: bool, out: Path) -> tuple[str, str]:
    """Run one case a few steps, then resume it one more step; returns the status and a
    hash of the final checkpoint."""
    from telesph import scenefile
    from telesph.runner import Run, load_checkpoint, state_checksum

    sets = (*sets, f"solver.serial={'true' if serial else 'false'}")
    sc = scenefile.load(scene, sets)
    res = Run(sc, out, source=scene, overrides=sets, steps=STEPS, quiet=True).execute()
    if res.status != "completed":
        return f"{res.status}: {res.error}", ""
    res = Run(sc, out, source=scene, overrides=sets, steps=STEPS + 1, quiet=True,
              resume=True).execute()
    final = sorted((out / "checkpoints").glob("step_*.npz"))[-1]
    state = load_checkpoint(final)
    for name in ("run_meta", "scene"):  # not the physics (the scene names temporary files)
        state.pop(name, None)
    return res.status, state_checksum(state)


def cache_stats() -> dict[str, int]:
    """Kernels of telesph this process compiled (misses) or loaded from disk (hits)."""
    import importlib
    import pkgutil

    from numba.core.registry import CPUDispatcher

    import telesph
    from telesph.parallel import ParallelKernel

    hits = misses = 0
    for info in pkgutil.iter_modules(telesph.__path__):
        module = importlib.import_module(f"telesph.{info.name}")
        for obj in vars(module).values():
            disps = ([obj.threaded, obj.serial] if isinstance(obj, ParallelKernel)
                     else [obj] if isinstance(obj, CPUDispatcher) else [])
            for d in disps:
                if getattr(d, "__module__", "").startswith("telesph"):
                    hits += sum(d.stats.cache_hits.values())
                    misses += sum(d.stats.cache_misses.values())
    return {"hits": hits, "misses": misses}


def main(argv: list[str]) -> int:
    import numba

    out_json = Path(argv[0])
    only = argv[argv.index("--only") + 1] if "--only" in argv else ""
    import warnings

    warnings.simplefilter("ignore")  # fixed-dt and CFL warnings are expected here
    records = []
    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        cases = builtin_cases() + probe_cases(tmp)
        k = 0
        for name, scene, sets in cases:
            for serial in (False, True):
                label = f"{name} [{'serial' if serial else 'threaded'}]"
                if only not in label:
                    continue
                k += 1
                try:
                    status, digest = run_case(scene, sets, serial, tmp / f"run{k}")
                    rec = {"case": label, "scene": Path(scene).name, "sets": list(sets),
                           "status": status, "state_sha256": digest}
                except Exception as err:  # the record is the point: keep going
                    rec = {"case": label, "scene": Path(scene).name, "sets": list(sets),
                           "status": "error", "error": f"{type(err).__name__}: {err}",
                           "traceback": traceback.format_exc()[-2000:]}
                records.append(rec)
                print(f"{rec['status']:>10}  {label}", flush=True)
    out_json.write_text(json.dumps({"boundscheck": bool(numba.config.BOUNDSCHECK),
                                    "cache_dir": str(numba.config.CACHE_DIR),
                                    "cache": cache_stats(), "pid": os.getpid(),
                                    "cases": records}, indent=1))
    bad = [r for r in records if r["status"] != "completed"]
    print(f"{len(records)} cases, {len(bad)} not completed", flush=True)
    return 1 if bad else 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
