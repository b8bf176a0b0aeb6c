"""Scene files in TOML: loading, ``--set`` overrides, validation and the resolved dump.

A scene file mirrors the dataclasses of :mod:`telesph.scene`: top-level keys
``name``, ``dim``, ``gravity``; tables ``[domain]``, ``[walls]``,
``[material]``, ``[solver]``, ``[output]``; an array of tables ``[[fluid]]``.
A top-level ``profile`` (``"paper"``) fills the keys that profile fixes where
the file and the overrides do not set them (:mod:`telesph.profiles`).
Every value goes through :func:`validate`, which refuses unknown keys (with a
did-you-mean), wrong types, out-of-range values, regions outside the domain,
overlapping blocks and a fixed dt the CFL estimate says will blow up, with
one :class:`SceneError` naming the file, the key path and what is allowed.
"""

from __future__ import annotations

import copy
import difflib
import functools
import math
import re
import tomllib
import typing
from dataclasses import MISSING, fields, is_dataclass
from importlib import resources
from pathlib import Path

import numpy as np

from . import bodies, profiles, shapes, sizes
from .scene import Domain, Scene, SceneError

BUILTIN_PACKAGE = "telesph.scenes_data"


# -- reading ---------------------------------------------------------------

def builtin_names() -> list[str]:
    """Names of the scenes shipped inside the package."""
    root = resources.files(BUILTIN_PACKAGE)
    return sorted(p.name[:-5] for p in root.iterdir() if p.name.endswith(".toml"))


def read_raw(scene: str) -> tuple[dict, str]:
    """The raw TOML dict of a scene file path or built-in name, and its source label."""
    path = Path(scene)
    if path.suffix == ".toml" or path.exists():
        if not path.is_file():
            raise SceneError("SCENE", scene, "no such scene file")
        text, source = _read_text(path), str(path)
    elif scene in builtin_names():
        text = (resources.files(BUILTIN_PACKAGE) / f"{scene}.toml").read_text()
        source = f"built-in scene {scene}"
    else:
        close = difflib.get_close_matches(scene, builtin_names(), n=1)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        raise SceneError("SCENE", scene, "neither a .toml file nor a built-in scene"
                         f"{hint}; built-in: " + ", ".join(builtin_names()))
    try:
        return tomllib.loads(text), source
    except tomllib.TOMLDecodeError as err:
        raise SceneError("TOML", MISSING, f"not valid TOML: {err}", source) from None


def source_of(scene: str) -> str:
    """The label a scene's errors carry: its file path, or 'built-in scene NAME'."""
    path = Path(scene)
    if path.suffix == ".toml" or path.exists() or scene not in builtin_names():
        return str(path)
    return f"built-in scene {scene}"


def _read_text(path: Path) -> str:
    """A scene file's text: UTF-8, with or without a byte-order mark."""
    try:
        data = path.read_bytes()
    except OSError as err:
        raise SceneError("SCENE", str(path), f"cannot be read: {err.strerror or err}") from None
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as err:
        raise SceneError("SCENE", str(path), f"not a UTF-8 text file (byte 0x{data[err.start]:02x} "
                         f"at offset {err.start}): a scene is a TOML file") from None


def load(scene: str, sets: list[str] | tuple[str, ...] = ()) -> Scene:
    """Load a scene file or built-in scene, apply ``KEY=VALUE`` overrides, resolve its
    profile, validate."""
    return load_with_report(scene, sets)[0]


def load_with_report(scene: str, sets: list[str] | tuple[str, ...] = ()
                     ) -> tuple[Scene, profiles.ProfileReport]:
    """:func:`load`, and the report of what the scene's profile set and what it kept."""
    raw, source = read_raw(scene)
    for item in sets:
        apply_set(raw, item, source)
    resolved, report = profiles.resolve(raw, source)
    return validate(resolved, source), report


# -- overrides -------------------------------------------------------------

_PART = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*)(?:\[(\d+)\])?$")


