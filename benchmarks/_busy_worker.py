"""A synthetic busy process for :mod:`benchmarks.shared`: N threads of pure compute, no barriers.

    python -m benchmarks._busy_worker 2

Each thread runs a numba loop without the GIL (``nogil``) until the process
is killed, so the process holds N cores as long as the OS gives them; it
uses no OpenMP, so no wait policy of its own enters the measurement.
Prints ``busy`` once the threads run.
"""

from __future__ import annotations

import sys
import threading

from numba import njit


@njit(nogil=True, cache=True)
def spin(n: int) -> float:
    """n dependent multiply-adds (about n / 4e8 s on this kind of core)."""
    x = 1.0
    for _ in range(n):
        x = x * 1.0000001 + 1e-9
    return x


def _forever() -> None:
    while True:
        spin(20_000_000)


def main(argv: list[str]) -> int:
    threads = int(argv[0]) if argv else 2
    spin(10)  # compile (or load) before the threads start
    workers = [threading.Thread(target=_forever, daemon=True) for _ in range(threads)]
    for w in workers:
        w.start()
    print("busy", flush=True)
    for w in workers:
        w.join()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
