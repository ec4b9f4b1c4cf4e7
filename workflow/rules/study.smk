# The study's rules: input/output/log/params/threads and one call each.
import json
from pathlib import Path


# `snakemake -j2 results/<study>/samples.csv` (or `sample`): the matrix alone, by rule
# sample; the study itself (`snakemake -j2`) gets it from rule simulate, whose runner
# samples while its cluster starts (issue 9: one job, its process and imports less). Both
# write the same samples.csv and study.json; where a target could come from either,
# sample makes it.
ruleorder: sample > simulate


rule sample:
    # A study follows its scene: the scene file is an input (edited -> newer) and the hash
    # of the resolved scene (file, scene_overrides, solver defaults) a param, so any change
    # re-samples (Snakemake's params trigger); the same in rule simulate, which samples
    # the study's own matrix.
    input:
        scene=SCENE["file"],
    output:
        samples=f"{R}/samples.csv",
        spec=f"{R}/study.json",
    params:
        # the validated sections, as JSON for the command (keys in their order: the order
        # of study.parameters is the order of the sample matrix's columns)
        study=json.dumps(CFG["study"]),
        dask=json.dumps(CFG["dask"]),
        scene_sha256=SCENE["sha256"],
    log:
        f"{R}/logs/sample.log",
    benchmark:
        f"{R}/benchmarks/sample.tsv"
    conda:
        ENV
    shell:
        # a command, not a run: block (Snakemake starts a new Snakemake for one: ~2 s)
        "python -m solver.study.sample --study {params.study:q} --dask {params.dask:q} "
        "--samples {output.samples:q} --spec {output.spec:q} 2>&1 | tee {log:q}"


rule simulate:
    # The study's matrix (as rule sample writes it, sampled while the cluster starts), its
    # runs on dask into study.zarr, then on the same cluster its numerical noise
    # (solver/study/noise.py) into noise.zarr: M study samples rerun as stored and with
    # every input moved by a relative step, 2 M or 3 M runs, timed in the noise log. One job,
    # so the local cluster starts and its workers warm up once (issue 9: a second job for
    # the noise started a second cluster, 3-4 s); runs already in the stores for this
    # study and these settings are not rerun (`--forcerun simulate` recomputes nothing).
    input:
        scene=SCENE["file"],
    output:
        samples=f"{R}/samples.csv",
        spec=f"{R}/study.json",
        # the markers of study.zarr and noise.zarr (workflow/rules/common.smk), written once
        # they are
        study=DONE["study"],
        noise=DONE["noise"],
    threads: SIM_THREADS
    params:
        # any change of the study's settings or its resolved scene reruns it (as rule
        # sample): the validated sections, as JSON for the command
        study=json.dumps(CFG["study"]),
        dask=json.dumps(CFG["dask"]),
        scene_sha256=SCENE["sha256"],
        # the stores' paths, from their markers (solver/study/markers.py)
        store=lambda wc, output: study_markers.store_of(output.study),
        noise_store=lambda wc, output: study_markers.store_of(output.noise),
        workers=DASK["workers"],
        tpw=DASK["threads_per_worker"],
        address=f"--scheduler-address {ADDRESS}" if ADDRESS else "",
        dashboard=f"--dashboard {DASHBOARD}" if DASHBOARD else "",
        noise_samples=CFG["study"]["noise"]["samples"],
        noise_step=CFG["study"]["noise"]["relative_step"],
        noise_method=CFG["study"]["noise"]["method"],
    log:
        # the job's whole output (the noise lines too); the noise lines alone
        simulate=f"{R}/logs/simulate.log",
        noise=f"{R}/logs/noise.log",
    benchmark:
        f"{R}/benchmarks/simulate.tsv"
    conda:
        ENV
    shell:
        # --watch-pid $PPID: $PPID is Snakemake itself (the shell's parent), so the runner
        # and its dask workers stop when Snakemake dies, even by kill -9 (never orphans)
        "python -m solver.study.runner --study {params.study:q} --dask {params.dask:q} "
        "--spec {output.spec:q} --samples {output.samples:q} "
        "--out {params.store:q} --workers {params.workers} --threads-per-worker {params.tpw} "
        "{params.address} {params.dashboard} --watch-pid $PPID "
        "--noise-out {params.noise_store:q} --noise-samples {params.noise_samples} "
        "--noise-relative-step {params.noise_step} --noise-method {params.noise_method} "
        "--noise-log {log.noise:q} 2>&1 | tee {log.simulate:q}; "
        "python -m solver.study.markers {params.store:q} {output.study:q} "
        "{params.noise_store:q} {output.noise:q}"


