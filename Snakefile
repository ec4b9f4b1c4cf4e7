# debrisflow's Sobol parameter study (docs/study.md; docs/interface.md "Study").
#
#   snakemake -j2                         the default study of config/config.yaml
#   snakemake -j2 --configfile MY.yaml    another study (keys merged; parameters replaced)
#   snakemake -j2 results/<study>/samples/sample_17.json   one sample's full run dataset
#   snakemake -j2 accuracy_all            the study's accuracy jobs (hll2, 100-800 cells;
#                                         docs/accuracy.md)
#
# One rule per step, each with its own input, output, log and benchmark:
#
#   sample -> simulate (dask) -> noise (dask) -> analyze (SALib) -> report  [<- accuracy]
#
# (`snakemake --rulegraph | dot -Tpng > rules.png` draws it). The rules are thin: each
# runs one `python -m solver.study.<step>` command with explicit arguments, calling
# importable, unit-tested code in solver/study/.

configfile: "config/config.yaml"


include: "workflow/rules/common.smk"
include: "workflow/rules/accuracy.smk"  # `snakemake -j2 accuracy_all` (docs/accuracy.md)
include: "workflow/rules/study.smk"


rule all:
    input:
        REPORT,
    default_target: True
