"""Named metrics of one run directory, the columns of a sweep's table.

A metric is a function ``(run: RunData) -> dict[str, float]``: it reads the
run directory (diagnostics, run.json, frames) and returns named scalars. It
works on diverged runs too (on the frames written before the divergence).
A metric that does not apply to a scene returns NaN (an empty cell), never a
made-up number. Add one to :data:`METRICS`, or pass your own to
:func:`telesph.sweep.run_sweep`.

Per frame it also gathers the series a sweep plots over time
(:meth:`RunData.series`): the leaked-particle count and each body's centre
of mass height.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import scenefile
from .metrics import SheetLeakCounter
from .rundir import Frame, diagnostics, frames, run_info
from .scene import Scene

LEAK_MARGIN = 0.5  # a leak is this many fluid spacings below the sheet's bottom layer


@dataclass
class RunData:
    """A run directory opened for metrics; frames are read once, on first use."""

    path: Path
    scene: Scene
    info: dict
    diag: dict[str, np.ndarray]
    _frames: list[Frame] | None = field(default=None, repr=False)
    _series: dict[str, np.ndarray] | None = field(default=None, repr=False)

    @classmethod
    def open(cls, path: Path) -> RunData:
        """Read ``scene.toml``, ``run.json`` and ``diagnostics.csv`` of a run directory."""
        path = Path(path)
        scene = scenefile.load(str(path / "scene.toml"))
        return cls(path, scene, run_info(path), diagnostics(path))

    @property
    def frames(self) -> list[Frame]:
        if self._frames is None:
            self._frames = list(frames(self.path))
        return self._frames

    def series(self) -> dict[str, np.ndarray]:
        """Per frame: ``t`` (s), ``leaked`` (count; NaN without a sheet body or without the
        ``id`` frame field, which the counter follows the sheet by), ``on_floor``
        (1 where a sheet lies within a fluid spacing of the floor, where nothing can get
        below it: a count of 0 there says nothing) and
        ``body{k}_com_z`` (m, height of body k's centre of mass; body particles of
        one body have equal masses, so it is their mean height)."""
        if self._series is None:
            cols: dict[str, list[float]] = {"t": [], "leaked": [], "on_floor": []}
            nbodies = len(self.scene.body)
            for k in range(1, nbodies + 1):
                cols[f"body{k}_com_z"] = []
            sheets = [k + 1 for k, b in enumerate(self.scene.body) if b.shape == "sheet"]
            l = self.scene.spacing
            up = self.scene.dim - 1
            counters = None
            for fr in self.frames:
                x = fr.points[:, : self.scene.dim]
                ph = np.asarray(fr.phase)
                cols["t"].append(fr.t)
                if sheets and (ph == 0).any() and "id" in fr.fields:
                    if counters is None:  # the first frame: the sheets as built
                        counters = [SheetLeakCounter(
                            fr.fields["id"], ph, x, k, self.scene.body[k - 1].spacing,
                            float(self.scene.domain.lo[-1]), LEAK_MARGIN * l, l, l)
                            for k in sheets]
                    counts = [c.count(fr.fields["id"], ph, x) for c in counters]
                    cols["leaked"].append(float(sum(len(a) + len(b) for a, b, _ in counts)))
                    cols["on_floor"].append(float(any(f for _, _, f in counts)))
                else:
                    cols["leaked"].append(math.nan)
                    cols["on_floor"].append(math.nan)
                for k in range(1, nbodies + 1):
                    mine = ph == k
                    cols[f"body{k}_com_z"].append(float(x[mine, up].mean()) if mine.any()
                                                  else math.nan)
            self._series = {k: np.asarray(v, float) for k, v in cols.items()}
        return self._series


def _nan_stat(fn, values: np.ndarray) -> float:
    values = np.asarray(values, float)
    values = values[np.isfinite(values)]
    return float(fn(values)) if values.size else math.nan


def leaks(run: RunData) -> dict[str, float]:
    """Leaked fluid particles (below a sheet body, see :mod:`telesph.metrics`): final, peak
    count, peak as a fraction of the fluid, the first frame time with a leak and the first
    with a sheet on the floor (s; NaN: never; on the floor no leak can show). NaN for
    scenes without a sheet body."""
    s = run.series()
    n_fluid = run.info.get("particles", {}).get("fluid") or 0
    leaked = s["leaked"]
    peak = _nan_stat(np.max, leaked)
    hit = np.flatnonzero(np.nan_to_num(leaked) > 0)
    floor = np.flatnonzero(np.nan_to_num(s["on_floor"]) > 0)
    final = float(leaked[-1]) if leaked.size else math.nan
    return {"leaked_final": final, "leaked_peak": peak,
            "leaked_peak_fraction": peak / n_fluid if n_fluid else math.nan,
            "t_first_leak": float(s["t"][hit[0]]) if hit.size else math.nan,
            "t_on_floor": float(s["t"][floor[0]]) if floor.size else math.nan}


def body_height(run: RunData) -> dict[str, float]:
    """Each body's centre-of-mass height, m: at the last frame, its lowest and its highest."""
    s = run.series()
    out = {}
    for name, z in s.items():
        if name.endswith("_com_z"):
            stem = name[: -len("_com_z")]
            out[f"{stem}_com_z_final"] = float(z[-1]) if z.size else math.nan
            out[f"{stem}_com_z_min"] = _nan_stat(np.min, z)
            out[f"{stem}_com_z_max"] = _nan_stat(np.max, z)
    return out