# `snakemake -j2 results/<study>/sobol.zarr.done` (or `analyze`): the indices alone, by
# rule analyze; the study itself (`snakemake -j2`) gets them from rule report, which
# computes them in its own process while it draws the study's figures (issue 9: one
# process and its imports less, and the second core busy while SALib runs). Both write
# the same sobol.zarr; where a target could come from either, analyze makes it.
ruleorder: analyze > report


rule analyze:
    input:
        study=DONE["study"],
        noise=DONE["noise"],
    output:
        DONE["sobol"],
    params:
        study=lambda wc, input: study_markers.store_of(input.study),
        noise=lambda wc, input: study_markers.store_of(input.noise),
        store=lambda wc, output: study_markers.store_of(output[0]),
        analysis=ANALYSIS_ARGS,
    log:
        f"{R}/logs/analyze.log",
    benchmark:
        f"{R}/benchmarks/analyze.tsv"
    conda:
        ENV
    shell:
        "python -m solver.study.analyze --study {params.study:q} --noise {params.noise:q} "
        "--out {params.store:q} {params.analysis} "
        "2>&1 | tee {log:q}; python -m solver.study.markers {params.store:q} {output:q}"


rule report:
    input:
        study=DONE["study"],
        noise=DONE["noise"],
        # what accuracy costs in time (workflow/rules/accuracy.smk), shown in the report
        accuracy=ACCURACY_REPORT if CFG["study"].get("accuracy_in_report", True) else [],
    output:
        html=report(REPORT, caption="../report/report.rst", category="Study"),
        figures=directory(f"{R}/figures"),
        sobol=DONE["sobol"],
    params:
        study=lambda wc, input: study_markers.store_of(input.study),
        noise=lambda wc, input: study_markers.store_of(input.noise),
        sobol=lambda wc, output: study_markers.store_of(output.sobol),
        analysis=ANALYSIS_ARGS,
        accuracy_dirs=lambda wc, input: " ".join(sorted({str(Path(f).parent)
                                                        for f in input.accuracy})),
    # its figures are drawn by this many processes (nothing else runs at the end of a study)
    threads: 2
    log:
        f"{R}/logs/report.log",
    benchmark:
        f"{R}/benchmarks/report.tsv"
    conda:
        ENV
    shell:
        "python -m solver.study.report --study {params.study:q} --noise {params.noise:q} "
        "--sobol {params.sobol:q} --analyze {params.analysis} --out {output.html:q} "
        "--figures {output.figures:q} --accuracy {params.accuracy_dirs} "
        "--processes {threads} 2>&1 | tee {log:q}; "
        "python -m solver.study.markers {params.sobol:q} {output.sobol:q}"


rule sample_run:
    # One sample's full run dataset (snapshots and hydrographs), rerun exactly from
    # what study.zarr recorded; fails (exit 4) if it does not reproduce the stored values.
    # The run dataset samples/sample_<N>.zarr is written beside the summary, the rule's
    # output (`snakemake -j2 results/<study>/samples/sample_<N>.json`); it is not an output
    # itself (Snakemake would put its .snakemake_timestamp inside), so it is removed here
    # if the rerun fails, as Snakemake removes a failed job's outputs.
    input:
        DONE["study"],
    output:
        summary=f"{R}/samples/sample_{{n}}.json",
    wildcard_constraints:
        n=r"\d+",
    params:
        study=lambda wc, input: study_markers.store_of(input[0]),
        store=lambda wc, output: str(Path(output.summary).with_suffix(".zarr")),
    log:
        f"{R}/logs/sample_{{n}}.log",
    conda:
        ENV
    shell:
        "python -m solver rerun {params.study:q} {wildcards.n} --out {params.store:q} --json "
        "> {output.summary:q} 2> >(tee {log:q} >&2) "
        "|| {{ rc=$?; rm -rf {params.store:q}; exit $rc; }}"
