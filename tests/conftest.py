"""Shared test setup: a headless environment, and the short thesis-f run several files replay."""

import dataclasses
import os
import signal

import pytest

# Headless everywhere: set before mujoco / dm_control are imported by any test. (mjquad itself sets
# nothing at import; the `mjquad` command and the render entry points pick EGL when unset.)
os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])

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
