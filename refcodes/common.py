"""What every worker process shares: peak memory, neighbour counts, versions, the entry point.

A worker is started as ``python -m MODULE 'JSON config'`` (by
:func:`refcodes.workers.run_worker`), measures, and prints its result as one
JSON object on the last line of stdout (:func:`worker_main`). These helpers
import nothing heavy at module level, so a worker's own import timings stay
its code's.
"""

from __future__ import annotations

import json
import os
import resource
import sys


def peak_rss_bytes() -> int:
    """Peak resident memory of this process so far, bytes.

    ``VmHWM`` of /proc/self/status where there is one: Linux's ``ru_maxrss``
    survives ``exec``, so a worker started by a large parent would report the
    parent's size. Elsewhere ``ru_maxrss`` (KiB on Linux, bytes on macOS).
    """
    try:
        with open("/proc/self/status", encoding="ascii") as f:
            for line in f:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    rss = int(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)
    return rss if sys.platform == "darwin" else rss * 1024


def neighbour_counts(x_fluid, x_wall, radius: float) -> dict:
    """Mean neighbours per fluid particle within ``radius`` (m), the particle itself left out.

    ``fluid``: fluid neighbours, ``wall``: wall (boundary) neighbours;
    ``fluid_max``: the most fluid neighbours any particle has (an interior
    one). Distances within 1e-6 of ``radius`` count as outside (the kernel is
    zero there; lattice sites exactly one support apart would otherwise flip
    with rounding). Computed with a k-d tree on the given positions.
    """
    import numpy as np
    from scipy.spatial import cKDTree

    x_fluid = np.asarray(x_fluid, dtype=float)
    if len(x_fluid) == 0:
        return {"fluid": 0.0, "wall": 0.0, "fluid_max": 0, "radius_m": radius}
    r = radius * (1.0 - 1e-6)
    own = cKDTree(x_fluid).query_ball_point(x_fluid, r, return_length=True) - 1
    x_wall = np.asarray(x_wall, dtype=float).reshape(-1, x_fluid.shape[1])
    wall = (cKDTree(x_wall).query_ball_point(x_fluid, r, return_length=True)
            if len(x_wall) else np.zeros(len(x_fluid)))
    return {"fluid": float(own.mean()), "wall": float(np.mean(wall)),
            "fluid_max": int(own.max()), "radius_m": radius}


def package_version(dist: str) -> str | None:
    """The installed version of distribution ``dist``, None when it is not installed."""
    from importlib import metadata

    try:
        return metadata.version(dist)
    except metadata.PackageNotFoundError:
        return None


def recorded_argv(argv: list[str], folder: str) -> list[str]:
    """``argv`` as results record it: the worker's temporary ``folder`` (removed after the
    run) by its name alone, so no absolute path of the machine gets into a results file.

    :func:`telesph.provenance.relative_to_repo`'s rule for a folder outside the repository;
    a worker does not import telesph (its import would count in the worker's timings).
    """
    folder = os.path.normpath(folder)
    name = os.path.basename(folder)
    return [name + a[len(folder):] if a == folder or a.startswith(folder + os.sep) else a
            for a in argv]


def worker_main(measure_fn, argv: list[str], usage: str | None) -> int:
    """Parse the JSON config in ``argv[0]``, measure, print the result as one JSON line."""
    if len(argv) != 1:
        print(usage, file=sys.stderr)
        return 2
    result = measure_fn(json.loads(argv[0]))
    sys.stdout.write("\n" + json.dumps(result) + "\n")
    sys.stdout.flush()
    return 0
