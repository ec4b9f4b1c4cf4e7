"""Hostile study configs.

Each bad config stops with one line that leads with the config key, the value given
(shortened) and what is allowed, before any job (through Python and through a real
``snakemake -j1``); a study follows its scene (editing the scene reruns every step);
:func:`solver.study.config.scene_file_drift` tells a rerun that the scene file moved on.
"""

import contextlib
import json
import logging
import shutil
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
import yaml

from solver.errors import InputError, short_repr
from solver.study import config as C
from solver.study.sample import sample, study_spec
from solver.study.testing import tiny_config

ROOT = Path(__file__).resolve().parents[1]
SNAKEMAKE = str(Path(sys.executable).parent / "snakemake")
FLUME = (ROOT / "config" / "scenes" / "usgs-flume-1995.yaml").resolve()  # package data
ONE_PARAM = {"release.aspect_ratio": [0.1, 0.4]}


def refusal(cfg) -> str:
    """The message of the InputError that validation and the checks raise for ``cfg``."""
    with pytest.raises(InputError) as e:
        C.check_study(C.validate_config(cfg))
    msg = str(e.value)
    assert "\n" not in msg and "Traceback" not in msg
    return msg


@pytest.fixture
def refused_address():
    """tcp://127.0.0.1:PORT of a port that is bound but not listening (refused for sure)."""
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    yield f"tcp://127.0.0.1:{s.getsockname()[1]}"
    s.close()


def latin1_scene(folder: Path) -> Path:
    p = folder / "latin1.yaml"
    p.write_bytes(FLUME.read_bytes().replace(b'description: "USGS', b'description: "caf\xe9 USGS'))
    return p


# -- samples ------------------------------------------------------------------------------

@pytest.mark.parametrize("value", [8.0, True, "8", "1e3"])
def test_samples_not_an_integer(value):
    cfg = tiny_config()
    cfg["study"]["samples"] = value
    msg = refusal(cfg)
    assert msg.startswith(f"config study.samples: got {value!r}; allowed: an integer")


def test_samples_1e3_read_from_yaml_is_refused():
    cfg = yaml.safe_load(yaml.safe_dump(tiny_config()).replace("samples: 8", "samples: 1e3"))
    assert cfg["study"]["samples"] == "1e3"  # PyYAML reads 1e3 as a string
    assert refusal(cfg).startswith("config study.samples: got '1e3'")


def test_samples_beyond_the_maximum():
    cfg = tiny_config()
    cfg["study"]["samples"] = 2**40
    msg = refusal(cfg)
    assert msg.startswith("config study.samples: got 1099511627776; allowed: an integer power "
                          "of two from 2 to 65,536")
    assert f"{C.MAX_RUNS:,}" in msg and "13,194,139,533,312 runs" in msg
    # the largest N of five parameters passes, the next power of two does not
    C.check_samples(65536, 5, True)
    with pytest.raises(InputError):
        C.check_samples(131072, 5, True)
    C.check_samples(2**17, 5, False)  # N (D + 2) = 7 N without second order
    # and the schema documents the figure
    assert f"{C.MAX_RUNS:,}" in C.load_schema()["properties"]["study"]["properties"][
        "samples"]["description"]


def test_sample_refuses_too_many_runs_without_allocating():
    prob = C.problem(C.validate_config(tiny_config()))
    with pytest.raises(ValueError, match="runs, more than"):
        sample(prob, 2**40, True, 1)
    with pytest.raises(ValueError, match="integer"):
        sample(prob, 8.0, True, 1)


def test_hydrographs_that_do_not_fit_memory():
    cfg = tiny_config(N=65536)
    cfg["study"]["scene_overrides"] = {"output.hydrograph_dt": 0.001}
    msg = refusal(cfg)
    assert msg.startswith("config study.samples: got 65536") and "GiB" in msg


# -- dask.scheduler_address ---------------------------------------------------------------

