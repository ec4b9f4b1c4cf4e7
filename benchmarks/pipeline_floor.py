"""The floor under the study pipeline's fixed cost: what starting its processes costs alone.

    python benchmarks/pipeline_floor.py [--repeat 3] [--N 64] [--noise-samples 32]
                                        [--folder DIR] [--keep DIR]

Issue 9 asks the fixed cost around a 768-run study (Snakemake itself, sample, the
cluster's start, analyze, report) to be under 10 s.  ``benchmarks/pipeline.py`` measures
that cost; this script measures how much of it is processes starting and importing their
libraries, which no change inside a job can remove.  It

1. runs a study of ``benchmarks/pipeline.py``'s shape (N = 64, 96 noise runs,
   ``accuracy_in_report: false``) through ``snakemake -j2`` once, untimed, unless
   ``--folder`` names a finished one;
2. for each of the jobs ``sample``, ``analyze`` and ``report`` of the four-job layout the
   study had before it ran two jobs (rules ``sample`` and ``analyze`` remain for their
   outputs alone): takes its exact shell command from dry runs in that folder (the report's
   without ``--analyze``), runs it ``--repeat`` times in turn
   as it is (wall time) and under ``python -X importtime`` (the sum of every top-level import,
   those done inside functions too), and times a bare interpreter (``python -c pass``);
   a job's work is its wall time less the interpreter's start and its imports (the report
   is run with ``--processes 2``, as ``snakemake -j2`` runs it);
3. times Snakemake's own floor: the same chain of four jobs (sample -> simulate -> analyze ->
   report, and ``all``) whose commands are ``true``, through ``snakemake -j2`` in a fresh
   folder, and a dry run of the finished study (reading the workflow and its config check);
4. reads the cluster's start and the workers' warm-up from the simulate job's log (with
   ``--folder``, the log of that folder's study, as fast or slow as the machine was then: for
   numbers of one window, let the script make its own study);
5. bounds what fewer processes could save: times each job's imports as one interpreter
   that imports the modules the job's own process held at its end (``sys.modules``, not
   those its forked children imported; a wall time, without the importtime's overhead), the
   same for the modules of analyze and report together (one job doing both), and Snakemake
   running a chain of two null jobs (simulate -> report: the sample job folded into
   simulate, analyze into report).  Its floor -- that chain, the
   cluster's start and the merged job's imports, with the sample job's imports counted as
   free -- and the same with the analyze and report jobs' present work shared perfectly over
   both cores is a lower bound of the fixed cost of any such layout of these libraries.

It prints the medians and the floor: Snakemake's null chain + each job's interpreter and
imports + the cluster's start, against the 10 s target.  Run it with the machine otherwise
idle: the load is printed before each timing.
"""

from __future__ import annotations

import argparse
import os
import re
import shlex
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from pipeline import (ROOT, _env, _load, log_times, run_once, snakemake_cmd, snakemake_exe,
                      write_config)

JOBS = ("sample", "analyze", "report")

NULL_SNAKEFILE = """\
# the study's chain of jobs, each a command that does nothing
rule all:
    input: "report.html"
rule sample:
    output: "samples.csv", "study.json"
    shell: "true; touch {output}"
rule simulate:
    input: "samples.csv", "study.json"
    output: "study.zarr.done", "noise.zarr.done"
    shell: "true; touch {output}"
rule analyze:
    input: "study.zarr.done", "noise.zarr.done"
    output: "sobol.zarr.done"
    shell: "true; touch {output}"
rule report:
    input: "study.zarr.done", "sobol.zarr.done", "noise.zarr.done"
    output: "report.html"
    shell: "true; touch {output}"
"""


def job_commands(folder: Path, cfgfile: Path) -> dict:
    """{rule: its shell command, without the ``2>&1 | tee LOG`` and the marker step}: the
    four-job layout of before issue 9's two jobs.  Rules ``sample`` and ``analyze`` still
    exist for their outputs alone, so their commands come from dry runs of those targets;
    the report's from the study's own dry run, without ``--analyze`` and its settings (the
    report as it ran after a job of analyze's)."""
    import yaml

    study = yaml.safe_load(cfgfile.read_text())["study"]["name"]
    found = {}
    for targets, rule in ((["results/%s/samples.csv" % study], "sample"),
                          (["results/%s/sobol.zarr.done" % study], "analyze"), ([], "report")):
        base = snakemake_cmd(ROOT, folder, cfgfile)  # targets first: --configfile takes
        cmd = base[:1] + targets + base[1:] + ["-n", "-p", "--forcerun", rule]  # a list
        out = subprocess.run(cmd, capture_output=True, text=True, env=_env(ROOT),
                             check=True).stdout
        now = None
        for line in out.splitlines():
            m = re.match(r"(?:local)?rule (\w+):", line)
            if m:
                now = m.group(1)
            elif line.startswith("Shell command: ") and now == rule:
                sh = line[len("Shell command: "):].split(" 2>&1 | tee ")[0]
                if rule == "report":
                    # snakemake -j2 gives the report its 2 threads; a dry run says 1
                    sh = sh.replace("--processes 1", "--processes 2")
                    sh = re.sub(r" --analyze --bootstrap \S+ --conf-level \S+"
                                r"( --emulator '[^']*')?", "", sh)
                found[rule] = sh
    missing = [j for j in JOBS if j not in found]
    if missing:
        raise SystemExit(f"pipeline_floor: no shell command for {missing} in the dry runs of "
                         f"{folder}")
    return found


