"""The ``telesph`` command: run, plan and list scenes.

    telesph run SCENE [--out DIR] [--set KEY=VALUE ...] [--t-end T | --steps N] [--resume]
    telesph plan SCENE [--set KEY=VALUE ...]
    telesph show SCENE [--profile NAME] [--set KEY=VALUE ...]   the resolved scene as TOML
    telesph sweep SCENE --grid KEY=V1,V2 [--grid ...] [--zip] [--repeat N] [--workers N]
                  [--threads N] [--dask ADDRESS] [--set ...] [--t-end T | --steps N] [--out DIR]
    telesph scenes
    telesph cache [--prune [--days D] [--dry-run]]

SCENE is a built-in scene name or a path to a TOML scene file. Every scene
command takes ``--profile NAME`` (``paper``: the paper's literal choices),
which fills the keys the profile fixes that the scene does not set itself, as
``--set profile=NAME`` before the other ``--set``. A user's
mistake ends with one line naming the file, the key and what is allowed
(exit status 2), never a traceback; a diverged run exits with 3, an
interrupted one with 130. A sweep exits with 0 when every variant completed or
diverged (both are rows of its table), 1 when one failed otherwise.
"""

from __future__ import annotations

import argparse
import logging
import sys
import warnings
from pathlib import Path

from . import scenefile
from .scene import SceneError
from .sweep_metrics import METRICS


def _sets(args) -> list[str]:
    """The ``--set`` overrides, ``--profile NAME`` first as ``profile=NAME``; SceneError
    naming ``--profile`` when a ``--set profile=...`` gives another name."""
    sets = list(args.set or ())
    if args.profile is None:
        return sets
    for item in sets:
        path, _, text = item.partition("=")
        if path.strip() == "profile" and scenefile.parse_value(text.strip()) != args.profile:
            raise SceneError("--profile", args.profile, f"differs from --set {item.strip()}: "
                             "give the profile once")
    return [f"profile={args.profile}", *sets]


def _load(args):
    return scenefile.load(args.scene, _sets(args))


def cmd_scenes(args) -> int:
    for name in scenefile.builtin_names():
        raw, _ = scenefile.read_raw(name)
        print(f"{name:<22} {raw.get('dim')}D")
    return 0


def cmd_plan(args) -> int:
    from .simulation import Simulation

    print(Simulation(_load(args)).describe_plan())
    return 0


def cmd_show(args) -> int:
    scene, report = scenefile.load_with_report(args.scene, _sets(args))
    print("\n".join(report.lines()))
    print(scenefile.dumps(scene), end="")
    return 0


def _check_length(args) -> None:
    """--steps and --t-end: at most one, each in range (an infinite end never comes)."""
    scenefile.check_length(args.steps, args.t_end, keys=("--steps", "--t-end"))
    if args.out is not None and not args.out.strip():
        raise SceneError("--out", args.out, "a folder name (leave --out out for the default)")


def cmd_run(args) -> int:
    from .runner import Run, StopSignals

    _check_length(args)
    sets = _sets(args)
    scene = scenefile.load(args.scene, sets)
    out = Path(args.out) if args.out else Path("runs") / scene.name
    with StopSignals():  # from here on, SIGINT / SIGTERM stop the run with a checkpoint
        run = Run(scene, out, source=args.scene, overrides=tuple(sets),
                  steps=args.steps, t_end=args.t_end, resume=args.resume,
                  overwrite=args.overwrite, quiet=args.quiet)
        result = run.execute()
    if result.status == "diverged":
        print(f"telesph: run stopped: {result.error}\n  last good state: {out}/checkpoints/"
              f"last_good.npz and {out}/frames/last_good.vtu", file=sys.stderr)
        return 3
    if result.status == "interrupted":
        print(f"telesph: {result.error or 'interrupted'} at step {result.steps}; checkpoint "
              f"written, continue with --resume --out {out}", file=sys.stderr)
        return result.info.get("exit_status", 130)
    if result.info.get("already_done"):
        print(f"{scene.name}: the run in {out} had already reached step {result.steps}, t = "
              f"{result.t:.4g} s: nothing to do", file=sys.stderr)
        return 0
    rate = result.info["fluid_particle_steps_per_s"]
    print(f"{scene.name}: {result.steps} steps to t = {result.t:.4g} s, "
          f"{result.info['particles']['fluid']} fluid particles, {result.wall_s:.2f} s wall, "
          f"{rate:.3g} fluid particle-steps/s; run directory {out}, "
          f"frames {out}/{scene.name}.pvd")
    return 0


def cmd_sweep(args) -> int:
    from .sweep import parse_grid, run_sweep

    _check_length(args)
    grid = parse_grid(args.grid or ())
    out = Path(args.out) if args.out else Path("sweeps") / Path(args.scene).stem
    res = run_sweep(args.scene, grid, out, sets=tuple(_sets(args)), zipped=args.zip,
                    repeat=args.repeat, workers=args.workers, threads=args.threads,
                    dask=args.dask, steps=args.steps, t_end=args.t_end,
                    metrics=args.metric or None, progress=not args.quiet)
    counts: dict[str, int] = {}
    for r in res.rows:
        counts[r["status"]] = counts.get(r["status"], 0) + 1
    print(f"sweep of {args.scene}: {len(res.rows)} runs (" + ", ".join(
        f"{n} {s}" for s, n in sorted(counts.items())) + f"); table {res.table}"
        + (f", plot {res.plot}" if res.plot else ""))
    for r in res.failed:
        first = (str(r["error"]).splitlines() or [""])[0]
        print(f"  {r['variant']}: {r['status']}: {first}", file=sys.stderr)
    if res.interrupted:
        print("telesph: sweep interrupted; run the same command again to resume it",
              file=sys.stderr)
        return 130
    # a diverged variant is a result; a failed one (an error other than divergence) is not
    return 1 if any(r["status"] == "failed" for r in res.rows) else 0


