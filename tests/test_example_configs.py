"""The example configs of config/examples/ (docs/study.md "Example configs"): each is valid
against the config schema, alone and as a --configfile over config/config.yaml, and
config/examples/three-inputs.yaml runs end to end through `snakemake -j2` exactly as given
(512 + 192 runs at the scene's 600 cells: about a minute on 2 cores, 57 s measured with the
machine also busy)."""

import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

from solver.study import config as C
from solver.study import store as S

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "config" / "examples"
THREE = EXAMPLES / "three-inputs.yaml"
SNAKEMAKE = str(Path(sys.executable).parent / "snakemake")


def test_every_example_is_a_valid_study_of_its_own_name():
    files = sorted(EXAMPLES.glob("*.yaml"))
    assert THREE in files
    names = set()
    for f in files:
        own = C.read_yaml(f, "--configfile")
        alone = C.validate_config(own)  # the schema (workflow/schemas/config.schema.yaml)
        C.check_study(alone)
        merged = C.load_config(overrides=own)  # as `snakemake --configfile f` reads it
        C.check_own_name({str(f): own}, merged["study"]["name"])
        assert merged["study"]["name"] == alone["study"]["name"] != "flume-sobol", f.name
        assert merged["study"]["parameters"] == alone["study"]["parameters"], f.name
        names.add(merged["study"]["name"])
        assert f"config/examples/{f.name}" in (ROOT / "docs" / "study.md").read_text(), f.name
    assert len(names) == len(files)  # results/<name>/ of their own


def test_three_inputs_is_what_it_says():
    cfg = C.load_config(overrides=C.read_yaml(THREE, "--configfile"))
    st = cfg["study"]
    assert st["name"] == "three-inputs" and st["samples"] == 64
    assert list(st["parameters"]) == ["material.phi_bed_deg", "pore_pressure.head",
                                      "pore_pressure.body"]
    assert C.n_runs(64, 3, st["second_order"]) == 512


def test_a_bad_example_is_refused_naming_the_key(tmp_path):
    """What the test above relies on: the schema refuses a wrong key or value by name."""
    text = THREE.read_text()
    bad = tmp_path / "bad.yaml"
    bad.write_text(text.replace("samples: 64 ", "samples: 60 "))
    with pytest.raises(C.InputError, match=r"study.samples: got 60; allowed: .*power of two"):
        C.load_config(overrides=C.read_yaml(bad, "--configfile"))
    bad.write_text(text.replace("  seed: 42\n", "  seed: 42\n  sead: 1\n"))
    with pytest.raises(C.InputError, match=r"study.sead: got 1; allowed: the keys of study"):
        C.validate_config(C.read_yaml(bad, "--configfile"))


@pytest.mark.slow
@pytest.mark.timeout(600)
def test_three_inputs_runs_end_to_end(tmp_path):
    (tmp_path / "config").symlink_to(ROOT / "config")  # config/config.yaml, config/scenes
    r = subprocess.run([SNAKEMAKE, "-j2", "--snakefile", str(ROOT / "Snakefile"),
                        "--directory", str(tmp_path), "--configfile",
                        "config/examples/three-inputs.yaml"],
                       capture_output=True, text=True, timeout=540)
    assert r.returncode == 0, r.stderr[-4000:]
    out = tmp_path / "results" / "three-inputs"
    assert (out / "report.html").stat().st_size > 100_000
    assert not (tmp_path / "results" / "accuracy").exists()  # accuracy_in_report: false
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        ds = S.open_verified(out / "study.zarr").load()
        sob = S.open_zarr(out / "sobol.zarr").load()
        nz = S.open_zarr(out / "noise.zarr").load()
    assert ds.sizes["sample"] == 512 and set(S.status_array(ds)) == {"ok"}
    names = ["material.phi_bed_deg", "pore_pressure.head", "pore_pressure.body"]
    for k in names:
        lo, hi = C.read_yaml(THREE, "x")["study"]["parameters"][k]
        assert lo <= ds[k].values.min() and ds[k].values.max() <= hi, k
    assert "material.phi_int_deg" not in ds and "release.aspect_ratio" not in ds
    assert list(sob["parameter"].values) == names
    assert sob["ST"].dims == ("output", "gauge", "parameter")
    assert np.all(np.isfinite(sob["ST"].values)) and sob.attrs["N"] == 64
    assert nz.sizes["pair"] == 64
