"""Benchmark of the whole study pipeline: real ``snakemake -j2``, end to end, per rule.

    python benchmarks/pipeline.py [--repeat 3] [--N 64] [--noise-samples 32] [--accuracy]
                                  [--source CHECKOUT] [--against CHECKOUT] [--keep DIR] [--json]

Runs a study of the default scene and parameters (``config/config.yaml``) with base size N
(N (2D + 2) runs: 768 at N = 64) and ``study.accuracy_in_report: false`` through
``snakemake -j2`` in a fresh temporary folder, ``--repeat`` times, and prints for each run
and as medians:

* the wall time of the whole ``snakemake`` command (s);
* each rule's wall time (s), from the ``benchmark:`` files of the rules
  (``results/<study>/benchmarks/<rule>.tsv``) or, for a checkout without them, from
  Snakemake's own records (``.snakemake/metadata``: the job's start and end);
* Snakemake's own share: the total less the rules (reading the workflow, building the
  DAG, starting jobs);
* the fan-out: from the first task submitted to the last chunk written, as the runner logs
  it (``simulate: 768 runs in 11.9 s wall``), and the same for the noise runs;
* fixed cost = total - study fan-out, and the same
  less the noise runs' fan-out too (what is left that is not the solver running);
* the fixed cost: Snakemake itself + sample + the cluster's start + analyze + report
  (the rest of the simulate job -- its store, the workers' warm-up, the cluster's close --
  not counted; a checkout of an older layout, whose simulate job sampled and whose report
  job computed the indices, has no sample or analyze job: what they did is in those
  jobs' times);
* the cluster's start and the workers' warm-up, where the logs say them.

``--accuracy`` then times the one-off accuracy jobs (``snakemake -j2 accuracy_all``: the
accuracy-cost study of two scenes, which a study with ``accuracy_in_report: true`` needs
once) on their own, and then that study in the same folder, so that the report's
accuracy section is timed but the accuracy jobs are not mixed into the study's time.

``--source`` is the checkout whose Snakefile, config and code are run (default: this one):
its folder goes first on the jobs' PYTHONPATH, so comparing two checkouts needs no
reinstall; ``--against`` runs a second checkout (e.g. an export of main) in turn with it,
run by run, so that both see the same load.  The load average is printed before each run:
on a shared machine, compare medians of runs with similar load.  (A checkout whose rules
have no ``benchmark:`` gets its per-rule times from Snakemake's metadata, which for a
``run:`` rule's job is not reliable.)  Before the timed runs the solver's kernel is compiled
into the numba cache once (untimed; a cold cache adds ~10 s to the first warm-up).
"""

from __future__ import annotations

import argparse
import base64
import csv
import json
import os
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
STUDY_RULES = ("sample", "simulate", "noise", "analyze", "report")


def _env(source: Path) -> dict:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(source) + (os.pathsep + env["PYTHONPATH"]
                                       if env.get("PYTHONPATH") else "")
    return env


def _others_cpu(seconds: float = 1.0):
    """CPU used by the machine's other processes over ``seconds`` (% of one core), or None
    without psutil.  The load average before a run still counts the previous run's
    workers; this does not."""
    try:
        import psutil
    except ImportError:
        return None
    procs = [q for q in psutil.process_iter() if q.pid != os.getpid()]
    for q in procs:
        try:
            q.cpu_percent(None)
        except psutil.Error:
            pass
    time.sleep(seconds)
    total = 0.0
    for q in procs:
        try:
            total += q.cpu_percent(None)
        except psutil.Error:
            pass
    return total


def _load() -> str:
    one, five, fifteen = os.getloadavg()
    others = _others_cpu()
    return f"{one:.2f} / {five:.2f} / {fifteen:.2f}" + (
        "" if others is None else f"; other processes {others:.0f}% of a core")


def snakemake_exe() -> str:
    """The ``snakemake`` beside this interpreter (its venv's), else the one on PATH."""
    exe = Path(sys.executable).parent / "snakemake"
    return str(exe) if exe.exists() else "snakemake"


def snakemake_cmd(source: Path, folder: Path, cfgfile: Path, *targets) -> list:
    return [snakemake_exe(), *targets, "-j2", "--snakefile",
            str(source / "Snakefile"), "--directory", str(folder), "--configfile",
            str(source / "config" / "config.yaml"), str(cfgfile)]


