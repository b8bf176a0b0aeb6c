"""A scene's geometry: the particle positions (m) of fluid blocks, bodies and walls.

Every position function returns an (k, dim) float64 array. Fluid blocks and
the lattice shapes (box, sphere, sheet) sit on a regular lattice of their
spacing; shells and caps put each layer on a sphere (3D: Fibonacci points)
or circle (2D) of its own radius, at about the body spacing; wall particles
continue the fluid lattice outside the box. :func:`geometry` makes a
scene's fluid and body positions once, for the checks and the build alike.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from .scene import Body, Scene

BODY_SHAPES = ("box", "sphere", "shell", "cap", "sheet", "points")  # body_positions
PIN_MODES = ("none", "rim", "region")  # body_pinned


def floor_or_inf(x: float) -> float:
    """floor(x) as a float, inf for an infinite or NaN x (no OverflowError)."""
    return float(math.floor(x)) if math.isfinite(x) else math.inf


def axis_counts(lo, hi, spacing: float) -> list[float]:
    """Lattice sites per axis of the box [lo, hi] (as :func:`lattice_points` makes)."""
    return [max(floor_or_inf((b - a) / spacing + 1e-9), 0.0)
            for a, b in zip(lo, hi, strict=True)]


def lattice_points(lo, hi, spacing: float) -> np.ndarray:
    """Sites lo + (k + 1/2) spacing inside the box [lo, hi]; (k, dim) m."""
    axes = [a + (np.arange(int(count)) + 0.5) * spacing
            for a, count in zip(lo, axis_counts(lo, hi, spacing), strict=True)]
    grids = np.meshgrid(*axes, indexing="ij")
    return np.stack([g.ravel() for g in grids], axis=1)


def box(lo, hi, spacing: float) -> np.ndarray:
    """Lattice sites lo + (k + 1/2) spacing inside the box [lo, hi]."""
    return lattice_points(lo, hi, spacing)


def sphere(center, radius: float, spacing: float) -> np.ndarray:
    """Lattice sites (cubic, centred on ``center``) within ``radius``."""
    c = np.asarray(center, float)
    n = int(math.floor(radius / spacing))
    ax = np.arange(-n, n + 1) * spacing
    pts = np.stack([g.ravel() for g in np.meshgrid(*([ax] * len(c)), indexing="ij")], axis=1)
    return c + pts[np.linalg.norm(pts, axis=1) <= radius + 1e-9 * spacing]


def _ring(radius: float, spacing: float, dim: int) -> np.ndarray:
    """Points about ``spacing`` apart on a circle (2D) or sphere (3D) of ``radius`` at 0."""
    if dim == 2:
        n = max(int(round(2 * math.pi * radius / spacing)), 1)
        a = 2 * math.pi * (np.arange(n) + 0.5) / n
        return radius * np.stack([np.cos(a), np.sin(a)], axis=1)
    n = max(int(round(4 * math.pi * radius**2 / spacing**2)), 1)
    k = np.arange(n) + 0.5
    z = 1 - 2 * k / n
    phi = math.pi * (1 + math.sqrt(5)) * k
    r = np.sqrt(1 - z * z)
    return radius * np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=1)


def shell(center, radius: float, layers: int, spacing: float, dim: int,
          cap_angle: float = 180.0) -> np.ndarray:
    """A spherical shell ``layers`` thick inward from ``radius``, optionally a cap.

    A cap keeps the points within ``cap_angle`` degrees of the upward pole
    (the last axis), so a cap of 90 degrees is a dome open downwards.
    """
    c = np.asarray(center, float)
    out = []
    for k in range(layers):
        r = radius - k * spacing
        if r <= 0:
            break
        pts = _ring(r, spacing, dim)
        if cap_angle < 180.0:
            cosang = pts[:, -1] / r
            pts = pts[cosang >= math.cos(math.radians(cap_angle)) - 1e-12]
        out.append(pts)
    return c + np.concatenate(out) if out else np.zeros((0, dim))


def sheet(center, size, layers: int, spacing: float) -> np.ndarray:
    """A horizontal sheet: extent ``size[:-1]`` around ``center``, ``layers`` thick downward."""
    c = np.asarray(center, float)
    d = len(c)
    axes = []
    for ax in range(d - 1):
        n = max(int(math.floor(size[ax] / spacing + 1e-9)) + 1, 1)
        axes.append(c[ax] + (np.arange(n) - (n - 1) / 2) * spacing)
    axes.append(c[-1] - np.arange(layers) * spacing)
    return np.stack([g.ravel() for g in np.meshgrid(*axes, indexing="ij")], axis=1)


def sheet_rim(x: np.ndarray, center, size, spacing: float) -> np.ndarray:
    """Mask of sheet particles within half a spacing of the sheet's in-plane edge."""
    c = np.asarray(center, float)
    rim = np.zeros(len(x), bool)
    for ax in range(x.shape[1] - 1):
        half = np.abs(x[:, ax] - c[ax]).max()
        rim |= np.abs(x[:, ax] - c[ax]) > half - 0.5 * spacing
    return rim


