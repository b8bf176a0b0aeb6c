"""A scene: everything a run needs, as plain dataclasses (SI units).

Build one in code (``Scene(dim=2, domain=Domain(...), fluid=[FluidBlock(...)])``)
or, later, load it from TOML. Each field's comment gives its unit and allowed
values; :meth:`Scene.check` refuses values the solver cannot use.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from .fluid import DENSITY_MODES, EOS_MODES, PRESSURE_FORMS
from .kernels import FAMILIES
from .walls import WALL_MODELS


class SceneError(ValueError):
    """A scene value the solver cannot use; names the key path and what is allowed."""

    def __init__(self, key: str, value, allowed: str, source: str | None = None):
        self.key, self.value, self.allowed, self.source = key, value, allowed, source
        where = f"{source}: " if source else ""
        super().__init__(f"{where}{key} = {value!r}: {allowed}")


@dataclass
class Domain:
    """The simulation box [lo, hi] (m); walls, if any, lie on its faces."""

    lo: tuple[float, ...]
    hi: tuple[float, ...]


@dataclass
class Walls:
    """Wall model on the faces of the domain box."""

    model: str = "clamp"  # clamp | free_slip | particles | none
    layers: int = 0  # wall-particle layers; 0: enough to cover the kernel support
    volume: str = "lattice"  # wall-particle volume: lattice | akinci
    viscosity: bool = True  # wall particles enter the viscosity sum (no-slip)


@dataclass
class Material:
    """The fluid's material and equation of state."""

    rest_density: float = 1000.0  # rho0, kg/m^3
    viscosity: float = 0.0  # kinematic nu, m^2/s (mu = nu rho0)
    sound_speed: float = 0.0  # c, m/s; 0: 10 sqrt(2 |g| H), H the tallest block
    eos: str = "linear"  # linear (k_press = c^2) | tait (gamma)
    gamma: float = 7.0  # Tait exponent
    clamp_negative: bool = True  # p >= 0
    mass: str = "lattice"  # lattice: the initial lattice sits at rho0 | spacing: rho0 l^d


@dataclass
class FluidBlock:
    """A box [lo, hi] (m) filled with fluid particles on a lattice of ``spacing`` (m)."""

    lo: tuple[float, ...]
    hi: tuple[float, ...]
    spacing: float
    velocity: tuple[float, ...] | None = None  # m/s, default at rest


@dataclass
class Solver:
    """Discretisation and time stepping."""

    kernel: str = "muller"  # muller | cubic_spline
    support_ratio: float = 1.5  # h / l (the paper: 1.5)
    pressure_force: str = "consistent"  # paper | consistent
    density: str = "mass"  # mass | volume
    dt: float = 0.0  # s; 0: adaptive from the CFL estimate
    cfl: float = 0.4  # Courant factor of the sound-speed limit
    precision: str = "float64"  # float64 | float32
    threads: int = 0  # 0: all cores
    serial: bool = False  # run the serial variant of every kernel
    sort_every: int = 1  # reorder particles in memory by cell every N steps


