"""Collision events read from MuJoCo's contacts, and the fleet's separation at the control rate.

Called once per control tick (after the physics steps of the previous tick). Whether anything
touches is read from the fleet's contact sensor (:data:`mjquad.vehicles.names.CONTACT_SENSOR`, its
``found``: the number of contacts when the last step began; with RK4, ``data.ncon`` is that of the
step's last stage and can lead it by a step at an onset), so that compiled code, which sees only
``sensordata``, watches the same ticks. With no contact (the usual case) a tick costs one read
and a copy of the velocities. Otherwise the contacts are
read as arrays (``data.contact.geom``, ``efc_address``, ``dim``): each contact's two bodies are
mapped to agent indices (``FLOOR`` = -1 for the world body, i.e. the floor), pairs are merged, and
the normal force of each contact is the sum of its pyramid's constraint forces (MuJoCo's default
pyramidal cone; ``mj_contactForce`` gives the same normal component).

An *event* is a pair (agent, agent or floor) that touches at a tick and did not at the previous
one. It records the onset time [s], the two bodies, the relative speed of their centres of mass at
onset [m/s] (two ticks before the tick that finds it: before its first impulse, which the previous
step's last RK4 stage may already apply) and the impulse [N s]: the normal force summed over the ticks the pair stays in
contact times the control period (the force sampled once a tick, held over it).

A *collision* (status ``collided``) is a vehicle-vehicle event with a relative speed above
:data:`COLLISION_SPEED`, or any floor event: vehicles that merely rest against each other
(a graze below 0.1 m/s) are counted as events but do not fail the run.
"""

from __future__ import annotations

import numpy as np

from mjquad.vehicles.names import CONTACT_SENSOR

FLOOR = -1  # the world body (the floor plane) in an event's body pair
COLLISION_SPEED = 0.1  # m/s: a vehicle-vehicle contact faster than this is a collision
MAX_EVENTS = 1000  # events kept in the summary (the counts are exact beyond it)


