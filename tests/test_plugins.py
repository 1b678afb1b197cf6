"""``--plugin MODULE``: a user's module registers a delay model, and the CLI and TOML reach it, in
this process and in a sweep's worker processes (local, and a real Dask cluster's)."""

import subprocess
import sys
import tomllib
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from mjquad.cli.app import main
from mjquad.core import plugins

PLUGIN = Path(__file__).parent / "data" / "plugin_two_level.py"
SWEEP = """
base = "thesis-f"
[set]
duration = 2
"network.delay.model" = "plug-two-level"
[grid]
"network.delay.high" = [0.5, 0.7]
"""


def _mjquad(*args, cwd):
    return subprocess.run([sys.executable, "-m", "mjquad", *args], cwd=cwd, capture_output=True, text=True, timeout=300)


def test_a_plugin_s_delay_model_flies_from_the_command_line(tmp_path):
    p = _mjquad("run", "thesis-f", "--plugin", str(PLUGIN), "--delay-model", "plug-two-level",
                "--set", "network.delay.high=0.9", "--set", "duration=3", "--out", "r", cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    toml = (tmp_path / "r" / "scenario.toml").read_text()
    assert 'model = "plug-two-level"' in toml and "high = 0.9" in toml
    import numpy as np

    from mjquad.core.result import Result

    d = Result.load(tmp_path / "r").extra["delays"]  # (T, E): the model's two levels, switching each second
    t = Result.load(tmp_path / "r").times
    assert np.allclose(d[(t > 0.1) & (t < 0.9)], 0.3) and np.allclose(d[(t > 1.1) & (t < 1.9)], 0.9)
    # without the plug-in the name is unknown: one line, exit 2
    p = _mjquad("run", "thesis-f", "--delay-model", "plug-two-level", cwd=tmp_path)
    assert p.returncode == 2 and "plug-two-level" in p.stderr and p.stderr.count("\n") == 1


def test_bad_plugins_are_one_line_exit_2(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "broken.py").write_text("raise RuntimeError('boom at import')\n")
    (tmp_path / "needs.py").write_text("import mjquad_no_such_dependency\n")
    for spec, msg in ((str(tmp_path / "nothere.py"), "no such file"),
                      ("mjquad_no_such_module", "no module named 'mjquad_no_such_module'"),
                      ("broken.py", "importing it raised RuntimeError: boom at import"),
                      ("needs.py", "importing it raised ModuleNotFoundError")):
        assert main(["run", "thesis-f", "--plugin", spec]) == 2
        err = capsys.readouterr().err
        assert msg in err and err.count("\n") == 1, err
        assert plugins.module_name(spec) not in sys.modules  # a failed load leaves nothing half-imported


@pytest.mark.slow
def test_sweep_workers_load_the_plugin_first(tmp_path):
    (tmp_path / "sweep.toml").write_text(SWEEP)
    p = _mjquad("sweep", "sweep.toml", "--out", "s", "--plugin", str(PLUGIN), "--workers", "2", cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    rows = pq.read_table(tmp_path / "s" / "runs.parquet").to_pylist()
    assert [r["status"] for r in rows] == ["completed", "completed"] and [r["network.delay.high"] for r in rows] == [0.5, 0.7]
    p = _mjquad("sweep", "sweep.toml", "--out", "s2", "--workers", "2", cwd=tmp_path)
    assert p.returncode == 2 and "network.delay.high: unknown key" in p.stderr and not (tmp_path / "s2").exists()


@pytest.fixture
def loaded():
    """The plug-in loaded in this process, as the CLI's parent does, and unloaded afterwards: the
    registry's names are in every scenario's TOML text, so its hash, which later tests compare."""
    from mjquad.network.delays import DELAY_MODELS

    plugins.load(str(PLUGIN))
    yield
    DELAY_MODELS.unregister("plug-two-level")
    sys.modules.pop(plugins.module_name(str(PLUGIN)), None)


@pytest.mark.slow
def test_dask_workers_load_the_plugin_first(tmp_path, loaded):
    from test_sweep_dask import Cluster

    from mjquad.sweep import grid, runner

    c = Cluster(tmp_path)
    try:
        s = grid.from_dict(tomllib.loads(SWEEP))
        bare = pq.read_table(runner.run(s, tmp_path / "bare", client=c.client).table).to_pylist()
        assert all(r["status"] == "error" and "unknown delay model" in r["error"] for r in bare)  # control
        out = runner.run(s, tmp_path / "out", client=c.client, plugins=(str(PLUGIN),))
        rows = pq.read_table(out.table).to_pylist()
        assert [r["status"] for r in rows] == ["completed", "completed"], rows
    finally:
        c.close()