@dataclass
class Scene:
    """A whole scene. ``gravity`` has ``dim`` components (m/s^2)."""

    dim: int
    domain: Domain
    fluid: list[FluidBlock] = field(default_factory=list)
    gravity: tuple[float, ...] | None = None
    walls: Walls = field(default_factory=Walls)
    material: Material = field(default_factory=Material)
    solver: Solver = field(default_factory=Solver)
    name: str = "scene"

    def gravity_vector(self) -> tuple[float, ...]:
        """Gravity with ``dim`` components; default -9.81 m/s^2 along the last axis."""
        if self.gravity is None:
            return tuple([0.0] * (self.dim - 1) + [-9.81])
        return tuple(float(g) for g in self.gravity)

    @property
    def spacing(self) -> float:
        """The fluid spacing l (m) that sets the support radius: the smallest block's."""
        return min(b.spacing for b in self.fluid)

    @property
    def support(self) -> float:
        """Kernel support radius h = support_ratio * l (m)."""
        return self.solver.support_ratio * self.spacing

    def sound_speed(self) -> float:
        """The sound speed c (m/s), given or derived from the tallest block under gravity."""
        c = self.material.sound_speed
        if c > 0:
            return c
        g = math.sqrt(sum(x * x for x in self.gravity_vector()))
        height = max(b.hi[-1] - b.lo[-1] for b in self.fluid)
        speed = max([math.sqrt(sum(u * u for u in b.velocity)) if b.velocity else 0.0
                     for b in self.fluid])
        c = 10.0 * max(math.sqrt(2.0 * g * height), speed)
        if not c > 0:
            raise SceneError("material.sound_speed", 0.0,
                             "cannot be derived without gravity or block velocity; give c > 0")
        return c

    def check(self) -> None:
        """Raise :class:`SceneError` on the first value the solver cannot use."""
        d = self.dim
        if d not in (2, 3):
            raise SceneError("dim", d, "allowed 2 or 3")
        for key in ("lo", "hi"):
            val = getattr(self.domain, key)
            if len(val) != d or not all(math.isfinite(x) for x in val):
                raise SceneError(f"domain.{key}", val, f"{d} finite numbers")
        if not all(h > lo for lo, h in zip(self.domain.lo, self.domain.hi, strict=True)):
            raise SceneError("domain.hi", self.domain.hi, "every component > domain.lo")
        if len(self.gravity_vector()) != d:
            raise SceneError("gravity", self.gravity, f"{d} numbers")
        if not self.fluid:
            raise SceneError("fluid", [], "at least one fluid block")
        for i, b in enumerate(self.fluid):
            if not (b.spacing > 0 and math.isfinite(b.spacing)):
                raise SceneError(f"fluid[{i}].spacing", b.spacing, "a finite number > 0 (m)")
            for key in ("lo", "hi"):
                val = getattr(b, key)
                if len(val) != d:
                    raise SceneError(f"fluid[{i}].{key}", val, f"{d} numbers")
            if b.velocity is not None and len(b.velocity) != d:
                raise SceneError(f"fluid[{i}].velocity", b.velocity, f"{d} numbers")
        choices = [
            ("walls.model", self.walls.model, WALL_MODELS),
            ("walls.volume", self.walls.volume, ("lattice", "akinci")),
            ("material.eos", self.material.eos, tuple(EOS_MODES)),
            ("material.mass", self.material.mass, ("lattice", "spacing")),
            ("solver.kernel", self.solver.kernel, tuple(FAMILIES)),
            ("solver.pressure_force", self.solver.pressure_force, tuple(PRESSURE_FORMS)),
            ("solver.density", self.solver.density, tuple(DENSITY_MODES)),
            ("solver.precision", self.solver.precision, ("float64", "float32")),
        ]
        for key, val, allowed in choices:
            if val not in allowed:
                raise SceneError(key, val, "allowed " + ", ".join(allowed))
        positive = [
            ("material.rest_density", self.material.rest_density),
            ("solver.support_ratio", self.solver.support_ratio),
            ("solver.cfl", self.solver.cfl),
            ("material.gamma", self.material.gamma),
        ]
        for key, val in positive:
            if not (val > 0 and math.isfinite(val)):
                raise SceneError(key, val, "a finite number > 0")
        nonneg = [
            ("material.viscosity", self.material.viscosity),
            ("material.sound_speed", self.material.sound_speed),
            ("solver.dt", self.solver.dt),
        ]
        for key, val in nonneg:
            if not (val >= 0 and math.isfinite(val)):
                raise SceneError(key, val, "a finite number >= 0")
        if self.solver.sort_every < 1:
            raise SceneError("solver.sort_every", self.solver.sort_every, "an integer >= 1")
        if self.solver.threads < 0:
            raise SceneError("solver.threads", self.solver.threads, "an integer >= 0 (0: all)")
        if self.walls.layers < 0:
            raise SceneError("walls.layers", self.walls.layers, "an integer >= 0 (0: auto)")
