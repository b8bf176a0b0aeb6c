"""Named metrics of a run's state (for validation, paper figures and sweeps)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


def sheet_envelope(x_body: np.ndarray, lo: np.ndarray, bin_width: float, nbins: np.ndarray
                   ) -> np.ndarray:
    """Lowest body particle height per in-plane bin (last axis is up), m.

    Bins are squares (segments in 2D) of ``bin_width`` over the first dim-1
    coordinates, starting at ``lo``; empty bins inside the sheet's extent
    (a tear) take the value of the nearest non-empty bin; bins outside it
    are NaN (nothing is below a sheet that is not there).
    """
    d = x_body.shape[1]
    idx = np.floor((x_body[:, : d - 1] - lo) / bin_width).astype(np.int64)
    idx = np.clip(idx, 0, nbins - 1)
    env = np.full(tuple(nbins), np.inf)
    np.minimum.at(env, tuple(idx.T), x_body[:, -1])
    empty = ~np.isfinite(env)
    if empty.all():
        return np.full(tuple(nbins), np.nan)
    if empty.any():
        from scipy import ndimage  # here, not at import: it costs every process ~0.5 s

        nearest = ndimage.distance_transform_edt(empty, return_distances=False,
                                                 return_indices=True)
        env = env[tuple(nearest)]
    # outside the sheet's in-plane extent nothing counts as below it
    span_lo = idx.min(axis=0)
    span_hi = idx.max(axis=0)
    grids = np.meshgrid(*[np.arange(n) for n in nbins], indexing="ij")
    outside = np.zeros(tuple(nbins), bool)
    for ax, g in enumerate(grids):
        outside |= (g < span_lo[ax]) | (g > span_hi[ax])
    env[outside] = np.nan
    return env


def leaked_below_sheet(x_fluid: np.ndarray, x_body: np.ndarray, bin_width: float,
                       margin: float = 0.0) -> np.ndarray:
    """Mask of fluid particles on the far (lower) side of a horizontal sheet or bag, by
    columns: the counter used until :class:`SheetLeakCounter`, kept to show what that one
    fixes (tests/test_metrics.py: beside a steep bag wall, under stray particles, across
    the empty columns of a stretched gap it is wrong).

    A fluid particle has leaked when it lies more than ``margin`` (m) below
    the lower envelope of the body: the lowest body particle in its in-plane
    bin of width ``bin_width`` (m; use the fluid spacing). Fluid beyond the
    sheet's in-plane extent never counts. Positions are (n, dim) arrays, m,
    with the last axis up.
    """
    x_fluid = np.asarray(x_fluid, float)
    x_body = np.asarray(x_body, float)
    if not len(x_fluid) or not len(x_body):
        return np.zeros(len(x_fluid), bool)
    d = x_body.shape[1]
    lo = np.minimum(x_body[:, : d - 1].min(axis=0), x_fluid[:, : d - 1].min(axis=0))
    hi = np.maximum(x_body[:, : d - 1].max(axis=0), x_fluid[:, : d - 1].max(axis=0))
    nbins = np.floor((hi - lo) / bin_width).astype(np.int64) + 1
    env = sheet_envelope(x_body, lo, bin_width, nbins)
    idx = np.clip(np.floor((x_fluid[:, : d - 1] - lo) / bin_width).astype(np.int64), 0,
                  nbins - 1)
    below = env[tuple(idx.T)] - margin
    with np.errstate(invalid="ignore"):
        return np.asarray(x_fluid[:, -1] < below)


@dataclass(frozen=True)
class SheetMesh:
    """The bottom layer of a sheet body as a mesh over its lattice, as built.

    ``ids``: (n,) particle ids of the bottom layer; ``cells``: index pairs (2D, segments
    between lattice neighbours) or triples (3D, two triangles per lattice square) into
    ``ids``; ``rim``: (n,) True on the lattice's border. The mesh follows the particles
    however far they move or stretch: it is connectivity, not bins.
    """

    ids: np.ndarray
    cells: np.ndarray
    rim: np.ndarray


def sheet_mesh(ids: np.ndarray, x0: np.ndarray, spacing: float) -> SheetMesh:
    """The :class:`SheetMesh` of a sheet from its particles as built.

    ``ids`` (n,) and ``x0`` (n, dim), m: the sheet's particles at t = 0 (last axis up);
    ``spacing``: its lattice spacing l_b, m. The bottom layer is the particles at the
    lowest height; their lattice indices are the rounded in-plane positions / l_b.
    """
    ids, x0 = np.asarray(ids), np.asarray(x0, float)
    d = x0.shape[1]
    bottom = np.flatnonzero(np.isclose(x0[:, -1], x0[:, -1].min(), atol=1e-6 * spacing))
    ij = np.rint((x0[bottom, : d - 1] - x0[bottom, : d - 1].min(axis=0)) / spacing)
    ij = ij.astype(np.int64)
    rim = np.zeros(len(bottom), bool)
    for ax in range(d - 1):
        rim |= (ij[:, ax] == ij[:, ax].min()) | (ij[:, ax] == ij[:, ax].max())
    at = {tuple(k): n for n, k in enumerate(ij)}
    cells = []
    for (i, *rest), a in at.items():
        if d == 2:
            b = at.get((i + 1,))
            if b is not None:
                cells.append((a, b))
            continue
        j = rest[0]
        b, c, e = at.get((i + 1, j)), at.get((i, j + 1)), at.get((i + 1, j + 1))
        if b is not None and c is not None and e is not None:
            cells += [(a, b, e), (a, e, c)]
    width = d if d == 3 else 2
    return SheetMesh(ids[bottom], np.asarray(cells, np.int64).reshape(-1, width), rim)


def below_mesh(x: np.ndarray, verts: np.ndarray, cells: np.ndarray, margin: float = 0.0
               ) -> np.ndarray:
    """Mask of points ``x`` (n, dim), m, more than ``margin`` (m) below a sheet mesh.

    ``verts`` (nv, dim): the mesh's vertex positions now; ``cells``: its segments (2D) or
    triangles (3D). A point is below when a vertical ray up from it (raised by
    ``margin``) crosses the mesh an odd number of times: inside a deep bag the ray leaves
    through the open top (even), beside the bag outside it crosses the bag's wall (odd),
    beyond the sheet's edge it crosses nothing.
    """
    x = np.asarray(x, float)
    out = np.zeros(len(x), bool)
    if not len(x) or not len(cells):
        return out
    d = x.shape[1]
    up = x[:, -1] + margin
    # the rays start a hair off the points, along no lattice direction: a point exactly
    # above a vertex or an edge (fluid and body lattices share their spacing's multiples)
    # would otherwise count its crossing twice
    extent = float(np.ptp(verts[:, : d - 1], axis=0).max()) or 1.0
    x = x.copy()
    x[:, : d - 1] += extent * 1e-9 * np.array([math.pi - 3.0, math.e - 2.0])[: d - 1]
    crossings = np.zeros(len(x), np.int64)
    chunk = max(1, 2_000_000 // max(1, len(cells)))
    for s in range(0, len(x), chunk):
        px, pz = x[s:s + chunk, : d - 1], up[s:s + chunk]
        if d == 2:
            a, b = verts[cells[:, 0]], verts[cells[:, 1]]
            xa, xb = a[:, 0][None], b[:, 0][None]
            p = px[:, :1]
            straddle = ((xa <= p) & (p < xb)) | ((xb <= p) & (p < xa))
            with np.errstate(divide="ignore", invalid="ignore"):
                f = (p - xa) / (xb - xa)
            z = a[:, 1][None] + f * (b[:, 1] - a[:, 1])[None]
            hit = straddle & (z > pz[:, None])
        else:
            a, b, c = (verts[cells[:, k]] for k in range(3))
            det = ((b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1])
                   - (c[:, 0] - a[:, 0]) * (b[:, 1] - a[:, 1]))
            ok = np.abs(det) > 1e-12
            with np.errstate(divide="ignore", invalid="ignore"):
                dx = px[:, 0:1] - a[:, 0][None]
                dy = px[:, 1:2] - a[:, 1][None]
                lb = (dx * (c[:, 1] - a[:, 1])[None] - dy * (c[:, 0] - a[:, 0])[None]) / det
                lc = (dy * (b[:, 0] - a[:, 0])[None] - dx * (b[:, 1] - a[:, 1])[None]) / det
            la = 1.0 - lb - lc
            inside = ok[None] & (la >= 0) & (lb >= 0) & (lc >= 0)
            z = la * a[:, 2][None] + lb * b[:, 2][None] + lc * c[:, 2][None]
            hit = inside & (z > pz[:, None])
        crossings[s:s + chunk] = hit.sum(axis=1)
    return crossings % 2 == 1


@dataclass
class LeakCensus:
    """One frame's leak count against a sheet mesh (:func:`leak_census`).

    ``leaked``: fluid below the mesh by more than the margin, not near the rim;
    ``past_rim``: below it within ``rim_radius`` (in-plane) of a rim particle (what
    slipped between a pinned rim and its wall, reported apart); ``floor_contact``: the
    bottom layer within ``contact`` of the floor, where no fluid can get below it, so a
    count of 0 there says nothing (undecidable).
    """

    leaked: np.ndarray
    past_rim: np.ndarray
    floor_contact: bool
    clearance: float


def leak_census(x_fluid: np.ndarray, mesh: SheetMesh, x_of_id, floor: float,
                margin: float, contact: float, rim_radius: float) -> LeakCensus:
    """Which fluid particles (``x_fluid`` (n, dim), m) have got below a sheet.

    ``x_of_id(ids)`` gives the current positions of the mesh's particles; ``floor``:
    the height of the domain's floor (m); ``margin``, ``contact``, ``rim_radius`` in m
    (:class:`LeakCensus`).
    """
    verts = np.asarray(x_of_id(mesh.ids), float)
    x_fluid = np.asarray(x_fluid, float)
    below = below_mesh(x_fluid, verts, mesh.cells, margin)
    near = np.zeros(len(x_fluid), bool)
    if below.any() and mesh.rim.any():
        from scipy.spatial import cKDTree

        d = x_fluid.shape[1]
        dist, _ = cKDTree(verts[mesh.rim, : d - 1]).query(x_fluid[below, : d - 1])
        near[np.flatnonzero(below)[dist <= rim_radius]] = True
    clearance = float(verts[:, -1].min() - floor)
    return LeakCensus(below & ~near, below & near, bool(clearance < contact), clearance)


class SheetLeakCounter:
    """Leaks through a sheet body, frame after frame (:func:`leak_census` with memory).

    Built from the first frame (the sheet as built): ``ids`` (n,), ``phase`` (n,) and
    ``x`` (n, dim) of every particle, the sheet's ``phase`` and lattice ``spacing`` (m).
    :meth:`count` takes each later frame in order and returns the fluid ids below the
    sheet (``leaked``: through it; ``past_rim``: within ``rim_radius`` of its rim when
    first seen below, so slipped between rim and wall) and whether it touches the floor.
    """

    def __init__(self, ids, phase, x, sheet_phase: int, spacing: float, floor: float,
                 margin: float, contact: float, rim_radius: float):
        on = np.asarray(phase) == sheet_phase
        self.mesh = sheet_mesh(np.asarray(ids)[on], np.asarray(x, float)[on], spacing)
        self.floor, self.margin, self.contact, self.rim_radius = (floor, margin, contact,
                                                                  rim_radius)
        self.seen: set[int] = set()
        self.at_rim: set[int] = set()

    def count(self, ids, phase, x) -> tuple[np.ndarray, np.ndarray, bool]:
        """(leaked ids, past-rim ids, floor contact) of one frame."""
        ids, x = np.asarray(ids), np.asarray(x, float)
        row = np.full(int(ids.max()) + 1, -1)
        row[ids] = np.arange(len(ids))
        fluid = np.asarray(phase) == 0
        c = leak_census(x[fluid], self.mesh, lambda q: x[row[q]], self.floor, self.margin,
                        self.contact, self.rim_radius)
        below = ids[fluid][c.leaked | c.past_rim]
        fresh = set(below.tolist()) - self.seen
        self.at_rim |= fresh & set(ids[fluid][c.past_rim].tolist())
        self.seen |= fresh
        rim = np.isin(below, np.fromiter(self.at_rim, np.int64, len(self.at_rim)))
        return below[~rim], below[rim], c.floor_contact


def clustered_front(x: np.ndarray, radius: float, neighbours: int = 3) -> float:
    """The largest x[:, 0] among points ``x`` (n, dim) with at least ``neighbours`` others
    within ``radius``: the furthest particle that is part of the fluid, not a droplet
    ahead of it (the largest x[:, 0] if none has).
    """
    from scipy.spatial import cKDTree

    x = np.asarray(x, dtype=float)
    counts = cKDTree(x).query_ball_point(x, radius, return_length=True) - 1
    keep = counts >= neighbours
    return float(x[keep, 0].max()) if keep.any() else float(x[:, 0].max())
