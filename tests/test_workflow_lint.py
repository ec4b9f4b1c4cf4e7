"""`snakemake --lint` finds nothing in the workflow: every rule with a command
has the conda environment workflow/envs/debrisflow.yaml, no command uses a variable from
outside its rule, and no rule file defines functions."""

import os
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest
import yaml

from solver.study import rules
from solver.study.testing import tiny_config

ROOT = Path(__file__).resolve().parents[1]
SNAKEMAKE = str(Path(sys.executable).parent / "snakemake")
CLEAN = "Congratulations, your workflow is in a good condition!"
#: what Snakemake says of any --configfile, lint or not (not a finding)
EXTENDED = ("Config file config/config.yaml is extended by additional config specified via "
            "the command line.")


def lint(folder, *args):
    r = subprocess.run([SNAKEMAKE, "--lint", "--snakefile", str(ROOT / "Snakefile"),
                        "--directory", str(folder), *args], capture_output=True, text=True,
                       timeout=120)
    lines = [ln for ln in (r.stdout + r.stderr).splitlines() if ln.strip()]
    return r.returncode, lines


@pytest.mark.slow
@pytest.mark.timeout(300)
def test_snakemake_lint_is_clean(tmp_path):
    # the default study (config/config.yaml, read from the working directory) and a small one
    (tmp_path / "config").symlink_to(ROOT / "config")
    cfg = tmp_path / "tiny.yaml"
    cfg.write_text(yaml.safe_dump(tiny_config(), sort_keys=False))
    for args, said in (([], [CLEAN]), (["--configfile", str(cfg)], [EXTENDED, CLEAN])):
        rc, lines = lint(tmp_path, *args)
        # any finding is a "Lints for rule ..." block, and exit status 1
        assert rc == 0 and lines == said, "\n".join(lines)


def test_every_rule_with_a_command_has_the_environment():
    """The conda: of each rule names workflow/envs/debrisflow.yaml, which exists and lists
    python 3.11 and the dependencies of pyproject.toml that the jobs import."""
    env = yaml.safe_load((ROOT / "workflow/envs/debrisflow.yaml").read_text())
    deps = [d for d in env["dependencies"] if isinstance(d, str)]
    assert "python=3.11" in deps
    names = {d.split(">")[0].split("=")[0].split("<")[0].lower() for d in deps}
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    wanted = {d.split("[")[0].split(">")[0].split("=")[0].lower()
              for d in project["dependencies"]} - {"snakemake"}  # jobs do not import it
    # conda-forge's name for matplotlib without the Qt GUI
    assert wanted - names <= {"matplotlib"} and "matplotlib-base" in names, wanted - names
    deploy = ROOT / "workflow/envs/debrisflow.post-deploy.sh"
    assert "pip install --no-deps --no-build-isolation -e" in deploy.read_text()
    assert "DEBRISFLOW_SOURCE" in deploy.read_text()
    for smk in (ROOT / "workflow/rules").glob("*.smk"):
        text = smk.read_text()
        assert text.count("    shell:\n") == text.count("    conda:\n"), smk.name


def test_job_environment_puts_this_python_first(tmp_path):
    bindir = str(Path(sys.executable).parent)
    env = {"PATH": f"/usr/bin{os.pathsep}/bin"}
    rules.job_environment(env, source=tmp_path)
    assert env["PATH"].split(os.pathsep) == [bindir, "/usr/bin", "/bin"]
    assert env["DEBRISFLOW_SOURCE"] == str(tmp_path.resolve())
    rules.job_environment(env)  # twice (each rule file calls it): once on PATH
    assert env["PATH"].split(os.pathsep).count(bindir) == 1
    assert rules.job_environment({})["PATH"] == bindir
