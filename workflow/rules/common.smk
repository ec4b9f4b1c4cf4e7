# Config: validated once against the schema, then checked against the scene's rules,
# all before any job starts (a bad bound stops here, nothing is run).
import json
import shlex

from solver.errors import InputError
from solver.study import config as study_config
from solver.study import markers as study_markers
from solver.study import rules as study_rules


# Each config file read again with the strict loader (Snakemake's own reading lets a key
# given twice pass: the later one wins silently). A study.parameters given in a
# --configfile replaces the default set, instead of Snakemake's key-by-key merge (which
# could only ever add parameters); anything that is not a mapping is left for the schema
# check below to name.
try:
    _over = {_p: study_config.read_yaml(_p, "--configfile") or {}
             for _p in dict.fromkeys([*workflow.configfiles, *workflow.overwrite_configfiles])}
except InputError as _e:
    raise study_rules.config_error(_e) from None
for _path in workflow.overwrite_configfiles or ():
    _st = _over[_path].get("study") if isinstance(_over[_path], dict) else None
    _params = _st.get("parameters") if isinstance(_st, dict) else None
    if _params is not None and isinstance(config.get("study"), dict):
        config["study"]["parameters"] = dict(_params) if isinstance(_params, dict) else _params


try:
    # the schema (workflow/schemas/config.schema.yaml, filling its defaults), with integer
    # keys that refuse 8.0; then the study against its scene: samples, the scheduler
    # address's form, the scene file (UTF-8), its gauges, every corner of the bounds
    CFG = study_config.validate_config(config)
    study_config.check_study(CFG)
    # a --configfile that changes the study names it: it would else replace the default's
    study_config.check_own_name({_p: _over[_p] for _p in workflow.overwrite_configfiles or ()},
                                CFG["study"]["name"])
    # what the sample rule depends on: the scene's file and the hash of the resolved scene
    SCENE = study_config.scene_identity(CFG)
    study_config.check_dashboard(CFG["dask"].get("dashboard"))
    if CFG["dask"].get("scheduler_address"):
        # an external cluster must answer now, not after `sample` and 30 s of retries
        study_config.check_scheduler_reachable(CFG["dask"]["scheduler_address"])
except InputError as _e:
    raise study_rules.config_error(_e) from None

# the rules' commands run plain `python`: this Python's (the project's environment), or
# with --use-conda the rule's conda environment, workflow/envs/debrisflow.yaml
study_rules.job_environment(source=workflow.basedir)
# every rule with a command runs in it (`snakemake --use-conda`; `snakemake --lint` asks)
ENV = "../envs/debrisflow.yaml"
STUDY = CFG["study"]["name"]
R = f"results/{STUDY}"
DASK = CFG["dask"]
ADDRESS = DASK.get("scheduler_address") or ""
DASHBOARD = DASK.get("dashboard") or ""
# the dask cluster of rules simulate and noise, as their commands take it
CLUSTER_ARGS = " ".join([f"--workers {DASK['workers']}",
                         f"--threads-per-worker {DASK['threads_per_worker']}"]
                        + ([f"--scheduler-address {shlex.quote(ADDRESS)}"] if ADDRESS else [])
                        + ([f"--dashboard {shlex.quote(DASHBOARD)}"] if DASHBOARD else []))
# Snakemake threads = the local cluster's cores, so `-j2` does not oversubscribe; an
# external cluster's workers are not on Snakemake's cores.
SIM_THREADS = 1 if ADDRESS else DASK["workers"] * DASK["threads_per_worker"]
REPORT = f"{R}/report.html"
# The stores (docs/interface.md) are not Snakemake outputs: a directory() output gets
# Snakemake's .snakemake_timestamp inside, which zarr warns about at every open. Each rule
# declares a marker beside its store instead (solver/study/markers.py: it holds the hash
# of the store's metadata), which the next rules take as input; the store's own path goes
# to the command as a param.
STORE = {k: f"{R}/{k}.zarr" for k in ("study", "noise", "sobol")}
DONE = {k: study_markers.marker(v) for k, v in STORE.items()}
# a marker whose store was deleted or rewritten by hand, a sample's summary whose run
# dataset was deleted: the job runs again
study_markers.drop_stale([(DONE[k], STORE[k]) for k in STORE])
study_markers.drop_orphan_summaries(f"{R}/samples")
# the analysis's settings, as the analyze command takes them (a change reruns it); the
# emulator's only for an emulator study
ANALYSIS_ARGS = (f"--bootstrap {CFG['study']['bootstrap']} --conf-level {CFG['study']['conf_level']}"
                 + (f" --emulator {shlex.quote(json.dumps(CFG['study']['emulator']))}"
                    if CFG["study"]["method"] == "emulator" else ""))
