"""A catalogue of malformed inputs: each exits 2 with one stderr line naming the key, no
traceback, and leaves no result directory behind."""

import os
import subprocess
import sys

import pytest

from mjquad.cli import app as cli
from mjquad.scenario.config import preset, to_toml

BASE = 'base = "thesis-f"\n'
FULL = to_toml(preset("thesis-f"))


def full(old: str, new: str) -> str:
    """The complete thesis-f file with one line changed (``old`` must be in it)."""
    assert old in FULL, old
    return FULL.replace(old, new, 1)


def drop(line_start: str) -> str:
    lines = [ln for ln in FULL.splitlines() if not ln.startswith(line_start)]
    assert len(lines) == len(FULL.splitlines()) - 1, line_start
    return "\n".join(lines) + "\n"


# (id, scenario file text or None for a preset, extra arguments, text the stderr line must contain)
CASES = [
    ("empty-file", "", [], "empty"),
    ("whitespace-file", "\n  \n", [], "empty"),
    ("non-utf8", b"name = \"\xff\xfe\"\n", [], "not UTF-8"),
    ("bad-toml", "duration = \n", [], "invalid TOML"),
    ("missing-topology", drop("topology ="), [], "topology: missing"),
    ("missing-duration", drop("duration ="), [], "duration: missing"),
    ("missing-delay-tau", drop("tau = 0.5"), [], "network.delay.tau: missing"),
    ("missing-sine-bound", full('model = "constant"', 'model = "sine"').replace("bound = 0.0", "# bound"), [],
     "network.delay.bound: missing"),
    ("unknown-top-key", BASE + "durration = 3.0\n", [], "durration: unknown key"),
    ("unknown-delay-key", BASE + "[network.delay]\ntaux = 0.1\n", [], "network.delay.taux: unknown key"),
    ("unknown-section", BASE + "[physics]\nrate = 1\n", [], "physics: unknown key"),
    ("wrong-type-duration", BASE + 'duration = "long"\n', [], "duration"),
    ("wrong-type-seed", BASE + "seed = 1.5\n", [], "seed"),
    ("wrong-type-bool", BASE + '[fleet]\nactuator_limits = "yes"\n', [], "fleet.actuator_limits"),
    ("wrong-type-table", BASE + "network = 3\n", [], "network"),
    ("nan-duration", BASE + "duration = nan\n", [], "duration = nan"),
    ("inf-delay", BASE + "[network.delay]\ntau = inf\n", [], "network.delay.tau = inf"),
    ("nan-in-positions", BASE + "[initial]\npositions = [[0, 0, 0], [1, nan, 1], [2, 0, 1], [3, 0, 1]]\n", [],
     "initial.positions[1][1]"),
    ("zero-physics-rate", BASE + "physics_rate = 0\n", [], "physics_rate"),
    ("negative-record-rate", BASE + "record_rate = -10.0\n", [], "record_rate"),
    ("control-not-dividing-physics", BASE + "control_rate = 300.0\n", [], "control_rate"),
    ("message-rate-not-dividing", BASE + '[network]\nsemantics = "packet"\nmessage_rate = 300.0\n', [],
     "network.message_rate"),
    ("bound-above-delay", BASE + '[network.delay]\nmodel = "sine"\ntau = 0.1\nbound = 0.2\n', [], "network.delay.bound"),
    ("adjacency-not-square", BASE + "[topology]\nadjacency = [[0, 0, 0], [1, 0, 0]]\n", [], "topology"),
    ("adjacency-wrong-size", BASE + "[topology]\nadjacency = [[0, 0, 0], [1, 0, 0], [0, 1, 0]]\n", [],
     "initial.preset"),
    ("leader-misses-follower", BASE + "[topology]\nadjacency = [[0,0,0,0],[1,0,0,0],[1,0,0,0],[0,0,0,0]]\n", [],
     "topology"),
    ("edge-out-of-range", BASE + "[topology]\nagents = 4\nedges = [[1, 0], [2, 0], [7, 0]]\n", [], "topology.edges[2]"),
    ("trace-missing-file", BASE + '[network.delay]\nmodel = "trace"\ntrace = "no-such-trace.csv"\n', [],
     "network.delay.trace"),
    ("gains-k2-wrong-length", BASE + "[gains]\nk2 = [0.2]\nk4 = [0.7, 1.4, 0.6, 0.1]\n", [], "gains.k2"),
    ("gains-two-forms", BASE + '[gains]\npreset = "thesis-f-0.5"\ndesigned = true\n', [], "gains"),
    ("gains-unknown-preset", BASE + '[gains]\npreset = "thesis-z"\n', [], "gains.preset"),
    ("unknown-delay-model", BASE + '[network.delay]\nmodel = "gamma"\n', [], "network.delay.model"),
    ("loss-probability-above-1", BASE + '[network]\nsemantics = "packet"\n[network.loss]\nmodel = "bernoulli"\np = 1.5\n',
     [], "p = 1.5"),
    ("loss-without-packets", BASE + '[network.loss]\nmodel = "bernoulli"\np = 0.1\n', [], "network.loss"),
    ("positions-too-few-agents", BASE + "[initial]\npositions = [[0, 0, 0], [1, 0, 1]]\n", [], "initial.positions"),
    ("positions-wrong-width", BASE + "[initial]\npositions = [[0, 0], [1, 0], [2, 0], [3, 0]]\n", [], "initial.positions"),
    ("unknown-plant", BASE + 'plant = "bullet"\n', [], "plant"),
    ("wrong-schema", 'schema = "mjquad.scenario/9"\n' + BASE, [], "schema"),
    ("unknown-base", 'base = "thesis-q"\n', [], "base = 'thesis-q'"),
    ("cli-negative-duration", None, ["--duration", "-1"], "duration"),
    ("cli-nan-delay", None, ["--delay", "nan"], "network.delay.tau = nan"),
    ("cli-control-rate", None, ["--control-rate", "333"], "control_rate"),
    ("cli-bad-gains-vector", None, ["--gains", "k2=1;k4=1,2"], "gains"),
    ("cli-ring-too-small", None, ["--topology", "ring:2"], "ring:2"),
    ("cli-bound-above-delay", None, ["--delay-model", "random", "--bound", "0.9"], "network.delay.bound"),
    ("cli-trace-missing", None, ["--delay-model", "trace", "--trace", "nope.csv"], "network.delay.trace"),
    ("cli-not-a-number", None, ["--duration", "ten"], "--duration"),
    ("cli-set-unknown-key", None, ["--set", "network.delay.taux=1"], "network.delay.taux: unknown key"),
    ("cli-set-no-equals", None, ["--set", "duration"], "KEY=VALUE"),
    ("cli-set-bad-value", None, ["--set", "duration=-3"], "duration = -3"),
    ("controller-negative-pole", BASE + "[controller]\nstation_pole = -1.0\n", [], "controller.station_pole = -1.0"),
    ("controller-unknown-option", BASE + "[controller]\nstiffness = 1.0\n", [], "controller.stiffness: unknown key"),
    ("controller-unknown-name", BASE + '[controller]\nname = "pid"\n', [], "controller.name = 'pid'"),
    ("controller-leader-integral-alone", BASE + "[controller]\nstation_integral = [0.1, 0.1]\n", [],
     "controller.station_integral"),
    ("cli-set-negative-integral", None, ["--set", "controller.integral_gain=[-1, 0]"], "controller.integral_gain"),
    ("controller-observer-past-the-rate", BASE + "control_rate = 100.0\nrecord_rate = 100.0\n[controller]\n"
     "disturbance_bandwidth = [60.0, 0.0]\n", [], "controller.disturbance_bandwidth = [60.0, 0.0]: the force observer"),
    ("controller-options-virtual-leader", 'base = "thesis-helix"\n[controller]\nstation_pole = 1.0\n', [],
     "controller.station_pole = 1: station-keeping needs a physical leader"),
    ("stack-unknown-kind", BASE + '[flight_stack]\nkind = "px4"\n', [], "flight_stack.kind = 'px4'"),
    ("stack-negative-gain", BASE + '[flight_stack]\nkind = "se3"\nposition_gain = [9.0, -1.0, 9.0]\n', [],
     "flight_stack.position_gain"),
    ("stack-outer-above-rate", BASE + '[flight_stack]\nkind = "se3"\nrate = 100.0\nouter_rate = 200.0\n', [],
     "flight_stack.outer_rate = 200 Hz"),
    ("stack-rate-not-dividing", BASE + '[flight_stack]\nkind = "se3"\nrate = 300.0\n', [], "flight_stack.rate = 300 Hz"),
    ("stack-rate-above-control", None, ["--set", "flight_stack.kind=se3", "--set", "flight_stack.rate=2000"],
     "flight_stack.rate = 2000 Hz"),
    ("stack-virtual-leader", 'base = "thesis-helix"\n[flight_stack]\nkind = "se3"\n', [],
     "flight_stack.kind = 'se3' with leader.motion set"),
    ("stack-mellinger-hummingbird", BASE + '[flight_stack]\nkind = "mellinger"\n', [],
     "flight_stack.kind = 'mellinger': the firmware's gains are the Crazyflie's"),
    ("stack-pid-hummingbird", BASE + '[flight_stack]\nkind = "pid"\n', [],
     "flight_stack.kind = 'pid': the firmware's gains are the Crazyflie's"),
    ("stack-pid-geometric-gain", 'base = "crazyflie-f"\n[flight_stack]\nkind = "pid"\nposition_gain = [9.0, 9.0, 9.0]\n',
     [], "flight_stack.position_gain with kind = 'pid'"),
    ("stack-pid-rate", 'base = "crazyflie-f"\n[flight_stack]\nkind = "pid"\nrate = 250.0\n', [],
     "flight_stack.rate = 250 Hz with kind = 'pid'"),
    ("stack-se3-no-feedforward", BASE + '[flight_stack]\nkind = "se3"\nvelocity_feedforward = false\n', [],
     "flight_stack.velocity_feedforward = false with kind = 'se3'"),
    ("stack-predictor", BASE + 'controller = "predictor"\n[flight_stack]\nkind = "se3"\n', [],
     "the controller PredictorController has no setpoint form"),
    ("cli-set-wrong-type", None, ["--set", "seed=1.5"], "seed"),
    ("cli-set-not-a-table", None, ["--set", "duration.x=1"], "not a table"),
    ("cli-set-unknown-controller", None, ["--set", "controller=nope"], "controller = 'nope'"),
    ("cli-set-unknown-vehicle", None, ["--set", "fleet.vehicle=nope"], "fleet.vehicle = 'nope'"),
    ("unknown-controller", BASE + 'controller = "pid"\n', [], "controller = 'pid'"),
    ("unknown-vehicle", BASE + '[fleet]\nvehicle = "crazyflie"\n', [], "fleet.vehicle = 'crazyflie'"),
    ("delay-param-of-another-model", BASE + '[network.delay]\nmodel = "constant"\nlow = 0.1\n', [],
     "network.delay.low: unknown key"),
    ("cli-unknown-preset", "PRESET:thesis-nope", [], "thesis-nope"),
    ("cli-missing-file", "PRESET:missing.toml", [], "missing.toml"),
]


