"""Running a measurement in a fresh worker process, and what the reference codes need for it.

:func:`run_worker` starts ``python -m MODULE 'JSON config'`` from the
repository root, reads the worker's result (the last JSON line of its
stdout) and adds how long the process took and how much CPU the rest of the
machine used meanwhile (``other_cores``, from /proc/stat: threaded kernels
slow down many times over when another process holds a core, so a caller
can discard and redo a busy run). :func:`reference_status` says which
reference codes are installed, without importing them; :func:`splash_env`
is the environment pySPlisHSPlasH's worker needs: its import segfaults
unless ``LD_PRELOAD`` names the system's ``libGLdispatch.so.0``
(:data:`GLDISPATCH`; its wheel's bundled GL libraries clash with the
system's), found by :func:`gldispatch_path`.

The workers: :data:`SPLASH_WORKER` (:mod:`refcodes.splash`),
:data:`PYSPH_3D_WORKER` (:mod:`refcodes.pysph_dam_break_3d`) and
:data:`PYSPH_2D_WORKER` (:mod:`refcodes.pysph_dam_break_2d`); telesph's own
throughput worker is ``benchmarks._throughput_worker``.
"""

from __future__ import annotations

import importlib.util
import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parent.parent
WORKER_TIMEOUT_S = 900.0  # a worker still running after this long is killed (WorkerError)
GLDISPATCH = "libGLdispatch.so.0"  # pySPlisHSPlasH's import segfaults without it preloaded

SPLASH_WORKER = "refcodes.splash"
PYSPH_3D_WORKER = "refcodes.pysph_dam_break_3d"
PYSPH_2D_WORKER = "refcodes.pysph_dam_break_2d"
MODULES = {"pySPlisHSPlasH": "pysplishsplash", "PySPH": "pysph"}  # import names
DISTRIBUTIONS = {"pySPlisHSPlasH": "pysplishsplash", "PySPH": "pysph"}  # pip names


def gldispatch_path() -> str | None:
    """Path of the system's ``libGLdispatch.so.0`` (``ldconfig -p``, then usual folders)."""
    try:
        out = subprocess.run(["ldconfig", "-p"], capture_output=True, text=True,
                             timeout=30).stdout
        for line in out.splitlines():
            if line.strip().startswith(GLDISPATCH) and "=>" in line:
                path = line.split("=>", 1)[1].strip()
                if os.path.exists(path):
                    return path
    except (OSError, subprocess.SubprocessError):
        pass
    for folder in ("/lib/x86_64-linux-gnu", "/usr/lib/x86_64-linux-gnu", "/usr/lib64",
                   "/usr/lib"):
        path = os.path.join(folder, GLDISPATCH)
        if os.path.exists(path):
            return path
    return None


def reference_status() -> dict:
    """For each reference code: installed (found without importing it), module, version.

    pySPlisHSPlasH's entry also has ``ld_preload``: :func:`gldispatch_path`.
    """
    from importlib import metadata as md

    out = {}
    for code, module in MODULES.items():
        try:
            found = importlib.util.find_spec(module) is not None
        except (ImportError, ValueError):
            found = False
        try:
            version = md.version(DISTRIBUTIONS[code])
        except md.PackageNotFoundError:
            version = None
        out[code] = {"installed": found, "module": module, "version": version}
    out["pySPlisHSPlasH"]["ld_preload"] = gldispatch_path()
    return out


def splash_env(threads: int, preload: str | None) -> dict:
    """The environment of a pySPlisHSPlasH worker: ``OMP_NUM_THREADS``, ``LD_PRELOAD``.

    ``preload`` is the ``ld_preload`` of :func:`reference_status` (left out when None).
    """
    return {"OMP_NUM_THREADS": str(threads), **({"LD_PRELOAD": preload} if preload else {})}


