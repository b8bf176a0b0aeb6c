"""Named scene profiles: the keys a choice of method fixes, as data, and their resolution.

A profile maps dotted key paths of the scene schema (``solver.kernel``; a path
through a list section, ``body.ldens``, means that key of every entry) to
values. ``paper`` holds the paper's literal choices, each with its source in
``docs/method.md``; ``default`` lists the same keys with the schema's shipped
defaults (read from the dataclasses, so it always equals them).

In a scene file (``profile = "paper"``) or with ``--profile paper``,
:func:`resolve` fills every key of the profile that the scene does not set
itself; the scene's own keys keep their values. In code,
:func:`apply` sets every key of the profile (in code every key is explicit).
"""

from __future__ import annotations

import copy
import difflib
import json
import typing
from dataclasses import MISSING, Field, dataclass, fields, is_dataclass

from .scene import Scene, SceneError

# (key path, value, source in docs/method.md); the order is the order of the reports
_PAPER = (
    ("solver.kernel", "muller",
     "poly6 / spiky / viscosity Laplacian (Mueller 2003), docs/method.md 1-2"),
    ("solver.support_ratio", 1.5, "r_e = 1.5 l_avr, docs/method.md 2"),
    ("solver.pressure_force", "paper", "Eq. (5), half the pressure gradient, docs/method.md 2"),
    ("solver.density", "mass", "mass summation, Eq. (3), docs/method.md 7.2"),
    ("material.eos", "linear", "linear p = k_press (rho - rho0), Eq. (4), docs/method.md 2"),
    ("walls.model", "clamp", "put back on the wall, v = 0 (3.1.2), docs/method.md 2"),
    ("material.artificial_viscosity", 0.0,
     "no artificial viscosity: the forces are (5) and (6) alone (3.1), docs/method.md 2"),
    ("body.damper", "upwind",
     "upwind dl: predicted length minus the current one (3.2.1), docs/method.md 3"),
    ("body.ldens", "literal",
     "step 5 read literally: the lowered threshold in all pairs (3.3), docs/method.md 4, 7.6"),
    ("body.body_pressure", True,
     "read literally, body particles are SPH particles in every pair (3.3), docs/method.md 4, 7.6"),
    ("body.h_spr_of", "body",
     "h_spr in the body's own initial spacing (3.2.1), docs/method.md 3, 7.7"),
)

DESCRIPTIONS = {"default": "the validated defaults",
                "paper": "the paper's literal choices (docs/method.md)"}


def _section_class(cls: type, name: str) -> type:
    """The dataclass of section ``name`` of ``cls`` (the entry class of a list section)."""
    tp = typing.get_type_hints(cls).get(name)
    if typing.get_origin(tp) is list:
        tp = typing.get_args(tp)[0]
    if tp is None or not is_dataclass(tp):
        raise KeyError(f"{name}: not a section of {cls.__name__}")
    return tp


def _is_list_section(cls: type, name: str) -> bool:
    return typing.get_origin(typing.get_type_hints(cls)[name]) is list


def field_of(path: str) -> Field:
    """The dataclass field of a dotted key path (``solver.kernel``, ``body.ldens``);
    KeyError when the schema has no such key."""
    *sections, leaf = path.split(".")
    cls = Scene
    for part in sections:
        cls = _section_class(cls, part)
    by_name = {f.name: f for f in fields(cls)}
    if leaf not in by_name:
        raise KeyError(f"{path}: not a scene key")
    return by_name[leaf]


def default_of(path: str):
    """The schema's default value of a dotted key path."""
    f = field_of(path)
    if f.default is not MISSING:
        return f.default
    if f.default_factory is not MISSING:
        return f.default_factory()
    raise KeyError(f"{path}: required, it has no default")


PAPER: dict[str, object] = {path: value for path, value, _ in _PAPER}
PAPER_FLUID: dict[str, object] = {k: v for k, v in PAPER.items() if not k.startswith("body.")}
DEFAULT: dict[str, object] = {path: default_of(path) for path in PAPER}
NAMES: tuple[str, ...] = tuple(field_of("profile").metadata["choices"])
# name -> {key path: value}; zip(strict) keeps the schema's choices and these in step
PROFILES: dict[str, dict[str, object]] = dict(zip(NAMES, (DEFAULT, PAPER), strict=True))
SOURCES: dict[str, dict[str, str]] = {
    "default": {path: "the shipped default (telesph.scene)" for path in DEFAULT},
    "paper": {path: source for path, _, source in _PAPER},
}


# Keys added after scene files began to store every key (scenefile.dumps), with the value
# that reproduces a file written before them: a table holding every other key of its
# section (a resolved file of that time) and not this one gets this value, not the default.
LEGACY: dict[str, object] = {"material.artificial_viscosity": 0.0}


def _fill_legacy(raw: dict) -> tuple[tuple[str, object], ...]:
    """Give the legacy keys their old values in the complete tables of ``raw`` (in place)."""
    filled = []
    for path, value in LEGACY.items():
        section, leaf = path.split(".")
        table = raw.get(section)
        others = {f.name for f in fields(_section_class(Scene, section))} - {
            p.split(".")[1] for p in LEGACY if p.startswith(section + ".")}
        if isinstance(table, dict) and leaf not in table and others <= set(table):
            table[leaf] = copy.deepcopy(value)
            filled.append((path, value))
    return tuple(filled)


