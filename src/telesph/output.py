"""Frames as VTK unstructured grids (meshio) and a ParaView time-series index (.pvd).

Every file is written to a temporary name in the same folder and renamed, so
a crash never leaves a half-written frame.
"""

from __future__ import annotations

import os
from pathlib import Path

import meshio
import numpy as np

from .particles import PHASE_WALL, Particles

FRAME_FIELDS = ("velocity", "density", "pressure", "rest_density", "phase", "id")


def atomic_write(path: Path, write) -> None:
    """Call ``write(tmp_path)`` then rename the temporary file onto ``path``."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}{path.suffix}")
    try:
        write(tmp)
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def write_frame(path: Path, particles: Particles, include_walls: bool = False) -> None:
    """One VTU frame of every non-wall particle (walls too if asked): points + fields."""
    P = particles
    keep = np.ones(P.n, bool) if include_walls else P["phase"] != PHASE_WALL
    pts = np.zeros((int(keep.sum()), 3))
    pts[:, : P.dim] = P.x[keep]
    vel = np.zeros_like(pts)
    vel[:, : P.dim] = P.v[keep]
    cells = [("vertex", np.arange(len(pts)).reshape(-1, 1))]
    data = {
        "velocity": vel,
        "density": P["rho"][keep].astype(np.float64),
        "pressure": P["p"][keep].astype(np.float64),
        "rest_density": P["rho0"][keep].astype(np.float64),
        "phase": P["phase"][keep].astype(np.int32),
        "id": P["pid"][keep].astype(np.int64),
    }
    mesh = meshio.Mesh(pts, cells, point_data=data)
    atomic_write(Path(path), lambda tmp: meshio.write(tmp, mesh, file_format="vtu"))


def write_pvd(path: Path, frames: list[tuple[float, str]]) -> None:
    """ParaView collection listing (time in s, file name relative to the .pvd)."""
    rows = "\n".join(f'    <DataSet timestep="{t:.9g}" part="0" file="{f}"/>' for t, f in frames)
    text = ('<?xml version="1.0"?>\n<VTKFile type="Collection" version="0.1">\n  <Collection>\n'
            f"{rows}\n  </Collection>\n</VTKFile>\n")
    atomic_write(Path(path), lambda tmp: Path(tmp).write_text(text))
