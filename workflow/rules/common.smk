# Config: validated once against the schema, then checked against the scene's rules,
# all before any job starts (a bad bound stops here, nothing is run).
import sys

import yaml
from snakemake.exceptions import WorkflowError
from snakemake.utils import validate

from solver.errors import InputError
from solver.study import config as study_config

# A study.parameters given in a --configfile replaces the default set, instead of
# Snakemake's key-by-key merge (which could only ever add parameters).
for _path in workflow.overwrite_configfiles or ():
    with open(_path) as _fh:
        _over = yaml.safe_load(_fh) or {}
    _params = (_over.get("study") or {}).get("parameters") if isinstance(_over, dict) else None
    if _params is not None:
        config.setdefault("study", {})["parameters"] = dict(_params)

validate(config, "../schemas/config.schema.yaml")
try:
    CFG = study_config.normalise(config)
    study_config.check_study(CFG)
except InputError as _e:
    raise WorkflowError(f"config error: {_e}\n(nothing was run; fix config/config.yaml or the "
                        "--configfile)") from None

PY = sys.executable
STUDY = CFG["study"]["name"]
R = f"results/{STUDY}"
DASK = CFG["dask"]
ADDRESS = DASK.get("scheduler_address") or ""
# Snakemake threads = the local cluster's cores, so `-j2` does not oversubscribe; an
# external cluster's workers are not on Snakemake's cores.
SIM_THREADS = 1 if ADDRESS else DASK["workers"] * DASK["threads_per_worker"]
REPORT = f"{R}/report.html"
