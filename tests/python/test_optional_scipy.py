"""scipy is the [sim] extra (issue 11): everything but the simulator, the reference estimators
and the demo works without it, and those say how to get it."""
from __future__ import annotations

import ast
import json
import pathlib
import subprocess
import sys

import gyrocal
from gyrocal.sim import simulate, write_session

PKG = pathlib.Path(gyrocal.__file__).parent

# Run in a fresh interpreter where importing scipy fails as if it were not installed.
NO_SCIPY = '''
import sys
class _NoScipy:
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] == "scipy":
            raise ModuleNotFoundError(f"No module named {name!r}", name=name)
        return None
sys.meta_path.insert(0, _NoScipy())
'''


def _run_without_scipy(code: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", NO_SCIPY + code], capture_output=True, text=True)


def _imports_scipy(path: pathlib.Path) -> bool:
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import) and any(a.name.split(".")[0] == "scipy" for a in node.names):
            return True
        if isinstance(node, ast.ImportFrom) and node.level == 0 and \
                (node.module or "").split(".")[0] == "scipy":
            return True
    return False


def test_only_the_simulator_reference_and_demo_import_scipy():
    users = {path.relative_to(PKG).as_posix() for path in PKG.rglob("*.py") if _imports_scipy(path)}
    assert users, "the scan found no scipy import at all: it is broken"
    allowed = [u for u in users if u.startswith(("sim/", "reference/")) or u == "cli/demo.py"]
    assert sorted(users) == sorted(allowed), users


def test_calibrate_and_compensate_work_without_scipy(tmp_path):
    manifest = write_session(simulate("lab", seed=0, duration_s=60), tmp_path / "s")
    r = _run_without_scipy(f'''
import numpy as np, gyrocal
cal = gyrocal.calibrate({str(manifest)!r})
out = cal.compensator().apply(np.ones((4, 3)))
print(sorted(m for m in sys.modules if m.split(".")[0] == "scipy"), cal.method, out.shape)
''')
    assert r.returncode == 0, r.stderr
    assert r.stdout.split() == ["[]", "ls", "(4,", "3)"]
    # the same through the command line
    r = _run_without_scipy(f'''
from gyrocal.cli import main
sys.exit(main(["calibrate", {str(manifest)!r}, "-o", {str(tmp_path / "cal.json")!r}, "--quiet"]))
''')
    assert r.returncode == 0, r.stderr
    assert json.loads((tmp_path / "cal.json").read_text())["schema"] == "gyrocal.calibration/1"


def test_simulator_and_reference_say_how_to_get_scipy(tmp_path):
    r = _run_without_scipy(f'''
from gyrocal.cli import main
sys.exit(main(["simulate", "--scenario", "lab", "-o", {str(tmp_path / "x")!r}]))
''')
    assert r.returncode == 1 and "pip install 'gyrocal[sim]'" in r.stderr, r.stderr
    assert "Traceback" not in r.stderr and not (tmp_path / "x").exists()
    r = _run_without_scipy("import gyrocal.reference")
    assert r.returncode != 0 and "pip install 'gyrocal[sim]'" in r.stderr