def write_config(folder: Path, name: str, N: int, noise_samples: int, accuracy: bool) -> Path:
    import yaml

    p = folder / f"{name}.yaml"
    p.write_text(yaml.safe_dump({"study": {"name": name, "samples": N,
                                           "noise": {"samples": noise_samples},
                                           "accuracy_in_report": accuracy}}))
    return p


def rule_times(folder: Path, study: str, rules) -> dict:
    """{rule: wall seconds} of the jobs that ran in ``folder``: from the rules' benchmark
    files where they have them, else from Snakemake's metadata (end - start)."""
    out = {}
    bdir = folder / "results" / study / "benchmarks"
    for r in rules:
        f = bdir / f"{r}.tsv"
        if f.is_file():
            rows = list(csv.DictReader(f.open(), delimiter="\t"))
            if rows:
                out[r] = float(rows[-1]["s"])
                cpu = rows[-1].get("cpu_time")
                if cpu not in (None, "", "NA"):
                    out[f"{r} cpu"] = float(cpu)
    # one record per output file: a job is its (rule, start); a rule's jobs are summed
    jobs = {}
    meta = folder / ".snakemake" / "metadata"
    for f in sorted(meta.glob("*")) if meta.is_dir() else ():
        try:
            d = json.loads(f.read_text())
        except (OSError, ValueError):
            continue
        r = d.get("rule")
        if r in rules and r not in out and d.get("starttime") and d.get("endtime"):
            dt = float(d["endtime"]) - float(d["starttime"])
            if dt >= 0:
                jobs[(r, d["starttime"])] = max(dt, jobs.get((r, d["starttime"]), 0.0))
    for (r, _), dt in jobs.items():
        out[r] = out.get(r, 0.0) + dt
    return out


def accuracy_job_times(folder: Path) -> dict:
    """{scene: wall seconds} of the accuracy jobs, from Snakemake's metadata (one record per
    output file, named by the output's path in base64)."""
    out = {}
    for f in sorted((folder / ".snakemake" / "metadata").glob("*")):
        try:
            d = json.loads(f.read_text())
            name = base64.b64decode(f.name).decode()
        except (OSError, ValueError):
            continue
        if d.get("rule") == "accuracy" and d.get("starttime") and d.get("endtime"):
            out[Path(name).parent.name] = float(d["endtime"]) - float(d["starttime"])
    return out


def _grep(path: Path, pattern: str):
    try:
        m = re.search(pattern, path.read_text())
    except OSError:
        return None
    return float(m.group(1)) if m else None


def log_times(folder: Path, study: str) -> dict:
    """The fan-outs, cluster starts and warm-ups the runner's logs state, in s."""
    logs = folder / "results" / study / "logs"
    sim, noi = logs / "simulate.log", logs / "noise.log"
    return {
        "fan_out": _grep(sim, r"simulate: \d+ runs in ([\d.]+) s wall"),
        "noise_fan_out": _grep(noi, r"noise: \d+ runs in ([\d.]+) s wall"),
        "cluster_start": _grep(sim, r"simulate: local dask cluster .* started in ([\d.]+) s"),
        "warm_up": _grep(sim, r"simulate: \d+ workers warmed up in ([\d.]+) s"),
        "noise_cluster_start": _grep(noi, r"noise: local dask cluster .* started in ([\d.]+) s"),
        "noise_warm_up": _grep(noi, r"noise: \d+ workers warmed up in ([\d.]+) s"),
    }


