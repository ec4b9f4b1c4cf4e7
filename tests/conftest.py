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


@pytest.fixture
def quiet():
    """A progress callback that prints nothing."""
    return lambda msg: None