def system_busy_cpu_s() -> float | None:
    """CPU seconds all processes of the machine have been busy since boot (/proc/stat).

    Sums user, nice, system, irq, softirq and steal over every CPU; idle and
    iowait are left out. The difference over an interval, less the CPU time of
    one's own processes, is what the rest of the machine used meanwhile. None
    where /proc/stat is missing.
    """
    try:
        with open("/proc/stat", encoding="ascii") as f:
            fields = f.readline().split()
        ticks = [int(x) for x in fields[1:9]]
        hz = os.sysconf("SC_CLK_TCK")
    except (OSError, ValueError, IndexError, AttributeError):
        return None
    user, nice, system, _idle, _iowait, irq, softirq, steal = ticks
    return (user + nice + system + irq + softirq + steal) / hz


def own_cpu_s() -> float:
    """CPU seconds (user + system) of this process and its finished children."""
    me, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(
        resource.RUSAGE_CHILDREN)
    return me.ru_utime + me.ru_stime + kids.ru_utime + kids.ru_stime


class WorkerError(RuntimeError):
    """A worker process failed; ``stderr`` holds the end of its error output."""

    def __init__(self, message: str, stderr: str = ""):
        super().__init__(message)
        self.stderr = stderr


def last_json_line(stdout: str) -> dict:
    """The last stdout line that is a JSON object (libraries may log to stdout too)."""
    for line in reversed(stdout.splitlines()):
        line = line.strip()
        if line.startswith("{"):
            try:
                return json.loads(line)
            except json.JSONDecodeError:
                continue
    raise json.JSONDecodeError("no JSON object line in the worker's stdout", stdout[-200:], 0)


def run_worker(cfg: dict, env_extra: dict | None = None, *, module: str,
               timeout_s: float = WORKER_TIMEOUT_S, base_env: dict | None = None) -> dict:
    """Run one worker process (``python -m module cfg``); returns its result plus ``process_s``.

    The process starts in :data:`REPO_ROOT` with this process's environment
    (or ``base_env``) updated by ``env_extra``. Also ``other_cpu_s``: CPU seconds the rest of
    the machine used while the worker ran (None where /proc/stat is
    missing), and ``other_cores``, that divided by ``process_s``: how many
    cores other work took from the run; ``stderr_tail`` when the worker
    wrote to stderr. Raises :class:`WorkerError` when the worker fails,
    prints no result or runs past ``timeout_s``.
    """
    env = dict(os.environ if base_env is None else base_env)
    env.update(env_extra or {})
    cmd = [sys.executable, "-m", module, json.dumps(cfg)]
    busy0, own0 = system_busy_cpu_s(), own_cpu_s()
    t0 = time.perf_counter()
    try:
        proc = subprocess.run(cmd, cwd=REPO_ROOT, env=env, capture_output=True, text=True,
                              timeout=timeout_s)
    except subprocess.TimeoutExpired as exc:
        raise WorkerError(f"{module} timed out after {timeout_s:.0f} s on {cfg}",
                          str(exc.stderr or "")[-4000:]) from exc
    process_s = time.perf_counter() - t0
    busy1, own1 = system_busy_cpu_s(), own_cpu_s()
    other = None if busy0 is None or busy1 is None else max(0.0, busy1 - busy0 - (own1 - own0))
    if proc.returncode != 0:
        raise WorkerError(f"{module} failed (exit {proc.returncode}) on {cfg}:\n"
                          f"{proc.stderr[-4000:]}", proc.stderr[-4000:])
    try:
        result = last_json_line(proc.stdout)
    except json.JSONDecodeError as exc:
        raise WorkerError(f"{module} printed no result on {cfg}: {exc}",
                          proc.stderr[-4000:]) from exc
    result["process_s"] = process_s
    result["other_cpu_s"] = other
    result["other_cores"] = None if other is None else other / process_s
    if proc.stderr.strip():
        result["stderr_tail"] = proc.stderr[-2000:]
    return result