NULL_SNAKEFILE_MERGED = """\
# the study's chain with sample folded into simulate and analyze into report
rule all:
    input: "report.html"
rule simulate:
    output: "samples.csv", "study.json", "study.zarr.done", "noise.zarr.done"
    shell: "true; touch {output}"
rule report:
    input: "study.zarr.done", "noise.zarr.done"
    output: "sobol.zarr.done", "report.html"
    shell: "true; touch {output}"
"""


def timed(args, cwd: Path, env=None) -> tuple:
    """(wall seconds, stderr) of one command."""
    t0 = time.perf_counter()
    r = subprocess.run(args, cwd=cwd, capture_output=True, text=True, env=env or _env(ROOT))
    wall = time.perf_counter() - t0
    if r.returncode != 0:
        raise SystemExit(f"pipeline_floor: {args[:4]} failed (exit {r.returncode}):\n"
                         + r.stderr[-2000:])
    return wall, r.stderr


def import_seconds(stderr: str) -> float:
    """The sum of the top-level imports' cumulative times in a ``-X importtime`` log (s)."""
    total = 0
    for line in stderr.splitlines():
        m = re.match(r"import time:\s+\d+ \|\s+(\d+) \| (\S.*)$", line)
        if m:  # a name with no leading space: imported at top level (or in a function)
            total += int(m.group(1))
    return total * 1e-6


def timed_cpu(args, cwd: Path) -> tuple:
    """(wall seconds, CPU seconds) of one command, its children's CPU included (those it
    waited for: a job's forked pool and its base run)."""
    import resource

    def cpu():
        r = resource.getrusage(resource.RUSAGE_CHILDREN)
        return r.ru_utime + r.ru_stime

    c0 = cpu()
    wall = timed(args, cwd)[0]
    return wall, cpu() - c0


def imported(py: str, args: list, cwd: Path) -> list:
    """The modules the process of the job ``python -m MODULE ARGS...`` holds when it ends
    (its ``sys.modules``; a forked child's imports are not in it), in import order."""
    assert args[0] == "-m", args
    with tempfile.NamedTemporaryFile("r", suffix=".txt") as f:
        code = ("import atexit, runpy, sys\n"
                "atexit.register(lambda: open(%r, 'w').write('\\n'.join(sys.modules)))\n"
                "sys.argv = %r\n"
                "runpy.run_module(%r, run_name='__main__', alter_sys=True)\n"
                % (f.name, [args[1]] + args[2:], args[1]))
        timed([py, "-c", code], cwd)
        names = f.read().split()
    return [m for m in names if not m.startswith("__main__")]


def import_wall(py: str, modules, cwd: Path) -> float:
    """Wall seconds of one interpreter that imports ``modules`` (and starts)."""
    code = ("import importlib\nfor m in %r:\n    try:\n        importlib.import_module(m)\n"
            "    except Exception:\n        pass\n" % (list(modules),))
    return timed([py, "-c", code], cwd)[0]


