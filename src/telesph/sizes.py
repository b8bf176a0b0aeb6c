"""How big a scene is, computed before anything is allocated.

Particle counts of the fluid blocks, bodies, wall layers and taps, the
bucket grid's cells and the temporary arrays of the build, from the scene's
numbers alone (no lattice is built), and a memory estimate checked against
this machine's memory: a scene that cannot fit is refused with the numbers
(``solver.max_memory`` raises the limit knowingly), and one the code cannot
index (int32 neighbour lists) is refused whatever the limit.
"""

from __future__ import annotations

import math
import os
from dataclasses import MISSING, dataclass, field

from .grid import MAX_CELLS, cells_over
from .scene import Body, Scene, SceneError
from .shapes import axis_counts
from .shapes import floor_or_inf as _floor

MAX_PARTICLES = 2**31 - 1  # neighbour lists hold int32 particle indices
SHARE_OF_MACHINE = 0.8  # default limit: this share of the machine's memory
GIB = 1024.0**3


@dataclass
class SceneSize:
    """Counts (particles) and bytes of a scene, by the key that sets each part."""

    particles: dict[str, float] = field(default_factory=dict)  # key -> particle count
    temporary: dict[str, float] = field(default_factory=dict)  # key -> peak build bytes
    cells: float = 0.0
    bytes_per_particle: float = 0.0

    @property
    def total_particles(self) -> float:
        return sum(self.particles.values())

    @property
    def bytes(self) -> float:
        """Estimated peak memory (B): the particle state and lists, the grid, the largest
        temporary array of the build."""
        steady = self.total_particles * self.bytes_per_particle + 9.0 * self.cells
        return steady + max(self.temporary.values(), default=0.0)

    def largest(self) -> str:
        """The key whose part costs the most memory."""
        costs = {k: n * self.bytes_per_particle for k, n in self.particles.items()}
        for k, b in self.temporary.items():
            costs[k] = max(costs.get(k, 0.0), b)
        costs["domain"] = costs.get("domain", 0.0) + 9.0 * self.cells
        return max(costs, key=costs.get)


def power_or_inf(base: float, exponent: int) -> float:
    """base ** exponent, inf where it overflows (float ** int raises OverflowError)."""
    try:
        return float(base) ** exponent
    except OverflowError:
        return math.inf


def _prod(values) -> float:
    out = 1.0
    for v in values:
        out *= float(v)
    return out


def body_count(body: Body, dim: int) -> tuple[float, float]:
    """Particles of one body and the sites its shape function builds first (an upper
    bound where the shape is cut from a lattice); 0 for keys not given (checked later)."""
    s = body.spacing
    if body.shape == "box" and body.lo is not None and body.hi is not None:
        n = _prod(axis_counts(body.lo, body.hi, s))
        return n, n
    if body.shape == "sphere":
        sites = power_or_inf(2.0 * _floor(body.radius / s) + 1.0, dim)
        return sites, sites
    if body.shape in ("shell", "cap"):
        n = 0.0
        for k in range(body.layers):
            r = body.radius - k * s
            if r <= 0:
                break
            ring = 2 * math.pi * r / s if dim == 2 else 4 * math.pi * power_or_inf(r / s, 2)
            n += max(ring, 1.0)
        return n, n
    if body.shape == "sheet" and body.size is not None:
        n = _prod(_floor(body.size[ax] / s + 1e-9) + 1 for ax in range(dim - 1))
        return n * body.layers, n * body.layers
    return 0.0, 0.0


def lattice_sum_sites(h: float, spacing: float, dim: int) -> float:
    """Points of the lattice sum of a body's rest density (:func:`kernels.lattice_sum`)."""
    return power_or_inf(2.0 * (-_floor(-h / spacing) + 1) + 1.0, dim)


def wall_count(scene: Scene, layers: int) -> tuple[float, float]:
    """Wall particles and the sites of the padded lattice they are cut from."""
    counts = axis_counts(scene.domain.lo, scene.domain.hi, scene.spacing)
    padded = _prod(c + 2 * layers for c in counts)
    if not math.isfinite(padded):
        return math.inf, math.inf
    return padded - _prod(counts), padded


def tap_count(scene: Scene) -> dict[str, float]:
    """Particles each tap emits over its window (an upper bound: a square nozzle)."""
    l = scene.spacing
    out = {}
    for i, t in enumerate(scene.tap):
        sites = power_or_inf(2.0 * _floor(t.radius / l) + 1.0, scene.dim - 1)
        speed = math.sqrt(sum(u * u for u in t.velocity))
        layers = speed * max(t.end - t.start, 0.0) / l + 1.0
        out[f"tap[{i}]"] = sites * layers
    return out


