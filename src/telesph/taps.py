"""Taps (the jellyfish's faucets): emit fluid particles during a time window.

A tap is a nozzle of radius R at a position, pointing along its velocity.
Each time the fluid it emitted has travelled one fluid spacing l, it adds a
layer of particles on a lattice of spacing l across the nozzle (a segment in
2D, a disc in 3D), placed at the distance already travelled, with the tap's
velocity; sites closer than l/2 to an existing particle are skipped, so it
never overlaps fluid or bodies. It emits |v| / l layers per second.
"""

from __future__ import annotations

import math

import numpy as np

from .scene import Tap


def nozzle_sites(tap: Tap, spacing: float) -> np.ndarray:
    """Lattice sites (k, dim) across the nozzle, relative to its centre, m."""
    d = len(tap.position)
    u = np.asarray(tap.velocity, float)
    u /= np.linalg.norm(u)
    # an orthonormal basis of the plane normal to u
    basis = np.linalg.svd(u[None, :])[2][1:]
    n = int(math.floor(tap.radius / spacing))
    ax = np.arange(-n, n + 1) * spacing
    if d == 2:
        coords = ax[:, None]
    else:
        coords = np.stack([g.ravel() for g in np.meshgrid(ax, ax, indexing="ij")], axis=1)
    coords = coords[np.linalg.norm(coords, axis=1) <= tap.radius + 1e-9 * spacing]
    return coords @ basis


def free_sites(sites: np.ndarray, existing: np.ndarray, min_distance: float) -> np.ndarray:
    """The sites (k, dim) farther than ``min_distance`` (m) from every existing particle."""
    from scipy.spatial import cKDTree

    if not len(existing) or not len(sites):
        return sites
    lo = sites.min(axis=0) - min_distance
    hi = sites.max(axis=0) + min_distance
    near = existing[np.all((existing >= lo) & (existing <= hi), axis=1)]
    if not len(near):
        return sites
    dist, _ = cKDTree(near).query(sites, k=1, distance_upper_bound=min_distance)
    return sites[~np.isfinite(dist)]


class Emitter:
    """The state of one tap: the time it has accounted for and how far its jet moved."""

    def __init__(self, tap: Tap, spacing: float):
        self.tap = tap
        self.spacing = spacing
        self.sites = nozzle_sites(tap, spacing)
        self.speed = float(np.linalg.norm(tap.velocity))
        self.t_last = tap.start  # s, time accounted up to
        self.travelled = spacing  # m since the last layer; a layer at the window's start
        self.emitted = 0

    def layers_due(self, t: float) -> list[float]:
        """Offsets (m, along the jet) of the layers emitted up to time t, not yet added."""
        tap = self.tap
        if t < tap.start:
            return []
        upto = min(t, tap.end)
        if upto > self.t_last:
            self.travelled += self.speed * (upto - self.t_last)
            self.t_last = upto
        out = []
        while self.travelled >= self.spacing * (1 - 1e-9):
            self.travelled -= self.spacing
            out.append(self.travelled)
        return out

    def positions(self, offset: float) -> np.ndarray:
        """Sites of one layer that has travelled ``offset`` metres from the nozzle."""
        u = np.asarray(self.tap.velocity, float) / self.speed
        return np.asarray(self.tap.position, float) + self.sites + offset * u
