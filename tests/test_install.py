"""The install story stays true: README's pinned torch fits pyproject's bound, .ci/run runs README
command 1 verbatim, the LICENSE matches the metadata, and the README says how to get the CPU build."""

from __future__ import annotations

import re
import tomllib
from pathlib import Path

from packaging.requirements import Requirement

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text(encoding="utf-8")
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))


def readme_command_1() -> str:
    block = re.search(r"```bash\n(.*?)\n```", README, re.S)
    assert block, "README has no set-up command"
    return block.group(1).strip()


def test_readme_torch_pin_fits_pyproject():
    pin = re.search(r"torch==([0-9][0-9.]*)", readme_command_1())
    assert pin, "README command 1 pins torch"
    torch = next(Requirement(r) for r in PYPROJECT["project"]["dependencies"] if r.startswith("torch"))
    assert torch.specifier.contains(pin.group(1)), (pin.group(1), str(torch.specifier))


def test_ci_runs_readme_command_1_verbatim():
    ci = (ROOT / ".ci" / "run").read_text(encoding="utf-8")
    assert readme_command_1() in ci


def test_license_matches_metadata():
    assert PYPROJECT["project"]["license"] == "MIT"
    assert (ROOT / "LICENSE").read_text(encoding="utf-8").startswith("MIT License")


def test_readme_says_how_to_get_the_cpu_build_and_which_systems_run_it():
    assert "install selector" in README and "CPU" in README
    assert "Linux" in README and "macOS" in README and "Windows" in README
