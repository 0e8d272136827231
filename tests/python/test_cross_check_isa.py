"""test_cross_check under every GYROCAL_MAX_ISA value, as ctest does for the C tests.

The dispatch level is read once per process (internal/cpu_dispatch.hpp), so each narrower
path runs the cross-check in a fresh interpreter. On a machine without AVX-512 (or AVX2) the
cap changes nothing and the run repeats the native path, which is harmless.
"""
from __future__ import annotations

import os
import pathlib
import subprocess
import sys

import pytest

HERE = pathlib.Path(__file__).resolve().parent


@pytest.mark.parametrize("isa", ["avx2", "baseline"])
def test_cross_check_on_every_dispatch_path(isa, tmp_path):
    env = {**os.environ, "GYROCAL_MAX_ISA": isa}
    proc = subprocess.run(
        [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-x",
         str(HERE / "test_cross_check.py")],
        cwd=tmp_path, env=env, capture_output=True, text=True, timeout=1800)
    assert proc.returncode == 0, f"GYROCAL_MAX_ISA={isa}:\n{proc.stdout[-4000:]}\n{proc.stderr[-2000:]}"
