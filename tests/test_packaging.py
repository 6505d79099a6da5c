"""Set-up guards: the README's commands, .ci/run and the conda env stay in step with pyproject."""

import re
import tomllib

import yaml

from conftest import REPO


def _readme_commands() -> list[str]:
    text = (REPO / "README.md").read_text()
    return re.findall(r"```bash\n(.+?)\n```", text)


def test_readme_starts_with_the_two_commands():
    cmds = _readme_commands()
    assert cmds[0].endswith("snakemake --cores 2"), cmds[0]
    assert cmds[1].endswith("pytest"), cmds[1]


def test_ci_runs_the_readme_test_command_verbatim():
    ci = (REPO / ".ci" / "run").read_text()
    assert _readme_commands()[1] in ci


def _pins(reqs: list[str]) -> dict[str, str]:
    out = {}
    for r in reqs:
        m = re.match(r"^([A-Za-z0-9_.-]+)\s*(.*)$", r.strip())
        if m and not r.startswith("-"):
            out[m.group(1).lower()] = m.group(2).replace(" ", "")
    return out


def test_conda_env_has_the_same_pins_as_pyproject():
    project = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]
    env = yaml.safe_load((REPO / "envs" / "slahmr.yaml").read_text())
    pip = next(d["pip"] for d in env["dependencies"] if isinstance(d, dict))
    assert _pins(project["dependencies"]) == _pins(pip)
    assert "torch==2.13.0" in project["dependencies"]
