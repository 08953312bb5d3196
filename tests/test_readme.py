"""The README a newcomer reads: short, the two commands first, and its Python example runs."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

README = Path(__file__).resolve().parents[1] / "README.md"
TEXT = README.read_text()


def _blocks(language: str) -> list[str]:
    return re.findall(rf"```{language}\n(.*?)```", TEXT, flags=re.S)


def test_the_readme_is_for_users_and_short() -> None:
    assert len(TEXT.split()) <= 1200


def test_the_readme_starts_with_the_two_commands() -> None:
    first = TEXT.split("```")[1]
    install, tests = first.removeprefix("bash\n").strip().splitlines()
    assert install.startswith("python3 -m venv .venv") and 'pip install -e ".[test,opensim]"' in install
    assert install.endswith("ioc fit --subject s07")
    assert tests == "python -m pytest -q"


def test_every_command_in_the_table_has_help_with_an_example() -> None:
    commands = sorted(set(re.findall(r"^\| `ioc (\w[\w-]*)", TEXT, flags=re.M)))
    assert {"subjects", "reference", "simulate", "report", "fit", "dev"} <= set(commands)
    for command in commands:
        res = subprocess.run([sys.executable, "-m", "ioc", command, "--help"], capture_output=True, text=True,
                             timeout=60)
        assert res.returncode == 0 and "example" in res.stdout, command


def test_every_link_of_the_readme_resolves() -> None:
    for target in re.findall(r"\]\(([^)#]+)\)", TEXT):
        if "://" not in target:
            assert (README.parent / target).exists(), target


@pytest.fixture(scope="module")
def example() -> dict:
    (code,) = _blocks("python")
    namespace: dict = {}
    exec(compile(code, "README.md", "exec"), namespace)
    return namespace


def test_the_python_example_runs_and_fits(example) -> None:
    solution, kkt = example["solution"], example["kkt"]
    assert solution.converged and solution.dynamics_gap_max < 1e-6
    fitted = kkt.weights_.as_dict()
    assert fitted["a5_torque"] == example["paper"].a5_torque  # the normaliser stays at its start
    assert all(w >= 0.0 for w in fitted.values())
    assert example["reconstruction"].dynamics_gap < 1e-6
