"""The flow-frame mass sum: one chain of additions against physics.mass_sum's four.

    python benchmarks/mass_sum.py [--cells 622 2487] [--repeat 20]

The time stepper sums the wet cells' depths once a step (the flow-frame extent,
``stepper.wet_mass``).  A single running sum is a chain of dependent additions, which
LLVM may not reorder without fast-math's ``reassoc`` (the kernels do not allow it: a
fresh compile would then differ in the last bits from a cached one), so it takes one
addition's latency per cell; :func:`solver.kernels.physics.mass_sum` keeps four
independent chains.  Prints nanoseconds per sum (best of ``--repeat`` rounds of 20,000
sums, CPU time) and the flume's share: times its 2,087 steps of ``hll2`` at 622 cells.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from numba import njit

from solver.kernels.physics import JIT, mass_sum


@njit(**JIT)
def one_chain(h, a, b):
    """The sum of h[a..b] in cell order (what the stepper did before)."""
    m = 0.0
    for i in range(a, b + 1):
        m += h[i]
    return m


@njit(**JIT)
def _many(fn, h, n, b):
    """n sums by ``fn`` (a dispatcher argument: numba compiles one _many per ``fn``, with a
    direct call)."""
    x = 0.0
    for _ in range(n):
        x += fn(h, 2, b)
        h[2] += 1.0e-300  # a new input each time: nothing is hoisted out of the loop
    return x


def best_ns(fn, h, b, n, repeat):
    _many(fn, h, 10, b)
    best = float("inf")
    for _ in range(repeat):
        t0 = time.process_time()
        _many(fn, h, n, b)
        best = min(best, time.process_time() - t0)
    return best / n * 1e9


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--cells", type=int, nargs="+", default=[622, 2487])
    p.add_argument("--repeat", type=int, default=20)
    a = p.parse_args(argv)
    n = 20000
    print(f"{'cells':>6} {'one chain ns':>13} {'mass_sum ns':>12} {'ratio':>6}")
    for cells in a.cells:
        h = np.random.default_rng(1).random(cells + 4)
        b = cells + 1
        one = best_ns(one_chain, h, b, n, a.repeat)
        four = best_ns(mass_sum, h, b, n, a.repeat)
        print(f"{cells:6d} {one:13.0f} {four:12.0f} {one / four:6.2f}")
        if cells == 622:
            print(f"       the flume (2,087 steps): {one * 2087e-6:.2f} ms -> "
                  f"{four * 2087e-6:.2f} ms of its ~19 ms")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
