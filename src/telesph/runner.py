"""The run loop: step a scene and keep its run directory, never losing work.

A run directory holds ``scene.toml`` (the resolved scene), ``run.json``
(provenance and totals), ``diagnostics.csv``, ``frames/*.vtu`` with the
ParaView index ``NAME.pvd``, and ``checkpoints/``. Every file is written to
a temporary name and renamed. A run that diverges stops with the error and
writes its last good state (``checkpoints/last_good.npz`` and
``frames/last_good.vtu``); Ctrl-C writes a checkpoint between two steps;
``resume`` continues from the newest checkpoint and ends bitwise identical to
an uninterrupted run at the same thread count.
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import logging
import math
import os
import shutil
import signal
import sys
import threading
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import provenance, scenefile
from .clock import Divergence
from .output import atomic_write, write_frame, write_pvd
from .particles import PHASE_FLUID, PHASE_WALL
from .runlock import RunLock
from .scene import Scene, SceneError
from .scenefile import first_difference
from .simulation import Simulation

log = logging.getLogger("telesph")

DIAGNOSTICS = ("step", "t", "dt", "kinetic", "potential", "spring", "max_speed",
               "max_density_error", "mean_density_error", "momentum_x", "momentum_y",
               "momentum_z", "ldens_min", "ldens_max", "collision_loops", "collision_contacts")
INTEGER_COLUMNS = {"step", "collision_loops", "collision_contacts"}
KEEP_CHECKPOINTS = 2


@dataclass
class RunResult:
    """How a run ended: ``status`` is completed, diverged or interrupted."""

    status: str
    out: Path
    steps: int
    t: float
    wall_s: float
    error: str | None = None
    info: dict = field(default_factory=dict)


def diagnostics_row(sim: Simulation) -> list[float]:
    """One row of diagnostics.csv for the current state (names in DIAGNOSTICS)."""
    P = sim.particles
    sel = sim.moving()
    fluid = P["phase"] == PHASE_FLUID
    err = np.abs(P["rho"][fluid].astype(float) / P["rho0"][fluid] - 1.0)
    speed = np.linalg.norm(P.v[sel].astype(float), axis=1)
    mom = np.zeros(3)
    mom[: P.dim] = sim.momentum()
    ldens = P["ldens"][P["phase"] > 0]
    scratch = sim.ctx.scratch
    lmin, lmax = (float(ldens.min()), float(ldens.max())) if ldens.size else (1.0, 1.0)
    return [sim.step_count, sim.t, sim.dt, sim.kinetic_energy(), sim.potential_energy(),
            sim.spring_energy(), float(speed.max()) if speed.size else 0.0,
            float(err.max()) if err.size else 0.0, float(err.mean()) if err.size else 0.0,
            *mom.tolist(), lmin, lmax, scratch.collision_loops, scratch.collision_contacts]


STOP_EXIT = {signal.SIGINT: 130, signal.SIGTERM: 143}  # 128 + the signal's number


def _save_npz(path: Path, arrays: dict) -> None:
    def write(tmp):
        with open(tmp, "wb") as f:
            np.savez(f, **arrays)
    atomic_write(path, write)


def state_checksum(arrays: dict) -> str:
    """SHA-256 (hex) of named arrays: names, dtypes, shapes and bytes, in name order."""
    digest = hashlib.sha256()
    for name in sorted(arrays):
        arr = np.ascontiguousarray(arrays[name])
        digest.update(f"{name}|{arr.dtype.str}|{arr.shape}|".encode())
        digest.update(arr.tobytes())
    return digest.hexdigest()


class CheckpointError(RuntimeError):
    """A checkpoint that cannot be used (the message says why)."""


def load_checkpoint(path: Path) -> dict:
    """The arrays of a checkpoint, verified against its checksum; raises CheckpointError."""
    try:
        with np.load(path) as data:
            state = {k: data[k] for k in data.files}
    except Exception as err:  # noqa: BLE001 - zip, pickle and OS errors all mean "damaged"
        raise CheckpointError(f"unreadable ({type(err).__name__}: {err})") from None
    saved = state.pop("checksum", None)
    if saved is not None and bytes(saved).decode(errors="replace") != state_checksum(state):
        raise CheckpointError("its checksum does not match its contents")
    for key in ("run_meta", "clock", "counters", "particles/pid"):
        if key not in state:
            raise CheckpointError(f"it has no {key!r} entry")
    return state


class StopSignals:
    """SIGINT and SIGTERM set a flag instead of killing the process (main thread only).

    The run loop checks the flag between steps, writes a checkpoint and ends
    with the signal's exit status (130, 143). A second signal of the same
    kind acts at once (KeyboardInterrupt, or exit 143). Used as a context
    manager; nested uses share the outer one, so the command line can install
    it before the scene is built and a signal during the build is honoured
    at the first step.
    """

    _active: StopSignals | None = None

    def __init__(self):
        self.signum: int | None = None
        self._previous: dict = {}
        self._outer: StopSignals | None = None

    def _handle(self, signum, frame) -> None:
        if self.signum == signum:  # asked twice: stop now
            if signum == signal.SIGINT:
                raise KeyboardInterrupt
            raise SystemExit(STOP_EXIT[signal.SIGTERM])
        self.signum = signum

    def __enter__(self) -> StopSignals:
        if StopSignals._active is not None:
            self._outer = StopSignals._active
            return self._outer
        if threading.current_thread() is threading.main_thread():
            for sig in STOP_EXIT:
                self._previous[sig] = signal.signal(sig, self._handle)
        StopSignals._active = self
        return self

    def __exit__(self, *exc) -> None:
        if self._outer is not None:
            return
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)
        StopSignals._active = None


class Run:
    """One run of a scene into a run directory."""

    def __init__(self, scene: Scene, out: Path, *, source: str | None = None,
                 overrides: tuple[str, ...] = (), steps: int | None = None,
                 t_end: float | None = None, resume: bool = False, overwrite: bool = False,
                 quiet: bool = False, extra_info: dict | None = None):
        self.out = Path(out)
        self.frames_dir = self.out / "frames"
        self.ckpt_dir = self.out / "checkpoints"
        self.scene = scene
        self.source = source
        self.overrides = tuple(overrides)
        self.steps = steps
        scenefile.check_length(steps, t_end, exclusive=False)  # with both, steps end it
        self.t_end = scene.solver.t_end if t_end is None else float(t_end)
        self.quiet = quiet
        self.extra_info = dict(extra_info or {})
        if not (self.t_end > 0 and math.isfinite(self.t_end)):  # a scene never validated
            raise SceneError("t_end", self.t_end, "a finite time > 0 (s)")
        if t_end is not None and steps is None:
            scenefile.check_run_length(scene, self.t_end, given_as="--t-end")
        self.frames: list[tuple[float, str]] = []
        self.next_frame = 0.0
        self.skipped_checkpoints: list[str] = []
        check_out_dir(self.out, must_exist=resume)
        self.lock = RunLock(self.out).acquire()  # one writer: held until execute() ends
        try:
            if resume:
                self._check_resumable()
            else:
                self._prepare_fresh(overwrite)
            self.sim = Simulation(scene)
            self.resumed_from = self._restore() if resume else None
        except BaseException:
            self.lock.release()
            raise

    # -- directory ----------------------------------------------------------
    def _prepare_fresh(self, overwrite: bool) -> None:
        if (self.out / "run.json").exists() and not overwrite:
            raise SceneError("--out", str(self.out), "already holds a run: pass --resume to "
                             "continue it, --overwrite to replace it, or choose another --out")
        for sub in (self.frames_dir, self.ckpt_dir):
            if sub.exists():
                shutil.rmtree(sub)
        for name in ("diagnostics.csv", "run.json", "scene.toml"):
            (self.out / name).unlink(missing_ok=True)
        self.frames_dir.mkdir(parents=True, exist_ok=True)
        self.ckpt_dir.mkdir(parents=True, exist_ok=True)
        atomic_write(self.out / "scene.toml",
                     lambda tmp: Path(tmp).write_text(scenefile.dumps(self.scene)))
        header = ",".join(DIAGNOSTICS) + "\n"
        atomic_write(self.out / "diagnostics.csv", lambda tmp: Path(tmp).write_text(header))

    def _check_resumable(self) -> None:
        saved = self.out / "scene.toml"
        if not saved.exists():
            raise SceneError("--resume", str(self.out), "no scene.toml there: not a run "
                             "directory")
        before = scenefile.to_dict(scenefile.load(str(saved)))
        now = scenefile.to_dict(self.scene)
        before["solver"].pop("t_end")
        now["solver"].pop("t_end")
        if before != now:
            diff = first_difference(before, now)
            raise SceneError("--resume", str(self.out), f"the scene differs from the run's "
                             f"scene.toml at {diff}: resume needs the same scene")

    def _checkpoints(self) -> list[Path]:
        return sorted(self.ckpt_dir.glob("step_*.npz"))

    def _restore(self) -> int | None:
        """Continue from the newest good checkpoint (a damaged one is skipped, with a
        warning saying which and why); None when there is none yet (the run was stopped
        before its first checkpoint): it starts again from step 0."""
        paths = self._checkpoints()
        if not paths:
            log.warning("%s has no checkpoint yet (stopped before its first one): starting "
                        "the run again from step 0", self.out)
            self._prepare_fresh(overwrite=True)
            return None
        for path in reversed(paths):
            try:
                state = load_checkpoint(path)
                break
            except CheckpointError as err:
                log.warning("checkpoint %s is damaged: %s; trying the one before it", path, err)
                self.skipped_checkpoints.append(f"{path.name}: {err}")
        else:
            raise SceneError("--resume", str(self.out), "no good checkpoint to resume from: "
                             + "; ".join(self.skipped_checkpoints))
        for bad in paths[paths.index(path) + 1:]:  # kept for inspection, out of the rotation
            bad.rename(bad.with_name(bad.name + ".damaged"))
        meta = json.loads(bytes(state.pop("run_meta")).decode())
        self.sim.set_state(state)
        self.frames = [tuple(f) for f in meta["frames"]]
        self.next_frame = meta["next_frame"]
        step = self.sim.step_count
        self._truncate_diagnostics(step)
        write_pvd(self.out / f"{self.scene.name}.pvd", self.frames)
        log.info("resumed %s from %s (step %d, t = %.6g s)", self.out, path.name, step,
                 self.sim.t)
        return step

    def _truncate_diagnostics(self, step: int) -> None:
        path = self.out / "diagnostics.csv"
        rows = list(csv.reader(io.StringIO(path.read_text())))
        keep = [rows[0]] + [r for r in rows[1:] if len(r) == len(DIAGNOSTICS)
                            and float(r[0]) <= step]
        buf = io.StringIO()
        csv.writer(buf, lineterminator="\n").writerows(keep)
        atomic_write(path, lambda tmp: Path(tmp).write_text(buf.getvalue()))

    # -- outputs ------------------------------------------------------------
    def _frame(self, name: str | None = None) -> None:
        if name is None:
            name = f"frame_{len(self.frames):05d}.vtu"
            self.frames.append((self.sim.t, f"frames/{name}"))
        write_frame(self.frames_dir / name, self.sim.particles, self.scene.output.fields,
                    self.scene.output.walls_in_frames)
        write_pvd(self.out / f"{self.scene.name}.pvd", self.frames)

    def _diagnostics(self) -> None:
        row = diagnostics_row(self.sim)
        with open(self.out / "diagnostics.csv", "a") as f:
            f.write(",".join(str(int(v)) if name in INTEGER_COLUMNS else repr(float(v))
                             for name, v in zip(DIAGNOSTICS, row, strict=True)) + "\n")

    def _checkpoint(self, name: str | None = None) -> Path:
        state = self.sim.get_state()
        meta = {"frames": self.frames, "next_frame": self.next_frame}
        state["run_meta"] = np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8)
        state["checksum"] = np.frombuffer(state_checksum(state).encode(), dtype=np.uint8)
        path = self.ckpt_dir / (name or f"step_{self.sim.step_count:09d}.npz")
        _save_npz(path, state)
        if name is None:
            for old in self._checkpoints()[:-KEEP_CHECKPOINTS]:
                old.unlink(missing_ok=True)
        return path

    def _write_last_good(self, step: int) -> None:
        """Write ``last_good.npz`` and ``.vtu``: the state after ``step`` steps, the last that
        passed every check, with the densities, pressures and accelerations of its own step
        (the failing step overwrote them). Taken from the newest checkpoint at or before it
        and stepped forward (a run is deterministic at a fixed thread count); the simulation
        is left at that state."""
        sim = self.sim
        seconds = dict(sim.stage_seconds)
        for path in reversed(self._checkpoints()):
            if int(path.stem.split("_")[1]) > step:
                continue
            try:
                state = load_checkpoint(path)
            except CheckpointError:
                continue
            state.pop("run_meta")
            sim.set_state(state)
            if step > sim.step_count:
                log.info("writing the last good state: stepping from %s to step %d", path.name,
                         step)
            try:
                with warnings.catch_warnings():  # said already, on the way there
                    warnings.simplefilter("ignore")
                    while sim.step_count < step:
                        sim.step()
            except Divergence:  # not expected (the same steps passed before): keep what is
                log.warning("the steps up to the last good state failed again")
            break
        sim.stage_seconds = seconds  # the run's timing, not the replay's
        self._checkpoint("last_good.npz")
        self._frame("last_good.vtu")

    def _info(self, status: str, started: str, wall: float, steps_done: int,
              error: str | None) -> dict:
        P = self.sim.particles
        nfluid = P.count(PHASE_FLUID)
        moving = int(self.sim.moving().sum())
        info = {
            "status": status,
            "scene": self.scene.name,
            "source": self.source,
            "overrides": list(self.overrides),
            "command": sys.argv,
            "version": provenance.versions(),
            "commit": provenance.git_commit(),
            "machine": provenance.machine_info(),
            "threads": self.sim.threads,
            "serial": self.scene.solver.serial,
            "start": started,
            "end": provenance.utc_now(),
            "steps": self.sim.step_count,
            "steps_this_session": steps_done,
            "resumed_from_step": self.resumed_from,
            "t": self.sim.t,
            "particles": {"fluid": nfluid, "wall": P.count(PHASE_WALL), "moving": moving},
            "wall_s": wall,
            "fluid_particle_steps_per_s": nfluid * steps_done / wall if wall > 0 else None,
            "stage_seconds": self.sim.stage_seconds,
            "error": error,
            "skipped_checkpoints": self.skipped_checkpoints,
        }
        info.update(self.extra_info)
        return info

    def _write_info(self, info: dict) -> None:
        text = json.dumps(info, indent=2, default=str) + "\n"
        atomic_write(self.out / "run.json", lambda tmp: Path(tmp).write_text(text))

    # -- the loop -----------------------------------------------------------
    def _done(self) -> bool:
        if self.steps is not None:
            return self.sim.step_count >= self.steps
        return self.sim.t >= self.t_end - 1e-12 * max(1.0, self.t_end)

    def _advance_frame_time(self) -> None:
        """Move next_frame past the current time by whole frame intervals."""
        fi, t = self.scene.output.frame_interval, self.sim.t + 1e-12
        if (t - self.next_frame) / fi > 1000:  # a step spanning many intervals: no loop
            q = t / fi
            nxt = (math.floor(q) + 1) * fi if math.isfinite(q) else t
            self.next_frame = nxt if nxt > t else math.nextafter(t, math.inf)
            return
        while self.next_frame <= t:
            self.next_frame += fi

    def execute(self) -> RunResult:
        """Run to the end (or divergence, or SIGINT / SIGTERM) and return how it ended;
        the run directory's lock is released at the end."""
        try:
            if self.resumed_from is not None and self._done():
                # a finished run resumed: nothing to add (no duplicate rows, run.json kept)
                info = json.loads((self.out / "run.json").read_text()) if (
                    self.out / "run.json").exists() else {}
                info["already_done"] = True
                return RunResult("completed", self.out, self.sim.step_count, self.sim.t, 0.0,
                                 None, info)
            with StopSignals() as stop:
                return self._execute(stop)
        finally:
            self.lock.release()

    def _execute(self, stop: StopSignals) -> RunResult:
        sim, out_cfg = self.sim, self.scene.output
        started = provenance.utc_now()
        self._write_info(self._info("running", started, 0.0, 0, None))
        if self.resumed_from is None:
            self._diagnostics()
            if out_cfg.frame_interval > 0:
                self._frame()
                self.next_frame = out_cfg.frame_interval
            self._checkpoint()  # step 0: a run stopped at any moment can be resumed
        progress = _Progress(self, quiet=self.quiet)
        start = time.perf_counter()
        last_ckpt = start
        steps_done = 0
        status, error = "completed", None
        try:
            while not self._done():
                if stop.signum is not None:
                    status = "interrupted"
                    error = f"stopped by {signal.Signals(stop.signum).name}"
                    self._checkpoint()
                    break
                sim.step()
                steps_done += 1
                if sim.step_count % out_cfg.diagnostics_every == 0:
                    self._diagnostics()
                if out_cfg.frame_interval > 0 and sim.t >= self.next_frame - 1e-12:
                    self._frame()
                    self._advance_frame_time()
                now = time.perf_counter()
                if (sim.step_count % out_cfg.checkpoint_every == 0
                        or now - last_ckpt > out_cfg.checkpoint_seconds):
                    self._checkpoint()
                    last_ckpt = now
                progress.update(steps_done, now - start)
        except Divergence as err:
            status, error = "diverged", str(err)
            self._write_last_good(err.step)
        finally:
            progress.close()
        wall = time.perf_counter() - start
        if status == "completed":
            self._diagnostics()
            if out_cfg.frame_interval > 0 and self.frames and self.frames[-1][0] != sim.t:
                self._frame()
            self._checkpoint()
        info = self._info(status, started, wall, steps_done, error)
        if status == "interrupted":
            info["exit_status"] = STOP_EXIT[stop.signum]
        self._write_info(info)
        return RunResult(status, self.out, sim.step_count, sim.t, wall, error, info)


