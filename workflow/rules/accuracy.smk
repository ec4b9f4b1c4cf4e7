# What accuracy costs in time (docs/accuracy.md): error against wall time per
# resolution of the study's scheme, for the scenes in ACCURACY_SCENES, as the study report
# shows it (the cells and schemes of solver/accuracy/settings.py, WORKFLOW_CELLS and
# WORKFLOW_SCHEMES, chosen there by measurement: the two jobs take seconds, not minutes).
# Their results depend only on the code and the scene: once made, Snakemake reruns them only
# when their outputs are gone or the scene file, the command or its params change; after an
# update of the solver itself, `snakemake -j2 --forcerun accuracy` redoes them.
#
#   snakemake -j2 accuracy_all                                   both scenes
#   snakemake -j2 results/accuracy/dambreak/accuracy.csv         one scene
#
# Standalone: it needs nothing from the other rule files, so the Snakefile can `include:` it
# anywhere.  Each job runs one `debrisflow accuracy` and takes two threads: with the
# default `snakemake -j2` that is every core Snakemake has, so no other job of the workflow
# runs beside it and the wall times it measures are not contention (beside the study, the
# dam break's hll2 at 800 cells took 11.5 ms against 3.6 ms alone).  Snakemake gives a job
# at most the cores it was given, so `-j1` runs it on one.  A fixed number, not
# `workflow.cores`: that made `snakemake --unlock` and `--report` fail without --cores.
# Its progress goes to the console as it runs (tee), not only to the log at the end.
from pathlib import Path

from solver.accuracy.settings import WORKFLOW_CELLS, WORKFLOW_SCHEMES
from solver.accuracy.settings import WORKFLOW_OUT as ACCURACY_OUT
from solver.study import rules as study_rules

# `python -m solver` is `debrisflow` (docs/interface.md); `python` is this Python, or with
# --use-conda the rule's environment (solver/study/rules.py, job_environment)
study_rules.job_environment(source=workflow.basedir)
# The flume of the paper (a reference run) and the dam break (an exact solution).
ACCURACY_SCENES = ["usgs-flume-1995", "dambreak"]
# What the study report shows of them (rule report, workflow/rules/study.smk).
# results/accuracy/<scene>/: the workflow's own, never the default of `debrisflow accuracy`
# by hand (results/accuracy-cli/<scene>/), so a run by hand leaves these files alone
ACCURACY_REPORT = expand(f"{ACCURACY_OUT}/{{scene}}/accuracy.{{ext}}", scene=ACCURACY_SCENES,
                         ext=["csv", "png"])


rule accuracy:
    input:
        # re-run when the scene changes
        scene="config/scenes/{scene}.yaml",
    output:
        csv=f"{ACCURACY_OUT}/{{scene}}/accuracy.csv",
        png=f"{ACCURACY_OUT}/{{scene}}/accuracy.png",
        json=f"{ACCURACY_OUT}/{{scene}}/accuracy.json",
    wildcard_constraints:
        scene="[A-Za-z0-9_.-]+",
    params:
        # the folder of the outputs, given explicitly (the command's default is elsewhere)
        out=lambda wc, output: str(Path(output.csv).parent),
        cells=",".join(map(str, WORKFLOW_CELLS)),
        schemes=",".join(WORKFLOW_SCHEMES),
    log:
        f"{ACCURACY_OUT}/{{scene}}/accuracy.log",
    threads: 2
    conda:
        "../envs/debrisflow.yaml"
    shell:
        "python -m solver accuracy {wildcards.scene} --cells {params.cells} "
        "--schemes {params.schemes} --out {params.out:q} 2>&1 | tee {log:q}"


rule accuracy_all:
    input:
        ACCURACY_REPORT,
