"""The plant seam: what the closed loop drives (MuJoCo rigid bodies or the thesis's model (3.24)).

A plant is built once per run by a factory registered in :data:`mjquad.vehicles.registry.PLANTS`
(``plant = "mujoco"`` in a scenario) from a :class:`PlantContext`, and is then driven with the
controller's wrench: per tick ``state()``, ``body_rates()``, ``apply(thrust, torques)``, ``step(n)``.

The MuJoCo plant also offers what a real vehicle's effects need (not part of the protocol; the loop
checks for them): ``rotors`` (True in rotor mode), ``rotor_commands()`` and ``rotor_thrusts()``
``(N, 4)`` [N], ``saturated()`` ``(N,)``, ``rotation()`` ``(N, 3, 3)`` and
``apply_external(force_world, torque_world)`` (see :mod:`mjquad.vehicles.mujoco_plant`).
"""

from __future__ import annotations

import dataclasses
from typing import Callable, Protocol, runtime_checkable

import numpy as np

from mjquad.vehicles.spec import VehicleSpec


@dataclasses.dataclass(frozen=True)
class PlantContext:
    """What a plant factory builds from.

    Attributes:
        vehicle: the vehicle spec (MJCF, mass, inertia).
        positions: ``(N, 3)`` initial positions [m]; row 0 the leader.
        euler: ``(N, 3)`` initial roll, pitch, yaw [rad].
        state0: ``(N, 12)`` initial thesis-order states (a virtual leader: its state at t = 0).
        gravity: |g| [m/s^2].
        timestep: physics step [s].
        actuator_limits: clamp commands to the vehicle's actuator ranges; with rotors, the box
            [0, f_max] of every rotor (MuJoCo only).
        vehicle_contacts: vehicles collide with each other (MuJoCo only).
        actuation: ``"wrench"`` (thrust and body torques act directly) or ``"rotors"`` (mixed
            into four rotor thrusts; MuJoCo only).
        motor_tau: rotors: spin-up motor time constant [s]; 0 = instant.
        motor_tau_down: rotors: spin-down time constant [s]; None = motor_tau.
        allocation: rotors: the mixer's policy for infeasible commands (``mjquad.control.mixer``).
        rotor_max_thrust: rotors: the rotor limit [N]; None = the vehicle's.
    """

    vehicle: VehicleSpec
    positions: np.ndarray
    euler: np.ndarray
    state0: np.ndarray
    gravity: float
    timestep: float
    actuator_limits: bool = False
    vehicle_contacts: bool = False
    actuation: str = "wrench"
    motor_tau: float = 0.0
    motor_tau_down: float | None = None
    allocation: str = "yaw-first"
    rotor_max_thrust: float | None = None


@runtime_checkable
class Plant(Protocol):
    """N vehicles stepped by the closed loop; arrays ``(N, ...)``, thesis state order."""

    name: str
    n_agents: int

    def state(self) -> np.ndarray:
        """``(N, 12)`` measured states ``[x y z, phi theta psi, xd yd zd, phid thetad psid]``."""
        ...

    def body_rates(self) -> np.ndarray:
        """``(N, 3)`` body angular velocity [rad/s] at the last :meth:`state`."""
        ...

    def apply(self, thrust: np.ndarray, torques: np.ndarray) -> None:
        """Hold thrust ``(N,)`` [N] along body z and body torques ``(N, 3)`` [N m] until the next apply."""
        ...

    def step(self, n: int) -> None:
        """Advance ``n`` physics steps."""
        ...

    def set_agent_state(self, i: int, s: np.ndarray) -> None:
        """Prescribe agent ``i``'s ``(12,)`` state (a virtual leader)."""
        ...

    def problem(self) -> str:
        """A plant-level reason to stop the run, or ''."""
        ...


PlantFactory = Callable[[PlantContext], Plant]