def run_once(source: Path, folder: Path, cfgfile: Path, study: str, targets=(),
             rules=STUDY_RULES) -> dict:
    load = _load()
    cmd = snakemake_cmd(source, folder, cfgfile, *targets)
    t0 = time.perf_counter()
    r = subprocess.run(cmd, capture_output=True, text=True, env=_env(source))
    total = time.perf_counter() - t0
    (folder / "snakemake.out").write_text(r.stdout + r.stderr)
    if r.returncode != 0:
        raise SystemExit(f"pipeline: snakemake failed (exit {r.returncode}) in {folder}:\n"
                         + (r.stdout + r.stderr)[-3000:])
    res = {"load_before": load, "total": total, "rules": rule_times(folder, study, rules)}
    res.update(log_times(folder, study))
    res["snakemake_own"] = total - sum(v for k, v in res["rules"].items() if k in rules)
    if res["fan_out"] is not None:
        res["fixed"] = total - res["fan_out"]
        res["fixed_less_noise"] = res["fixed"] - (res["noise_fan_out"] or 0.0)
    rr = res["rules"]
    if "report" in rr and res["cluster_start"]:
        # the fixed cost: Snakemake, sample, the cluster's start,
        # analyze and report (not the rest of the simulate job: its store, warm-up, noise);
        # a checkout whose simulate job samples, or whose report job computes the indices,
        # has no sample or analyze job (0 s: its time is in that job's)
        res["listed"] = (res["snakemake_own"] + rr.get("sample", 0.0) + res["cluster_start"]
                         + rr.get("analyze", 0.0) + rr["report"])
    return res


def _s(x) -> str:
    return "    -  " if x is None else f"{x:6.2f} s"


def show(label: str, r: dict, rules) -> None:
    print(f"  {label} (load average before: {r['load_before']}): total {r['total']:.2f} s")
    print("    per rule, wall (CPU): " + ", ".join(
        f"{k} {r['rules'][k]:.2f} s" + (f" ({r['rules'][k + ' cpu']:.2f} s)"
                                        if k + " cpu" in r["rules"] else "")
        for k in rules if k in r["rules"]) + f"; Snakemake itself {r['snakemake_own']:.2f} s")
    if r.get("fan_out") is not None:
        print(f"    fan-out: study {_s(r['fan_out'])}, noise {_s(r['noise_fan_out'])}; "
              f"cluster start {_s(r['cluster_start'])}, warm-up {_s(r['warm_up'])}"
              + (f"; noise job's cluster start {_s(r['noise_cluster_start'])}, warm-up "
                 f"{_s(r['noise_warm_up'])}" if r.get("noise_cluster_start") is not None
                 else ""))
        print(f"    fixed cost (total - study fan-out): {r['fixed']:.2f} s; less the noise "
              f"runs' fan-out too: {r['fixed_less_noise']:.2f} s"
              + (f"; fixed cost (Snakemake, sample, cluster start, analyze, "
                 f"report): {r['listed']:.2f} s" if r.get("listed") is not None else ""))


def median_of(runs, key, sub=None):
    # (a checkout of another layout may lack a rule, and so the fixed cost as listed)
    vals = [(r.get(key) if sub is None else r[key].get(sub)) for r in runs]
    vals = [v for v in vals if v is not None]
    return statistics.median(vals) if vals else None


def summary(runs, rules) -> dict:
    out = {k: median_of(runs, k) for k in ("total", "fan_out", "noise_fan_out", "fixed",
                                           "fixed_less_noise", "listed", "snakemake_own",
                                           "cluster_start", "warm_up", "noise_warm_up")}
    out["rules"] = {k: median_of(runs, "rules", k) for k in rules}
    return out


def warm_numba_cache(source: Path) -> float:
    """Compile (or load) the solver's kernel into the numba cache: one short run, untimed
    as far as the study is concerned."""
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "solver", "run", "usgs-flume-1995", "--set",
                    "numerics.t_end=0.2", "--set",
                    "output.times=[0.1]", "--json"], env=_env(source), check=True,
                   capture_output=True, cwd=source)  # (-m puts the cwd first on sys.path)
    return time.perf_counter() - t0


