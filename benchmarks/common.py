"""Helpers shared by the studies: provenance (commit, machine, versions) and atomic output.

Every results JSON is built as ``{**metadata(...), "results": ...}`` so it
records where and how its numbers were measured.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path

from telesph import provenance
from telesph.provenance import machine_info, utc_now, versions

REPO_ROOT = Path(__file__).resolve().parent.parent


def git_commit(root: Path = REPO_ROOT) -> str | None:
    """The checkout's commit, ``-dirty`` when tracked files changed (see telesph.provenance)."""
    return provenance.git_commit(root)


def source_fingerprint(root: Path = REPO_ROOT, folder: str = "src") -> str | None:
    """SHA-256 (hex) over the names and bytes of every ``*.py`` under ``root/folder``.

    Unlike the commit it changes with uncommitted edits, so comparing it at the
    start and the end of a study shows whether the measured code changed meanwhile.
    None if the folder is missing.
    """
    base = Path(root) / folder
    if not base.is_dir():
        return None
    digest = hashlib.sha256()
    for path in sorted(base.rglob("*.py")):
        digest.update(path.relative_to(base).as_posix().encode() + b"\0")
        digest.update(path.read_bytes() + b"\0")
    return digest.hexdigest()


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


def load_average() -> list[float] | None:
    """The 1, 5 and 15 minute load averages (runnable processes), None where unknown."""
    try:
        return [round(x, 2) for x in os.getloadavg()]
    except (OSError, AttributeError):
        return None


def metadata(study: str, threads: int | list[int], parameters: dict, quick: bool,
             source_at_start: str | None = None) -> dict:
    """The provenance block every results JSON starts with (call it when the study ends).

    ``threads`` is the thread count the study ran with, or the list of them
    when it compares several; ``parameters`` holds every input that sets the
    numbers (problem size, steps, repeats, ...). ``source_at_start`` is the
    :func:`source_fingerprint` taken when the study began; ``source_changed``
    says whether the sources differ now (None when not given).
    """
    source = source_fingerprint()
    return {
        "study": study,
        "created_utc": utc_now(),
        "quick": bool(quick),
        "commit": git_commit(),
        "source_sha256": source,
        "source_changed": None if source_at_start is None else source != source_at_start,
        "machine": machine_info(),
        "threads": threads,
        "load_average": load_average(),
        "versions": versions(),
        "parameters": parameters,
    }


@contextlib.contextmanager
def atomic_path(path: Path) -> Iterator[Path]:
    """Yield a temporary path next to ``path``; on success move it onto ``path``.

    The temporary file sits in the same folder, so ``os.replace`` is atomic: a
    reader sees the old file or the complete new one, never a partial one. On
    an exception the temporary file is removed and ``path`` is left as it was.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    try:
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600; give the usual mode
        yield Path(tmp)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def write_json(path: Path, data: dict) -> Path:
    """Write ``data`` as indented JSON to ``path`` atomically (temp file + os.replace)."""
    with atomic_path(path) as tmp:
        with open(tmp, "w", encoding="utf-8") as f:
            json.dump(data, f, indent=2)
            f.write("\n")
            f.flush()
            os.fsync(f.fileno())
    return Path(path)


def footer(fig, data: dict) -> None:
    """A grey line at the bottom of a figure: CPU, cores, commit (and QUICK) of ``data``."""
    mach = data["machine"]
    commit = (data["commit"] or "none")[:12] + ("-dirty" if str(data["commit"]).endswith(
        "-dirty") else "")
    fig.text(0.01, 0.01, f"{mach['cpu_model']}, {mach['cpu_usable']} cores; commit {commit}"
             + ("; QUICK" if data["quick"] else ""), fontsize=7, color="0.4")