def cap_rim(x: np.ndarray, center, spacing: float) -> np.ndarray:
    """Mask of cap particles within one spacing (along the surface) of the cap's margin."""
    rel = x - np.asarray(center, float)
    r = np.linalg.norm(rel, axis=1)
    angle = np.arccos(np.clip(rel[:, -1] / np.maximum(r, 1e-300), -1, 1))
    return r * (angle.max() - angle) < spacing


def body_positions(body: Body, dim: int) -> np.ndarray:
    """Initial particle positions (k, dim) of one body, m."""
    if body.shape == "box":
        return box(body.lo, body.hi, body.spacing)
    if body.shape == "sphere":
        return sphere(body.center, body.radius, body.spacing)
    if body.shape in ("shell", "cap"):
        angle = body.cap_angle if body.shape == "cap" else 180.0
        return shell(body.center, body.radius, body.layers, body.spacing, dim, angle)
    if body.shape == "sheet":
        return sheet(body.center, body.size, body.layers, body.spacing)
    return from_file(body.file, dim)


def body_pinned(body: Body, x: np.ndarray) -> np.ndarray:
    """Mask of the body's pinned particles."""
    if body.pin == "rim":
        if body.shape == "sheet":
            return sheet_rim(x, body.center, body.size, body.spacing)
        return cap_rim(x, body.center, body.spacing)
    if body.pin == "region":
        lo, hi = np.asarray(body.pin_lo), np.asarray(body.pin_hi)
        return np.all((x >= lo) & (x <= hi), axis=1)
    return np.zeros(len(x), bool)


def wall_layers(scene: Scene) -> int:
    """Wall-particle layers: as given, or enough to cover the kernel support."""
    if scene.walls.layers > 0:
        return scene.walls.layers
    return int(math.ceil(scene.support / scene.spacing - 1e-9))


def wall_particle_positions(lo, hi, spacing: float, layers: int, dim: int) -> np.ndarray:
    """Sites of ``layers`` lattice layers outside every face of the box [lo, hi].

    Along each axis the sites are lo + (k + 1/2) spacing inside and
    lo - (j + 1/2) spacing, hi + (j + 1/2) spacing outside, so each wall
    continues the fluid lattice that fills the box from that wall. Edges and
    corners are filled. Returns an (k, dim) array, m.
    """
    lo = np.asarray(lo, float)[:dim]
    hi = np.asarray(hi, float)[:dim]
    axes = []
    for ax in range(dim):
        count = int(np.floor((hi[ax] - lo[ax]) / spacing + 1e-9))
        outer = (np.arange(layers) + 0.5) * spacing
        inner = lo[ax] + (np.arange(count) + 0.5) * spacing
        axes.append(np.concatenate([lo[ax] - outer[::-1], inner, hi[ax] + outer]))
    grids = np.meshgrid(*axes, indexing="ij")
    pts = np.stack([g.ravel() for g in grids], axis=1)
    inside = np.all((pts > lo) & (pts < hi), axis=1)
    return pts[~inside]


@dataclass
class Geometry:
    """A scene's fluid and body positions before carving, each (k, dim) m."""

    fluid: list[np.ndarray]  # one per [[fluid]] block
    body: list[np.ndarray]  # one per [[body]]


class MeshFileError(ValueError):
    """A mesh file that gives no usable points (the message says why)."""


def from_file(path: str, dim: int) -> np.ndarray:
    """The points of a mesh file (any format meshio reads), first ``dim`` coordinates.

    Raises :class:`MeshFileError` for a file meshio cannot read (meshio raises
    several kinds of error, prints, or calls ``sys.exit``), one without
    ``dim`` coordinates per point, or with a non-finite coordinate.
    """
    import contextlib
    import io

    import meshio

    said = io.StringIO()
    try:
        with contextlib.redirect_stdout(said), contextlib.redirect_stderr(said):
            mesh = meshio.read(path)
        pts = np.asarray(mesh.points, dtype=float)
    except (Exception, SystemExit) as err:  # noqa: BLE001 (meshio's errors are of many kinds)
        detail = " ".join(said.getvalue().split()) or f"{type(err).__name__}: {err}"
        raise MeshFileError(f"meshio could not read it ({detail})") from None
    if pts.ndim != 2 or pts.shape[1] < dim:
        raise MeshFileError(f"its points have shape {pts.shape}: {dim} coordinates each are "
                            "needed")
    pts = np.ascontiguousarray(pts[:, :dim])
    bad = ~np.isfinite(pts).all(axis=1)
    if bad.any():
        raise MeshFileError(f"{int(bad.sum())} point(s) have a non-finite coordinate (first: "
                            f"point {int(np.flatnonzero(bad)[0])})")
    return pts
