"""The [aero], [wind], [sensing] and [mismatch] tables: off by default, round-trip
through TOML and --set, and bad values exit 2 with one stderr line naming the key."""

import dataclasses
import subprocess
import sys

import pytest

from mjquad.scenario import config as S
from mjquad.scenario.schema import AeroConfig, MismatchConfig, SensingConfig, WindConfig


def test_defaults_are_off():
    sc = S.preset("thesis-f")
    assert not (sc.aero.enabled or sc.wind.enabled or sc.sensing.enabled or sc.mismatch.enabled)


def test_realism_tables_roundtrip(tmp_path):
    sc = dataclasses.replace(
        S.preset("thesis-f"),
        aero=AeroConfig(rotor_drag=True, body_drag=True, ground_effect=True, downwash=True,
                        rotor_drag_coefficient=1e-4, body_drag_coefficients=(0.01, 0.02, 0.03)),
        wind=WindConfig(mean=(2.0, -1.0, 0.0), sigma=0.4, altitude=5.0, length_scale=(30.0, 30.0, 5.0)),
        sensing=SensingConfig(position_noise=1e-3, attitude_noise=1e-3, position_bias=(0.01, 0.0, 0.0), rate=250.0,
                              latency=0.004),
        mismatch=MismatchConfig(mass=0.05, inertia=(0.1, -0.1, 0.02), com_offset=(0.002, 0.0, 0.0), spread=0.02,
                                payload=0.05),
    )
    path = tmp_path / "s.toml"
    path.write_text(S.to_toml(sc))
    assert S.load_toml(path) == sc


def _run(args):
    return subprocess.run([sys.executable, "-m", "mjquad", "run", "thesis-f", "--duration", "0.01", *args],
                          capture_output=True, text=True, timeout=120)


@pytest.mark.parametrize("setting, named", [
    ("wind.sigma=-0.5", "wind.sigma = -0.5"),
    ("wind.mean=[1,2]", "wind.mean"),
    ("wind.altitude=1", "wind.altitude"),
    ("wind.length_scale=[10,0,5]", "wind.length_scale"),
    ("aero.rotor_drag_coefficient=-1e-5", "aero.rotor_drag_coefficient"),
    ("aero.body_drag_coefficients=[0.1,-0.1,0]", "aero.body_drag_coefficients"),
    ("aero.body_drag=maybe", "aero.body_drag"),
    ("sensing.position_noise=-1", "sensing.position_noise"),
    ("sensing.rate=300", "sensing.rate"),
    ("sensing.latency=-0.1", "sensing.latency"),
    ("sensing.rate_bias=[0,0]", "sensing.rate_bias"),
    ("mismatch.mass=-0.95", "mismatch.mass"),
    ("mismatch.inertia=[0,-1,0]", "mismatch.inertia"),
    ("mismatch.payload=-0.1", "mismatch.payload"),
    ("mismatch.com_offset=[0.5,0,0]", "mismatch.com_offset"),
])
def test_bad_realism_value_exits_2_naming_the_key(setting, named):
    p = _run(["--set", setting])
    assert p.returncode == 2, p.stderr
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and named in lines[0] and "Traceback" not in p.stderr, p.stderr


def test_bad_value_in_a_file_exits_2(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text('base = "thesis-f"\nduration = 0.01\n[wind]\nsigma = -1.0\n')
    p = subprocess.run([sys.executable, "-m", "mjquad", "run", str(path)], capture_output=True, text=True, timeout=120)
    assert p.returncode == 2 and "wind.sigma = -1.0" in p.stderr and len(p.stderr.strip().splitlines()) == 1


def _realism_tables():
    from hypothesis import strategies as st

    f = st.floats
    vec = lambda lo, hi: st.tuples(f(lo, hi), f(lo, hi), f(lo, hi))  # noqa: E731
    opt = lambda s: st.none() | s  # noqa: E731
    aero = st.builds(AeroConfig, rotor_drag=st.booleans(), body_drag=st.booleans(), ground_effect=st.booleans(),
                     downwash=st.booleans(), rotor_drag_coefficient=opt(f(0, 1)),
                     body_drag_coefficients=opt(vec(0, 1)),
                     downwash_coefficients=opt(st.tuples(f(0, 1e4), f(1e-3, 1), f(-1, 1))))
    wind = st.builds(WindConfig, mean=vec(-30, 30), sigma=f(0, 10), altitude=f(3.048, 300),
                     length_scale=opt(vec(0.1, 1e3)), airspeed=opt(f(0.1, 50)))
    sensing = st.builds(SensingConfig, position_noise=f(0, 1), attitude_noise=f(0, 1), velocity_noise=f(0, 1),
                        rate_noise=f(0, 1), position_bias=vec(-1, 1), rate_bias=vec(-1, 1),
                        rate=st.sampled_from([None, 10.0, 100.0, 500.0]), latency=f(0, 10))
    mismatch = st.builds(MismatchConfig, mass=f(-0.9, 10), inertia=vec(-0.89, 10), com_offset=vec(-0.1, 0.1),
                         spread=f(0, 0.3), com_spread=f(0, 0.1), payload=f(0, 10))
    return st.tuples(aero, wind, sensing, mismatch)


def test_random_realism_tables_roundtrip():
    """Any valid [aero], [wind], [sensing], [mismatch] survives TOML exactly (hypothesis, seeded)."""
    import tomllib

    from hypothesis import HealthCheck, given, seed, settings

    @seed(10)
    @settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow])
    @given(_realism_tables())
    def check(tables):
        aero, wind, sensing, mismatch = tables
        sc = dataclasses.replace(S.preset("thesis-f"), aero=aero, wind=wind, sensing=sensing, mismatch=mismatch)
        assert S.from_dict(tomllib.loads(S.to_toml(sc))) == sc

    check()


def test_aero_on_the_reference_plant_exits_2():
    p = _run(["--set", "plant=reference", "--set", "aero.body_drag=true"])
    assert p.returncode == 2 and "[aero] and [mismatch] need the MuJoCo plant" in p.stderr.strip().splitlines()[-1]
    assert "Traceback" not in p.stderr
