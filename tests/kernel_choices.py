"""A pytest plugin that records which compiled kernels each test asks for.

A kernel choice (effects, scheme, frame, gate for the finite volumes; effects
and frame for the Lagrangian scheme) is compiled once per process and costs
tens of seconds, so the suite's run time follows the number of distinct
choices.  Run, from the checkout::

    PYTHONPATH=$PWD:$PWD/tests python -m pytest -p kernel_choices tests/test_foo.py

and it appends to ``kernel-choices.jsonl`` (``KERNEL_CHOICES_OUT`` names another
file) a line per test: its node id and the choices it asked for; and prints the count
of distinct choices per file.  With ``KERNEL_CHOICES_DRY=1`` nothing is
compiled: the first choice a test asks for fails it, so a whole-suite count
takes a minute (a test that asks for several choices then shows only its
first).  Not loaded by the suite itself.
"""

from __future__ import annotations

import collections
import json
import os

import pytest

from solver.kernels import lagrangian, stepper


class _NotCompiled(Exception):
    """Raised instead of compiling, with ``KERNEL_CHOICES_DRY=1``."""


class _Recording(dict):
    """The kernels' dict of made choices, noting every key it is asked about."""

    def __init__(self, kind, made, seen):
        super().__init__(made)
        self.kind, self.seen = kind, seen

    def __contains__(self, key):
        self.seen.add((self.kind, "+".join(sorted(key[0])) or "-", *map(str, key[1:])))
        if os.environ.get("KERNEL_CHOICES_DRY") == "1":
            raise _NotCompiled(f"{self.kind} {key}")
        return super().__contains__(key)


_current: set = set()
_by_test: dict = {}


def pytest_configure(config):
    stepper._made = _Recording("fv", stepper._made, _current)
    lagrangian._made = _Recording("lagrangian", lagrangian._made, _current)


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_protocol(item, nextitem):
    _current.clear()
    yield
    _by_test[item.nodeid] = sorted(_current)
    with open(_out_path(), "a") as f:  # line by line: a killed run keeps what it saw
        f.write(json.dumps([item.nodeid, _by_test[item.nodeid]]) + "\n")


def _out_path():
    out = os.environ.get("KERNEL_CHOICES_OUT", "kernel-choices.jsonl")
    worker = os.environ.get("PYTEST_XDIST_WORKER")
    return f"{out}.{worker}" if worker else out


def pytest_sessionfinish(session):
    per_file = collections.defaultdict(set)
    for nodeid, keys in _by_test.items():
        per_file[nodeid.split("::")[0]].update(map(tuple, keys))
    every = set().union(*per_file.values()) if per_file else set()
    lines = [f"{len(v):4d}  {k}" for k, v in sorted(per_file.items())]
    lines.append(f"{len(every):4d}  distinct in all")
    print("\nkernel choices per file:\n" + "\n".join(lines))
