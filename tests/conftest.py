"""Shared test setup: a headless environment, and the short thesis-f run several files replay."""

import dataclasses
import os
import signal

import pytest

# Headless everywhere: set before mujoco / dm_control are imported by any test. (mjquad itself sets
# nothing at import; the `mjquad` command and the render entry points pick EGL when unset.)
os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])
# Mesa's llvmpipe (EGL on the CPU) rasterises on threads: a replay rendered in another order then
# differed from the first in a few pixels of some frames about one trial in ten (measured; none in
# 25 on one thread). The render tests assert bit-identical frames, so they render on one thread.
os.environ.setdefault("LP_NUM_THREADS", "1")

# A suite started in the background of a non-interactive shell (`./scripts/test &`) inherits Ctrl-C
# ignored, and so would every command a test starts: the tests that send one a real SIGINT would
# then wait on a run that never sees it. Python's handler here (each xdist worker runs this) makes
# the commands start with SIGINT at its default, as from a terminal.
signal.signal(signal.SIGINT, signal.default_int_handler)


@pytest.fixture(scope="session")
def thesis_f_3s():
    """3 s of thesis-f on MuJoCo, simulated once per session (render and plot tests replay it)."""
    from mjquad.scenario import config as scenario
    from mjquad.sim import loop as sim

    return sim.run(dataclasses.replace(scenario.preset("thesis-f"), duration=3.0))


@pytest.fixture(scope="session")
def thesis_f_3s_dir(thesis_f_3s, tmp_path_factory):
    """:func:`thesis_f_3s` saved as a result directory (treat as read-only; copy it to change it)."""
    return thesis_f_3s.save(tmp_path_factory.mktemp("shared") / "thesis-f-3s")


_UNCOMPILED_RUN = """
import pathlib, sys
from mjquad.scenario import config
from mjquad.sim import kernel, loop
assert not kernel.COMPILED
for folder in sys.argv[1:]:
    d = pathlib.Path(folder)
    loop.run(config.load_toml(d / "scenario.toml")).save(d / "result")
"""


def uncompiled(scenarios, folder):
    """The Results of ``scenarios`` run by the same code uncompiled (MJQUAD_NO_COMPILE=1, one
    subprocess; each scenario through its TOML, as a user would give it), saved under ``folder``
    and loaded back: the reference a compiled run is compared with."""
    import subprocess
    import sys
    from pathlib import Path

    from mjquad.core.result import Result
    from mjquad.scenario import config

    dirs = []
    for i, sc in enumerate(scenarios):
        d = Path(folder) / f"uncompiled-{i}"
        d.mkdir(parents=True)
        (d / "scenario.toml").write_text(config.to_toml(sc))
        dirs.append(d)
    p = subprocess.run([sys.executable, "-c", _UNCOMPILED_RUN, *map(str, dirs)], capture_output=True, text=True,
                       timeout=1800, env={**os.environ, "MJQUAD_NO_COMPILE": "1"})
    assert p.returncode == 0, p.stderr[-3000:]
    return [Result.load(d / "result") for d in dirs]
