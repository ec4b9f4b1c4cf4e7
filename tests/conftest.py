import os
import sys

import pytest
from hypothesis import HealthCheck, settings

HERE = os.path.dirname(os.path.abspath(__file__))
if HERE not in sys.path:
    sys.path.insert(0, HERE)

# Hypothesis profiles: "ci" (the default) draws the same examples on every run, so a
# failure reproduces; HYPOTHESIS_PROFILE=explore draws ten times as many, afresh.
_SLOW_OK = [HealthCheck.too_slow, HealthCheck.data_too_large]
settings.register_profile("ci", max_examples=40, derandomize=True, database=None, deadline=None,
                          suppress_health_check=_SLOW_OK)
settings.register_profile("explore", max_examples=400, deadline=None,
                          suppress_health_check=_SLOW_OK)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))


# The README's test command runs the suite on two workers, `-n 2 --dist loadgroup`:
# pytest-xdist hands out one test at a time, but the tests of one xdist_group go whole
# to one worker, the largest groups first.  The hard cases are grouped by their compiled
# kernel (tests/test_hard_cases.py: kernel), so one worker compiles each; the tests of
# these modules share a module-scoped fixture (a pip install, a study computed once)
# that a second worker would build again, so each module is a group.
WHOLE_MODULES = {"test_install", "test_stores", "test_study_dask", "test_study_emulator",
                 "test_study_faults", "test_study_snakemake"}


def pytest_collection_modifyitems(config, items):
    for item in items:
        name = item.module.__name__ if item.module else ""
        if name in WHOLE_MODULES and item.get_closest_marker("xdist_group") is None:
            item.add_marker(pytest.mark.xdist_group(name))


@pytest.fixture
def quiet():
    """A progress callback that prints nothing."""
    return lambda msg: None