class ContactMonitor:
    """Events from the contacts of one MuJoCo model/data pair.

    Args:
        model, data: the compiled fleet and its state.
        agent_of_body: ``(nbody,)`` agent index of each body (its subtree's vehicle), ``FLOOR``
            for the world body, -2 for anything else.
        qvel: ``(N, 6)`` view of the free joints' velocities (world linear first).
        period: control period [s] (the impulse's time step).
    """

    def __init__(self, model, data, agent_of_body: np.ndarray, qvel: np.ndarray, period: float):
        self.model, self.data = model, data
        adr = int(model.sensor(CONTACT_SENSOR).adr[0])
        self.found = data.sensordata[adr: adr + 1]  # a view: the sensor's found, written by mj_step
        self.agent_of_geom = np.asarray(agent_of_body)[model.geom_bodyid]
        self.qvel = qvel
        # (2, N, 3): the velocities two ticks and one tick back (a contact the sensor finds at a
        # step's start may have acted in the previous step's last RK4 stage: two back precede it)
        self.prev_vel = np.repeat(np.array(qvel[None, :, :3]), 2, axis=0)
        self.period = float(period)
        self.active: dict[tuple[int, int], int] = {}  # pair -> index of its open event
        self.events: list[dict] = []
        self.count = self.vehicle_count = self.floor_count = 0
        self.first_collision: dict | None = None

    def tick(self, t: float) -> None:
        """Read this tick's contacts (nothing to do when there are none)."""
        if self.found[0] == 0.0:
            if self.active:
                self.active = {}
            self._shift()
            return
        pairs, force, pos = self._pairs()
        now = {}
        for k, (a, b) in enumerate(map(tuple, pairs)):  # a few touching pairs, only while in contact
            idx = self.active.get((a, b))
            if idx is None:
                idx = self._open(t, a, b, pos[k])
            if idx is not None and idx < len(self.events):
                self.events[idx]["impulse"] += float(force[k]) * self.period
            now[(a, b)] = idx
        self.active = now
        self._shift()

    def _shift(self) -> None:
        np.copyto(self.prev_vel[0], self.prev_vel[1])
        np.copyto(self.prev_vel[1], self.qvel[:, :3])

    def _pairs(self):
        """Unique (a, b) body pairs in contact (a > b; FLOOR last), their summed normal forces [N]
        and one contact position [m] each."""
        c = self.data.contact
        n = self.data.ncon
        ag = self.agent_of_geom[np.asarray(c.geom[:n])]  # (n, 2)
        ok = (ag >= FLOOR).all(axis=1)
        rows = np.asarray(c.efc_address[:n])
        dim = np.asarray(c.dim[:n])
        width = np.where(dim > 1, 2 * (dim - 1), 1)  # pyramidal cone: 2 (dim - 1) rows per contact
        efc = np.asarray(self.data.efc_force)
        normal = np.array([efc[r : r + w].sum() if r >= 0 else 0.0 for r, w in zip(rows, width)])
        pair = np.sort(ag[ok], axis=1)[:, ::-1]  # (a, b) with a >= b: the floor (-1) second
        uniq, inv = np.unique(pair, axis=0, return_inverse=True)
        force = np.bincount(inv.ravel(), weights=normal[ok], minlength=len(uniq))
        first = np.zeros(len(uniq), dtype=np.intp)
        first[inv.ravel()[::-1]] = np.arange(len(inv.ravel()))[::-1]
        return uniq, force, np.asarray(c.pos[:n])[ok][first]

    def _open(self, t: float, a: int, b: int, pos: np.ndarray) -> int | None:
        va = self.prev_vel[0, a]  # before the contact's first impulse
        vb = self.prev_vel[0, b] if b != FLOOR else np.zeros(3)
        speed = float(np.linalg.norm(va - vb))
        self.count += 1
        floor = b == FLOOR
        self.floor_count += int(floor)
        self.vehicle_count += int(not floor)
        collision = floor or speed > COLLISION_SPEED
        ev = {"time": float(t), "bodies": [int(a), "floor" if floor else int(b)], "relative_speed": speed,
              "impulse": 0.0, "position": [float(x) for x in pos], "collision": bool(collision)}
        if collision and self.first_collision is None:
            self.first_collision = ev
        if len(self.events) >= MAX_EVENTS:
            return None
        self.events.append(ev)
        return len(self.events) - 1

    def summary(self) -> dict:
        """Counts, the first collision and the events (JSON-ready)."""
        pairs = sorted({tuple(e["bodies"]) for e in self.events}, key=str)
        first = self.first_collision
        return {
            "contact_events": self.count,
            "collision_count": sum(e["collision"] for e in self.events),
            "vehicle_contacts_count": self.vehicle_count,
            "floor_contacts_count": self.floor_count,
            "first_collision_time": None if first is None else first["time"],
            "collision_pairs": [list(p) for p in pairs],
            "collision_events": self.events,
        }


def agent_of_body(model, body_ids: np.ndarray) -> np.ndarray:
    """``(nbody,)``: each body's agent (the vehicle whose body, or subtree root, it belongs to),
    ``FLOOR`` for the world body, -2 for any other body."""
    out = np.full(model.nbody, -2, dtype=np.intp)
    out[0] = FLOOR
    root = np.asarray(model.body_rootid)
    for i, b in enumerate(np.asarray(body_ids)):
        out[root == root[b]] = i
    out[0] = FLOOR
    return out


class SeparationMonitor:
    """Closest pair distance at every control tick and the time spent below ``distance`` [m].

    Its running figures live in one array, ``acc`` = [closest distance [m], its time [s] (NaN
    before the first tick), ticks below ``distance``, ``distance``], which a compiled tick
    updates in place (:func:`mjquad.sim.kernel.separation`); ``pairs`` ``(2, P)``: the agent pairs."""

    def __init__(self, n_agents: int, distance: float, period: float):
        self.iu = np.triu_indices(n_agents, 1)
        self.pairs = np.array(self.iu, dtype=np.int64).reshape(2, -1)
        self.distance = float(distance)
        self.period = float(period)
        self.acc = np.array([np.inf, np.nan, 0.0, self.distance])

    def tick(self, t: float, positions: np.ndarray) -> None:
        d = positions[self.iu[0]] - positions[self.iu[1]]
        m = float(np.sqrt(np.einsum("ij,ij->i", d, d).min()))
        acc = self.acc
        if m < acc[0]:
            acc[0], acc[1] = m, float(t)
        acc[2] += m < self.distance

    def summary(self) -> dict:
        acc = self.acc
        return {
            "safety_distance": self.distance,
            "min_separation_control_rate": float(acc[0]),
            "min_separation_time": None if np.isnan(acc[1]) else float(acc[1]),
            "time_below_safety_distance": int(acc[2]) * self.period,
        }
