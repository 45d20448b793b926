"""Package hygiene: one version, printed by `orient --version`; the packages say they are typed.
(That the wheel builds and installs in a fresh venv is checked by .ci/check_wheel.)"""

import subprocess
import sys
import tomllib
from pathlib import Path

from packaging.version import Version

import service
from service.cli import main

REPO = Path(__file__).resolve().parents[2]


def test_one_version_and_orient_version_prints_it(capsys):
    project = tomllib.loads((REPO / "pyproject.toml").read_text())
    assert "version" in project["project"]["dynamic"]
    assert project["tool"]["setuptools"]["dynamic"]["version"] == {"attr": "service.__version__"}
    Version(service.__version__)  # PEP 440, or this raises
    try:
        main(["--version"])
    except SystemExit as exit:
        assert exit.code == 0
    assert capsys.readouterr().out.strip() == f"orient {service.__version__}"
    out = subprocess.run(
        [sys.executable, "-m", "service.cli", "--version"], capture_output=True, text=True, cwd=REPO
    )
    assert out.returncode == 0 and out.stdout.strip() == f"orient {service.__version__}"


def test_every_package_is_marked_typed_and_ships_the_marker():
    project = tomllib.loads((REPO / "pyproject.toml").read_text())
    assert "py.typed" in project["tool"]["setuptools"]["package-data"]["*"]
    for name in project["tool"]["setuptools"]["packages"]["find"]["include"]:
        assert (REPO / name.rstrip("*") / "py.typed").is_file(), name
