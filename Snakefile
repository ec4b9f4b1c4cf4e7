# debrisflow's Sobol parameter study (issue #3; docs/study.md; docs/interface.md "Study").
#
#   snakemake -j2                         the default study of config/config.yaml
#   snakemake -j2 --configfile MY.yaml    another study (keys merged; parameters replaced)
#   snakemake -j2 results/<study>/samples/sample_17.json   one sample's full run dataset
#   snakemake -j1 accuracy_all            the accuracy-cost study (issue #4, docs/accuracy.md)
#
# sample -> simulate (dask) -> analyze (SALib) -> report, in two jobs: simulate samples
# while its cluster starts, report analyses while it draws (rules sample and analyze make
# samples.csv and sobol.zarr.done alone); the rules are thin: each calls importable,
# unit-tested code in solver/study/ with explicit arguments.

configfile: "config/config.yaml"


include: "workflow/rules/common.smk"
include: "workflow/rules/accuracy.smk"  # `snakemake -j1 accuracy_all` (docs/accuracy.md)
include: "workflow/rules/study.smk"


rule all:
    input:
        REPORT,
    default_target: True


# Once the jobs are done: Snakemake's scheduler leaves a 1 s timer behind that its process
# waits for before exiting, with nothing left to wake, and the interpreter's last garbage
# searches over Snakemake's imports took 0.35 s more (solver/study/rules.py: workflow_ended)
onsuccess:
    study_rules.workflow_ended()


onerror:
    study_rules.workflow_ended()