def parse_value(text: str):
    """A ``--set`` value as TOML (numbers, booleans, arrays, quoted strings) or a bare word."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def apply_set(raw: dict, item: str, source: str | None = None) -> None:
    """Apply one ``KEY=VALUE`` override (``solver.dt=1e-4``, ``fluid[1].spacing=0.02``)."""
    if "=" not in item:
        raise SceneError("--set", item, "expected KEY=VALUE, e.g. solver.dt=1e-4", source)
    path, text = item.split("=", 1)
    parts = path.strip().split(".")
    node = raw
    walked = []
    for depth, part in enumerate(parts):
        m = _PART.match(part)
        if not m:
            raise SceneError("--set", item, f"bad key path {path!r}", source)
        name, index = m.group(1), m.group(2)
        walked.append(part)
        last = depth == len(parts) - 1
        if index is not None:
            seq = node.get(name)
            if not isinstance(seq, list) or int(index) >= len(seq):
                size = len(seq) if isinstance(seq, list) else 0
                raise SceneError(".".join(walked), MISSING,
                                 f"no such entry: the scene has {size} {name} entries", source)
            if last:
                raise SceneError(".".join(walked), MISSING, "give a key inside the entry",
                                 source)
            node = seq[int(index)]
        elif last:
            node[name] = parse_value(text.strip())
        else:
            node = node.setdefault(name, {})
            if not isinstance(node, dict):
                raise SceneError(".".join(walked), node, "not a table", source)


# -- validation ------------------------------------------------------------

@functools.cache
def _hints(cls) -> dict:
    """The type hints of a scene dataclass (read only; cached: they are fixed, and
    resolving them again for every section of every scene load was slow)."""
    return typing.get_type_hints(cls)


def _number(path, value, md, integer=False):
    kind = "an integer" if integer else "a number"
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, bool) or not isinstance(value, int | float) or (
            integer and not isinstance(value, int)):
        raise SceneError(path, value, _allowed(md, kind))
    if not math.isfinite(value):
        raise SceneError(path, value, _allowed(md, "a finite number"))
    lo, hi = md.get("lo"), md.get("hi")
    if lo is not None and (value < lo or (md.get("lo_open") and value == lo)):
        raise SceneError(path, value, _allowed(md, kind))
    if hi is not None and value > hi:
        raise SceneError(path, value, _allowed(md, kind))
    if md.get("choices") and value not in md["choices"]:
        raise SceneError(path, value, _allowed(md, kind))
    return value if integer else float(value)


def _allowed(md: dict, kind: str) -> str:
    parts = [kind]
    if md.get("choices"):
        parts = ["one of " + ", ".join(repr(c) for c in md["choices"])]
    lo, hi = md.get("lo"), md.get("hi")
    if lo is not None:
        parts.append(f"{'>' if md.get('lo_open') else '>='} {lo:g}")
    if hi is not None:
        parts.append(f"<= {hi:g}")
    unit = f" ({md['unit']})" if md.get("unit") else ""
    return "allowed " + " ".join(parts[:1]) + (", " + " and ".join(parts[1:]) if parts[1:]
                                                else "") + unit


def _value(path: str, value, tp, md: dict, dim: int):
    if is_dataclass(tp):
        return _section(path, value, tp, dim)
    origin = typing.get_origin(tp)
    if origin is list:
        (item,) = typing.get_args(tp)
        if not isinstance(value, list):
            raise SceneError(path, value, "an array of tables ([[...]] entries)")
        return [_section(f"{path}[{i}]", v, item, dim) for i, v in enumerate(value)]
    if md.get("vector"):
        if value is None:
            return None
        if not isinstance(value, list | tuple) or len(value) != dim:
            raise SceneError(path, value, f"allowed a list of {dim} numbers ({md['unit']})")
        return tuple(_number(f"{path}[{i}]", v, {"unit": md["unit"]})
                     for i, v in enumerate(value))
    if origin is tuple and typing.get_args(tp)[0] is float:  # a list of numbers, any length
        if not isinstance(value, list | tuple):
            raise SceneError(path, value, f"a list of numbers ({md['unit']})")
        return tuple(_number(f"{path}[{i}]", v, {"unit": md["unit"]})
                     for i, v in enumerate(value))
    if origin is tuple:  # a list of strings, e.g. output.fields
        if not isinstance(value, list | tuple) or not all(isinstance(v, str) for v in value):
            raise SceneError(path, value, "a list of strings")
        bad = [v for v in value if v not in md["choices"]]
        if bad:
            raise SceneError(path, bad[0], "allowed " + ", ".join(md["choices"]))
        return tuple(value)
    if tp is bool:
        if not isinstance(value, bool):
            raise SceneError(path, value, "allowed true or false")
        return value
    if tp is int:
        return _number(path, value, md, integer=True)
    if tp is float:
        return _number(path, value, md)
    if tp is str:
        if not isinstance(value, str):
            raise SceneError(path, value, _allowed(md, "a string"))
        if md.get("choices") and value not in md["choices"]:
            close = difflib.get_close_matches(value, md["choices"], n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise SceneError(path, value, "allowed " + ", ".join(md["choices"]) + hint)
        return value
    raise TypeError(f"scene schema: unhandled type {tp} at {path}")  # a bug, not user input


def _section(path: str, raw, cls, dim: int):
    if not isinstance(raw, dict):
        raise SceneError(path, raw, "a table")
    hints = _hints(cls)
    names = [f.name for f in fields(cls)]
    for k in raw:
        if k not in names:
            close = difflib.get_close_matches(k, names, n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            where = f"{path}.{k}" if path else k
            raise SceneError(where, MISSING, f"unknown key{hint}; allowed: " + ", ".join(names))
    values = {}
    for f in fields(cls):
        where = f"{path}.{f.name}" if path else f.name
        if f.name in raw:
            values[f.name] = _value(where, raw[f.name], hints[f.name], dict(f.metadata), dim)
        elif f.default is MISSING and f.default_factory is MISSING:
            raise SceneError(where, MISSING, "required: " + (f.metadata.get("doc") or "a value"))
    return cls(**values)


def validate(raw: dict, source: str | None = None) -> Scene:
    """Turn a raw scene dict into a checked :class:`Scene`, or raise :class:`SceneError`."""
    scene = typed(raw, source)
    check(scene, source)
    return scene


def typed(raw: dict, source: str | None = None) -> Scene:
    """The :class:`Scene` of a raw dict with every key's type, range and allowed values
    checked, not yet the checks across keys (:func:`check`).

    The scene's profile (:mod:`telesph.profiles`) first fills the keys it fixes that the
    dict does not hold (``raw`` is not changed); a dict holding every key, as
    ``to_dict`` writes it, keeps all its own values.
    """
    try:
        if not isinstance(raw, dict):
            raise SceneError("scene", raw, "a table")
        raw, _ = profiles.resolve(raw, source)
        dim_md = dict(next(f for f in fields(Scene) if f.name == "dim").metadata)
        if "dim" not in raw:
            raise SceneError("dim", MISSING, "required: 2 or 3")
        dim = _number("dim", raw["dim"], dim_md, integer=True)
        return _section("", raw, Scene, dim)
    except SceneError as err:
        raise err.at(source) from None


_last_checked: dict = {}  # the fingerprint and geometry of the scene checked last


def check(scene: Scene, source: str | None = None) -> shapes.Geometry:
    """The checks across keys of a typed scene (domain, blocks, bodies, sizes, time step);
    returns its geometry (fluid and body positions, read-only), which the build uses.

    The last scene checked is remembered by its content (and its mesh files' size and
    time), so a scene loaded and then built is checked and its geometry made once.
    """
    key = _fingerprint(scene)
    if _last_checked.get("key") != key:
        _last_checked.clear()
        try:
            geometry = _cross_checks(scene)
        except SceneError as err:
            raise err.at(source) from None
        for arr in geometry.fluid + geometry.body:
            arr.flags.writeable = False
        _last_checked.update(key=key, geometry=geometry)
    return _last_checked["geometry"]


def _fingerprint(scene: Scene) -> str:
    files = [(b.file, Path(b.file).stat().st_size, Path(b.file).stat().st_mtime_ns)
             for b in scene.body if b.shape == "points" and Path(b.file).is_file()]
    return repr((to_dict(scene, resolve=False), files))


def _cross_checks(scene: Scene) -> None:
    d = scene.dim
    dom: Domain = scene.domain
    for ax in range(d):
        if not dom.hi[ax] > dom.lo[ax]:
            raise SceneError(f"domain.hi[{ax}]", dom.hi[ax], f"must be > domain.lo[{ax}] = "
                             f"{dom.lo[ax]:g} (m)")
    if not (scene.fluid or scene.body or scene.tap):
        raise SceneError("fluid", [], "at least one [[fluid]] block, [[body]] or [[tap]]")
    if not scene.walls.backstop and scene.walls.model != "particles":
        raise SceneError("walls.backstop", False, "only with walls.model = particles (is "
                         f"{scene.walls.model}): the other wall models have no wall particles")
    if scene.walls.pressure == "extrapolated" and scene.walls.model != "particles":
        raise SceneError("walls.pressure", scene.walls.pressure, "only with walls.model = "
                         f"particles (is {scene.walls.model}): the other wall models have no "
                         "wall particles; use mirror")
    _ = scene.spacing  # raises when no block gives it and solver.spacing is 0
    for i, b in enumerate(scene.fluid):
        for ax in range(d):
            if not b.hi[ax] > b.lo[ax]:
                raise SceneError(f"fluid[{i}].hi[{ax}]", b.hi[ax],
                                 f"must be > fluid[{i}].lo[{ax}] = {b.lo[ax]:g} (m)")
            tol = 1e-9 * (dom.hi[ax] - dom.lo[ax])
            if b.lo[ax] < dom.lo[ax] - tol:
                raise SceneError(f"fluid[{i}].lo[{ax}]", b.lo[ax],
                                 f"outside the domain: must be >= domain.lo[{ax}] = "
                                 f"{dom.lo[ax]:g} (m)")
            if b.hi[ax] > dom.hi[ax] + tol:
                raise SceneError(f"fluid[{i}].hi[{ax}]", b.hi[ax],
                                 f"outside the domain: must be <= domain.hi[{ax}] = "
                                 f"{dom.hi[ax]:g} (m)")
    _check_support(scene)
    _check_threads(scene)
    sizes.check(scene, shapes.wall_layers(scene))  # before any lattice is allocated
    points = []
    for i, b in enumerate(scene.fluid):
        pts = shapes.lattice_points(b.lo, b.hi, b.spacing)
        if len(pts) == 0:
            raise SceneError(f"fluid[{i}].spacing", b.spacing,
                             "larger than the block: the block holds no particle")
        points.append(pts)
    _check_overlaps(scene, points)
    clouds = _check_bodies(scene)
    _check_carving(scene, points, clouds)
    _check_actuation_and_taps(scene)
    if len(scene.gravity_vector()) != d:
        raise SceneError("gravity", scene.gravity, f"allowed a list of {d} numbers (m/s^2)")
    scene.sound_speed()
    _check_dt(scene)
    _check_plausible(scene)
    return shapes.Geometry(fluid=points, body=[x for x, _ in clouds])


def _check_support(scene: Scene) -> None:
    """The support radius h must see each block's lattice neighbours and fit in the domain."""
    h, l = scene.support, scene.spacing
    key = "solver.spacing" if scene.solver.spacing > 0 else "solver.support_ratio"
    value = scene.solver.spacing if scene.solver.spacing > 0 else scene.solver.support_ratio
    for i, b in enumerate(scene.fluid):
        if h < b.spacing * (1 - 1e-9):
            raise SceneError(key, value, f"the support radius h = {h:.4g} m (support_ratio x "
                             f"spacing) is below fluid[{i}].spacing = {b.spacing:g} m: no "
                             "particle would see a neighbour; give solver.spacing >= "
                             f"{b.spacing / scene.solver.support_ratio:.4g} m, or 0 (the "
                             "smallest block's)")
    extent = min(hi - lo for lo, hi in zip(scene.domain.lo, scene.domain.hi, strict=True))
    if h >= extent:
        raise SceneError(key, value, f"the support radius h = {h:.4g} m (support_ratio x "
                         f"spacing {l:.4g} m) is not below the domain's smallest extent "
                         f"{extent:.4g} m: nothing would be resolved")