@pytest.mark.parametrize("addr,parsed", [
    ("tcp://head:8786", ("tcp", "head", 8786)),
    ("tls://10.0.0.1:8786", ("tls", "10.0.0.1", 8786)),
    ("tcp://[::1]:8786", ("tcp", "::1", 8786)),
    ("head.cluster.org:8786", ("tcp", "head.cluster.org", 8786)),
])
def test_scheduler_address_forms(addr, parsed):
    assert C.parse_scheduler_address(addr) == parsed


@pytest.mark.parametrize("addr,why", [
    ("not-an-address", "no :PORT"), ("tcp://head", "no :PORT"), ("tcp://head:0", "port"),
    ("tcp://head:70000", "port"), ("tcp://head:http", "port"), ("inproc://x:1", "scheme"),
    ("foo://head:1", "scheme"), ("tcp://bad host:1", "host"), ("tcp://:8786", "no :PORT"),
])
def test_scheduler_address_malformed(addr, why):
    cfg = tiny_config(address=addr)
    msg = refusal(cfg)
    assert msg.startswith(f"config dask.scheduler_address: got {addr!r}; allowed: ")
    assert "SCHEME://HOST:PORT" in msg and why in msg


def _serve(reply):
    """A listener on 127.0.0.1 that answers every connection as one peer would: sends
    ``reply`` (None: closes at once), until the checker hangs up after a reply, or for the
    dask connect's retries when it closes; returns (address, stop event, thread)."""
    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen()
    srv.settimeout(0.1)
    stop = threading.Event()

    def serve():
        while not stop.is_set():
            try:
                conn, _ = srv.accept()
            except TimeoutError:
                continue
            with conn:
                if reply is not None:
                    with contextlib.suppress(OSError):  # the checker may hang up first
                        conn.sendall(reply)
                        conn.recv(1)  # until the checker hangs up
        srv.close()

    t = threading.Thread(target=serve, daemon=True)
    t.start()
    return f"tcp://127.0.0.1:{srv.getsockname()[1]}", stop, t


@pytest.fixture(scope="module")
def scheduler():
    """A real dask scheduler (and one worker) on 127.0.0.1, in this process."""
    from distributed import LocalCluster

    with LocalCluster(n_workers=1, threads_per_worker=1, processes=False, protocol="tcp://",
                      host="127.0.0.1", dashboard_address=None,
                      silence_logs=logging.ERROR) as cluster:
        yield cluster


def test_scheduler_reachable(refused_address, scheduler):
    """dask's own connection to the address, then the server's identity: a real scheduler
    passes (with or without tcp://); anything else is one line naming the key, the value,
    what is allowed and why, before any job."""
    def why(addr, timeout=C.CONNECT_TIMEOUT):
        with pytest.raises(InputError) as e:
            C.check_scheduler_reachable(addr, timeout)
        msg = str(e.value)
        assert msg.startswith(f"config dask.scheduler_address: got '{addr}'; allowed: ")
        assert "SCHEME://HOST:PORT" in msg and "\n" not in msg
        return msg

    C.check_scheduler_reachable(scheduler.scheduler_address)
    C.check_scheduler_reachable(scheduler.scheduler_address.removeprefix("tcp://"))
    worker = next(iter(scheduler.workers.values())).address
    assert why(worker).endswith("(a dask Worker answers there, not a scheduler)")
    # a closed port: dask retries for the timeout, then says so (and why, as it saw it)
    t0 = time.monotonic()
    assert "(no dask scheduler answered within 0.5 s" in why(refused_address, 0.5)
    assert time.monotonic() - t0 < 5
    with socket.socket() as silent:  # listens (the kernel accepts), never speaks
        silent.bind(("127.0.0.1", 0))
        silent.listen()
        addr = f"tcp://127.0.0.1:{silent.getsockname()[1]}"
        assert why(addr, 0.2).endswith("(something listens there, but sent no dask "
                                       "handshake within 0.4 s)")
        # tls without the dask config's TLS settings: dask cannot even try
        assert "needs dask's TLS settings" in why(addr.replace("tcp://", "tls://"), 0.2)
    for reply, text in [(b"SSH-2.0-OpenSSH_9.2\r\n", "it is not a dask scheduler"),
                        (None, "closed the connection without a dask handshake")]:
        addr, stop, t = _serve(reply)
        assert text in why(addr)
        stop.set()
        t.join()


