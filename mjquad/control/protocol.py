"""The controller seam: what a controller is built from, what it is given each tick, what it returns.

A controller is built once per run by a factory registered in
:data:`mjquad.control.registry.CONTROLLERS` (or passed to ``sim.run(controller=...)``)::

    def make(ctx: ControllerContext) -> Controller: ...

and called every control tick with the tick's time, the measured states, what the delayed network
delivered and the measured body rates; it returns each vehicle's :class:`Wrench` (collective thrust
and body torques). The torque map is the controller's business (:mod:`mjquad.control.torque`), with
the vehicle's *nominal* mass and inertia from the context. Pure numpy; never imports mujoco.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Callable, Protocol, runtime_checkable

import numpy as np

from mjquad.control.gains import Gains
from mjquad.network.layer import Delivery
from mjquad.network.topology import Topology


@dataclasses.dataclass(frozen=True)
class Wrench:
    """One tick's commands for ``(..., N)`` vehicles.

    Attributes:
        actuators: ``(..., N, 4)`` ``[T (N), tau_x, tau_y, tau_z (N m, body axes)]``: what the plant
            receives (recorded as ``Result.actuators``).
        u: ``(..., N, 4)`` thesis inputs ``[T/m (m/s^2), phi_dd, theta_dd, psi_dd (rad/s^2)]``, or
            ``None`` for a controller that does not use them (recorded as NaN).
        virtual: ``(..., N, 3)`` decoupled virtual inputs ``(u'_z, u'_y, u'_x)`` [chain units], or None.
    """

    actuators: np.ndarray
    u: np.ndarray | None = None
    virtual: np.ndarray | None = None

    @classmethod
    def of(cls, thrust: np.ndarray, torques: np.ndarray, u=None, virtual=None) -> "Wrench":
        """From thrust ``(..., N)`` [N] and body torques ``(..., N, 3)`` [N m]."""
        thrust = np.asarray(thrust, dtype=float)
        act = np.empty(thrust.shape + (4,))
        act[..., 0], act[..., 1:4] = thrust, torques
        return cls(act, u, virtual)

    @property
    def thrust(self) -> np.ndarray:
        """``(..., N)`` collective thrust [N] along each body z axis."""
        return self.actuators[..., 0]

    @property
    def torques(self) -> np.ndarray:
        """``(..., N, 3)`` body torques [N m]."""
        return self.actuators[..., 1:4]


@dataclasses.dataclass(frozen=True)
class ControllerContext:
    """Everything a controller factory may use (resolved from the scenario by ``sim``).

    Attributes:
        topology: the graph (``receivers``, ``senders``, ``weights`` of the E receiver-sorted channels).
        gains: network and local gains.
        gravity: |g| [m/s^2] the law assumes.
        mass: nominal vehicle mass [kg] (from the vehicle spec's compiled model).
        inertia: ``(3,)`` nominal principal inertia [kg m^2].
        control_rate: control ticks per second [Hz].
        own_delay: age [s] of the own rows of :attr:`Delivery.stacked` (the nominal delay tau).
        torque_map: ``"exact"`` or ``"thesis"`` (``scenario.fleet.torque_map``).
        derivative_source: ``"delayed"`` or ``"current"`` (``scenario.fleet.derivative_source``).
        leader: a virtual leader's motion (``state(t)``, ``chain_input(t)``) or None.
        formation: a :class:`mjquad.control.formation.Formation` (offsets from the leader), or
            None: no offsets (the thesis law, bit for bit).
        safety: a :class:`mjquad.control.safety.SafetyFilter` settings object, or None (no filter).
        options: the controller's options (the ``[controller]`` table's keys, built as the
            factory's ``Options`` dataclass), or None: its defaults.
        station: ``(3,)`` the leader's initial position [m], where station-keeping holds it.
    """

    topology: Topology
    gains: Gains
    gravity: float
    mass: float
    inertia: np.ndarray
    control_rate: float
    own_delay: float = 0.0
    torque_map: str = "exact"
    derivative_source: str = "delayed"
    leader: Any = None
    formation: Any = None
    safety: Any = None
    options: Any = None
    station: Any = None

    @property
    def n_agents(self) -> int:
        return self.topology.n_agents


@runtime_checkable
class Controller(Protocol):
    """Called once per control tick (vectorised over agents; no per-agent Python loop)."""

    def __call__(self, t: float, state: np.ndarray, delivery: Delivery, body_rates: np.ndarray) -> Wrench:
        """``t`` [s]; ``state`` ``(N, 12)`` measured, thesis order; ``delivery`` the delayed
        network's rows and ages; ``body_rates`` ``(N, 3)`` measured body angular velocity [rad/s]."""
        ...


ControllerFactory = Callable[[ControllerContext], Controller]
