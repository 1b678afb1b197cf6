"""Importing mjquad changes nothing global: no environment variable, no matplotlib backend.

Each module under mjquad is imported in a fresh interpreter with a clean environment (no
MUJOCO_GL, PYOPENGL_PLATFORM or MPLBACKEND); the environment afterwards must equal the one before,
and matplotlib, if imported at all, must still hold its "auto" backend sentinel (nothing forced).
"""

import json
import os
import subprocess
import sys

import pytest

DRIVER = r"""
import importlib, json, os, pkgutil, sys
before = dict(os.environ)
import mjquad
def walk(path, prefix):  # the module names, found from the files (walk_packages would import the packages)
    for m in pkgutil.iter_modules(path, prefix):
        yield m.name
        if m.ispkg:
            yield from walk([os.path.join(path[0], m.name.rsplit(".", 1)[-1])], m.name + ".")
names = ["mjquad"] + sorted(walk(mjquad.__path__, "mjquad."))
changed = {}
for name in names:
    importlib.import_module(name)
    now = dict(os.environ)
    if now != before:
        changed[name] = {k: now.get(k) for k in set(now) | set(before) if now.get(k) != before.get(k)}
        os.environ.clear(); os.environ.update(before)
backend = None
if "matplotlib" in sys.modules:
    import matplotlib, matplotlib.rcsetup
    raw = dict.__getitem__(matplotlib.rcParams, "backend")
    backend = None if raw is matplotlib.rcsetup._auto_backend_sentinel else str(raw)
print(json.dumps({"modules": names, "changed": changed, "backend": backend,
                  "pyplot": "matplotlib.pyplot" in sys.modules}))
"""

SCRUB = ("MUJOCO_GL", "PYOPENGL_PLATFORM", "MPLBACKEND", "PYGAME_HIDE_SUPPORT_PROMPT", "SDL_AUDIODRIVER")


def _clean_env():
    return {k: v for k, v in os.environ.items() if k not in SCRUB and not k.startswith("PYTEST")}


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    cwd = tmp_path_factory.mktemp("imports")
    p = subprocess.run([sys.executable, "-c", DRIVER], capture_output=True, text=True, env=_clean_env(),
                       cwd=cwd, timeout=300)
    assert p.returncode == 0, p.stderr
    return json.loads(p.stdout.strip().splitlines()[-1])


def test_every_module_was_imported(report):
    names = report["modules"]
    assert {"mjquad.cli.app", "mjquad.viz.render", "mjquad.viz.plots", "mjquad.core.result"} <= set(names)
    assert len(names) >= 40


# The learning environments import gymnasium and pettingzoo, which set these two variables (pygame's
# banner, SDL's audio driver) at their own import; nothing else may change.
THIRD_PARTY = {"PYGAME_HIDE_SUPPORT_PROMPT", "SDL_AUDIODRIVER"}


def test_importing_sets_no_environment_variable(report):
    learn = {k: v for k, v in report["changed"].items() if k == "mjquad.envs" or k.startswith("mjquad.envs.")}
    rest = {k: v for k, v in report["changed"].items() if k not in learn}
    assert rest == {}, "modules that change os.environ at import: " + json.dumps(report["changed"])
    assert all(set(v) <= THIRD_PARTY for v in learn.values()), learn


def test_importing_forces_no_matplotlib_backend(report):
    assert report["backend"] is None, f"matplotlib backend forced to {report['backend']!r} at import"
    assert not report["pyplot"]  # pyplot is never needed: figures are detached Figure objects


def test_cli_chooses_egl_only_when_the_user_chose_nothing(tmp_path):
    code = ("import os; from mjquad.viz.render import choose_gl_backend; choose_gl_backend(); "
            "print(os.environ.get('MUJOCO_GL'), os.environ.get('PYOPENGL_PLATFORM'))")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=_clean_env(), cwd=tmp_path)
    assert p.stdout.split() == ["egl", "egl"], p.stderr
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       env={**_clean_env(), "MUJOCO_GL": "osmesa"}, cwd=tmp_path)
    assert p.stdout.split() == ["osmesa", "osmesa"], p.stderr
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       env={**_clean_env(), "MUJOCO_GL": "glfw"}, cwd=tmp_path)
    assert p.stdout.split() == ["glfw", "None"], p.stderr


def test_mjquad_command_runs_headless_with_nothing_set(tmp_path):
    """The command with no MUJOCO_GL picks EGL itself, before mujoco is imported (here `mjquad model`)."""
    code = ("import os, sys; from mjquad.cli.app import main; rc = main(['model', 'thesis-f', '-o', 'f.xml']); "
            "import mujoco.rendering.classic.gl_context as g; print(rc, g._MUJOCO_GL)")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=_clean_env(), cwd=tmp_path,
                       timeout=300)
    assert p.returncode == 0, p.stderr
    assert p.stdout.split()[-2:] == ["0", "egl"] and (tmp_path / "f.xml").is_file()