def _check_threads(scene: Scene) -> None:
    from .parallel import max_threads

    top = max_threads()
    if scene.solver.threads > top:
        raise SceneError("solver.threads", scene.solver.threads, f"at most {top} on this "
                         "machine (NUMBA_NUM_THREADS); 0: all of them")


NEEDS = {"box": ("lo", "hi"), "sphere": ("center", "radius"), "shell": ("center", "radius"),
         "cap": ("center", "radius"), "sheet": ("center", "size"), "points": ("file",)}


def _check_carving(scene: Scene, points: list[np.ndarray], clouds: list) -> None:
    """Refuse a fluid block that the bodies would carve away whole (build.carve_fluid)."""
    from scipy.spatial import cKDTree

    if not clouds:
        return
    for i, pts in enumerate(points):
        kept = np.ones(len(pts), bool)
        tree = cKDTree(pts)
        for (x, spacing), body in zip(clouds, scene.body, strict=True):
            reach = 0.5 * (scene.spacing + spacing) + body.gap * scene.spacing
            for hits in tree.query_ball_point(x, reach - 1e-9 * reach):
                kept[hits] = False
        if not kept.any():
            raise SceneError(f"fluid[{i}]", MISSING, f"all its {len(pts)} particles lie inside "
                             "a body (closer than (l + l_b)/2 + gap l): the body would carve "
                             "the block away whole; move or shrink the block or the body")


