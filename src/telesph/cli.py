"""The ``telesph`` command: ``run``, ``plan`` and ``scenes``.

The scene issue will add scene files, ``--set`` overrides, checkpoints and
``--resume``; for now SCENE is the name of a built-in scene.
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings
from pathlib import Path

from . import scenes
from .scene import SceneError
from .simulation import Simulation
from .stages import Divergence

BUILTIN = {
    "dam_break_2d": lambda: scenes.dam_break(dim=2, spacing=0.01),
    "dam_break_3d": lambda: scenes.dam_break(dim=3, spacing=0.02),
    "hydrostatic_2d": lambda: scenes.hydrostatic(dim=2),
    "hydrostatic_3d": lambda: scenes.hydrostatic(dim=3, spacing=0.1),
}
DEFAULT_T_END = {"dam_break_2d": 1.0, "dam_break_3d": 0.5, "hydrostatic_2d": 2.0,
                 "hydrostatic_3d": 1.0}


def _scene(name: str):
    if name not in BUILTIN:
        raise SceneError("SCENE", name, "allowed built-in scenes: " + ", ".join(BUILTIN))
    return BUILTIN[name]()


def cmd_scenes(args) -> int:
    for name in BUILTIN:
        print(name)
    return 0


def cmd_plan(args) -> int:
    print(Simulation(_scene(args.scene)).describe_plan())
    return 0


def cmd_run(args) -> int:
    from tqdm import tqdm

    from .output import write_frame, write_pvd

    sim = Simulation(_scene(args.scene))
    out = Path(args.out or Path("runs") / args.scene)
    out.mkdir(parents=True, exist_ok=True)
    t_end = args.t_end if args.t_end is not None else DEFAULT_T_END[args.scene]
    frames: list[tuple[float, str]] = []

    def frame() -> None:
        name = f"frame_{len(frames):05d}.vtu"
        write_frame(out / name, sim.particles)
        frames.append((sim.t, name))
        write_pvd(out / f"{args.scene}.pvd", frames)

    nfluid = int(sim.fluid().sum())
    frame()
    next_frame = args.frame_interval
    start = time.perf_counter()
    bar = tqdm(total=args.steps if args.steps else t_end, disable=args.quiet or None,
               unit="step" if args.steps else "s", bar_format="{l_bar}{bar}| {n:.3g}/{total:.3g} "
               "[{elapsed}<{remaining}, {postfix}]")
    try:
        while (sim.step_count < args.steps) if args.steps else (sim.t < t_end - 1e-12):
            sim.step()
            bar.update(1 if args.steps else sim.dt)
            if sim.step_count % 50 == 0:
                rate = nfluid * sim.step_count / (time.perf_counter() - start)
                bar.set_postfix_str(f"t={sim.t:.3f} s, step {sim.step_count}, {rate:.3g} p-steps/s")
            if sim.t >= next_frame - 1e-12:
                frame()
                next_frame += args.frame_interval
    except Divergence as err:
        bar.close()
        frame()
        print(f"telesph: run stopped: {err}; last state in {out / frames[-1][1]}", file=sys.stderr)
        return 3
    bar.close()
    wall = time.perf_counter() - start
    if frames[-1][0] != sim.t:
        frame()
    print(f"{args.scene}: {sim.step_count} steps to t = {sim.t:.4g} s, {nfluid} fluid particles, "
          f"{wall:.2f} s wall, {nfluid * sim.step_count / wall:.3g} fluid particle-steps/s, "
          f"{len(frames)} frames in {out}/{args.scene}.pvd")
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="telesph", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("run", help="run a scene")
    p.add_argument("scene")
    p.add_argument("--out", help="run directory (default runs/SCENE)")
    p.add_argument("--t-end", type=float, help="end time, s")
    p.add_argument("--steps", type=int, help="number of steps instead of an end time")
    p.add_argument("--frame-interval", type=float, default=0.02, help="s between frames")
    p.add_argument("--quiet", action="store_true")
    p.set_defaults(func=cmd_run)
    p = sub.add_parser("plan", help="print the stage pipeline of a scene")
    p.add_argument("scene")
    p.set_defaults(func=cmd_plan)
    sub.add_parser("scenes", help="list built-in scenes").set_defaults(func=cmd_scenes)
    args = parser.parse_args(argv)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("default")
            return args.func(args)
    except SceneError as err:
        print(f"telesph: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
