"""States after a few steps of every built-in scene and of the option probes, by hash.

The guard of behaviour-preserving changes (the renovation): each case is
built and stepped ``STEPS`` times in its serial kernels (so the thread
count does not enter), then once more after a checkpoint round trip
(``get_state`` / ``set_state`` into a fresh Simulation), and every state
array is hashed. ``tests/data/bitwise_states.json`` holds the hashes of the
commit that wrote it; ``tests/test_bitwise.py`` compares.

    python tests/bitwise_states.py            # print the hashes
    python tests/bitwise_states.py --write    # record them (for a change meant to alter them)
"""

from __future__ import annotations

import hashlib
import json
import platform
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
from kernel_pass import PROBE_2D, PROBE_3D  # tests/ is on the path: pytest's or the script's

STEPS = 6  # two neighbour-list builds with a memory sort (sort_every = 5) and a build without
DATA = Path(__file__).with_name("data") / "bitwise_states.json"

# Option families whose stages differ from the built-in scenes' (a few steps each).
PROBE_SETS: list[tuple[str, tuple[str, ...]]] = [
    ("as given", ()),
    ("extrapolated wall pressure, skin", ("walls.pressure=extrapolated", "solver.skin=0.3")),
    ("tait, paper force, cubic spline, volume density",
     ("material.eos=tait", "solver.pressure_force=paper", "solver.kernel=cubic_spline",
      "solver.support_ratio=2", "solver.density=volume", "body[0].ldens=rest_volume",
      "body[0].body_pressure=true")),
    ("clamp walls, fixed dt, ramp, exact damper", ("walls.model=clamp", "solver.dt=2e-5",
                                                   "gravity_ramp=0.5", "body[0].damper=exact")),
]


def cases(tmp: Path) -> list[tuple[str, str, tuple[str, ...]]]:
    """(label, scene name or file, overrides) for every case."""
    from telesph import scenefile

    out = [(name, name, ()) for name in scenefile.builtin_names()]
    for dim, text in (("2d", PROBE_2D), ("3d", PROBE_3D)):
        path = tmp / f"probe_{dim}.toml"
        path.write_text(text)
        out += [(f"probe_{dim} {label}", str(path), sets) for label, sets in PROBE_SETS]
    return out


def digests(state: dict) -> dict[str, str]:
    """SHA-256 (first 16 hex digits) of each array of a state, but its scene text.

    The neighbour lists' two numbers are hashed as the end of the counters, where
    states before the step context kept them.
    """
    state = dict(state)
    if "lists" in state:
        state["counters"] = np.concatenate([state["counters"], state.pop("lists")])
    out = {}
    for name in sorted(state):
        if name == "scene":  # text of the schema, not of the physics
            continue
        arr = np.ascontiguousarray(state[name])
        h = hashlib.sha256(f"{arr.dtype.str}|{arr.shape}|".encode() + arr.tobytes())
        out[name] = h.hexdigest()[:16]
    return out


def run_case(scene: str, sets: tuple[str, ...]) -> dict[str, str]:
    """Hashes of the state after STEPS steps and one more after a checkpoint round trip."""
    from telesph import Simulation, scenefile

    sc = scenefile.load(scene, (*sets, "solver.serial=true"))
    sim = Simulation(sc)
    sim.run(steps=STEPS)
    state = sim.get_state()
    again = Simulation(sc)
    again.set_state(state)
    again.step()
    return digests(again.get_state())


def machine() -> str:
    """What decides float results: the processor, numpy's and numba's versions."""
    import numba

    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            cpu = next(line.split(":", 1)[1].strip() for line in f if line.startswith("model name"))
    except (OSError, StopIteration):
        pass
    return f"{platform.machine()} {cpu}; numpy {np.__version__}; numba {numba.__version__}"


def compute(tmp: Path) -> dict[str, dict[str, str]]:
    warnings.simplefilter("ignore")  # fixed-dt warnings are expected in a probe
    return {label: run_case(scene, sets) for label, scene, sets in cases(tmp)}


def main(argv: list[str]) -> int:
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        result = compute(Path(tmp))
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True,
                            text=True, cwd=Path(__file__).parent).stdout.strip()
    record = {"commit": commit, "machine": machine(), "steps": STEPS, "cases": result}
    if "--write" in argv:
        DATA.parent.mkdir(exist_ok=True)
        DATA.write_text(json.dumps(record, indent=1) + "\n")
        print(f"wrote {DATA} ({len(result)} cases)")
    else:
        print(json.dumps(record, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