def _check_bodies(scene: Scene) -> list[tuple[np.ndarray, float]]:
    """Check every body; returns each body's particle positions and spacing."""
    from scipy.spatial import cKDTree

    d = scene.dim
    lo, hi = np.asarray(scene.domain.lo), np.asarray(scene.domain.hi)
    clouds = []
    for i, b in enumerate(scene.body):
        where = f"body[{i}]"
        for name in NEEDS[b.shape]:
            if getattr(b, name) in (None, 0.0, ""):
                raise SceneError(f"{where}.{name}", MISSING, f"required for shape = {b.shape!r}")
        if b.shape == "points" and not Path(b.file).is_file():
            raise SceneError(f"{where}.file", b.file, "no such file")
        if b.pin == "region" and (b.pin_lo is None or b.pin_hi is None):
            raise SceneError(f"{where}.pin_lo", MISSING, "pin = 'region' needs pin_lo and pin_hi")
        if b.pin == "rim" and b.shape not in ("sheet", "cap"):
            raise SceneError(f"{where}.pin", b.pin, "rim is defined for shape sheet or cap; use "
                             "pin = 'region' for other shapes")
        if b.ldens == "literal" and not b.body_pressure:
            raise SceneError(f"{where}.ldens", b.ldens, "without body_pressure = true this is "
                             "the model ldens = 'body_fluid' (the threshold toward bodies "
                             "acts only in body-body pressure): set body_pressure = true, or "
                             "ldens = 'body_fluid'")
        if b.ldens.startswith("rest_volume") and scene.solver.density != "volume":
            raise SceneError(f"{where}.ldens", b.ldens, "needs solver.density = 'volume' (the "
                             "rest volume enters the density sum only there); with "
                             "solver.density = 'mass' set ldens = 'body_fluid', 'literal' "
                             "or 'off'")
        try:
            x = shapes.body_positions(b, d)
        except shapes.MeshFileError as err:
            raise SceneError(f"{where}.file", b.file, str(err)) from None
        if len(x) < 2:
            raise SceneError(where, MISSING, f"holds {len(x)} particle(s): at least 2 are needed; "
                             "enlarge it or lower body.spacing")
        out = np.any((x < lo - 1e-9) | (x > hi + 1e-9), axis=1)
        if out.any():
            raise SceneError(where, MISSING, f"{int(out.sum())} particles lie outside the domain "
                             f"{list(lo)} - {list(hi)}")
        _check_coincident(where, x, b.spacing)
        clouds.append((x, b.spacing))
    for j in range(len(clouds)):
        for i in range(j):
            gap = 0.5 * (clouds[i][1] + clouds[j][1])
            dist, _ = cKDTree(clouds[i][0]).query(clouds[j][0], distance_upper_bound=gap)
            if np.isfinite(dist).any():
                raise SceneError(f"body[{j}]", MISSING, f"overlaps body[{i}]: particles closer "
                                 f"than their contact distance {gap:g} m")
    return clouds


