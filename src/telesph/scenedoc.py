"""Generate ``docs/scenes.md``, the scene-file reference, from the schema's metadata.

    python -m telesph.scenedoc > docs/scenes.md

A test keeps the committed file equal to this output.
"""

from __future__ import annotations

import typing
from dataclasses import MISSING, fields, is_dataclass

from .scene import Actuation, Body, Domain, FluidBlock, Material, Output, Scene, Solver, Tap, Walls

SECTIONS = [("", Scene, "top level"), ("domain", Domain, "[domain]"),
            ("fluid", FluidBlock, "[[fluid]] (one table per block)"), ("walls", Walls, "[walls]"),
            ("material", Material, "[material]"), ("solver", Solver, "[solver]"),
            ("output", Output, "[output]"), ("body", Body, "[[body]] (one table per body)"),
            ("actuation", Actuation, "[[actuation]] (spring forces on a body)"),
            ("tap", Tap, "[[tap]] (fluid emitters)")]

INTRO = """# Scene files

A scene is a TOML file (or a built-in scene: `telesph scenes` lists them;
`telesph show NAME` prints one resolved). Every key below has a default
unless marked *required*; units are SI. Unknown keys, wrong types and
values outside the allowed range are refused before anything runs, with the
file, the key path (e.g. `fluid[1].spacing`) and what is allowed.
`telesph run SCENE --set KEY=VALUE` overrides any key through the same
checks (`--set solver.kernel=cubic_spline`, `--set "fluid[0].hi=[0.5, 1.0]"`).

Checks across keys: `domain.hi > domain.lo`; every fluid block inside the
domain and holding at least one particle; no two blocks with particles
closer than half a spacing; a fixed `solver.dt` above twice the CFL
estimate is refused unless `solver.force_dt = true` (above the estimate it
is warned about once).

The run directory gets `scene.toml`, this scene with every default filled
in and derived values (gravity, sound speed) written as numbers, so that
`telesph run RUN/scene.toml` repeats the run exactly.
"""


def _default(f) -> str:
    if f.default is not MISSING:
        return "none (derived)" if f.default is None else repr(f.default).replace("'", '"')
    if f.default_factory is not MISSING:
        value = f.default_factory()
        if is_dataclass(value):
            return "(table)"
        if isinstance(value, tuple):
            return "[" + ", ".join(f'"{v}"' for v in value) + "]"
        return repr(value)
    return "*required*"


def _allowed(md: dict) -> str:
    parts = []
    if md.get("choices"):
        parts.append(", ".join(f"`{c}`" for c in md["choices"]))
    if md.get("lo") is not None:
        parts.append(f"{'>' if md.get('lo_open') else '>='} {md['lo']:g}")
    if md.get("hi") is not None:
        parts.append(f"<= {md['hi']:g}")
    if md.get("vector"):
        parts.append("dim numbers")
    return "; ".join(parts)


def reference() -> str:
    """The Markdown reference of every scene key."""
    out = [INTRO]
    for prefix, cls, title in SECTIONS:
        hints = typing.get_type_hints(cls)
        out.append(f"## {title}\n")
        out.append("| key | default | unit | allowed | meaning |")
        out.append("|---|---|---|---|---|")
        for f in fields(cls):
            if is_dataclass(hints[f.name]) or typing.get_origin(hints[f.name]) is list:
                continue
            md = f.metadata
            name = f"{prefix}.{f.name}" if prefix else f.name
            out.append(f"| `{name}` | {_default(f)} | {md.get('unit') or ''} | {_allowed(md)} | "
                       f"{md.get('doc', '')} |")
        out.append("")
    return "\n".join(out)


if __name__ == "__main__":
    print(reference(), end="")
