"""Bad rotor parameters: each exits 2 with one stderr line naming the key, no traceback,
and no result directory (the contract of tests/test_cli_errors.py)."""

import pytest

from mjquad.cli import app as cli
from mjquad.core.errors import ConfigError
from mjquad.scenario.config import preset
from mjquad.scenario.overrides import override_assignments

BASE = 'base = "thesis-f"\n'
ROTORS = BASE + '[fleet]\nactuation = "rotors"\nactuator_limits = true\n'

# (id, scenario file text or None for the thesis-f preset, extra arguments, text the stderr line must contain)
CASES = [
    ("negative-lag", ROTORS + "motor_tau = -0.01\n", [], "fleet.motor_tau = -0.01"),
    ("negative-lag-down", ROTORS + "motor_tau = 0.01\nmotor_tau_down = -1\n", [], "fleet.motor_tau_down = -1"),
    ("nan-lag", ROTORS + "motor_tau = nan\n", [], "fleet.motor_tau = nan"),
    ("lag-without-rotors", BASE + "[fleet]\nmotor_tau = 0.02\n", [], "fleet.motor_tau = 0.02: needs fleet.actuation"),
    ("down-without-up", ROTORS + "motor_tau_down = 0.02\n", [], "fleet.motor_tau_down = 0.02"),
    # Hummingbird: m g = 7.0168 N, so four rotors need at least 1.7542 N each
    ("rotor-limit-below-hover", ROTORS + "rotor_max_thrust = 1.7\n", [], "fleet.rotor_max_thrust = 1.7"),
    ("rotor-limit-zero", ROTORS + "rotor_max_thrust = 0.0\n", [], "fleet.rotor_max_thrust = 0.0"),
    ("unknown-actuation", BASE + '[fleet]\nactuation = "jets"\n', [], "fleet.actuation = 'jets'"),
    ("unknown-allocation", ROTORS + 'allocation = "pray"\n', [], "fleet.allocation = 'pray'"),
    ("unknown-vehicle", BASE + '[fleet]\nvehicle = "crazyflie3"\n', [], "fleet.vehicle = 'crazyflie3'"),
    ("rotors-on-xfrc", ROTORS + 'transmission = "xfrc"\n', [], "fleet.transmission = 'xfrc': needs fleet.actuation = 'wrench'"),
    ("lag-shorter-than-the-step", ROTORS + "motor_tau = 0.0002\n", [], "fleet.motor_tau = 0.0002 s: shorter than the physics step"),
    ("cli-set-negative-lag", None, ["--set", "fleet.actuation=rotors", "--set", "fleet.motor_tau=-1"], "fleet.motor_tau = -1"),
    ("cli-set-rotor-limit-below-hover", None,
     ["--set", "fleet.actuation=rotors", "--set", "fleet.rotor_max_thrust=1.0"], "fleet.rotor_max_thrust = 1.0"),
    ("cli-set-unknown-vehicle", None, ["--set", "fleet.vehicle=blimp"], "fleet.vehicle = 'blimp'"),
    ("crazyflie-limit-below-hover", BASE + '[fleet]\nvehicle = "crazyflie2"\nactuation = "rotors"\nrotor_max_thrust = 0.06\n',
     [], "fleet.rotor_max_thrust = 0.06"),
    ("rotors-on-the-reference-plant", 'plant = "reference"\n' + ROTORS, [],
     "fleet.actuation = 'rotors'"),
]


def _main(argv) -> int:
    try:
        return cli.main(argv)
    except SystemExit as exc:
        return exc.code


@pytest.mark.parametrize("case", CASES, ids=[c[0] for c in CASES])
def test_bad_rotor_parameter_exits_2_with_one_line(case, tmp_path, capsys, monkeypatch):
    name, text, extra, needle = case
    monkeypatch.chdir(tmp_path)
    spec = "thesis-f"
    if text is not None:
        spec = str(tmp_path / "bad.toml")
        (tmp_path / "bad.toml").write_text(text)
    out = tmp_path / "out"
    rc = _main(["run", spec, "--out", str(out), "-q", "--duration", "1", *extra])
    err = capsys.readouterr().err
    assert rc == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0], err
    assert "Traceback" not in err
    assert not out.exists() and not list(tmp_path.glob(".out.*"))


def test_the_same_errors_from_python():
    sc = preset("thesis-f")
    with pytest.raises(ConfigError, match=r"fleet.motor_tau = -0.5") as info:
        override_assignments(sc, ["fleet.actuation=rotors", "fleet.motor_tau=-0.5"])
    assert "\n" not in str(info.value)
    with pytest.raises(ConfigError, match=r"fleet.rotor_max_thrust = 1.5: .*hover thrust m g = 7.0168 N"):
        override_assignments(sc, ["fleet.actuation=rotors", "fleet.rotor_max_thrust=1.5"])
    # at the hover limit exactly (4 f_max = m g) it is accepted: the check is n f_max >= m g
    override_assignments(sc, ["fleet.actuation=rotors", "fleet.rotor_max_thrust=1.7542"])
