"""Controller gains: the network gains k (from the LMIs) and the local gains l, yaw PD.

A :class:`Gains` records how it was made (``provenance``): a thesis preset cites its table, a
design from :mod:`mjquad.design` records theorem, delay, theta, gamma, s, eigenvalues and solver.
Preset values are copied from the thesis (THESIS.md, "Numbers to reproduce").
"""

from __future__ import annotations

import dataclasses
import re
from types import MappingProxyType
from typing import Any, Mapping

import numpy as np

from mjquad.core.errors import ConfigError

L2_THESIS = (0.0, -1.0)  # local gain of the z chain: poles [0, -1] (5.1)
L4_THESIS = (0.0, -6.0, -11.0, -6.0)  # local gain of the x, y chains: poles [0, -1, -2, -3]
YAW_PD_THESIS = (4.0, 4.0)  # u4 = -4 psi - 4 psidot (5.1)


def _vec(name: str, value, n: int) -> tuple[float, ...]:
    arr = np.asarray(value, dtype=float).ravel() if not isinstance(value, str) else None
    if arr is None or arr.size != n or not np.all(np.isfinite(arr)):
        raise ConfigError(f"gains.{name} = {value!r}: expected {n} finite numbers")
    return tuple(float(x) for x in arr)


@dataclasses.dataclass(frozen=True)
class Gains:
    """Gains of the consensus law (4.2) for the z chain (n = 2) and the x, y chains (n = 4).

    Attributes:
        k2, k4: network gains (row vectors), dimensionless in the chain coordinates.
        l2, l4: local gains; defaults are the thesis's pole placements.
        yaw_pd: (kp, kd) of the local yaw law ``u4 = -kp psi - kd psidot`` [1/s^2, 1/s].
        name: a preset name or ``"designed"`` / ``"explicit"``.
        provenance: how the gains were made (read-only mapping).
    """

    k2: tuple[float, ...]
    k4: tuple[float, ...]
    l2: tuple[float, ...] = L2_THESIS
    l4: tuple[float, ...] = L4_THESIS
    yaw_pd: tuple[float, ...] = YAW_PD_THESIS
    name: str = "explicit"
    provenance: Mapping[str, Any] = dataclasses.field(default_factory=dict)

    def __post_init__(self):
        for field, n in (("k2", 2), ("k4", 4), ("l2", 2), ("l4", 4), ("yaw_pd", 2)):
            object.__setattr__(self, field, _vec(field, getattr(self, field), n))
        object.__setattr__(self, "provenance", MappingProxyType(dict(self.provenance)))

    def as_dict(self) -> dict:
        return {
            "name": self.name,
            "k2": list(self.k2),
            "k4": list(self.k4),
            "l2": list(self.l2),
            "l4": list(self.l4),
            "yaw_pd": list(self.yaw_pd),
            "provenance": _jsonable(dict(self.provenance)),
        }


def _jsonable(x):
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple, np.ndarray)):
        return [_jsonable(v) for v in np.asarray(x, dtype=object).tolist()] if isinstance(x, np.ndarray) else [_jsonable(v) for v in x]
    if isinstance(x, (np.floating, np.integer)):
        return x.item()
    return x


def _preset(name, k2, k4, source, tau, topology):
    return Gains(k2, k4, name=name, provenance={"source": source, "tau": tau, "topology": topology, "theorem": 1})


# Table 5.5 (case e, Theorem 1 designed at the actual delay).
_TABLE_5_5 = {
    0.1: ((0.1833, 0.2801), (0.1294, 0.1066, -0.1865, -0.1471)),
    0.2: ((0.2486, 0.4212), (0.3340, 0.5799, 0.1064, -0.0694)),
    0.3: ((0.2557, 0.4264), (0.5895, 1.0359, 0.3839, 0.0052)),
    0.4: ((0.2752, 0.4189), (1.0179, 1.8294, 0.8860, 0.1397)),
    0.5: ((0.2914, 0.4152), (1.5870, 2.9000, 1.5395, 0.2835)),
    0.6: ((0.3716, 0.4180), (2.2235, 4.0792, 2.2243, 0.3918)),
}

PRESETS: Mapping[str, Gains] = MappingProxyType(
    {
        "thesis-f-0.5": _preset(
            "thesis-f-0.5", (0.2284, 0.3318), (0.7886, 1.4242, 0.6958, 0.1174), "thesis section 5.2", 0.5, "f"
        ),
        "thesis-ring6-0.3": _preset(
            "thesis-ring6-0.3", (0.2593, 0.4279), (1.1019, 2.000, 0.9778, 0.1440), "thesis section 5.3", 0.3, "ring:6"
        ),
        **{
            f"thesis-e-{tau}": _preset(f"thesis-e-{tau}", k2, k4, "thesis Table 5.5", tau, "e")
            for tau, (k2, k4) in _TABLE_5_5.items()
        },
        "thesis-tv-e": Gains(
            (1.2419, 1.4259),
            (4.7298, 8.5353, 4.7316, 1.0009),
            name="thesis-tv-e",
            provenance={
                "source": "thesis Table 6.1",
                "theorem": 2,
                "tau": 0.1,
                "d": 0.01,
                "gamma": 0.01,
                "s": 0.18,
                "topology": "e",
            },
        ),
    }
)

_EXPLICIT = re.compile(r"^\s*k2\s*=\s*([^;]+);\s*k4\s*=\s*([^;]+?)\s*$")


def parse_gains(spec: str) -> Gains:
    """A preset name (``thesis-e-0.5``) or explicit ``k2=a,b;k4=a,b,c,d``."""
    spec = str(spec).strip()
    if spec in PRESETS:
        return PRESETS[spec]
    m = _EXPLICIT.match(spec)
    if not m:
        raise ConfigError(
            f"gains {spec!r}: expected a preset ({', '.join(PRESETS)}) or explicit 'k2=a,b;k4=a,b,c,d'"
        )
    try:
        k2 = [float(x) for x in m.group(1).split(",")]
        k4 = [float(x) for x in m.group(2).split(",")]
    except ValueError:
        raise ConfigError(f"gains {spec!r}: k2 and k4 must be comma-separated numbers") from None
    return Gains(k2, k4, name="explicit", provenance={"source": "explicit"})