# -- schema errors: one line, the key, the value, what the schema allows -----------------

@pytest.mark.parametrize("mutate,first", [
    (lambda c: c.__setitem__("study", [1, 2]),
     "config study: got [1, 2]; allowed: a mapping with the keys name, scene,"),
    (lambda c: c.__setitem__("dask", 5), "config dask: got 5; allowed: a mapping with the keys"),
    (lambda c: c["study"].__setitem__("outputs", ["runout_speed"]),
     "config study.outputs[0]: got 'runout_speed'; allowed: one of: arrival_time, peak_depth"),
    (lambda c: c["study"].__setitem__("typo", 1), ("config study.typo: got 1; allowed: the keys "
     "of study: name, scene,")),
    (lambda c: c["study"].pop("samples"), ("config study.samples: got nothing; allowed: an "
     "integer >= 2")),
    (lambda c: c["study"]["parameters"].__setitem__("material.phi_bed_deg", [24.0]),
     "config study.parameters.material.phi_bed_deg: got [24.0]; allowed: null or a list of 2"),
    (lambda c: c["study"].__setitem__("conf_level", 1.5),
     "config study.conf_level: got 1.5; allowed: a number > 0 and < 1"),
    (lambda c: c["dask"].__setitem__("workers", 2.0),
     "config dask.workers: got 2.0; allowed: an integer >= 1"),
    (lambda c: c["study"].__setitem__("scene_overrides", {1: 2}),
     "config study.scene_overrides: got 1; allowed: a non-empty string"),
    (lambda c: c["study"].__setitem__("scene_overrides", list(range(1000))),
     "config study.scene_overrides: got [0, 1, 2,"),
])
def test_schema_error_is_one_line(mutate, first):
    cfg = tiny_config()
    mutate(cfg)
    msg = refusal(cfg)
    assert msg.startswith(first), msg
    assert len(msg) < 400  # the value shortened, no schema dump


# -- the scene ------------------------------------------------------------------------------

def test_scene_without_gauges():
    cfg = tiny_config()
    cfg["study"]["scene_overrides"]["gauges"] = []
    msg = refusal(cfg)
    assert msg.startswith("config study.scene_overrides.gauges: got []; allowed: at least one "
                          "gauge")


@pytest.mark.parametrize("over,first", [
    ({"numerics..cells": 1}, ("config study.scene_overrides: got 'numerics..cells'; allowed: a "
     "dotted scene key")),
    ({"nope.key": 1}, ("config study.scene_overrides.nope.key: nope: got {'key': 1}; allowed: "
     "a known key")),
    ({"numerics": {"cells": "x"}}, ("config study.scene_overrides.numerics: numerics.cells: got "
     "'x'; allowed: an integer")),
    ({"output.hydrograph_dt": 0}, "config study.scene_overrides.output.hydrograph_dt: got 0"),
])
def test_scene_override_named_by_its_config_key(over, first):
    cfg = tiny_config(scene_overrides=over)
    assert refusal(cfg).startswith(first)


def test_scene_file_not_utf8(tmp_path):
    p = latin1_scene(tmp_path)
    cfg = tiny_config()
    cfg["study"]["scene"] = str(p)
    msg = refusal(cfg)
    assert (msg.startswith(f"config study.scene: got {short_repr(str(p))}") and "UTF-8" in msg
            and "0xe9" in msg)


def test_spec_records_the_scene_file_and_hash():
    cfg = C.validate_config(tiny_config())
    spec = study_spec(cfg)
    assert spec["scene_file"] == str(FLUME)
    assert spec["scene_sha256"] == C.scene_sha256(spec["scene_yaml"])
    assert C.scene_identity(cfg) == {"file": str(FLUME), "sha256": spec["scene_sha256"]}


