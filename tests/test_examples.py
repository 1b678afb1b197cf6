"""The scripts in examples/ run as a user would run them (short durations), and say what they
should: the numbers they print are checked against the library."""

import re
import subprocess
import sys
from pathlib import Path

import pytest

from mjquad.core.result import Result

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"


def _run(name: str, *args: str, cwd: Path) -> str:
    r = subprocess.run([sys.executable, str(EXAMPLES / name), *args], cwd=cwd, capture_output=True, text=True,
                       timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]
    assert "Traceback" not in r.stderr
    return r.stdout


def test_every_example_is_tested():
    tested = {"run_preset.py", "change_delay.py", "design_own_graph.py", "own_controller.py", "learn_rollouts.py",
              "train_cma.py"}
    assert {p.name for p in EXAMPLES.glob("*.py")} == tested


def test_run_preset_writes_result_and_figures(tmp_path):
    out = _run("run_preset.py", "--duration", "5", "--out", "r", cwd=tmp_path)
    assert re.search(r"thesis-f on mujoco: completed", out)
    pngs = sorted((tmp_path / "r").glob("*.png"))
    assert len(pngs) >= 4 and all(p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" for p in pngs)
    assert (tmp_path / "r" / "summary.json").is_file()


def test_change_delay_reports_the_exact_margin_and_both_sides(tmp_path):
    out = _run("change_delay.py", "--duration", "3", "--delays", "0.5", "1.6", cwd=tmp_path)
    m = float(re.search(r"margin of thesis-f-0.5 on graph f: ([0-9.]+) s", out).group(1))
    assert m == pytest.approx(1.492, abs=1e-3)  # tests/test_margin.py pins the same value
    assert "tau = 0.50 s (below the margin)" in out and "tau = 1.60 s (above the margin)" in out


def test_design_own_graph_designs_feasible_gains_with_margin_above_the_design_delay(tmp_path):
    out = _run("design_own_graph.py", "--duration", "3", "--tau", "0.3", cwd=tmp_path)
    tau_max = float(re.search(r"tau_max = ([0-9.]+) s", out).group(1))
    margin = float(re.search(r"exact delay margin ([0-9.]+) s", out).group(1))
    assert tau_max > 0.3  # the design delay is feasible
    assert margin >= 0.3  # Theorem 1 guarantees stability up to the design delay; the exact margin agrees
    assert "MuJoCo, 5 vehicles, tau = 0.3 s: completed" in out


@pytest.mark.slow  # 45 s of flight and a video, about 20 s
def test_own_controller_flies_thesis_f_through_the_delayed_network_and_renders(tmp_path):
    out = _run("own_controller.py", "--duration", "45", "--out", "r", cwd=tmp_path)
    m = re.search(r"delayed-pd on thesis-f \(tau = 0.5 s\): completed, t_c = ([0-9.]+), final error ([0-9.e+-]+) m", out)
    assert m, out
    assert float(m.group(1)) < 45.0 and float(m.group(2)) < 0.1  # settled below the 0.1 m cutoff
    saved = Result.load(tmp_path / "r")  # a saved result like any other: controller named in it
    assert saved.meta["controller"] == "delayed-pd" and saved.states.shape[1:] == (4, 12)
    still = tmp_path / "r" / "still.png"
    assert still.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and still.stat().st_size > 10_000
    assert len(list((tmp_path / "r").glob("*.png"))) >= 5


def test_learn_rollouts_scripted_beats_random_in_both_apis(tmp_path):
    """The scripted policy holds the fleet aloft to the end and earns more than the random one."""
    lines = [l for l in _run("learn_rollouts.py", "2", cwd=tmp_path).splitlines() if " return " in l]
    got = {tuple(l.split()[:2]): (float(l.split()[3]), l.split("(", 1)[1]) for l in lines}
    assert set(got) == {(api, p) for api in ("gymnasium", "pettingzoo") for p in ("scripted", "random")}
    for api in ("gymnasium", "pettingzoo"):
        assert got[(api, "scripted")][1] == "ran to the end)"
        assert got[(api, "scripted")][0] > got[(api, "random")][0]


@pytest.mark.slow
def test_train_cma_improves_the_fleet_s_return(tmp_path):
    """Three generations of CMA-ES, 16 candidates flown as 16 fleets of the vector env: the gains
    it keeps earn a higher return (less integrated consensus error) than the ones it started from."""
    out = _run("train_cma.py", "3", "5", cwd=tmp_path)
    assert len(re.findall(r"^generation +\d+: best return", out, flags=re.M)) == 3
    start, trained = map(float, re.search(r"starting gains (-?[0-9.]+), of the trained gains (-?[0-9.]+)", out).groups())
    assert trained > start + 1.0, out
