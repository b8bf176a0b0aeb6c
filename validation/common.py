"""What every validation case shares: checks, provenance, output files."""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field

import matplotlib

matplotlib.use("Agg")

from telesph import provenance  # noqa: E402
from telesph.provenance import write_json  # noqa: E402, F401  (atomic, numpy-safe; re-exported)


@dataclass
class Check:
    """One metric against its reference and tolerance."""

    case: str
    metric: str
    value: float
    reference: float
    tolerance: float
    passed: bool
    note: str = ""
    params: dict = field(default_factory=dict)


def within(case: str, metric: str, value: float, reference: float, tolerance: float,
           note: str = "", params: dict | None = None) -> Check:
    """Check |value - reference| <= tolerance."""
    ok = bool(abs(value - reference) <= tolerance)
    return Check(case, metric, float(value), float(reference), float(tolerance), ok, note,
                 params or {})


def at_most(case: str, metric: str, value: float, limit: float, note: str = "",
            params: dict | None = None) -> Check:
    """Check value <= limit (reference 0, tolerance = limit)."""
    return Check(case, metric, float(value), 0.0, float(limit), bool(value <= limit), note,
                 params or {})


def provenance_block() -> dict:
    """Commit, machine, versions and UTC time for results files (telesph.provenance.record)."""
    return provenance.record()


class Timer:
    """Wall-clock seconds of a block: ``with Timer() as t: ...; t.seconds``."""

    def __enter__(self):
        self.start = time.perf_counter()
        return self

    def __exit__(self, *exc):
        self.seconds = time.perf_counter() - self.start


def as_dict(check: Check) -> dict:
    return asdict(check)