def null_chain(snakefile: str, folder: Path) -> float:
    """Wall seconds of ``snakemake -j2`` running the null chain ``snakefile`` in ``folder``."""
    if folder.exists():
        shutil.rmtree(folder)
    folder.mkdir()
    (folder / "Snakefile").write_text(snakefile)
    return timed([snakemake_exe(), "-j2", "--quiet"], folder)[0]


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--repeat", type=int, default=3, help="timings of each job (default 3)")
    p.add_argument("--N", type=int, default=64, help="Sobol base size of the study (12 N runs)")
    p.add_argument("--noise-samples", type=int, default=32, help="study.noise.samples")
    p.add_argument("--folder", default=None,
                   help="a finished study folder of benchmarks/pipeline.py (--keep); else one "
                        "is made, untimed")
    p.add_argument("--keep", default=None, help="keep the folders made here in this folder")
    a = p.parse_args(argv)
    base = Path(a.keep) if a.keep else Path(tempfile.mkdtemp(prefix="pipeline-floor-"))
    base.mkdir(parents=True, exist_ok=True)
    py = sys.executable
    print(f"pipeline floor: {os.cpu_count()} cores; python {py}")
    if a.folder:
        folder = Path(a.folder).resolve()
        cfg = folder / "pipeline.yaml"
    else:
        folder = base / "study"
        if folder.exists():
            shutil.rmtree(folder)
        folder.mkdir()
        cfg = write_config(folder, "pipeline", a.N, a.noise_samples, False)
        t0 = time.perf_counter()
        run_once(ROOT, folder, cfg, "pipeline")
        print(f"  the study (untimed here) ran in {time.perf_counter() - t0:.1f} s: {folder}")
    cmds = job_commands(folder, cfg)
    logs = log_times(folder, "pipeline")

    bare, walls, imps = [], {j: [] for j in JOBS}, {j: [] for j in JOBS}
    cpus = {j: [] for j in JOBS}
    mods = {}
    for i in range(a.repeat):
        print(f"  round {i + 1}/{a.repeat} (load before: {_load()})")
        bare.append(timed([py, "-c", "pass"], folder)[0])
        for j in JOBS:
            args = shlex.split(cmds[j])
            assert args[0] == "python", args
            w, c = timed_cpu([py] + args[1:], folder)
            walls[j].append(w)
            cpus[j].append(c)
            imps[j].append(import_seconds(timed([py, "-X", "importtime"] + args[1:],
                                                folder)[1]))
            if j not in mods:
                mods[j] = imported(py, args[1:], folder)
    together = mods["analyze"] + [m for m in mods["report"] if m not in mods["analyze"]]
    iwall = {j: [] for j in JOBS + ("analyze+report",)}
    for i in range(a.repeat):
        for j in JOBS:
            iwall[j].append(import_wall(py, mods[j], folder))
        iwall["analyze+report"].append(import_wall(py, together, folder))

    # both null chains in a fresh folder each round (no .snakemake from the last), in turn
    null_runs, merged_runs, dry_runs = [], [], []
    for i in range(a.repeat):
        null_runs.append(null_chain(NULL_SNAKEFILE, base / "null"))
        merged_runs.append(null_chain(NULL_SNAKEFILE_MERGED, base / "null-merged"))
        dry_runs.append(timed(snakemake_cmd(ROOT, folder, cfg) + ["-n", "--quiet"], folder)[0])

    med = statistics.median
    start = med(bare)
    iw = {j: med(v) for j, v in iwall.items()}
    work = {j: max(med(walls[j]) - iw[j], 0.0) for j in JOBS}
    print(f"\n  medians of {a.repeat} (s):")
    print(f"  {'job':<10}{'wall':>8}{'python start':>14}{'imports':>10}{'imports, wall':>15}"
          f"{'work':>8}")
    for j in JOBS:
        print(f"  {j:<10}{med(walls[j]):8.2f}{start:14.2f}{med(imps[j]):10.2f}{iw[j]:15.2f}"
              f"{work[j]:8.2f}")
    print("  (imports: the sum of -X importtime's top-level imports, children's too; imports, "
          "wall: one interpreter that starts and imports the modules the job's process held; "
          "work: wall - imports, wall)")
    cs = logs.get("cluster_start") or 0.0
    print(f"  the cluster's start (simulate log): {cs:.2f} s; its workers' warm-up "
          f"{(logs.get('warm_up') or 0.0):.2f} s (not counted)")
    print(f"  Snakemake, a chain of the study's four jobs doing nothing: {med(null_runs):.2f} s; "
          f"a dry run of the finished study: {med(dry_runs):.2f} s")
    floor = med(null_runs) + sum(iw[j] for j in JOBS) + cs
    real = sum(med(walls[j]) for j in JOBS) + med(null_runs) + cs
    print(f"  FLOOR of the fixed cost as issue 9 lists it (Snakemake's null chain + each job's "
          f"start and imports, wall + the cluster's start): {floor:.2f} s (target < 10 s); "
          f"with the jobs' work: {real:.2f} s")

    print(f"\n  fewer processes: analyze and report's modules in one interpreter "
          f"{iw['analyze+report']:.2f} s (saves "
          f"{iw['analyze'] + iw['report'] - iw['analyze+report']:.2f} s of two); Snakemake, "
          f"a chain of two jobs doing nothing (sample in simulate, analyze in report): "
          f"{med(merged_runs):.2f} s")
    low = med(merged_runs) + cs + iw["analyze+report"]
    # the analyze and report jobs' CPU (their children's too) less their imports (one
    # core's worth: an interpreter imports on one thread)
    cpu = sum(max(med(cpus[j]) - iw[j], 0.0) for j in ("analyze", "report"))
    print("  the jobs' CPU, children included: "
          + ", ".join(f"{j} {med(cpus[j]):.2f} s" for j in JOBS))
    print(f"  FLOOR of such a layout (that chain + the cluster's start + the merged job's "
          f"imports; the sample job's imports free): {low:.2f} s; with the analyze and report "
          f"jobs' present work ({cpu:.2f} s of CPU beyond their imports) shared perfectly "
          f"over both cores: {low + 0.5 * cpu:.2f} s (target < 10 s)")
    if not a.keep:
        shutil.rmtree(base, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