def _check_coincident(where: str, x: np.ndarray, spacing: float) -> None:
    """Refuse body particles closer than 1e-6 of the body spacing (a zero-length spring)."""
    from scipy.spatial import cKDTree

    pairs = cKDTree(x).query_pairs(1e-6 * spacing, output_type="ndarray")
    if len(pairs):
        i, j = (int(v) for v in pairs[0])
        raise SceneError(where, MISSING, f"{len(pairs)} pair(s) of particles coincide (first: "
                         f"points {i} and {j} at {x[i].tolist()}): a spring between them has "
                         "no rest length; remove the duplicates")


def _check_actuation_and_taps(scene: Scene) -> None:
    for g, a in enumerate(scene.actuation):
        where = f"actuation[{g}]"
        if a.body >= len(scene.body):
            raise SceneError(f"{where}.body", a.body, f"the scene has {len(scene.body)} bodies "
                             "(indices from 0)")
        if (a.region_lo is None) != (a.region_hi is None):
            raise SceneError(f"{where}.region_lo", a.region_lo, "give both region_lo and "
                             "region_hi, or neither")
        if a.radial and (len(a.radial) != 2 or scene.body[a.body].center is None):
            raise SceneError(f"{where}.radial", list(a.radial), "[r_min, r_max], for a body "
                             "with a center")
        if a.schedule == "linear":
            if len(a.times) != len(a.forces) or not a.times:
                raise SceneError(f"{where}.forces", list(a.forces), f"one force per time: "
                                 f"{len(a.times)} times given")
            if any(t1 <= t0 for t0, t1 in zip(a.times, a.times[1:], strict=False)):
                raise SceneError(f"{where}.times", list(a.times), "strictly increasing")
        elif a.duration > a.period:
            raise SceneError(f"{where}.duration", a.duration, f"<= period = {a.period:g} s")
    lo, hi = np.asarray(scene.domain.lo), np.asarray(scene.domain.hi)
    for i, t in enumerate(scene.tap):
        where = f"tap[{i}]"
        if not any(v != 0 for v in t.velocity):
            raise SceneError(f"{where}.velocity", list(t.velocity), "non-zero (m/s)")
        if not t.end > t.start:
            raise SceneError(f"{where}.end", t.end, f"> tap start = {t.start:g} s")
        p = np.asarray(t.position)
        if np.any(p < lo) or np.any(p > hi):
            raise SceneError(f"{where}.position", list(t.position), "inside the domain")


