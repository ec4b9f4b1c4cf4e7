# The study's rules: one step each, with its input, output, log, benchmark and one command.
#
# The stores (study.zarr, noise.zarr, sobol.zarr) are not outputs themselves: each rule
# declares the store's marker <store>.done (workflow/rules/common.smk, DONE), the next
# rules take the marker as input and the store's path as a param.
import json
from pathlib import Path


rule sample:
    # The study's matrix (SALib's scrambled Sobol sequence, or the emulator's design) and
    # its spec. A study follows its scene: the scene file is an input (edited -> newer) and
    # the hash of the resolved scene (file, scene_overrides, solver defaults) a param, so
    # any change re-samples (Snakemake's params trigger).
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
        "python -m solver.study.sample --study {params.study:q} --dask {params.dask:q} "
        "--samples {output.samples:q} --spec {output.spec:q} 2>&1 | tee {log:q}"


rule simulate:
    # The matrix's runs on dask into study.zarr; a study stopped (Ctrl-C, kill -9 of
    # Snakemake) resumes from its finished chunks, and runs already in the store for this
    # study are not rerun (`--forcerun simulate` recomputes nothing).
    input:
        samples=rules.sample.output.samples,
        spec=rules.sample.output.spec,
    output:
        DONE["study"],
    threads: SIM_THREADS
    params:
        store=lambda wc, output: study_markers.store_of(output[0]),
        cluster=CLUSTER_ARGS,
    log:
        f"{R}/logs/simulate.log",
    benchmark:
        f"{R}/benchmarks/simulate.tsv"
    conda:
        ENV
    shell:
        # --watch-pid $PPID: $PPID is Snakemake itself (the shell's parent), so the runner
        # and its dask workers stop when Snakemake dies, even by kill -9 (never orphans)
        "python -m solver.study.runner --spec {input.spec:q} "
        "--samples {input.samples:q} --out {params.store:q} {params.cluster} "
        "--watch-pid $PPID 2>&1 | tee {log:q}; "
        "python -m solver.study.markers {params.store:q} {output:q}"


rule noise:
    # The study's numerical noise (solver/study/noise.py): M study samples rerun as stored
    # and with every input moved by a relative step, 2 M or 3 M runs, on a dask cluster of
    # its own; a noise.zarr that already holds these runs is kept (nothing rerun).
    input:
        DONE["study"],
    output:
        DONE["noise"],
    threads: SIM_THREADS
    params:
        study=lambda wc, input: study_markers.store_of(input[0]),
        store=lambda wc, output: study_markers.store_of(output[0]),
        samples=CFG["study"]["noise"]["samples"],
        step=CFG["study"]["noise"]["relative_step"],
        method=CFG["study"]["noise"]["method"],
        cluster=CLUSTER_ARGS,
    log:
        f"{R}/logs/noise.log",
    benchmark:
        f"{R}/benchmarks/noise.tsv"
    conda:
        ENV
    shell:
        "python -m solver.study.noise --study {params.study:q} "
        "--out {params.store:q} --samples {params.samples} --relative-step {params.step} "
        "--method {params.method} {params.cluster} --watch-pid $PPID 2>&1 | tee {log:q}; "
        "python -m solver.study.markers {params.store:q} {output:q}"


rule analyze:
    # The Sobol indices (SALib, or the emulator's) with their intervals, and the noise's
    # share of each output's variance, into sobol.zarr.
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
        "python -m solver.study.analyze --study {params.study:q} "
        "--noise {params.noise:q} --out {params.store:q} {params.analysis} 2>&1 | tee {log:q}; "
        "python -m solver.study.markers {params.store:q} {output:q}"


rule report:
    # The self-contained page with its figures beside it.
    input:
        study=DONE["study"],
        noise=DONE["noise"],
        sobol=DONE["sobol"],
        # what accuracy costs in time (workflow/rules/accuracy.smk), shown in the report
        accuracy=ACCURACY_REPORT if CFG["study"].get("accuracy_in_report", True) else [],
    output:
        html=report(REPORT, caption="../report/report.rst", category="Study"),
        figures=directory(f"{R}/figures"),
    params:
        study=lambda wc, input: study_markers.store_of(input.study),
        noise=lambda wc, input: study_markers.store_of(input.noise),
        sobol=lambda wc, input: study_markers.store_of(input.sobol),
        accuracy_dirs=lambda wc, input: " ".join(sorted({str(Path(f).parent)
                                                        for f in input.accuracy})),
    log:
        f"{R}/logs/report.log",
    benchmark:
        f"{R}/benchmarks/report.tsv"
    conda:
        ENV
    shell:
        "python -m solver.study.report --study {params.study:q} --noise {params.noise:q} "
        "--sobol {params.sobol:q} --out {output.html:q} --figures {output.figures:q} "
        "--accuracy {params.accuracy_dirs} 2>&1 | tee {log:q}"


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
    benchmark:
        f"{R}/benchmarks/sample_{{n}}.tsv"
    conda:
        ENV
    shell:
        "python -m solver rerun {params.study:q} {wildcards.n} --out {params.store:q} --json "
        "> {output.summary:q} 2> >(tee {log:q} >&2) "
        "|| {{ rc=$?; rm -rf {params.store:q}; exit $rc; }}"