@dataclass(frozen=True)
class ProfileReport:
    """What resolving a scene's profile did.

    ``filled``: (key path, value) the profile wrote, the scene not setting them;
    ``kept``: (key path, the scene's value, the profile's value) the scene set itself.
    List entries are named by index (``body[1].ldens``).
    """

    name: str
    filled: tuple[tuple[str, object], ...] = ()
    kept: tuple[tuple[str, object, object], ...] = ()
    legacy: tuple[tuple[str, object], ...] = ()

    def lines(self) -> list[str]:
        """The report as TOML comment lines (``telesph show``'s header)."""
        head = [f'# profile "{self.name}": {DESCRIPTIONS[self.name]}']
        if self.legacy:
            head.append("# a file written before these keys existed, their old values: "
                        + ", ".join(f"{k} = {_text(v)}" for k, v in self.legacy))
        if self.name == "default":
            return head
        filled = ", ".join(f"{k} = {_text(v)}" for k, v in self.filled) or "nothing"
        out = [*head, f"# set by the profile: {filled}"]
        if self.kept:
            out.append("# kept the scene's own: " + ", ".join(
                f"{k} = {_text(mine)} " + ("(the profile's too)" if _same(mine, theirs)
                                            else f"(the profile's: {_text(theirs)})")
                for k, mine, theirs in self.kept))
        return out


def _same(a, b) -> bool:
    """Equal as scene values (1.5 and 1.5; True is not 1)."""
    return type(a) is type(b) and a == b or (
        isinstance(a, int | float) and isinstance(b, int | float)
        and not isinstance(a, bool) and not isinstance(b, bool) and a == b)


def _text(value) -> str:
    """A value as TOML writes it (strings quoted, booleans lower case)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return json.dumps(value)
    return repr(value)


def check_name(name, source: str | None = None) -> str:
    """``name`` if it is a profile, else a SceneError naming the key ``profile``."""
    if isinstance(name, str) and name in PROFILES:
        return name
    close = difflib.get_close_matches(name, NAMES, n=1) if isinstance(name, str) else []
    hint = f" (did you mean {close[0]!r}?)" if close else ""
    raise SceneError("profile", name, "allowed " + ", ".join(NAMES) + hint, source)


def _raw_slots(raw: dict, path: str) -> list[tuple[dict, str, str]]:
    """(table, leaf key, key path as reported) for every place of ``path`` in a raw scene
    dict: one per entry of a list section, a missing table section created. Places whose
    tables are not tables are left out (validation names them)."""
    *sections, leaf = path.split(".")
    nodes, cls = [(raw, "")], Scene
    for part in sections:
        listed = _is_list_section(cls, part)
        cls = _section_class(cls, part)
        deeper = []
        for node, label in nodes:
            where = f"{label}.{part}" if label else part
            if listed:
                entries = node.get(part)
                if isinstance(entries, list):
                    deeper += [(e, f"{where}[{i}]") for i, e in enumerate(entries)
                               if isinstance(e, dict)]
            elif isinstance(node.setdefault(part, {}), dict):
                deeper.append((node[part], where))
        nodes = deeper
    return [(node, leaf, f"{label}.{leaf}" if label else leaf) for node, label in nodes]


def resolve(raw: dict, source: str | None = None) -> tuple[dict, ProfileReport]:
    """A copy of the raw scene dict with its profile's keys filled where the scene does
    not set them, and the report; ``raw`` itself is left as it was.

    The profile is ``raw["profile"]`` (absent: ``default``, which fills nothing: its
    values are the schema's defaults). SceneError naming ``profile`` for an unknown name.
    Before the profile, a table written in full before a key of :data:`LEGACY` existed
    gets that key's old value (a run directory's scene.toml repeats its run).
    """
    name = check_name(raw.get("profile", "default"), source)
    out = copy.deepcopy(raw)
    legacy = _fill_legacy(out)
    if name == "default":
        return out, ProfileReport(name, legacy=legacy)
    filled, kept = [], []
    for path, value in PROFILES[name].items():
        for table, leaf, where in _raw_slots(out, path):
            if leaf in table:
                kept.append((where, table[leaf], value))
            else:
                table[leaf] = copy.deepcopy(value)
                filled.append((where, value))
    return out, ProfileReport(name, tuple(filled), tuple(kept), legacy)


def _objects(scene: Scene, path: str) -> list[tuple[object, str]]:
    """(dataclass instance, attribute) for every place of ``path`` in a scene."""
    *sections, leaf = path.split(".")
    objs: list = [scene]
    for part in sections:
        objs = [x for o in objs for x in (getattr(o, part) if isinstance(getattr(o, part), list)
                                          else [getattr(o, part)])]
    return [(o, leaf) for o in objs]


def apply(scene: Scene, name: str) -> Scene:
    """A copy of a code-built scene with every key of profile ``name`` set to the profile's
    value (overriding the scene's: in code every key is explicit) and ``profile = name``."""
    check_name(name)
    out = copy.deepcopy(scene)
    for path, value in PROFILES[name].items():
        for obj, attr in _objects(out, path):
            setattr(obj, attr, copy.deepcopy(value))
    out.profile = name
    return out
