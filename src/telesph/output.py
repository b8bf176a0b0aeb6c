"""Frames as VTK unstructured grids (meshio) and a ParaView time-series index (.pvd).

Every file is written to a temporary name in the same folder and renamed
(:func:`telesph.provenance.atomic_write`, re-exported here), so a crash never
leaves a half-written frame.
"""

from __future__ import annotations

from pathlib import Path

import meshio
import numpy as np

from .particles import PHASE_WALL, Particles
from .provenance import atomic_write  # runner and sweep import it from here too

# output.fields: the point fields a frame can carry (see _fields)
FRAME_FIELDS = ("velocity", "density", "pressure", "rest_density", "phase", "id", "acceleration",
                "mass", "ldens")


def _vector(P: Particles, name: str, keep: np.ndarray) -> np.ndarray:
    out = np.zeros((int(keep.sum()), 3))
    out[:, : P.dim] = P[name][keep]
    return out


def frame_data(P: Particles, keep: np.ndarray) -> dict:
    """Every frame field by name (scene key ``output.fields``), for the rows in ``keep``."""
    return {
        "velocity": lambda: _vector(P, "v", keep),
        "acceleration": lambda: _vector(P, "a", keep),
        "density": lambda: P["rho"][keep].astype(np.float64),
        "pressure": lambda: P["p"][keep].astype(np.float64),
        "rest_density": lambda: P["rho0"][keep].astype(np.float64),
        "mass": lambda: P["m"][keep].astype(np.float64),
        "phase": lambda: P["phase"][keep].astype(np.int32),
        "id": lambda: P["pid"][keep].astype(np.int64),
        "ldens": lambda: P["ldens"][keep].astype(np.float64),
    }


def write_frame(path: Path, particles: Particles, fields=("velocity", "density", "pressure",
                "rest_density", "phase", "id", "ldens"), include_walls: bool = False) -> None:
    """One VTU frame: the particles as vertices, with the named point fields."""
    P = particles
    keep = np.ones(P.n, bool) if include_walls else P["phase"] != PHASE_WALL
    pts = _vector(P, "x", keep)
    cells = [("vertex", np.arange(len(pts)).reshape(-1, 1))]
    makers = frame_data(P, keep)
    data = {name: makers[name]() for name in fields}
    mesh = meshio.Mesh(pts, cells, point_data=data)
    atomic_write(Path(path), lambda tmp: meshio.write(tmp, mesh, file_format="vtu"))


def write_pvd(path: Path, frames: list[tuple[float, str]]) -> None:
    """ParaView collection listing (time in s, file name relative to the .pvd)."""
    rows = "\n".join(f'    <DataSet timestep="{t:.9g}" part="0" file="{f}"/>' for t, f in frames)
    text = ('<?xml version="1.0"?>\n<VTKFile type="Collection" version="0.1">\n  <Collection>\n'
            f"{rows}\n  </Collection>\n</VTKFile>\n")
    atomic_write(Path(path), lambda tmp: Path(tmp).write_text(text))
