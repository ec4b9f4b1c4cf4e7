#!/usr/bin/env bash
# Run by Snakemake once, inside the new environment of debrisflow.yaml (--use-conda):
# installs the project from the checkout the workflow runs from. DEBRISFLOW_SOURCE is set
# by workflow/rules/common.smk (solver/study/rules.py, job_environment) to the Snakefile's
# folder. --no-deps: debrisflow.yaml has every dependency; --no-build-isolation: its
# setuptools builds it, nothing is fetched.
set -euo pipefail
python -m pip install --no-deps --no-build-isolation -e "${DEBRISFLOW_SOURCE:?not set: run this through snakemake --use-conda}"
