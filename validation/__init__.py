"""The validation suite: telesph against analytic and published answers.

``python -m validation [CASE ...] [--quick] [--out DIR]`` runs the cases,
writes ``DIR/summary.json`` and one PNG and one JSON of plotted series per
case, prints a table and exits non-zero when a check fails.
"""

import importlib


def miss_reason(case: str, metric: str) -> str | None:
    """Why ``metric`` of ``case`` misses: the case module's ``MISSES`` entry whose key is the
    longest prefix of the metric; None when the case gives no reason."""
    misses = getattr(importlib.import_module(f"validation.{case}"), "MISSES", {})
    keys = [k for k in misses if metric.startswith(k)]
    return misses[max(keys, key=len)] if keys else None