def _check_overlaps(scene: Scene, points: list[np.ndarray]) -> None:
    from scipy.spatial import cKDTree

    trees = [cKDTree(p) for p in points]
    for j in range(len(points)):
        for i in range(j):
            gap = 0.5 * min(scene.fluid[i].spacing, scene.fluid[j].spacing)
            dist, _ = trees[i].query(points[j], k=1, distance_upper_bound=gap)
            close = np.isfinite(dist)
            if close.any():
                raise SceneError(f"fluid[{j}]", MISSING,
                                 f"overlaps fluid[{i}]: {int(close.sum())} particles closer "
                                 f"than half a spacing ({gap:g} m); move or shrink a block")


def _check_dt(scene: Scene) -> None:
    from .timestep import limits

    dt = scene.solver.dt
    if dt <= 0:
        return
    moving = [b.velocity for b in scene.fluid + scene.body if b.velocity]
    moving += [t.velocity for t in scene.tap]
    vmax = max([math.sqrt(sum(u * u for u in v)) for v in moving] + [0.0])
    g = math.sqrt(sum(x * x for x in scene.gravity_vector()))
    lim = limits(scene.spacing, scene.sound_speed(), scene.material.viscosity, vmax, g,
                 scene.solver.cfl)
    if dt > 2.0 * lim["dt"] and not scene.solver.force_dt:
        which = min((v, n) for n, v in lim.items() if n != "dt")[1]
        raise SceneError("solver.dt", dt, f"the CFL estimate is {lim['dt']:.3g} s (limited by "
                         f"{which}); a dt above twice it will blow up: use solver.dt <= "
                         f"{2 * lim['dt']:.3g}, 0 for adaptive, or set solver.force_dt = true")


