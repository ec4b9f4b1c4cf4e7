# The study's rules: input/output/log/params/threads and one call each.


rule sample:
    # A study follows its scene: the scene file is an input (edited -> newer) and the hash
    # of the resolved scene (file, scene_overrides, solver defaults) a param, so any change
    # re-samples, and simulate, analyze and report follow (their inputs change).
    input:
        scene=SCENE["file"],
    output:
        samples=f"{R}/samples.csv",
        spec=f"{R}/study.json",
    params:
        # any change of the study's settings re-samples (Snakemake's params trigger)
        study=CFG["study"],
        scene_sha256=SCENE["sha256"],
    log:
        f"{R}/logs/sample.log",
    run:
        from solver.study.sample import sample_step

        with open(log[0], "w") as fh:

            def say(msg):
                print(msg, file=fh, flush=True)
                print(msg, file=sys.stderr, flush=True)

            sample_step(CFG, output.samples, output.spec, log=say)


rule simulate:
    input:
        spec=f"{R}/study.json",
        samples=f"{R}/samples.csv",
    output:
        # the marker of study.zarr (workflow/rules/common.smk), written once it is
        DONE["study"],
    threads: SIM_THREADS
    params:
        store=STORE["study"],
        workers=DASK["workers"],
        tpw=DASK["threads_per_worker"],
        address=f"--scheduler-address {ADDRESS}" if ADDRESS else "",
    log:
        f"{R}/logs/simulate.log",
    shell:
        # --watch-pid $PPID: $PPID is Snakemake itself (the shell's parent), so the runner
        # and its dask workers stop when Snakemake dies, even by kill -9 (never orphans)
        "{PY} -m solver.study.runner --spec {input.spec:q} --samples {input.samples:q} "
        "--out {params.store:q} --workers {params.workers} --threads-per-worker {params.tpw} "
        "{params.address} --watch-pid $PPID "
        "2>&1 | tee {log:q}; {PY} -m solver.study.markers {params.store:q} {output:q}"


rule noise:
    # The numerical noise (solver/study/noise.py): M study samples rerun as stored and with
    # every input moved by a relative step, on dask like simulate; 2 M runs, timed in the log.
    input:
        DONE["study"],
    output:
        DONE["noise"],
    threads: SIM_THREADS
    params:
        study=STORE["study"],
        store=STORE["noise"],
        samples=CFG["study"]["noise"]["samples"],
        step=CFG["study"]["noise"]["relative_step"],
        method=CFG["study"]["noise"]["method"],
        workers=DASK["workers"],
        tpw=DASK["threads_per_worker"],
        address=f"--scheduler-address {ADDRESS}" if ADDRESS else "",
    log:
        f"{R}/logs/noise.log",
    shell:
        # --watch-pid $PPID: stop with Snakemake, as simulate does
        "{PY} -m solver.study.noise --study {params.study:q} --out {params.store:q} "
        "--samples {params.samples} --relative-step {params.step} --method {params.method} "
        "--workers {params.workers} --threads-per-worker {params.tpw} {params.address} "
        "--watch-pid $PPID "
        "2>&1 | tee {log:q}; {PY} -m solver.study.markers {params.store:q} {output:q}"


rule analyze:
    input:
        DONE["study"],
        DONE["noise"],
    output:
        DONE["sobol"],
    params:
        study=STORE["study"],
        noise=STORE["noise"],
        store=STORE["sobol"],
        bootstrap=CFG["study"]["bootstrap"],
        conf=CFG["study"]["conf_level"],
    log:
        f"{R}/logs/analyze.log",
    shell:
        "{PY} -m solver.study.analyze --study {params.study:q} --noise {params.noise:q} "
        "--out {params.store:q} --bootstrap {params.bootstrap} --conf-level {params.conf} "
        "2>&1 | tee {log:q}; {PY} -m solver.study.markers {params.store:q} {output:q}"


rule report:
    input:
        DONE["study"],
        DONE["sobol"],
        DONE["noise"],
        # what accuracy costs in time (workflow/rules/accuracy.smk), shown in the report
        accuracy=ACCURACY_REPORT if CFG["study"].get("accuracy_in_report", True) else [],
    output:
        html=report(REPORT, caption="../report/report.rst", category="Study"),
        figures=directory(f"{R}/figures"),
    params:
        study=STORE["study"],
        sobol=STORE["sobol"],
        noise=STORE["noise"],
        accuracy_dirs=lambda wc, input: " ".join(sorted({str(Path(f).parent)
                                                        for f in input.accuracy})),
    log:
        f"{R}/logs/report.log",
    shell:
        "{PY} -m solver.study.report --study {params.study:q} --sobol {params.sobol:q} "
        "--noise {params.noise:q} --out {output.html:q} --figures {output.figures:q} "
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
        study=STORE["study"],
        store=lambda wc: f"{R}/samples/sample_{wc.n}.zarr",
    log:
        f"{R}/logs/sample_{{n}}.log",
    shell:
        "{PY} -m solver rerun {params.study:q} {wildcards.n} --out {params.store:q} --json "
        "> {output.summary:q} 2> >(tee {log:q} >&2) "
        "|| {{ rc=$?; rm -rf {params.store:q}; exit $rc; }}"
