"""The layer contracts of pyproject.toml hold (import-linter), and they do catch a violation."""

import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
LINT = Path(sys.executable).with_name("lint-imports")


def _lint(cwd: Path) -> subprocess.CompletedProcess:
    # PYTHONPATH first: import-linter imports the package from cwd, not from the installed copy.
    return subprocess.run([str(LINT), "--no-cache"], cwd=cwd, capture_output=True, text=True, timeout=300,
                          env={"PYTHONPATH": str(cwd), "PATH": "/usr/bin:/bin"})


def test_layer_contracts_are_kept():
    r = _lint(ROOT)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    assert "3 kept, 0 broken" in r.stdout


def test_a_control_module_importing_mujoco_breaks_the_contract(tmp_path):
    shutil.copytree(ROOT / "mjquad", tmp_path / "mjquad", symlinks=True, ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copy(ROOT / "pyproject.toml", tmp_path)
    bad = tmp_path / "mjquad" / "control" / "leaders.py"
    bad.write_text("import mujoco  # a physics import in a pure layer\nfrom mjquad.sim import loop\n" + bad.read_text())
    r = _lint(tmp_path)
    assert r.returncode == 1
    assert "BROKEN" in r.stdout
    assert "mjquad.control.leaders -> mujoco" in r.stdout
    assert "mjquad.control.leaders -> mjquad.sim.loop" in r.stdout