@pytest.mark.parametrize("case", CASES, ids=[c[0] for c in CASES])
def test_malformed_input(case, tmp_path, capsys, monkeypatch):
    name, text, extra, needle = case
    monkeypatch.chdir(tmp_path)
    if text is None:
        spec = "thesis-f"
    elif isinstance(text, str) and text.startswith("PRESET:"):
        spec = text[7:]
    else:
        spec = str(tmp_path / "bad.toml")
        (tmp_path / "bad.toml").write_bytes(text if isinstance(text, bytes) else text.encode())
    out = tmp_path / "out"
    rc = _main(["run", spec, "--out", str(out), "-q", *extra])
    err = capsys.readouterr().err
    assert rc == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert needle in lines[0], lines[0]
    assert "Traceback" not in err
    assert not out.exists()
    assert not list(tmp_path.glob(".out.*"))  # no temporary result left either


def _main(argv) -> int:
    """``mjquad ARGV`` in this process; argparse errors exit through SystemExit."""
    try:
        return cli.main(argv)
    except SystemExit as exc:
        return exc.code


def test_catalogue_size():
    assert len(CASES) >= 30


@pytest.mark.parametrize("args, needle", [
    (["run", "BAD", "--out", "OUT"], "duration = nan"),
    (["scenario", "check", "BAD"], "duration = nan"),
    (["run", "thesis-f", "--seed", "-1", "--out", "OUT"], "seed"),
])
def test_malformed_input_in_a_process(args, needle, tmp_path):
    """The same contract seen from a shell: no traceback, exit 2, one line, nothing written."""
    bad = tmp_path / "bad.toml"
    bad.write_text(BASE + "duration = nan\n")
    out = tmp_path / "out"
    argv = [str(bad) if a == "BAD" else str(out) if a == "OUT" else a for a in args]
    env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    p = subprocess.run([sys.executable, "-m", "mjquad", *argv], capture_output=True, text=True, env=env, timeout=120)
    assert p.returncode == 2, p.stderr
    assert len(p.stderr.strip().splitlines()) == 1, p.stderr
    assert needle in p.stderr and "Traceback" not in p.stderr
    assert not out.exists()
