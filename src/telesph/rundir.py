"""Reading a run directory back: its frames, diagnostics, run.json and scene.

What a figure or a sweep metric reads comes from here, so what it reports is
what ParaView shows when the same frames are opened.
"""

from __future__ import annotations

import csv
import json
import math
import re
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np


@dataclass
class Frame:
    """One frame of a run directory: time (s), points (n, 3) m, point fields by name."""

    t: float
    points: np.ndarray
    fields: dict

    @property
    def phase(self) -> np.ndarray:
        """Phase per point: 0 fluid, -1 wall, k > 0 body k."""
        return self.fields["phase"]


def frame_times(run_dir: Path) -> list[tuple[float, str]]:
    """(time in s, file relative to the run directory) of every frame, in time order (from
    the .pvd index)."""
    pvds = sorted(Path(run_dir).glob("*.pvd"))
    if not pvds:
        return []
    return [(float(t), name) for t, name in
            re.findall(r'timestep="([^"]+)"[^>]*file="([^"]+)"', pvds[0].read_text())]


def frames(run_dir: Path, t_min: float = -math.inf, t_max: float = math.inf
           ) -> Iterator[Frame]:
    """The frames with t_min <= t <= t_max (s) of a run directory, in time order; only those
    are read."""
    import meshio

    for t, name in frame_times(run_dir):
        if t_min <= t <= t_max:
            mesh = meshio.read(Path(run_dir) / name)
            yield Frame(t, np.asarray(mesh.points), dict(mesh.point_data))


def diagnostics(run_dir: Path) -> dict[str, np.ndarray]:
    """diagnostics.csv as float columns by name (empty arrays when it has no rows)."""
    with open(Path(run_dir) / "diagnostics.csv") as f:
        reader = csv.DictReader(f)
        rows = list(reader)
        names = reader.fieldnames or []
    return {k: np.array([float(r[k]) for r in rows]) for k in names}


def run_info(run_dir: Path) -> dict:
    """run.json of a run directory."""
    return json.loads((Path(run_dir) / "run.json").read_text())
