"""A plain (non-editable) install works from any folder (docs/interface.md).

The package is installed with ``pip install --no-deps --target DIR .`` (a wheel
built from this checkout), then used from an empty folder with only DIR ahead
of the test environment on the path: the named scenes, the study's default
config and its schema must come with the package, not from the checkout.
"""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    target = tmp_path_factory.mktemp("site")
    r = subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps",
                        "--target", str(target), str(ROOT)],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]
    return target


def _py(installed, cwd, *args, timeout=300):
    env = dict(os.environ, PYTHONPATH=str(installed), PYTHONNOUSERSITE="1")
    return subprocess.run([sys.executable, *args], cwd=cwd, env=env, capture_output=True,
                          text=True, timeout=timeout)


def test_installed_package_is_the_one_imported(installed, tmp_path):
    r = _py(installed, tmp_path, "-c", "import solver; print(solver.__file__)")
    assert r.returncode == 0, r.stderr
    assert Path(r.stdout.strip()).resolve().is_relative_to(Path(installed).resolve())
    # the data ships: every scene of the checkout, the default config, the schema
    data = Path(installed) / "solver" / "data"
    assert sorted(p.name for p in (data / "scenes").glob("*.yaml")) == sorted(
        p.name for p in (ROOT / "config" / "scenes").glob("*.yaml"))
    assert (data / "config.yaml").read_text() == (ROOT / "config" / "config.yaml").read_text()
    assert (data / "config.schema.yaml").read_text() == (
        ROOT / "workflow" / "schemas" / "config.schema.yaml").read_text()
    # the report's style and script: the report module reads them at import
    r = _py(installed, tmp_path, "-c", "import solver.study.report as r; "
            "print(len(r.CSS) > 100, 'data-figures-loaded' in r.CHECK_JS)")
    assert r.returncode == 0 and r.stdout.split() == ["True", "True"], r.stderr


def test_installed_cli_runs_a_named_scene_from_another_folder(installed, tmp_path):
    r = _py(installed, tmp_path, "-m", "solver.cli", "scenes")
    assert r.returncode == 0, r.stderr
    assert "usgs-flume-1995" in r.stdout and "dambreak" in r.stdout
    r = _py(installed, tmp_path, "-m", "solver.cli", "run", "usgs-flume-1995",
            "--set", "numerics.cells=60", "--set", "numerics.t_end=2",
            "--set", "output.times=[1.0]", "--json")
    assert r.returncode == 0, r.stderr
    s = json.loads(r.stdout)
    assert s["scene"] == "usgs-flume-1995" and s["status"] in ("ok", "stopped")
    # an unknown name lists the shipped scenes
    r = _py(installed, tmp_path, "-m", "solver.cli", "run", "no-such-scene")
    assert r.returncode == 2 and "usgs-flume-1995" in r.stderr, r.stderr


def test_installed_study_config_and_schema(installed, tmp_path):
    code = ("from solver.study.config import load_config, SCHEMA_PATH; "
            "c = load_config(); print(c['study']['scene'], SCHEMA_PATH.exists())")
    r = _py(installed, tmp_path, "-c", code)
    assert r.returncode == 0, r.stderr
    assert r.stdout.split() == ["usgs-flume-1995", "True"]
