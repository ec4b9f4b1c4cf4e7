"""Where a first compile of a kernel spends its time: CPU seconds per numba compile.

Runs one scene in a fresh process on an empty numba cache (a temporary
NUMBA_CACHE_DIR) and prints the CPU time of the first run (the compile and the
run) and, from numba's event API (``numba.core.event``: one ``numba:compile``
event per function numba compiles, ``numba:llvm_lock`` around LLVM's work),
each compiled function's own CPU time and the time under LLVM.  CPU time, not
wall time: on a shared machine the wall time of a compile says more about the
other jobs than about the compile.

    PYTHONPATH=. python benchmarks/compile_time.py [scene] [--set key=value ...]

What it found (numba 0.68, the default flume kernel, hll2 with bed friction,
pore pressure, earth pressure and curvature; CPU s on a 2-core machine shared
with other jobs, load 1.7-12, so each figure is higher than on an idle one):

* before: 41-46 s (43 s wall at load 1.7); about 11 s under LLVM; 80 compiled
  functions, of which numba's own overloads for the stepper's three slice
  assignments (their broadcasting and its error messages) took about 5 s;
* most of the rest was numba's inlining (``inline="always"``) of the per-cell
  pieces and plug-ins: it types every inlined piece again inside each caller,
  and the pieces nest (face_values > cell_faces > predict > resistance >
  basal_friction);
* after (no slice assignments; numba inlines only the two face fluxes,
  physics.POINT; LLVM inlines the other pieces into the loops, which stay
  vectorised): 25-29 s (27 s wall at load 1.7; ``debrisflow run
  usgs-flume-1995`` 21 s wall), 9-10 s under LLVM, 48 functions; the runs as
  fast (benchmarks/speed.py);
* the pieces that no choice changes (the gauges, hydrographs and snapshots:
  solver.kernels.record, and physics' module-level functions) are compiled
  once and cached for every choice: a second kernel choice compiled in 18 s.

What is left is numba's work per compiled function (about 40 of them, each
typed, lowered and optimised on its own, and linked into its caller, whose
module LLVM optimises again) and LLVM's optimisation of the linked kernel.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time

CHILD = r"""
import sys, time
from numba.core import event


class CPU(event.Listener):
    def __init__(self):
        self.stack, self.rows, self.llvm, self.t_llvm = [], [], 0.0, None

    def on_start(self, ev):
        if ev.kind == "numba:compile":
            self.stack.append([time.process_time(), 0.0,
                               ev.data["dispatcher"].py_func.__qualname__])
        elif ev.kind == "numba:llvm_lock":
            self.t_llvm = time.process_time()

    def on_end(self, ev):
        if ev.kind == "numba:compile":
            t0, child, name = self.stack.pop()
            d = time.process_time() - t0
            self.rows.append((d - child, name))
            if self.stack:
                self.stack[-1][1] += d
        elif ev.kind == "numba:llvm_lock" and self.t_llvm is not None:
            self.llvm += time.process_time() - self.t_llvm
            self.t_llvm = None


L = CPU()
event.register("numba:compile", L)
event.register("numba:llvm_lock", L)
from solver.scene import load_scene
from solver.simulate import run
c0 = time.process_time()
r = run(load_scene(sys.argv[1], sys.argv[2:]), progress=lambda m: None)
c1 = time.process_time()
print(f"first run: {c1 - c0:.1f} s CPU (the run itself {r.summary['cpu_time']:.2f} s); "
      f"{L.llvm:.1f} s under LLVM; {len(L.rows)} functions compiled")
agg = {}
for own, name in L.rows:
    key = name.split("__")[0]
    agg[key] = agg.get(key, 0.0) + own
for key, own in sorted(agg.items(), key=lambda kv: -kv[1])[:20]:
    print(f"  {own:6.2f} s  {key}")
"""


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scene", nargs="?", default="usgs-flume-1995")
    ap.add_argument("--set", action="append", default=[], help="a scene override key=value")
    a = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        t0 = time.perf_counter()
        res = subprocess.run([sys.executable, "-c", CHILD, a.scene, *a.set], env=env, check=False)
        print(f"(wall {time.perf_counter() - t0:.1f} s, on an empty numba cache)")
    return res.returncode


if __name__ == "__main__":
    sys.exit(main())
