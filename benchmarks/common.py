"""Helpers shared by the studies: their provenance block, source fingerprint and figure footer.

Every results JSON is built as ``{**metadata(...), "results": ...}`` so it
records where and how its numbers were measured; the provenance in it is
:func:`telesph.provenance.record`'s, and the files are written with
:func:`telesph.provenance.write_json` / :func:`telesph.provenance.atomic_path`
(re-exported here); a path in them is :func:`telesph.provenance.relative_to_repo`'s
(re-exported too), never absolute. The busy-machine check :func:`system_busy_cpu_s` is
:mod:`refcodes.workers`', shared with the reference-code runs.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

from refcodes.workers import system_busy_cpu_s  # noqa: F401  (re-exported for the studies)
from telesph import provenance
from telesph.provenance import (  # noqa: F401  (re-exported)
    atomic_path,
    relative_to_repo,
    write_json,
)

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
    record = provenance.record(REPO_ROOT)
    return {
        "study": study,
        "created_utc": record["created_utc"],
        "quick": bool(quick),
        "commit": record["commit"],
        "source_sha256": source,
        "source_changed": None if source_at_start is None else source != source_at_start,
        "machine": record["machine"],
        "threads": threads,
        "load_average": load_average(),
        "versions": record["versions"],
        "parameters": parameters,
    }


def footer(fig, data: dict) -> None:
    """A grey line at the bottom of a figure: CPU, cores, commit (and QUICK) of ``data``."""
    mach = data["machine"]
    commit = (data["commit"] or "none")[:12] + ("-dirty" if str(data["commit"]).endswith(
        "-dirty") else "")
    fig.text(0.01, 0.01, f"{mach['cpu_model']}, {mach['cpu_usable']} cores; commit {commit}"
             + ("; QUICK" if data["quick"] else ""), fontsize=7, color="0.4")
