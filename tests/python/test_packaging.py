"""Packaging: one version number (the C header's) everywhere, the licence shipped, the
console entry points, and every module of the source tree installed."""
from __future__ import annotations

import importlib.metadata
import pathlib
import re
import subprocess
import sys

import gyrocal
from gyrocal import _core

ROOT = pathlib.Path(__file__).resolve().parents[2]
HEADER = ROOT / "libgyrocal" / "include" / "gyrocal" / "gyrocal.h"


def _header_version() -> str:
    text = HEADER.read_text()
    parts = [re.search(rf"^#define GYROCAL_VERSION_{k} (\d+)$", text, re.M).group(1)
             for k in ("MAJOR", "MINOR", "PATCH")]
    return ".".join(parts)


def test_one_version_number_header_distribution_runtime():
    # The distribution's metadata is read from the header by the build (pyproject.toml); the
    # runtime string comes from the compiled library.  All three must be the same.
    header = _header_version()
    assert importlib.metadata.version("gyrocal") == header
    assert _core.version() == header
    assert gyrocal.__version__ == header
    major, minor, patch = (int(p) for p in header.split("."))
    assert _core.VERSION_NUMBER == major * 10000 + minor * 100 + patch


def test_distribution_declares_mit_and_ships_license():
    dist = importlib.metadata.distribution("gyrocal")
    assert dist.metadata["License"] == "MIT"
    text = (ROOT / "LICENSE").read_text()
    assert text.startswith("MIT License") and "The libgyrocal authors" in text


def test_python_dash_m_gyrocal_runs_the_cli():
    r = subprocess.run([sys.executable, "-m", "gyrocal", "--version"], capture_output=True,
                       text=True)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == f"gyrocal {_header_version()}"
    # a usage error through the same entry point gives the CLI's exit code 2, not a traceback
    r = subprocess.run([sys.executable, "-m", "gyrocal", "calibrate"], capture_output=True,
                       text=True)
    assert r.returncode == 2 and "Traceback" not in r.stderr


def test_every_module_of_the_source_tree_is_installed_and_imports():
    # The wheel step of CI runs only the tests that depend on how the package was built and
    # shipped (scripts/test_wheel.sh), so a module left out of the wheel must fail here
    # rather than in a test that no longer runs against it.  In a source-tree run the two
    # trees are the same directory and the check reduces to importing every module.
    source = ROOT / "python" / "gyrocal"
    installed = pathlib.Path(gyrocal.__file__).resolve().parent

    def files(tree: pathlib.Path) -> set[str]:
        return {p.relative_to(tree).as_posix() for p in tree.rglob("*")
                if p.suffix in (".py", ".pyi", ".typed") and "__pycache__" not in p.parts}
    missing = files(source) - files(installed)
    assert not missing, f"not installed from {source}: {sorted(missing)}"
    for rel in sorted(files(installed)):
        if rel.endswith(".py") and not rel.endswith("__main__.py"):
            name = ("gyrocal." + rel[:-3].replace("/", ".")).removesuffix(".__init__")
            importlib.import_module(name)
