"""The progress lines of the study's long steps (simulate, noise, analyze).

A step that runs for more than a few seconds says how far it is: runs done of the total,
runs per second, the time elapsed and the time left.
"""

from __future__ import annotations

import sys
import time

import numpy as np


def stderr(msg) -> None:
    """A progress line to stderr, at once (the rule's log and the console both see it)."""
    print(msg, file=sys.stderr, flush=True)


def fmt_duration(s: float) -> str:
    """``s`` seconds as ``42s``, ``3m05s`` or ``1h02m`` (``?`` where unknown)."""
    if not np.isfinite(s):
        return "?"
    s = int(round(s))
    if s < 60:
        return f"{s}s"
    if s < 3600:
        return f"{s // 60}m{s % 60:02d}s"
    return f"{s // 3600}h{(s % 3600) // 60:02d}m"


class Progress:
    """'simulate: 384/1536 runs (25%), 12.3 runs/s, elapsed 31s, ETA 1m40s' as runs
    finish, at most once per ``every`` seconds (and always for the last)."""

    def __init__(self, total, done, log=stderr, every=1.0, label="simulate"):
        self.total, self.done0, self.done = total, done, done
        self.log, self.every, self.label = log, every, label
        self.t0 = time.perf_counter()
        self.last = -np.inf

    def update(self, n, force=False):
        self.done += n
        now = time.perf_counter()
        if not force and now - self.last < self.every and self.done < self.total:
            return
        self.last = now
        el = now - self.t0
        rate = (self.done - self.done0) / el if el > 0 else float("nan")
        eta = (self.total - self.done) / rate if rate > 0 else float("nan")
        self.log(f"{self.label}: {self.done}/{self.total} runs "
                 f"({100 * self.done / self.total:.0f}%), {rate:.1f} runs/s, "
                 f"elapsed {fmt_duration(el)}, ETA {fmt_duration(eta)}")


def each_output_at_each_gauge(ds, outputs, log, describe):
    """Yield ``(o, out, g, Y)`` for every output and gauge of the study ``ds`` (``Y`` the
    output at the gauge over the samples), logging before each ``describe(out, gauge)``, a
    pair (what, detail), as 'analyze: what (k/n)detail' and, from the second on, the time
    left (the Saltelli analysis and the emulator's both go through their outputs so)."""
    gauges = ds["gauge"].values
    G, nout = gauges.size, len(outputs)
    t0 = time.perf_counter()
    for o, out in enumerate(outputs):
        Yall = ds[out].values
        for g in range(G):
            if log:
                k = o * G + g
                el = time.perf_counter() - t0
                eta = f", ETA {el / k * (nout * G - k):.0f} s" if k else ""
                what, detail = describe(out, gauges[g])
                log(f"analyze: {what} ({k + 1}/{nout * G}){detail}{eta}")
            yield o, out, g, Yall[:, g]