def test_scene_file_drift(tmp_path):
    p = tmp_path / "flume.yaml"
    p.write_text(FLUME.read_text())
    over = {"numerics.cells": 200}
    cfg = tiny_config(scene_overrides=over)
    cfg["study"]["scene"] = str(p)
    spec = study_spec(C.validate_config(cfg))
    stored = spec["scene_yaml"]
    assert C.scene_file_drift(stored, str(p), over) is None
    assert C.study_scene_drift(spec) is None
    # a comment, or a default written out, is no difference
    p.write_text(FLUME.read_text() + "# a comment\n")
    assert C.scene_file_drift(stored, str(p), over) is None
    # without the study's overrides the file's scene differs in numerics.cells
    assert "numerics.cells 200 -> 600" in C.scene_file_drift(stored, str(p))
    p.write_text(FLUME.read_text().replace("density: 2000.0", "density: 2100.0")
                 .replace("gauges: [2.0, 33.0, 67.0]", "gauges: [2.0, 33.0]"))
    drift = C.study_scene_drift(spec)
    assert drift.startswith(f"the scene file {p} now differs from the study's stored scene: ")
    assert "material.density 2000.0 -> 2100.0" in drift
    assert "gauges [2.0, 33.0, 67.0] -> [2.0, 33.0]" in drift and "\n" not in drift
    p.unlink()
    assert "no longer makes a valid scene" in C.scene_file_drift(stored, str(p), over)
    assert C.study_scene_drift({"model": "ishigami", "scene": ""}) is None


# -- through snakemake: nothing runs, one clear line ---------------------------------------

def _snakemake(tmp_path, cfg, *args, timeout=300):
    cf = tmp_path / "cfg.yaml"
    cf.write_text(yaml.safe_dump(cfg, sort_keys=False))
    return subprocess.run(
        [SNAKEMAKE, *args, "-j1", "--snakefile", str(ROOT / "Snakefile"), "--directory",
         str(tmp_path), "--configfile", str(cf)],
        check=False, capture_output=True, text=True, timeout=timeout)


@pytest.mark.slow
def test_snakemake_stops_before_any_job(tmp_path, refused_address):
    """A real ``snakemake -j1`` for each hostile config (each used to run jobs or end in a
    traceback): each stops at once with the key, the value, what is allowed."""
    latin = latin1_scene(tmp_path)
    cases = [
        (("study", "samples"), 8.0, "config study.samples: got 8.0; allowed: an integer"),
        (("study", "samples"), 2**40, ("config study.samples: got 1099511627776; allowed: an "
         "integer power of two")),
        (("dask", "scheduler_address"), refused_address,
         f"config dask.scheduler_address: got '{refused_address}'; allowed: "),
        (("dask", "scheduler_address"), "not-an-address",
         "config dask.scheduler_address: got 'not-an-address'; allowed: "),
        (("study",), [1, 2], "config study: got [1, 2]; allowed: a mapping"),
        (("study", "scene_overrides", "gauges"), [],
         "config study.scene_overrides.gauges: got []; allowed: at least one gauge"),
        # (a long temporary path, as under pytest-xdist, is echoed cut: short_repr)
        (("study", "scene"), str(latin),
         f"config study.scene: got {short_repr(str(latin))}; allowed: "),
        (("study", "outputs"), ["runout_speed"],
         ("config study.outputs[0]: got 'runout_speed'; allowed: one of: arrival_time, "
         "peak_depth")),
    ]
    for path, value, first in cases:
        cfg = tiny_config(N=2, parameters=ONE_PARAM, workers=1)
        node = cfg
        for k in path[:-1]:
            node = node[k]
        node[path[-1]] = value
        work = tmp_path / f"case{cases.index((path, value, first))}"
        work.mkdir()
        r = _snakemake(work, cfg)
        err = r.stdout + r.stderr
        assert r.returncode != 0, err
        lines = [ln for ln in err.splitlines() if ln.strip()]
        assert lines[0].startswith("WorkflowError in file"), err
        assert lines[1].startswith(first), err
        if refused_address in first:
            # (and, as dask saw it, almost always: "nothing listens there, connection refused")
            assert f"(no dask scheduler answered within {C.CONNECT_TIMEOUT:g} s" in lines[1], err
        assert "nothing was run" in lines[2] and len(lines) <= 4, err
        assert "Traceback" not in err and "Building DAG" not in err, err
        assert not (work / "results").exists(), err
    # a key given twice in a config file (Snakemake's own reading keeps the last silently)
    work = tmp_path / "duplicate"
    work.mkdir()
    text = yaml.safe_dump(tiny_config(N=2, parameters=ONE_PARAM), sort_keys=False)
    (work / "cfg.yaml").write_text(text.replace("  samples: 2\n", "  samples: 2\n  samples: 4\n"))
    r = subprocess.run(
        [SNAKEMAKE, "-j1", "--snakefile", str(ROOT / "Snakefile"), "--directory", str(work),
         "--configfile", str(work / "cfg.yaml")], check=False, capture_output=True, text=True,
        timeout=300)
    lines = [ln for ln in (r.stdout + r.stderr).splitlines() if ln.strip()]
    assert r.returncode != 0 and lines[1].startswith(
        f"--configfile ({work / 'cfg.yaml'}): study.samples: got 'samples'; allowed: each key "
        "once"), lines
    assert not (work / "results").exists()