def grid_cells(scene: Scene) -> float:
    """Cells of the bucket grid over the domain (capped as the grid caps them)."""
    h = scene.support
    margin = 2.0 * h  # the solver's grid: the domain +- 2 h, cells of (1 + skin) h / 2
    lo = [a - margin for a in scene.domain.lo]
    hi = [b + margin for b in scene.domain.hi]
    cells = cells_over(scene.dim, h * (1.0 + scene.solver.skin) / 2.0, lo, hi)
    return min(cells, float(MAX_CELLS))


def bytes_per_particle(scene: Scene) -> float:
    """Memory per particle (B): the fields twice (a spare buffer for the memory sort),
    bucket and list bookkeeping, and about 10 B per neighbour (the list and its rows)."""
    width = 4 if scene.solver.precision == "float32" else 8
    fields = 4 * 3 * width + 10 * width + 13
    reach = scene.solver.support_ratio * (1.0 + scene.solver.skin)
    neighbours = math.pi * reach**2 if scene.dim == 2 else 4.0 / 3.0 * math.pi * reach**3
    return 2 * fields + 64 + 10.0 * neighbours + 100


def estimate(scene: Scene, wall_layers: int) -> SceneSize:
    """The size of a scene whose keys passed their own checks (finite, in range)."""
    d = scene.dim
    size = SceneSize(bytes_per_particle=bytes_per_particle(scene), cells=grid_cells(scene))
    for i, b in enumerate(scene.fluid):
        n = _prod(axis_counts(b.lo, b.hi, b.spacing))
        size.particles[f"fluid[{i}].spacing"] = n
        size.temporary[f"fluid[{i}].spacing"] = 2.0 * n * d * 8
    for i, b in enumerate(scene.body):
        n, sites = body_count(b, d)
        key = f"body[{i}].spacing"
        size.particles[key] = n
        lattice = lattice_sum_sites(scene.support, b.spacing, d) * (d + 3) * 8
        size.temporary[key] = max(2.0 * sites * d * 8, lattice)
    if scene.walls.model == "particles":
        n, padded = wall_count(scene, wall_layers)
        size.particles["domain"] = n
        size.temporary["domain"] = 2.0 * padded * d * 8 + padded
    size.particles.update(tap_count(scene))
    return size


def machine_memory() -> float:
    """Bytes this process may use: physical memory, or less under a cgroup or RLIMIT_AS."""
    limits = []
    try:
        limits.append(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
    except (ValueError, OSError, AttributeError):
        pass
    try:
        text = open("/sys/fs/cgroup/memory.max").read().strip()
        if text.isdigit():
            limits.append(int(text))
    except OSError:
        pass
    try:
        import resource

        soft = resource.getrlimit(resource.RLIMIT_AS)[0]
        if soft != resource.RLIM_INFINITY and soft > 0:
            limits.append(soft)
    except (ImportError, ValueError, OSError):
        pass
    return float(min(limits)) if limits else math.inf


def check(scene: Scene, wall_layers: int) -> SceneSize:
    """Refuse a scene too large to index or to fit in memory; returns its size."""
    size = estimate(scene, wall_layers)
    n = size.total_particles
    parts = ", ".join(f"{k} {v:.3g}" for k, v in size.particles.items() if v)
    if n > MAX_PARTICLES:
        key = max(size.particles, key=size.particles.get)
        raise SceneError(key, _value(scene, key), f"the scene would hold about {n:.3g} "
                         f"particles ({parts}): at most {MAX_PARTICLES} (int32 neighbour "
                         "lists); coarsen the spacing or shrink the region")
    given = scene.solver.max_memory
    limit = given * GIB if given > 0 else SHARE_OF_MACHINE * machine_memory()
    if size.bytes > limit:
        key = size.largest()
        where = ("solver.max_memory" if given > 0 else
                 f"{SHARE_OF_MACHINE:.0%} of this machine's {machine_memory() / GIB:.3g} GiB")
        raise SceneError(key, _value(scene, key), f"the scene would need about "
                         f"{size.bytes / GIB:.3g} GiB ({n:.3g} particles: {parts}; "
                         f"{size.cells:.3g} grid cells), above the limit of {limit / GIB:.3g} "
                         f"GiB ({where}): coarsen the spacing or shrink the region, or raise "
                         "solver.max_memory (GiB) to allow more")
    return size


def _value(scene: Scene, key: str):
    """The scene's value at a size key (for the error message)."""
    if key == "domain":
        return [list(scene.domain.lo), list(scene.domain.hi)]
    head, _, attr = key.partition(".")
    name, index = head.rstrip("]").split("[")
    item = getattr(scene, name)[int(index)]
    return getattr(item, attr) if attr else MISSING
