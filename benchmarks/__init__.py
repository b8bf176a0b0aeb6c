"""Benchmarks of telesph, one module per study.

Run from the repository root::

    python -m benchmarks [throughput|all] [--quick] [--out DIR]

Each study is a module with ``run(out: Path, quick: bool) -> dict`` that
writes ``OUT/<study>.json`` (and any figures) and returns the same results
dict. Register a new study in :data:`benchmarks.__main__.STUDIES`. Every
results JSON carries the git commit, the machine, the thread count(s), the
package versions and the study's parameters (see :func:`benchmarks.common.metadata`).
"""
