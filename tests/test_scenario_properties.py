"""Property test: random valid scenarios, drawn from the keys' descriptions, survive the TOML
round trip exactly (``from_dict(tomllib.loads(to_toml(sc))) == sc``)."""

import atexit
import shutil
import tempfile
import tomllib
from pathlib import Path

import pytest

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mjquad.scenario import config as S
from mjquad.scenario import fields

N_CHANNELS = S.build_topology("f").n_channels  # every drawn scenario flies topology f (4 agents)
TRACE = Path(tempfile.mkdtemp(prefix="mjquad-trace-")) / "trace.csv"
atexit.register(shutil.rmtree, TRACE.parent, True)
TRACE.write_text("time,delay\n0,0.1\n5000,0.3\n20000,0.2\n")


def number(spec: fields.Spec, high: float = 1e6):
    """Finite floats inside a Spec's bounds."""
    low = -high if spec.low is None else spec.low
    top = spec.high if spec.high is not None else high
    return st.floats(min_value=low, max_value=top, allow_nan=False, allow_infinity=False, exclude_min=spec.open_low)


def spec(cls, key):
    return fields.specs(cls)[key]


def choice(cls, key):
    return st.sampled_from(spec(cls, key).names())


@st.composite
def delays(draw):
    model = draw(st.sampled_from(["constant", "sine", "random", "trace"]))
    tau = draw(number(spec(S.DelayConfig, "tau"), 10.0))
    kw = dict(model=model, tau=tau, bound=draw(st.floats(0.0, tau)),
              rate=draw(number(spec(S.DelayConfig, "rate"), 1e3)))
    if model == "sine":
        lo, hi = sorted(draw(st.lists(st.floats(1e-3, 1e3), min_size=2, max_size=2)))
        kw["frequency_range"] = (lo, hi)
        kw["frequencies"] = draw(st.none() | st.tuples(*[st.floats(1e-3, 1e3)] * N_CHANNELS))
    if model == "trace":
        kw.update(trace=str(TRACE), spread=draw(st.floats(0.0, 1000.0)))
    return S.DelayConfig(**kw)


@st.composite
def losses(draw):
    model = draw(choice(S.LossConfig, "model"))
    prob = st.floats(0.0, 1.0)
    if model == "bernoulli":
        return S.LossConfig(model=model, p=draw(prob))
    if model == "gilbert":
        p_gb, p_bg = draw(prob), draw(st.floats(1e-6, 1.0))
        return S.LossConfig(model=model, p_gb=p_gb, p_bg=p_bg, loss_good=draw(prob), loss_bad=draw(prob))
    return S.LossConfig()


rows = st.tuples(*[st.floats(-1e3, 1e3)] * 3)


@st.composite
def initials(draw):
    if draw(st.booleans()):
        return S.InitialConfig(preset="table-5.1")
    pos = draw(st.tuples(*[rows] * 4))
    angles = st.tuples(*[st.floats(-360.0, 360.0)] * 3)  # one turn either way (the key's range)
    return S.InitialConfig(preset=None, positions=pos, euler_deg=draw(st.none() | st.tuples(*[angles] * 4)))


@st.composite
def fault_schedules(draw, duration: float):
    """Up to 3 faults that never overlap (each in its own third of the run), of any kind."""
    out = []
    for k in range(draw(st.integers(0, 3))):
        # the last third ends at the duration itself: duration * 3 / 3 can round an ulp above it
        lo, hi = duration * k / 3, duration if k == 2 else duration * (k + 1) / 3
        t = draw(st.floats(lo, hi, exclude_max=True))
        until = draw(st.none() | st.floats(t, hi, exclude_min=True)) if k < 2 else draw(st.none() | st.just(duration))
        if until is None and k < 2:
            until = hi  # an open-ended fault would overlap the next third's
        kind = draw(st.sampled_from(list(spec(S.FaultConfig, "kind").names())))
        target = {}
        if kind == "link-down":
            target["links"] = draw(st.lists(st.sampled_from([(3.0, 1.0), (1.0, 0.0), (2.0, 3.0)]), min_size=1,
                                            max_size=2, unique=True))
        if kind in ("motor-failure", "sensor-freeze"):
            target["agent"] = draw(st.integers(0, 3))
        out.append(S.FaultConfig(time=t, kind=kind, until=until, silence=draw(choice(S.FaultConfig, "silence")),
                                 **target))
    return tuple(out)


