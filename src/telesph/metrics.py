"""Named metrics of a run's state (for validation, paper figures and sweeps)."""

from __future__ import annotations

import numpy as np
from scipy import ndimage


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
    """Mask of fluid particles on the far (lower) side of a horizontal sheet or bag.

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
