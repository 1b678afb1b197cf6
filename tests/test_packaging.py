"""The package as a user gets it: the wheel's contents, an installed (non-editable) mjquad that
runs from any directory, the declared package list, and a light ``mjquad --help``."""

import json
import os
import shutil
import subprocess
import sys
import sysconfig
import tomllib
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())


def _clean_env(**extra):
    """No PYTHONPATH, no venv activation, nothing of pytest's: the child sees only what it installed."""
    drop = ("PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV", "PYTHONSTARTUP", "PYTHONSAFEPATH")
    env = {k: v for k, v in os.environ.items() if k not in drop and not k.startswith(("PYTEST", "PIP_"))}
    return {**env, "PIP_NO_CACHE_DIR": "1", "PIP_DISABLE_PIP_VERSION_CHECK": "1", **extra}


# --------------------------------------------------------------------------- fast checks
def test_declared_packages_cover_every_package_folder():
    declared = set(PYPROJECT["tool"]["setuptools"]["packages"])
    found = {".".join(p.parent.relative_to(ROOT).parts) for p in (ROOT / "mjquad").rglob("__init__.py")
             if "__pycache__" not in p.parts and "assets" not in p.parts}
    assert found == declared, f"missing from pyproject: {sorted(found - declared)}, stale: {sorted(declared - found)}"


def test_assets_are_declared_as_package_data():
    data = PYPROJECT["tool"]["setuptools"]["package-data"]["mjquad"]
    assert "assets/*/*.xml" in data and "assets/*/*.md" in data
    link = ROOT / "mjquad" / "assets"
    assert link.is_symlink() and link.resolve() == (ROOT / "assets").resolve()


DRIVER = r"""
import sys
from mjquad.cli.app import main
try:
    main(sys.argv[1:])
except SystemExit:
    pass
heavy = [m for m in ("cvxpy", "clarabel", "mujoco", "dm_control", "matplotlib") if m in sys.modules]
print("HEAVY=" + ",".join(heavy), file=sys.stderr)
"""


@pytest.mark.parametrize("argv", [["--help"], ["run", "--help"], ["render", "--help"], ["scan", "--help"]])
def test_help_imports_no_cvxpy_nor_physics(argv, tmp_path):
    p = subprocess.run([sys.executable, "-c", DRIVER, *argv], capture_output=True, text=True, cwd=tmp_path,
                       timeout=120)
    assert p.returncode == 0, p.stderr
    assert "usage: mjquad" in p.stdout
    heavy = p.stderr.strip().rsplit("HEAVY=", 1)[-1].split(",")
    assert heavy == [""], f"mjquad {' '.join(argv)} imported {heavy}"


# --------------------------------------------------------------------------- the wheel, installed
@pytest.fixture(scope="module")
def wheel(tmp_path_factory):
    """A wheel built from a copy of the repository (the build writes build/ and *.egg-info there,
    not into the working tree), without build isolation (offline)."""
    base = tmp_path_factory.mktemp("wheel")
    src = base / "src"
    src.mkdir()
    for name in ("pyproject.toml", "README.md"):
        shutil.copy2(ROOT / name, src / name)
    shutil.copytree(ROOT / "assets", src / "assets")
    shutil.copytree(ROOT / "mjquad", src / "mjquad", symlinks=True,
                    ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    p = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "--no-index",
                        "-w", str(base / "dist"), str(src)], capture_output=True, text=True, env=_clean_env(),
                       cwd=base, timeout=300)
    assert p.returncode == 0, p.stdout[-2000:] + p.stderr[-2000:]
    (whl,) = (base / "dist").glob("mjquad-*.whl")
    return whl


@pytest.fixture(scope="module")
def venv(wheel, tmp_path_factory):
    """A fresh venv holding mjquad from the wheel only; its dependencies come from this project's
    venv through a .pth path entry (no index, no network)."""
    v = tmp_path_factory.mktemp("venv") / "v"
    subprocess.run([sys.executable, "-m", "venv", str(v)], check=True, timeout=300, env=_clean_env())
    py = v / "bin" / "python"
    site = Path(subprocess.run([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                               capture_output=True, text=True, check=True, env=_clean_env()).stdout.strip())
    # Our deps, appended after the new venv's own site-packages (a path line: the editable-install
    # hook among them is a .pth of that folder and so is not run).
    (site / "zz_mjquad_deps.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    p = subprocess.run([str(py), "-m", "pip", "install", "--no-index", "--no-deps", str(wheel)],
                       capture_output=True, text=True, env=_clean_env(), timeout=300)
    assert p.returncode == 0, p.stderr
    return v, site


@pytest.mark.slow
def test_wheel_ships_the_assets_and_every_module(wheel):
    names = set(zipfile.ZipFile(wheel).namelist())
    assets = {n for n in names if n.startswith("mjquad/assets/")}
    for f in (ROOT / "assets").rglob("*"):
        if f.is_file() and f.suffix in (".xml", ".md") and len(f.relative_to(ROOT / "assets").parts) == 2:
            assert "mjquad/assets/" + f.relative_to(ROOT / "assets").as_posix() in assets
    assert "mjquad/assets/quadrotor/hummingbird.xml" in assets and "mjquad/assets/quadrotor/scene.xml" in assets
    for py in (ROOT / "mjquad").rglob("*.py"):
        if "__pycache__" not in py.parts:
            assert py.relative_to(ROOT).as_posix() in names, py
    assert not any(n.startswith(("tests/", "assets/")) for n in names)  # only inside the package


@pytest.mark.slow
def test_installed_wheel_runs_from_any_directory(venv, tmp_path):
    v, site = venv
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    env = _clean_env()
    env.pop("MUJOCO_GL", None)  # the command picks its headless backend itself
    env.pop("PYOPENGL_PLATFORM", None)
    probe = ("import json, mjquad, mjquad.vehicles.names as n; "
             "print(json.dumps({'file': mjquad.__file__, 'assets': str(n.ASSET_DIR), "
             "'xml': n.VEHICLE_XML.is_file() and n.SCENE_XML.is_file()}))")
    p = subprocess.run([str(v / "bin" / "python"), "-c", probe], capture_output=True, text=True, env=env,
                       cwd=elsewhere, timeout=120)
    assert p.returncode == 0, p.stderr
    info = json.loads(p.stdout)
    installed = (site / "mjquad").resolve()
    assert Path(info["file"]).resolve().parent == installed  # from the wheel, not editable, not the repository
    assert Path(info["assets"]).resolve().is_relative_to(installed) and info["xml"]
    assert not Path(info["file"]).resolve().is_relative_to(ROOT)

    out = tmp_path / "r"
    p = subprocess.run([str(v / "bin" / "mjquad"), "run", "thesis-f", "--duration", "2", "--out", str(out), "-q"],
                       capture_output=True, text=True, env=env, cwd=elsewhere, timeout=600)
    assert p.returncode == 0, p.stderr
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "completed" and s["n_agents"] == 4 and s["schema"] == "mjquad.result/1"
    assert s["sim_time"] == pytest.approx(2.0)
    assert list(elsewhere.iterdir()) == []  # nothing written into the working directory