@st.composite
def scenarios(draw):
    physics = draw(st.sampled_from([250.0, 500.0, 1000.0, 2000.0]))
    control = physics / draw(st.sampled_from([1, 2, 5]))
    record = control / draw(st.sampled_from([1, 2, 5, 10]))
    loss = draw(losses())
    packet = loss.model != "none" or draw(st.booleans())
    radio = S.RadioConfig(range=draw(st.none() | st.floats(1e-3, 1e4)), exponent=draw(st.floats(0.5, 6.0)),
                          shadowing=draw(st.floats(0.0, 20.0)) if packet else 0.0)
    mode = draw(choice(S.SwitchingConfig, "mode"))
    graphs = tuple(draw(st.lists(st.sampled_from(["f", "a", "e", "h"]), min_size=1, max_size=3)))
    switching = S.SwitchingConfig() if mode == "none" else S.SwitchingConfig(
        mode=mode, graphs=graphs, dwell=draw(st.floats(1e-2, 1e3)),
        times=tuple(float(k) for k in range(len(graphs))) if mode == "schedule" else ())
    queue = {"capacity": draw(st.integers(1, 64)), "channel_rate": draw(st.floats(1e-2, 1e4))} \
        if packet and draw(st.booleans()) else {}
    network = S.NetworkConfig(
        draw(delays()), loss, semantics="packet" if packet else "signal",
        message_rate=(control / draw(st.sampled_from([1, 2, 4]))) if packet and draw(st.booleans()) else None,
        initial_history=draw(choice(S.NetworkConfig, "initial_history")), radio=radio, switching=switching, **queue,
    )
    fleet_keys = {k: draw(st.booleans() if s.kind == "bool" else st.sampled_from(s.names()))
                  for k, s in fields.specs(S.FleetConfig).items()
                  if s.kind == "bool" or s.names()}  # numeric rotor keys keep their defaults
    if fleet_keys.get("actuation") == "rotors":  # rotor actuators are MuJoCo actuators: no xfrc route
        fleet_keys["transmission"] = "site"
    fleet = S.FleetConfig(**fleet_keys)
    leader = S.LeaderConfig(motion=draw(choice(S.LeaderConfig, "motion")), waypoints=draw(st.tuples(rows, rows)),
                            dwell=draw(st.floats(1e-3, 1e3)), radius=draw(st.floats(1e-3, 1e3)),
                            period=draw(st.floats(1e-3, 1e3)), climb=draw(st.floats(-10, 10)))
    gains = draw(st.sampled_from(list(spec(S.GainsConfig, "preset").names())) | st.builds(
        S.GainsConfig, k2=st.tuples(*[st.floats(-10, 10)] * 2), k4=st.tuples(*[st.floats(-10, 10)] * 4)))
    name = draw(st.text(st.characters(exclude_categories=("Cs",)), min_size=1, max_size=12))
    duration = draw(st.floats(1e-3, 1e4))
    return S.Scenario(
        name=name, topology="f", gains=gains, network=network, fleet=fleet, initial=draw(initials()), leader=leader,
        duration=duration, physics_rate=physics, control_rate=control, record_rate=record,
        cutoff=draw(number(spec(S.Scenario, "cutoff"), 1e3)), gravity=draw(number(spec(S.Scenario, "gravity"), 100.0)),
        plant=draw(choice(S.Scenario, "plant")), seed=draw(st.integers(0, 2**63 - 1)),
        controller=draw(choice(S.Scenario, "controller")), faults=draw(fault_schedules(duration)),
    )


@pytest.mark.slow  # 300 scenarios, about 50 s
@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(scenarios())
def test_toml_round_trip_of_random_scenarios(sc):
    text = S.to_toml(sc)
    assert S.from_dict(tomllib.loads(text)) == sc


def _flat(data: dict, prefix: str = "") -> dict:
    out = {}
    for key, value in data.items():
        path = f"{prefix}{key}"
        if isinstance(value, dict):
            out.update(_flat(value, path + "."))
        else:
            out[path] = value
    return out


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(scenarios())
def test_override_with_every_key_of_a_scenario_gives_that_scenario(sc):
    changes = _flat(tomllib.loads(S.to_toml(sc)))
    changes.pop("schema")
    assert S.override(S.preset("thesis-f"), changes) == sc
