"""Where a result came from: package versions, git commit, machine, time."""

from __future__ import annotations

import datetime as _dt
import os
import platform
import subprocess
from pathlib import Path

PACKAGE_DIR = Path(__file__).resolve().parent


def cpu_model() -> str | None:
    """The CPU's model name from /proc/cpuinfo (Linux), else ``platform.processor()``."""
    try:
        with open("/proc/cpuinfo", encoding="utf-8", errors="replace") as f:
            for line in f:
                name, _, value = line.partition(":")
                if name.strip() == "model name":
                    return value.strip()
    except OSError:
        pass
    return platform.processor() or None


def total_memory_bytes() -> int | None:
    """Total physical memory in bytes, None where unknown."""
    try:
        return int(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
    except (ValueError, OSError, AttributeError):
        return None


def machine_info() -> dict:
    """Host, platform, CPU model, logical cores (all and usable) and memory (bytes)."""
    try:
        usable = len(os.sched_getaffinity(0))
    except AttributeError:
        usable = os.cpu_count()
    return {"host": platform.node(), "platform": platform.platform(),
            "cpu_model": cpu_model(), "cpu_count": os.cpu_count(), "cpu_usable": usable,
            "memory_bytes": total_memory_bytes()}


def versions() -> dict[str, str | None]:
    """Versions of python, numpy, numba, scipy, meshio and telesph."""
    from importlib import metadata as md

    out: dict[str, str | None] = {"python": platform.python_version()}
    for name in ("telesph", "numpy", "numba", "scipy", "meshio"):
        try:
            out[name] = md.version(name)
        except md.PackageNotFoundError:
            out[name] = None
    return out


def git_commit(root: Path = PACKAGE_DIR) -> str | None:
    """``git rev-parse HEAD`` of the checkout holding ``root``, ``-dirty`` if it has changes.

    Changes to tracked files under any ``output/`` folder (committed results
    that a study rewrites) do not make it dirty: they are results, not code.
    None when ``root`` is not inside a git checkout (an installed wheel) or git is missing.
    """
    try:
        run = dict(cwd=root, capture_output=True, text=True, check=True, timeout=30)
        head = subprocess.run(["git", "rev-parse", "HEAD"], **run).stdout.strip()
        status = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no", "--",
                                 ":/", ":(top,exclude,glob)**/output/**"], **run).stdout
    except (OSError, subprocess.SubprocessError):
        return None
    return (head + ("-dirty" if status.strip() else "")) if head else None


def utc_now() -> str:
    """The current UTC time, ISO 8601 to the second."""
    now = _dt.datetime.now(_dt.UTC).replace(microsecond=0)
    return now.isoformat().replace("+00:00", "Z")
