"""The project's published results as documents, generated from the committed result files.

``python -m report`` regenerates every result (validation, paper figures, benchmarks) at the
current commit and then the documents; ``python -m report docs`` only the documents, from the
result files already there; ``python -m report check`` says which committed document differs
from what the result files give (the test suite runs it).
"""
