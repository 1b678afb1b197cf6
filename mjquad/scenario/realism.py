"""The effects of a real vehicle as scenario overrides: the rungs of ``mjquad ablate``'s ladder.

:data:`EFFECTS` maps an effect's name to the key paths it sets (``{key path: value}`` for
:func:`mjquad.scenario.overrides.override`), in the ladder's order. Each entry is the effect
*alone* on top of the ideal scenario, with whatever it cannot act without (wind acts only through
the drag terms, so the wind rung turns drag on too). :func:`realistic` applies every effect at
once. A key that does not exist fails loudly: :func:`override` refuses unknown key paths, and the
tests apply every entry.

The values are the Hummingbird's published ones where there are some (DESIGN.md, "Vehicle
facts"; the asset README cites them) and stated assumptions where there are none (sensing noise
of a motion-capture system, a 5 % mass error).
"""

from __future__ import annotations

from types import MappingProxyType
from typing import Iterable, Mapping

from mjquad.core.errors import ConfigError
from mjquad.scenario.overrides import override
from mjquad.scenario.schema import Scenario

# Every effect flies the vehicle on its four rotors (the ideal rung commands the wrench directly):
# rotor thrusts are what limits, lag, rotor drag and ground effect act on.
_ROTORS = {"fleet.actuation": "rotors"}
_DRAG = {"aero.rotor_drag": True, "aero.body_drag": True}  # what wind acts through ([wind] docstring)


def _fx(changes: dict) -> Mapping[str, object]:
    return MappingProxyType({**_ROTORS, **changes})


EFFECTS: Mapping[str, Mapping[str, object]] = MappingProxyType({
    # four rotors and the mixer, unlimited and instant: the same wrench as the ideal rung
    "rotors": _fx({}),
    # each rotor in [0, f_max] (the vehicle's MJCF: w_max 838 rad/s, about 6 N), yaw given up first
    "rotor_limits": _fx({"fleet.actuator_limits": True, "fleet.allocation": "yaw-first"}),
    # RotorS's Hummingbird: 0.0125 s spin-up, 0.025 s spin-down
    "motor_lag": _fx({"fleet.motor_tau": 0.0125, "fleet.motor_tau_down": 0.025}),
    # RotorS rotor drag (H-force) and RotorPy-style quadratic body drag, ground effect near the
    # floor, downwash between stacked vehicles (consensus stacks followers on the leader)
    "aero": _fx({**_DRAG, "aero.ground_effect": True, "aero.downwash": True}),
    # 2 m/s steady wind plus light Dryden turbulence (sigma_w = 0.5 m/s), through the drag terms
    "wind": _fx({**_DRAG, "wind.mean": (2.0, 0.0, 0.0), "wind.sigma": 0.5}),
    # motion capture at 100 Hz with 10 ms latency: 5 mm position, 0.5 deg attitude, gyro noise
    "sensing": _fx({"sensing.position_noise": 0.005, "sensing.attitude_noise": 0.0087, "sensing.velocity_noise": 0.02,
                    "sensing.rate_noise": 0.01, "sensing.rate": 100.0, "sensing.latency": 0.01}),
    # the plant 5 % heavier, inertia 10 % off, 5 mm centre-of-mass offset; 2 % spread per vehicle
    "mismatch": _fx({"mismatch.mass": 0.05, "mismatch.inertia": (0.1, 0.1, 0.1),
                     "mismatch.com_offset": (0.005, 0.0, 0.0), "mismatch.spread": 0.02}),
})


def effect(sc: Scenario, name: str) -> Scenario:
    """``sc`` with one effect of :data:`EFFECTS` on (a ConfigError naming the accepted effects)."""
    return override(sc, EFFECTS[check_names([name])[0]])


def check_names(names: Iterable[str]) -> list[str]:
    """``names`` as a list, each an effect of :data:`EFFECTS` (else a one-line ConfigError)."""
    names = list(names)
    for name in names:
        if name not in EFFECTS:
            raise ConfigError(f"effect {name!r}: unknown; expected one of {', '.join(EFFECTS)}")
    return names


def combined(names: Iterable[str]) -> dict[str, object]:
    """The overrides of several effects together (shared keys agree: a later effect only adds)."""
    out: dict[str, object] = {}
    for name in names:
        out.update(EFFECTS[name])
    return out


def realistic(sc: Scenario, names: Iterable[str] | None = None) -> Scenario:
    """``sc`` with every effect of :data:`EFFECTS` on (or those named), in the table's order."""
    names = list(EFFECTS) if names is None else check_names(names)
    return override(sc, combined(n for n in EFFECTS if n in names))
