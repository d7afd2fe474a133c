"""What gets installed: every package folder is listed, and nothing generic lands at the top level."""

from __future__ import annotations

import subprocess
import sys
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _pyproject() -> dict:
    return tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))


def test_every_package_folder_is_listed():
    setup = _pyproject()["tool"]["setuptools"]
    listed = set(setup["packages"])
    dirs = setup["package-dir"]
    on_disk = set()
    for pkg, folder in [("pvfx_mcp", "pvfx_mcp"), *((k, v) for k, v in dirs.items())]:
        base = ROOT / folder
        for d in [base, *[p for p in base.rglob("*") if p.is_dir()]]:
            if "__pycache__" in d.parts or not any(d.glob("*.py")):
                continue
            on_disk.add(".".join([pkg, *d.relative_to(base).parts]))
    assert on_disk == listed, f"pyproject packages out of step: missing {sorted(on_disk - listed)}, " \
                              f"stale {sorted(listed - on_disk)}"
    for folder in dirs.values():
        assert (ROOT / folder / "__init__.py").exists()


def test_installed_names_are_namespaced(tmp_path):
    # -I: no current folder on sys.path, so only what the installation provides is importable.
    code = ("import importlib.util as u, pvfx_mcp.renderer, pvfx_mcp.prompts;"
            "print(u.find_spec('renderer') is None, u.find_spec('prompts') is None,"
            " bool(pvfx_mcp.prompts.load('design')))")
    out = subprocess.run([sys.executable, "-I", "-c", code], cwd=tmp_path, capture_output=True, text=True,
                         timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["True", "True", "True"]