def report_medians(label, runs) -> dict:
    med = summary(runs, STUDY_RULES)
    print(f"{label}, median of {len(runs)}: total {med['total']:.2f} s; "
          + ", ".join(f"{k} {v:.2f} s" for k, v in med["rules"].items()
                      if v is not None and k in STUDY_RULES)
          + f"; Snakemake itself {med['snakemake_own']:.2f} s")
    if med["fan_out"] is not None:
        print(f"{label}, median: study fan-out {med['fan_out']:.2f} s, noise fan-out "
              f"{_s(med['noise_fan_out']).strip()}; FIXED COST (total - study fan-out) "
              f"{med['fixed']:.2f} s (target < 10 s); less the noise runs too "
              f"{med['fixed_less_noise']:.2f} s"
              + (f"; fixed cost (Snakemake, sample, cluster start, analyze, "
                 f"report) {med['listed']:.2f} s" if med.get("listed") is not None else ""))
    return med


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--repeat", type=int, default=3, help="timed study runs (default 3)")
    p.add_argument("--N", type=int, default=64, help="Sobol base size (runs = 12 N)")
    p.add_argument("--noise-samples", type=int, default=32, help="study.noise.samples")
    p.add_argument("--accuracy", action="store_true",
                   help="also time the one-off accuracy jobs, on their own, and then the "
                        "study with accuracy_in_report: true")
    p.add_argument("--source", default=str(ROOT),
                   help="the checkout to run (its Snakefile, config and code)")
    p.add_argument("--against", default=None,
                   help="another checkout (e.g. main's) run in turn with --source, run by "
                        "run, so that both see the same load of a shared machine")
    p.add_argument("--keep", default=None, help="keep the run folders in this folder")
    p.add_argument("--json", action="store_true", help="also print the numbers as JSON")
    a = p.parse_args(argv)
    source = Path(a.source).resolve()
    sources = ([("against", Path(a.against).resolve())] if a.against else []) + \
        [("source", source)]
    base = Path(a.keep) if a.keep else Path(tempfile.mkdtemp(prefix="pipeline-bench-"))
    base.mkdir(parents=True, exist_ok=True)
    runs_per = 12 * a.N
    noise_runs = 3 * a.noise_samples
    print(f"pipeline benchmark: snakemake -j2, N = {a.N}: {runs_per} study runs + "
          f"{noise_runs} noise runs (second differences), accuracy_in_report: false; "
          f"{os.cpu_count()} cores; NUMBA_CACHE_DIR={os.environ.get('NUMBA_CACHE_DIR', '')}")
    for label, src in sources:
        print(f"  {label}: {src}; numba cache warmed in {warm_numba_cache(src):.2f} s "
              "(untimed)")
    runs = {label: [] for label, _ in sources}
    for i in range(a.repeat):
        for label, src in sources:
            folder = base / f"{label}-{i + 1}"
            if folder.exists():
                shutil.rmtree(folder)
            folder.mkdir()
            cfg = write_config(folder, "pipeline", a.N, a.noise_samples, False)
            r = run_once(src, folder, cfg, "pipeline")
            runs[label].append(r)
            show(f"{label} run {i + 1}/{a.repeat}", r, STUDY_RULES)
    result = {"N": a.N, "runs": runs_per, "noise_runs": noise_runs}
    for label, src in sources:
        result[label] = {"checkout": str(src), "study": runs[label],
                         "median": report_medians(label, runs[label])}
    if a.accuracy:
        folder = base / "accuracy"
        if folder.exists():
            shutil.rmtree(folder)
        folder.mkdir()
        # the accuracy rule's input is config/scenes/<scene>.yaml in the working folder
        (folder / "config").symlink_to(source / "config")
        cfg = write_config(folder, "pipeline-acc", a.N, a.noise_samples, True)
        acc = run_once(source, folder, cfg, "pipeline-acc", targets=("accuracy_all",),
                       rules=("accuracy",))
        acc["per_scene"] = accuracy_job_times(folder)
        print(f"  accuracy jobs alone (snakemake -j2 accuracy_all; load average before: "
              f"{acc['load_before']}): {acc['total']:.2f} s in all; per scene "
              + ", ".join(f"{k} {v:.2f} s" for k, v in acc["per_scene"].items())
              + "; once per checkout (their results are kept and not redone)")
        st = run_once(source, folder, cfg, "pipeline-acc")
        st["accuracy_rule_ran"] = "accuracy" in (folder / "snakemake.out").read_text().split(
            "Job stats:")[-1].split("\n\n")[0]
        show("the study with accuracy_in_report: true, accuracy jobs already done", st,
             STUDY_RULES)
        print("    (the accuracy jobs " + ("ran again: not what this measures"
                                          if st["accuracy_rule_ran"] else "did not run again")
              + ")")
        result["accuracy"] = {"jobs": acc, "study": st}
    if a.json:
        print(json.dumps(result, default=float))
    if not a.keep:
        shutil.rmtree(base, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