MAX_STEPS = 1e12  # a run needing more steps than this to reach t_end never ends


def check_length(steps, t_end, keys: tuple[str, str] = ("steps", "t_end"),
                 exclusive: bool = True) -> None:
    """Refuse a run length: steps not an integer >= 1, t_end not a finite time > 0, or
    both given (``exclusive``). ``keys`` name them as the caller's user wrote them (the
    command line's ``--steps`` / ``--t-end``, the API's ``steps`` / ``t_end``)."""
    steps_key, t_end_key = keys
    if exclusive and steps is not None and t_end is not None:
        raise SceneError(steps_key, steps, f"give {steps_key} or {t_end_key}, not both")
    if t_end is not None and (isinstance(t_end, bool) or not isinstance(
            t_end, int | float | np.number) or not (math.isfinite(t_end) and t_end > 0)):
        raise SceneError(t_end_key, t_end, "a finite time > 0 (s)")
    if steps is not None and (isinstance(steps, bool) or not isinstance(
            steps, int | np.integer) or steps < 1):
        raise SceneError(steps_key, steps, "an integer >= 1")


def _spring_limits(scene: Scene, body) -> tuple[float, float]:
    """Estimates (s) of the spring and damper step limits of a body's interior particle,
    0.5 sqrt(m / (n k)) and 0.5 m / (n d), with m = s rho0 l_b^d and n the lattice sites
    within the connection radius (bodies.spring_dt_limits takes the real springs)."""
    lb, d = body.spacing, scene.dim
    mass = body.specific_gravity * scene.material.rest_density * lb**d
    radius = bodies.spring_radius_of(scene, body) / lb
    springs = max(sizes.power_or_inf(2.0 * math.floor(radius) + 1.0, d) - 1.0, 1.0)
    dt_k = 0.5 * math.sqrt(mass / (springs * body.k)) if body.k > 0 else math.inf
    dt_d = 0.5 * mass / (springs * body.d) if body.d > 0 else math.inf
    return dt_k, dt_d


def _check_plausible(scene: Scene) -> None:
    """Refuse a scene whose step would be meaningless: a start faster than the divergence
    bound (it would stop at step 0), or a time step below 1e-12 of t_end."""
    bound = scene.solver.max_speed or scene.sound_speed()
    speeds = [0.0]
    for kind, items in (("fluid", scene.fluid), ("body", scene.body), ("tap", scene.tap)):
        for i, item in enumerate(items):
            if item.velocity:
                speed = math.sqrt(sum(u * u for u in item.velocity))
                speeds.append(speed)
                if speed >= bound:
                    raise SceneError(f"{kind}[{i}].velocity", list(item.velocity),
                                     f"speed {speed:.4g} m/s is not below the divergence bound "
                                     f"{bound:.4g} m/s (solver.max_speed, 0: the sound speed): "
                                     "the run would stop at step 0")
    check_run_length(scene, scene.solver.t_end, max(speeds))