def _jobs(out: str) -> set:
    """The rules a snakemake (dry) run lists in its job stats."""
    rules = set()
    if "Job stats:" in out:
        table = out.split("Job stats:", 1)[1].split("\n\n", 1)[0].splitlines()[3:]
        rules = {ln.split()[0] for ln in table if ln.split() and ln.split()[0] != "total"}
    return rules


@pytest.mark.slow
def test_study_follows_its_scene(tmp_path):
    """Editing the scene file reruns every step that follows it (sample, simulate, noise,
    analyze), through the file's mtime and through the resolved scene's hash alone; a
    comment does not change the hash."""
    scene = tmp_path / "scene.yaml"
    shutil.copy(FLUME, scene)
    cfg = tiny_config(N=8, workers=1, parameters=ONE_PARAM)
    cfg["study"]["scene"] = "scene.yaml"  # relative to the working directory
    target = "results/tiny/sobol.zarr.done"
    r = _snakemake(tmp_path, cfg, target)
    assert r.returncode == 0, r.stderr
    assert _jobs(_snakemake(tmp_path, cfg, "-n", target).stdout) == set()
    old = (tmp_path / "results/tiny/samples.csv").stat().st_mtime_ns

    def edit(text, keep_mtime):
        scene.write_text(text)
        if keep_mtime:  # older than every output: only the params hash can notice
            import os
            os.utime(scene, ns=(old - 10**9, old - 10**9))
        return _jobs(_snakemake(tmp_path, cfg, "-n", target).stdout)

    flume = FLUME.read_text()
    assert edit(flume + "# a comment\n", keep_mtime=True) == set()
    denser = flume.replace("density: 2000.0", "density: 2100.0")
    assert edit(denser, keep_mtime=True) == {"sample", "simulate", "noise", "analyze"}
    assert edit(denser, keep_mtime=False) == {"sample", "simulate", "noise", "analyze"}
    # the matrix alone follows the scene too
    assert _jobs(_snakemake(tmp_path, cfg, "-n", "results/tiny/samples.csv").stdout) == {
        "sample"}
    r = _snakemake(tmp_path, cfg, "results/tiny/study.zarr.done")  # simulate again
    assert r.returncode == 0, r.stderr
    import xarray as xr

    with xr.open_zarr(tmp_path / "results/tiny/study.zarr", consolidated=False) as ds:
        assert yaml.safe_load(ds.attrs["scene"])["material"]["density"] == 2100.0
    # the noise and the indices are left
    assert _jobs(_snakemake(tmp_path, cfg, "-n", target).stdout) == {"noise", "analyze"}
    spec = json.loads((tmp_path / "results/tiny/study.json").read_text())
    assert spec["scene_file"] == str(scene.resolve())
    assert spec["scene_sha256"] == C.scene_sha256(spec["scene_yaml"])