def check_out_dir(out: Path, must_exist: bool = False) -> None:
    """Refuse (SceneError on ``--out``) a run directory that cannot be made or written,
    before anything is built: a file in its place, a parent that is a file, no permission."""
    if str(out).strip() == "":
        raise SceneError("--out", str(out), "a folder name")
    if out.exists() and not out.is_dir():
        raise SceneError("--out", str(out), "is a file, not a folder: choose another --out")
    if must_exist and not out.is_dir():
        raise SceneError("--resume", str(out), "no such folder: nothing to resume")
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / f".write-test-{os.getpid()}"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as err:
        raise SceneError("--out", str(out), f"cannot be written ({err.strerror or err}): "
                         "choose another --out") from None


class _Progress:
    """tqdm on a terminal, log lines every 10 % otherwise, nothing when quiet."""

    def __init__(self, run: Run, quiet: bool):
        self.run = run
        self.nfluid = max(run.sim.particles.count(PHASE_FLUID), 1)
        self.bar = None
        self.quiet = quiet
        self.by_steps = run.steps is not None
        self.total = run.steps if self.by_steps else run.t_end
        self.next_log = 0.1
        if not quiet and sys.stderr.isatty():
            from tqdm import tqdm

            self.bar = tqdm(total=self.total, unit="step" if self.by_steps else "s",
                            bar_format="{l_bar}{bar}| {n:.4g}/{total:.4g} [{elapsed}<{remaining}"
                            "{postfix}]")
            self.bar.update(self._done())

    def _done(self) -> float:
        sim = self.run.sim
        return sim.step_count if self.by_steps else sim.t

    def update(self, steps: int, wall: float) -> None:
        if self.quiet or steps % 10:
            return
        sim = self.run.sim
        rate = self.nfluid * steps / wall if wall > 0 else 0.0
        frac = self._done() / self.total if self.total else 1.0
        if self.bar is not None:
            self.bar.n = self._done()
            self.bar.set_postfix_str(f"t={sim.t:.4g} s, step {sim.step_count}, "
                                     f"{rate:.3g} particle-steps/s", refresh=True)
        elif frac >= self.next_log:
            log.info("%s: t = %.4g s (%.0f %%), step %d, %.3g particle-steps/s",
                     self.run.scene.name, sim.t, 100 * frac, sim.step_count, rate)
            self.next_log += 0.1

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