def check_run_length(scene: Scene, t_end: float, v_max: float = 0.0,
                     given_as: str | None = None) -> None:
    """Refuse an end time the run would need more than MAX_STEPS steps to reach.

    ``given_as`` names the key (e.g. ``--t-end``) when t_end is not the scene's own.
    """
    from .timestep import limits

    if scene.solver.dt > 0:
        dt, key, value, why = scene.solver.dt, "solver.dt", scene.solver.dt, "fixed"
    else:
        g = math.sqrt(sum(x * x for x in scene.gravity_vector()))
        lim = limits(scene.spacing, scene.sound_speed(), scene.material.viscosity,
                     v_max, g, scene.solver.cfl)
        names = {"sound": ("material.sound_speed", scene.sound_speed()),
                 "viscosity": ("material.viscosity", scene.material.viscosity),
                 "acceleration": ("gravity", list(scene.gravity_vector()))}
        for i, b in enumerate(scene.body):
            lim[f"spring of body {i}"], lim[f"damper of body {i}"] = _spring_limits(scene, b)
            names[f"spring of body {i}"] = (f"body[{i}].k", b.k)
            names[f"damper of body {i}"] = (f"body[{i}].d", b.d)
        dt, which = min((v, n) for n, v in lim.items() if n != "dt")
        key, value = names[which]
        why = f"the CFL estimate, limited by {which}"
        if which == "sound" and scene.material.sound_speed == 0:
            value, why = 0.0, why + (f", with the derived sound speed {scene.sound_speed():.4g}"
                                     " m/s: 10 x the fastest start speed or 10 sqrt(2 g H)")
    if not dt > 0 or t_end / dt > MAX_STEPS:  # dt may underflow to 0
        if given_as:
            key, value = given_as, t_end
        steps = t_end / dt if dt > 0 else math.inf
        raise SceneError(key, value, f"the run would need about {steps:.3g} steps of dt = "
                         f"{dt:.3g} s ({why}) to reach {given_as or 'solver.t_end'} = "
                         f"{t_end:g} s, more than {MAX_STEPS:g}: it would never end")


# -- writing ---------------------------------------------------------------

def to_dict(scene: Scene, resolve: bool = True) -> dict:
    """The scene as a TOML-ready dict; ``resolve`` fills derived defaults in.

    Resolved: gravity, sound speed and block velocities are written as the
    numbers the run uses, so the file repeats the run exactly.

    ``profile`` is written only when it is not ``default`` (a profile's keys are all
    written anyway): the dict of a default scene is the one from before profiles
    existed, so run directories and checkpoints written then still match it.
    """
    def conv(obj):
        if is_dataclass(obj):
            out = {}
            for f in fields(obj):
                v = getattr(obj, f.name)
                if v is None:
                    continue
                out[f.name] = conv(v)
            return out
        if isinstance(obj, list | tuple | np.ndarray):
            return [conv(v) for v in obj]
        if isinstance(obj, np.generic):  # numpy scalars are numbers and booleans too
            return obj.item()
        return obj

    out = conv(copy.deepcopy(scene))
    if out.get("profile") == "default":
        del out["profile"]
    if resolve:
        out["gravity"] = list(scene.gravity_vector())
        out["material"]["sound_speed"] = scene.sound_speed()
        out["walls"]["pressure"] = scene.walls.effective_pressure()
        for b in out["fluid"]:
            b.setdefault("velocity", [0.0] * scene.dim)
    return out


def dumps(scene: Scene) -> str:
    """The resolved scene as TOML text."""
    import tomli_w

    return tomli_w.dumps(to_dict(scene))


def first_difference(a, b, path: str = "") -> str:
    """The key path of the first place where two nested dicts/lists differ, with both values."""
    if isinstance(a, dict) and isinstance(b, dict):
        for k in list(a) + [k for k in b if k not in a]:
            if a.get(k) != b.get(k):
                return first_difference(a.get(k), b.get(k), f"{path}.{k}" if path else k)
    if isinstance(a, list) and isinstance(b, list) and len(a) == len(b):
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            if x != y:
                return first_difference(x, y, f"{path}[{i}]")
    return f"{path} ({a!r} != {b!r})"