def energy(run: RunData) -> dict[str, float]:
    """Energies from diagnostics.csv, J (J/m in 2D): final kinetic, peak kinetic, final
    total (kinetic + potential + spring) and its change from the first row."""
    d = run.diag
    if not d.get("kinetic", np.empty(0)).size:
        return {k: math.nan for k in ("kinetic_final", "kinetic_peak", "energy_final",
                                      "energy_change")}
    total = d["kinetic"] + d["potential"] + d["spring"]
    return {"kinetic_final": float(d["kinetic"][-1]), "kinetic_peak": float(d["kinetic"].max()),
            "energy_final": float(total[-1]), "energy_change": float(total[-1] - total[0])}


def density_error(run: RunData) -> dict[str, float]:
    """Fluid density error |rho / rho0 - 1| from diagnostics.csv: the largest over the run of
    the per-row maximum, and the final mean."""
    d = run.diag
    mx, mean = d.get("max_density_error"), d.get("mean_density_error")
    if mx is None or not mx.size:
        return {"max_density_error_peak": math.nan, "mean_density_error_final": math.nan}
    return {"max_density_error_peak": float(mx.max()),
            "mean_density_error_final": float(mean[-1])}


def cost(run: RunData) -> dict[str, float]:
    """Wall time of the stepping (s), steps, fluid particles and fluid particle-steps per s."""
    i = run.info
    rate = i.get("fluid_particle_steps_per_s")
    return {"wall_s": float(i.get("wall_s") or math.nan), "steps": float(i.get("steps", 0)),
            "fluid_particles": float(i.get("particles", {}).get("fluid", 0)),
            "particle_steps_per_s": float(rate) if rate is not None else math.nan,
            "t_reached": float(i.get("t", math.nan))}


def state(run: RunData) -> dict[str, float]:
    """Whether the run left a finite state (1) or not (0): every diagnostics row, and the
    positions and velocities of its newest checkpoint (``last_good.npz`` after a divergence)."""
    diag_ok = all(np.isfinite(col).all() for col in run.diag.values())
    ckpt = run.path / "checkpoints"
    newest = sorted(ckpt.glob("step_*.npz"))
    if run.info.get("status") == "diverged" and (ckpt / "last_good.npz").exists():
        newest = [ckpt / "last_good.npz"]
    state_ok = math.nan
    if newest:
        with np.load(newest[-1]) as data:
            state_ok = float(np.isfinite(data["particles/x"]).all()
                             and np.isfinite(data["particles/v"]).all())
    return {"finite_diagnostics": float(diag_ok), "finite_state": state_ok}


Metric = Callable[[RunData], dict[str, float]]

METRICS: dict[str, Metric] = {
    "leaks": leaks,
    "body_height": body_height,
    "energy": energy,
    "density_error": density_error,
    "cost": cost,
    "state": state,
}
