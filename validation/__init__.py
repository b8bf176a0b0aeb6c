"""The validation suite: telesph against analytic and published answers.

``python -m validation [CASE ...] [--quick] [--out DIR]`` runs the cases,
writes ``DIR/summary.json`` and one PNG and one JSON of plotted series per
case, prints a table and exits non-zero when a check fails.
"""
