"""Where a result came from (package versions, git commit, machine, time) and how it is written.

The one implementation of both for the package and the studies
(``validation/``, ``benchmarks/``, ``paper_figures/``): :func:`record` is the
provenance block every results file starts with, :func:`atomic_path` /
:func:`atomic_write` write any file under a temporary name in the same
folder and ``os.replace`` it onto the target, and :func:`write_json` writes
JSON that way. :func:`relative_to_repo` is how a results file records a path
(a run directory, a scene file): relative to the repository root, never absolute.
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import functools
import json
import os
import platform
import subprocess
import tempfile
from collections.abc import Callable, Iterator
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
    return dict(_versions())


@functools.cache
def _versions() -> dict[str, str | None]:
    # once per process: the modules in memory do not change with the installed metadata
    # after import, and reading it (about 50 ms here) cost every run twice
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


def repo_root(start: Path = PACKAGE_DIR) -> Path | None:
    """The root of the git checkout holding ``start``: the nearest folder at or above it
    with a ``.git`` (a folder, or a worktree's file); None outside a checkout (a wheel)."""
    start = Path(start).resolve()
    for folder in (start, *start.parents):
        if (folder / ".git").exists():
            return folder
    return None


REPO_ROOT = repo_root()  # the package's checkout (None when installed from a wheel)


def _relative(path: str | os.PathLike, folder: str | os.PathLike | None) -> str | None:
    """``path`` relative to ``folder`` (POSIX separators) when inside it, else None; both
    as given (absolute) and with links resolved, so a linked folder still matches."""
    if folder is None:
        return None
    folders = dict.fromkeys((Path(os.path.abspath(folder)), Path(folder).resolve()))
    paths = dict.fromkeys((Path(os.path.abspath(path)), Path(path).resolve()))
    for f in folders:
        for p in paths:
            if p.is_relative_to(f):
                return p.relative_to(f).as_posix()
    return None


def relative_to_repo(path: str | os.PathLike, base: str | os.PathLike | None = None,
                     root: str | os.PathLike | None = REPO_ROOT) -> str:
    """``path`` as a results file records it: never the machine's absolute path.

    Relative to the repository root ``root`` (default :data:`REPO_ROOT`, the package's
    checkout) when ``path`` is inside it, e.g. ``validation/output/runs/...`` (``.`` for
    the root itself); else relative to ``base`` (the results file's folder) when inside
    that (a study whose ``--out`` is outside the checkout); else its last component alone
    (a temporary folder, an interpreter outside the checkout). POSIX separators; a
    relative ``path`` is taken from the current folder. A reader resolves a recorded path
    against the repository root when the results file is inside the repository, else
    against the results file's folder.
    """
    rel = _relative(path, root)
    if rel is None:
        rel = _relative(path, base)
    return Path(os.path.abspath(path)).name if rel is None else rel


def utc_now() -> str:
    """The current UTC time, ISO 8601 to the second."""
    now = _dt.datetime.now(_dt.UTC).replace(microsecond=0)
    return now.isoformat().replace("+00:00", "Z")


def record(root: Path = PACKAGE_DIR) -> dict:
    """The provenance block of a results file: commit, machine, versions, UTC time.

    ``commit`` is :func:`git_commit` of the checkout holding ``root`` (by
    default the package's; ``-dirty`` when tracked code changed, None outside
    a checkout), ``machine`` :func:`machine_info`, ``versions``
    :func:`versions` and ``created_utc`` :func:`utc_now`.
    """
    return {"commit": git_commit(root), "machine": machine_info(), "versions": versions(),
            "created_utc": utc_now()}


def _read_umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


# read once: os.umask can only be read by setting it, which would race with other threads
_UMASK = _read_umask()


@contextlib.contextmanager
def atomic_path(path: Path) -> Iterator[Path]:
    """Yield a temporary path next to ``path``; on success move it onto ``path``.

    The temporary file sits in the same folder (created if missing), so
    ``os.replace`` is atomic: a reader sees the old file or the complete new
    one, never a partial one. Its name ends in ``path``'s suffix, for writers
    that go by it. On an exception the temporary file is removed and
    ``path`` is left as it was.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=f".tmp{path.suffix}",
                               dir=path.parent)
    os.close(fd)
    try:
        os.chmod(tmp, 0o666 & ~_UMASK)  # mkstemp makes 0600; give the usual mode
        yield Path(tmp)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def atomic_write(path: Path, write: Callable[[Path], object]) -> None:
    """Call ``write(tmp_path)``, then move the temporary file onto ``path`` (see atomic_path)."""
    with atomic_path(path) as tmp:
        write(tmp)


def _json_default(obj):
    """numpy scalars and arrays (anything with ``tolist``) as plain JSON values, paths as
    strings, other numbers (``__float__``) as floats."""
    if hasattr(obj, "tolist"):
        return obj.tolist()
    if isinstance(obj, Path):
        return str(obj)
    if hasattr(obj, "__float__"):
        return float(obj)
    raise TypeError(f"{type(obj).__name__} is not JSON serialisable")


def write_json(path: Path, data) -> Path:
    """Write ``data`` as JSON (indent 2, a final newline) to ``path`` atomically; returns ``path``.

    numpy scalars and arrays are written as numbers and lists. The file is
    flushed to disk before it replaces ``path``.
    """
    text = json.dumps(data, indent=2, default=_json_default) + "\n"
    with atomic_path(path) as tmp:
        with open(tmp, "w", encoding="utf-8") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
    return Path(path)
