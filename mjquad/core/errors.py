"""Errors a user can cause, and the one-line messages they carry.

Every error that bad input can trigger is a :class:`MjquadError`. Its message is a single line
that names the offending key or value and says what is accepted; the CLI prints it to stderr and
exits with code 2, without a traceback.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np


class MjquadError(Exception):
    """Bad input: a one-line message naming the value and what is accepted."""

    def __init__(self, message: str):
        super().__init__(" ".join(str(message).split()))  # force a single line


class ConfigError(MjquadError, ValueError):
    """A configuration value is out of range, of the wrong type or inconsistent."""


class TopologyError(MjquadError, ValueError):
    """A communication graph the thesis's theory does not cover (e.g. a follower unreachable)."""


class DesignError(MjquadError):
    """An LMI design that cannot be carried out as asked (e.g. infeasible at the given delay)."""


class StageFailure(Exception):
    """A stage of the closed loop produced a non-finite value: the run stops with status ``failed``
    and this reason (the stage, the first agent, the time), never a downstream symptom."""

    def __init__(self, stage: str, agent: int, t: float):
        self.stage, self.agent, self.t = stage, int(agent), float(t)
        super().__init__(f"{stage} produced a non-finite value for agent {self.agent} at t = {self.t:.6g} s")

    @classmethod
    def check(cls, stage: str, values: np.ndarray, t: float) -> None:
        """Raise one naming ``stage``, the first agent (row) of ``values`` ``(N, ...)`` holding a NaN
        or inf, and the time ``t`` [s]; nothing when every value is finite."""
        if math.isfinite(values.sum()):  # one reduction: any inf or NaN makes the sum non-finite
            return
        raise cls(stage, int(np.argmin(np.isfinite(values).reshape(values.shape[0], -1).all(axis=1))), t)


def require_finite(name: str, value: Any) -> float:
    """Return ``value`` as a float, or raise ConfigError if it is not a finite real number."""
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ConfigError(f"{name} = {value!r}: expected a finite number") from None
    if isinstance(value, bool) or not math.isfinite(x):
        raise ConfigError(f"{name} = {value!r}: expected a finite number")
    return x


def require_positive(name: str, value: Any, unit: str = "") -> float:
    """A finite number > 0."""
    x = require_finite(name, value)
    if x <= 0:
        raise ConfigError(f"{name} = {value!r}: expected a number > 0{(' ' + unit) if unit else ''}")
    return x


def require_nonnegative(name: str, value: Any, unit: str = "") -> float:
    """A finite number >= 0."""
    x = require_finite(name, value)
    if x < 0:
        raise ConfigError(f"{name} = {value!r}: expected a number >= 0{(' ' + unit) if unit else ''}")
    return x


def require_probability(name: str, value: Any) -> float:
    """A finite number in [0, 1]."""
    x = require_finite(name, value)
    if not 0.0 <= x <= 1.0:
        raise ConfigError(f"{name} = {value!r}: expected a probability in [0, 1]")
    return x


def read_user_text(path, what: str) -> str:
    """The UTF-8 text of a user's file; ConfigError naming ``what`` and the path otherwise."""
    try:
        with open(path, encoding="utf-8") as f:
            return f.read()
    except FileNotFoundError:
        raise ConfigError(f"{what} {str(path)!r}: file not found") from None
    except UnicodeDecodeError:
        raise ConfigError(f"{what} {str(path)!r}: not UTF-8 text") from None
    except OSError as exc:
        raise ConfigError(f"{what} {str(path)!r}: cannot be read ({exc.strerror})") from None