def cmd_cache(args) -> int:
    from . import numba_cache

    print(f"numba cache of this source: {numba_cache.CACHE_DIR}")
    if args.prune:
        gone = numba_cache.prune(args.days, dry_run=args.dry_run)
        verb = "would remove" if args.dry_run else "removed"
        print(f"{verb} {len(gone)} folder(s) of other versions unused for {args.days:g} days"
              + "".join(f"\n  {p}" for p in gone))
    return 0


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="telesph", description="SPH fluids and telescopic bodies")
    sub = p.add_subparsers(dest="command", required=True)

    def scene_args(q):
        q.add_argument("scene", help="built-in scene name or path to a .toml scene file")
        q.add_argument("--set", action="append", metavar="KEY=VALUE",
                       help="override a scene key, e.g. --set solver.dt=1e-4 (repeatable)")
        q.add_argument("--profile", metavar="NAME",
                       help="a named set of scene keys: paper (the paper's literal choices, "
                       "docs/method.md) or default; fills the keys it fixes that the scene and "
                       "--set do not set (as --set profile=NAME before the other --set)")

    q = sub.add_parser("run", help="run a scene into a run directory")
    scene_args(q)
    q.add_argument("--out", help="run directory (default runs/NAME)")
    q.add_argument("--t-end", type=float, help="end time (s), instead of solver.t_end")
    q.add_argument("--steps", type=int, help="stop after this many steps in all")
    q.add_argument("--resume", action="store_true", help="continue from the last checkpoint")
    q.add_argument("--overwrite", action="store_true", help="replace a run already in --out")
    q.add_argument("--quiet", action="store_true", help="no progress output")
    q.set_defaults(func=cmd_run)
    q = sub.add_parser("plan", help="print the stage pipeline and particle counts")
    scene_args(q)
    q.set_defaults(func=cmd_plan)
    q = sub.add_parser("show", help="print the resolved scene as TOML")
    scene_args(q)
    q.set_defaults(func=cmd_show)
    q = sub.add_parser("sweep", help="run a scene over a grid of overrides into one table")
    scene_args(q)
    q.add_argument("--grid", action="append", metavar="KEY=V1,V2,...",
                   help="a scene key and the values to sweep (repeatable; commas inside [] "
                   "or quotes do not split)")
    q.add_argument("--zip", action="store_true",
                   help="pair the grids' values element-wise instead of their product")
    q.add_argument("--repeat", type=int, default=1, help="runs of each variant (default 1)")
    q.add_argument("--workers", type=int, help="parallel runs (default: the cores, at most "
                   "one per variant)")
    q.add_argument("--threads", type=int, help="numba threads per run (default: the cores "
                   "divided by the workers; 1 with --dask)")
    q.add_argument("--dask", metavar="ADDRESS", help="submit the runs to this dask.distributed "
                   "scheduler (tcp://host:port) instead of the local pool")
    q.add_argument("--metric", action="append", metavar="NAME",
                   help="a metric to gather (repeatable; default all: " + ", ".join(METRICS)
                   + ")")
    q.add_argument("--out", help="sweep directory (default sweeps/SCENE)")
    q.add_argument("--t-end", type=float, help="end time of every run (s)")
    q.add_argument("--steps", type=int, help="steps of every run")
    q.add_argument("--quiet", action="store_true", help="no progress bar")
    q.set_defaults(func=cmd_sweep)
    sub.add_parser("scenes", help="list the built-in scenes").set_defaults(func=cmd_scenes)
    q = sub.add_parser("cache", help="where compiled kernels are kept; --prune removes old ones")
    q.add_argument("--prune", action="store_true", help="remove the folders of other source "
                   "versions not written to for --days days")
    q.add_argument("--days", type=float, default=30.0, help="age for --prune (default 30)")
    q.add_argument("--dry-run", action="store_true", help="with --prune: only list them")
    q.set_defaults(func=cmd_cache)
    return p


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    logging.basicConfig(level=logging.WARNING if getattr(args, "quiet", False) else logging.INFO,
                        format="%(asctime)s %(message)s", datefmt="%H:%M:%S")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("default")
            return args.func(args)
    except SceneError as err:
        if getattr(args, "scene", None) and not err.key.startswith(("-", "SCENE", "TOML")):
            err.at(scenefile.source_of(args.scene))  # found while building: name the file too
        print(f"telesph: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:  # before the run's handler, or a second Ctrl-C
        print("telesph: interrupted; --resume continues from the last checkpoint, if any",
              file=sys.stderr)
        return 130


if __name__ == "__main__":
    raise SystemExit(main())
