"""Faults, switching graphs and radio range as per-channel masks over the fixed channel list.

The network keeps the topology's E channels; what changes is which of them carry messages. A
:class:`Gate` computes, each control tick and in O(E) array operations (no Python loop over
channels or agents), the channels that are *up*, and hands the mask to the network
(:meth:`mjquad.network.layer.Network.set_channels`). A channel that is not up carries nothing; its
receiver either drops the term from its graph sum (``silence = "drop"``: the effective graph
loses the edge, as if ``a_ij = 0``) or keeps using the last message it had (``"hold"``: stale
data). Why masks: the controller, its gains and the buffers stay those of the fixed graph, so a
schedule of faults costs nothing when no fault is active and never rebuilds anything.

When a silence takes effect: in ``signal`` semantics the mask gates what a receiver reads at
``t`` (the sender's history at ``t - tau_ij``), so just after a recovery it reads values sent
while the link was down; in ``packet`` semantics a message sent while its channel is silent is
never delivered, nor is one in flight when the channel goes silent.

Fault kinds (each from ``time`` [s] until ``until`` [s], or to the end of the run):

* ``link-down``: the listed channels ``[receiver, sender]`` (agent indices, leader 0).
* ``outage``: every channel.
* ``leader-loss``: every channel the leader sends on (its radio is lost; it keeps flying).
* ``motor-failure``: agent ``agent``'s commands are cut (zero thrust and torque: every rotor
  stops) and it falls; its outgoing channels go silent (``drop``: it leaves the graph) or keep
  showing its last message (``hold``: its neighbours see stale data).
* ``sensor-freeze``: agent ``agent`` senses (and so flies on and publishes) the state it had
  when the fault began.

Radio range (:class:`Radio`): a channel exists only while its receiver is within ``range`` of its
sender; inside, a message is lost with the log-distance path-loss probability
``p(d) = Phi(10 n log10(d / range) / sigma)`` (log-normal shadowing of ``sigma`` dB against the
receiver's threshold, met on average at ``range``; ``sigma = 0``: no loss inside the range).

Switching (:class:`Switching`): at each switching instant the graph becomes one of a set of
sub-graphs of the topology (a schedule, or a Markov chain drawn once from its own seeded stream).

Events (:attr:`Gate.events`, ``summary.json`` ``events``): each fault's start and recovery, each
change of the effective graph, and each follower that the leader stops (or starts again) to
reach over it; reachability is computed only when the mask changes. This module never imports
mujoco.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from mjquad.core.errors import ConfigError
from mjquad.network.topology import _unreachable

FAULT_KINDS = ("link-down", "outage", "leader-loss", "motor-failure", "sensor-freeze")
SILENCES = ("drop", "hold")
_AGENT_KINDS = ("motor-failure", "sensor-freeze")
_EPS = 1e-9  # s: a tick at k / rate counts as reaching a fault time within float noise


@dataclasses.dataclass(frozen=True)
class Fault:
    """One scheduled fault (agent indices 0-based, leader 0; times [s])."""

    time: float
    kind: str
    until: float | None = None
    links: tuple = ()
    agent: int | None = None
    silence: str = "drop"
    rotor: int | None = None  # motor-failure: the one rotor that stops (None: all)


@dataclasses.dataclass(frozen=True)
class Schedule:
    """Faults resolved against the channels: ``hits (F, E)`` the channels each silences,
    ``cut``/``freeze (F, N)`` the agents whose commands are cut or sensors frozen."""

    faults: tuple
    start: np.ndarray
    end: np.ndarray
    hits: np.ndarray
    hold: np.ndarray
    cut: np.ndarray
    freeze: np.ndarray
    rotor_cut: np.ndarray | None = None  # (F, N, R): the single rotors each stops

    @property
    def instants(self) -> np.ndarray:
        """Sorted distinct start and end times [s] (where the fault masks change)."""
        t = np.concatenate([self.start, self.end[np.isfinite(self.end)]])
        return np.unique(t)


def resolve(faults, receivers, senders, n_agents: int, duration: float, key: str = "faults",
            n_rotors: int = 0) -> Schedule:
    """Check ``faults`` (a sequence of :class:`Fault`) against the channels and the run; one-line
    ConfigError naming ``faults[k].<key>``, the value and what is accepted."""
    r, s = np.asarray(receivers, dtype=np.intp), np.asarray(senders, dtype=np.intp)
    n_f, n_e = len(faults), r.size
    start, end = np.zeros(n_f), np.full(n_f, np.inf)
    hits = np.zeros((n_f, n_e), dtype=bool)
    cut, freeze = np.zeros((n_f, n_agents), dtype=bool), np.zeros((n_f, n_agents), dtype=bool)
    rotor_cut = np.zeros((n_f, n_agents, max(n_rotors, 1)), dtype=bool)
    for k, f in enumerate(faults):  # configuration time: a few faults
        where = f"{key}[{k}]"
        _check_times(f, where, duration)
        start[k], end[k] = f.time, np.inf if f.until is None else f.until
        hits[k] = _channels(f, where, r, s, n_agents)
        if f.rotor is not None:
            _check_rotor(f, where, n_rotors)
            rotor_cut[k, f.agent, f.rotor] = True
        elif f.kind in _AGENT_KINDS:
            (cut if f.kind == "motor-failure" else freeze)[k, f.agent] = True
    hold = np.array([f.silence == "hold" for f in faults], dtype=bool)
    sched = Schedule(tuple(faults), start, end, hits, hold, cut, freeze, rotor_cut)
    _check_overlaps(sched, key)
    return sched


def _check_times(f: Fault, where: str, duration: float) -> None:
    if f.kind not in FAULT_KINDS:
        raise ConfigError(f"{where}.kind = {f.kind!r}: expected one of {', '.join(FAULT_KINDS)}")
    if not (0.0 <= f.time < duration):
        raise ConfigError(f"{where}.time = {f.time!r}: outside the run; expected a time in [0, {duration:g}) s")
    if f.until is not None and not (f.time < f.until <= duration):
        raise ConfigError(f"{where}.until = {f.until!r}: expected a time in ({f.time:g}, {duration:g}] s "
                          "(after the fault's time, inside the run; leave it unset for a fault that lasts)")
    if f.silence not in SILENCES:
        raise ConfigError(f"{where}.silence = {f.silence!r}: expected one of {', '.join(SILENCES)}")


def _check_rotor(f: Fault, where: str, n_rotors: int) -> None:
    if f.kind != "motor-failure":
        raise ConfigError(f"{where}.rotor: given; {f.kind} takes no rotor")
    if n_rotors == 0:
        raise ConfigError(f"{where}.rotor = {f.rotor!r}: one rotor's failure needs fleet.actuation = 'rotors' "
                          "(in wrench mode a failure stops every rotor: leave rotor unset)")
    if not (0 <= f.rotor < n_rotors):
        raise ConfigError(f"{where}.rotor = {f.rotor!r}: unknown rotor; expected 0..{n_rotors - 1}")


def _channels(f: Fault, where: str, r: np.ndarray, s: np.ndarray, n: int) -> np.ndarray:
    """(E,) the channels fault ``f`` silences (agent and link targets checked)."""
    wants_agent, wants_links = f.kind in _AGENT_KINDS, f.kind == "link-down"
    if wants_agent and f.agent is None:
        raise ConfigError(f"{where}.agent: missing; {f.kind} needs agent = i (0 = leader)")
    if not wants_agent and f.agent is not None:
        raise ConfigError(f"{where}.agent: given; {f.kind} takes no agent")
    if wants_links and not f.links:
        raise ConfigError(f"{where}.links: missing; link-down needs links = [[receiver, sender], ...]")
    if not wants_links and f.links:
        raise ConfigError(f"{where}.links: given; {f.kind} takes no links")
    if wants_agent and not (0 <= f.agent < n):
        raise ConfigError(f"{where}.agent = {f.agent!r}: unknown agent; expected 0..{n - 1} (0 = leader)")
    if f.kind == "outage":
        return np.ones(r.size, dtype=bool)
    if f.kind == "leader-loss":
        return s == 0
    if f.kind == "motor-failure":
        return s == f.agent
    if f.kind == "sensor-freeze":
        return np.zeros(r.size, dtype=bool)
    out = np.zeros(r.size, dtype=bool)
    for link in f.links:
        hit = (r == link[0]) & (s == link[1]) if len(link) == 2 else np.zeros(r.size, dtype=bool)
        if not hit.any():
            have = ", ".join(f"[{a}, {b}]" for a, b in zip(r.tolist(), s.tolist()))
            raise ConfigError(f"{where}.links: {list(link)!r} is not a channel [receiver, sender] of the topology; "
                              f"it has {have}")
        out |= hit
    return out


def _check_overlaps(sched: Schedule, key: str) -> None:
    """Refuse faults that overlap in time and contradict: on a shared channel one drops and the
    other holds, or the same kind hits the same target twice (which one's end is the recovery?)."""
    f = sched.faults
    for a in range(len(f)):
        for b in range(a + 1, len(f)):
            if not (sched.start[a] < sched.end[b] and sched.start[b] < sched.end[a]):
                continue
            shared = bool((sched.hits[a] & sched.hits[b]).any())
            same = f[a].kind == f[b].kind and (shared or (f[a].agent is not None and f[a].agent == f[b].agent))
            if shared and sched.hold[a] != sched.hold[b]:
                raise ConfigError(f"{key}[{b}] ({f[b].kind}, silence = {f[b].silence}) overlaps {key}[{a}] "
                                  f"({f[a].kind}, silence = {f[a].silence}) on shared channels: they contradict")
            if same:
                raise ConfigError(f"{key}[{b}] ({f[b].kind} from {f[b].time:g} s) overlaps {key}[{a}] ({f[a].kind} "
                                  f"from {f[a].time:g} s) on the same target; merge them into one fault")


@dataclasses.dataclass(frozen=True)
class Radio:
    """Links only within ``range`` [m]; inside it, log-distance path loss of exponent ``exponent``
    with ``shadowing`` [dB] log-normal fading against the threshold met on average at ``range``."""

    range: float
    exponent: float = 2.0
    shadowing: float = 0.0

    @property
    def figures(self) -> np.ndarray:
        """``(range [m], exponent, shadowing [dB])``, as :func:`loss_probabilities` takes them."""
        return np.array([self.range, self.exponent, self.shadowing])

    def loss_probability(self, d: np.ndarray) -> np.ndarray:
        """``(E,)`` probability that a message over distance ``d`` [m] (inside the range) is lost."""
        d = np.asarray(d, dtype=float)
        p = np.zeros(d.size)
        if self.shadowing > 0.0:
            loss_probabilities(d.ravel(), self.figures, p)
        return p.reshape(d.shape)


def loss_probabilities(d, radio, p):
    """``p[c] = Phi(10 n log10(d[c] / range) / sigma)`` for each channel's distance ``d[c]`` [m],
    ``radio`` = (range, n, sigma): a loop over the channels, plain Python here and compiled by the
    compiled tick (its radio shadowing)."""
    scale = 1.0 / (radio[2] * math.sqrt(2.0))
    for c in range(d.size):
        margin = 10.0 * radio[1] * math.log10(max(d[c], 1e-9) / radio[0])
        p[c] = 0.5 * math.erfc(-margin * scale)


@dataclasses.dataclass(frozen=True)
class Switching:
    """The graph in force from each of ``times`` [s] (ascending, the first 0): ``masks[k]`` (E,)
    the topology channels of graph ``graph[k]``; ``names`` the graphs' names for events."""

    times: np.ndarray
    graph: np.ndarray
    masks: np.ndarray
    names: tuple

    @classmethod
    def markov(cls, masks: np.ndarray, names: tuple, dwell: float, duration: float,
               rng: np.random.Generator) -> "Switching":
        """A continuous-time Markov chain: exponential holding times of mean ``dwell`` [s], each
        jump to one of the other graphs uniformly; starts in graph 0. Drawn once, here."""
        times, graph, t, g = [0.0], [0], 0.0, 0
        while len(masks) > 1:
            t += rng.exponential(dwell)
            if t >= duration:
                break
            g = (g + 1 + int(rng.integers(len(masks) - 1))) % len(masks)
            times.append(t)
            graph.append(g)
        return cls(np.array(times), np.array(graph, dtype=np.intp), masks, names)


def reached(receivers: np.ndarray, senders: np.ndarray, up: np.ndarray, n_agents: int) -> np.ndarray:
    """``(N,)`` True for the agents the leader reaches over the channels that are up."""
    out = np.ones(n_agents, dtype=bool)
    out[_unreachable(n_agents, receivers[up], senders[up])] = False
    return out


def _pairs(receivers: np.ndarray, senders: np.ndarray, mask: np.ndarray) -> list:
    return np.stack([receivers[mask], senders[mask]], axis=1).tolist()


class Gate:
    """Which channels carry messages, which agents fly blind or powerless, tick by tick.

    Args:
        receivers, senders: ``(E,)`` the topology's channels.
        n_agents: N.
        schedule: a :class:`Schedule` (or None).
        radio: a :class:`Radio` (or None).
        switching: a :class:`Switching` (or None).
        rng: the radio loss's own stream (used only with shadowing).
    """

    def __init__(self, receivers, senders, n_agents: int, schedule: Schedule | None = None,
                 radio: Radio | None = None, switching: Switching | None = None, rng: np.random.Generator | None = None):
        self.receivers = np.asarray(receivers, dtype=np.intp)
        self.senders = np.asarray(senders, dtype=np.intp)
        self.n_agents, self.n_channels = int(n_agents), self.receivers.size
        self.schedule, self.radio, self.switching = schedule, radio, switching
        self.rng = rng if rng is not None else np.random.default_rng(0)
        self.events: list[dict] = []
        self._active = np.zeros(0 if schedule is None else len(schedule.faults), dtype=bool)
        self._instants = np.zeros(0) if schedule is None else schedule.instants
        self._next = 0  # index of the next fault instant not yet reached
        self._graph = -1  # index into switching.times of the graph in force
        e, n = self.n_channels, self.n_agents
        self.up = np.ones(e, dtype=bool)
        self.hold = np.zeros(e, dtype=bool)
        self.cut = np.zeros(n, dtype=bool)
        self.rotor_cut = np.zeros((n, 1), dtype=bool)  # (N, R) single rotors stopped
        self.frozen = np.zeros(n, dtype=bool)
        self.ever_cut = np.zeros(n, dtype=bool)
        self._fault_down = np.zeros(e, dtype=bool)
        self._fault_hold = np.zeros(e, dtype=bool)
        self._in_graph = np.ones(e, dtype=bool)
        self._frozen_state, self._frozen_rates = np.zeros((n, 12)), np.zeros((n, 3))  # what a frozen sensor holds
        self._freeze_new = np.zeros(n, dtype=bool)
        self._reached = np.ones(n, dtype=bool)
        self._first = True
        self.lost = None  # (E,) this tick's radio losses (packet semantics), or None
        # whether update draws the shadowing's losses; the compiled tick draws the same stream a
        # chunk ahead (shadow_draws) and applies them itself
        self.draws = True
        self.keeps_last = schedule is not None and bool(schedule.hold.any())  # may a channel hold?

    # -- per tick --------------------------------------------------------------------------------
    def update(self, t: float, positions: np.ndarray) -> bool:
        """Advance to time ``t`` [s] with ``positions`` ``(N, 3)`` [m]; True when the mask changed."""
        due = self._next < self._instants.size and self._instants[self._next] <= t + _EPS
        if due:
            self._faults_at(t)
        sw = self.switching
        switch = sw is not None and self._graph + 1 < sw.times.size and sw.times[self._graph + 1] <= t + _EPS
        if switch:
            self._switch_at(t)
        if not (due or switch or self._first or self.radio is not None):
            return False  # nothing can have changed: a tick between fault instants costs two comparisons
        up = ~self._fault_down & self._in_graph
        if self.radio is not None:
            d = np.linalg.norm(positions[self.receivers] - positions[self.senders], axis=-1)
            up &= d <= self.radio.range
            if self.radio.shadowing > 0.0 and self.draws:
                self.lost = self.shadow_draws(1)[0] < self.radio.loss_probability(d)
        changed = self._first or not np.array_equal(up, self.up)
        if changed:  # new arrays only on a change: the network reuses what it derived from the old
            self._graph_changed(t, up)
            self.up, self.hold = up, self._fault_hold & ~up
        elif not np.array_equal(self._fault_hold & ~up, self.hold):
            self.hold = self._fault_hold & ~up
        self._first = False
        return changed

    def sensed(self, state: np.ndarray, rates: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``state (N, 12)`` and body ``rates (N, 3)`` as the agents sense them: an agent whose
        sensors froze keeps the values of the tick they froze at (:func:`freeze_rows`, the
        arithmetic the compiled tick runs)."""
        m, nu = np.array(state, dtype=float), np.array(rates, dtype=float)
        n = m.shape[0]
        flags = np.concatenate([self.frozen, self.new_freezes()]).astype(np.int64)
        freeze_rows(m, nu, np.empty(2 * n), np.empty((4, n)), flags, self._frozen_state, self._frozen_rates)
        return m, nu

    def shadow_draws(self, count: int) -> np.ndarray:
        """``(count, E)`` the shadowing's uniform draws of ``count`` ticks, in tick order."""
        return self.rng.random((count, self.n_channels))

    def base_up(self) -> np.ndarray:
        """``(E,)`` the channels up before radio range: no fault silences them, the graph in force has them."""
        return ~self._fault_down & self._in_graph

    def next_change(self) -> float:
        """The time [s] of the next fault instant or graph switch not yet reached (inf: none);
        between such times only radio range can change the masks."""
        times = [self._instants[self._next]] if self._next < self._instants.size else []
        sw = self.switching
        if sw is not None and self._graph + 1 < sw.times.size:
            times.append(sw.times[self._graph + 1])
        return float(min(times)) if times else np.inf

    def new_freezes(self) -> np.ndarray:
        """``(N,)`` the agents whose sensors froze at the last update, taken (by :meth:`sensed`, or
        the compiled tick, which keeps the frozen values itself)."""
        new = self._freeze_new
        self._freeze_new = np.zeros_like(new)
        return new

    def flying(self) -> np.ndarray:
        """``(N,)`` True for the agents whose motors run (a falling vehicle may tumble)."""
        return ~(self.cut | self.rotor_cut.any(axis=1))

    # -- changes ---------------------------------------------------------------------------------
    def _faults_at(self, t: float) -> None:
        sc = self.schedule
        while self._next < self._instants.size and self._instants[self._next] <= t + _EPS:
            self._next += 1
        active = (sc.start <= t + _EPS) & (t + _EPS < sc.end)
        for k in np.nonzero(active != self._active)[0]:  # only the faults that start or end now
            self.events.append(self._fault_event(float(t), sc.faults[k], bool(active[k])))
        was_frozen = self.frozen
        self._active = active
        self._fault_down = sc.hits[active].any(axis=0)
        self._fault_hold = sc.hits[active & sc.hold].any(axis=0)
        self.cut = sc.cut[active].any(axis=0)
        if sc.rotor_cut is not None:
            self.rotor_cut = sc.rotor_cut[active].any(axis=0)
        self.frozen = sc.freeze[active].any(axis=0)
        self._freeze_new = self.frozen & ~was_frozen
        self.ever_cut |= self.cut | self.rotor_cut.any(axis=1)

    def _fault_event(self, t: float, f: Fault, starts: bool) -> dict:
        ev = {"time": t, "kind": f.kind if starts else "recovery"}
        if not starts:
            ev["of"] = f.kind
        if f.agent is not None:
            ev["agents"] = [int(f.agent)]
        if f.links:
            ev["links"] = [list(map(int, link)) for link in f.links]
        return ev

    def _switch_at(self, t: float) -> None:
        sw = self.switching
        g = int(np.searchsorted(sw.times, t + _EPS, side="right")) - 1
        if g != self._graph:
            self._graph = g
            self._in_graph = sw.masks[sw.graph[g]]
            self.events.append({"time": float(t), "kind": "switch", "graph": sw.names[sw.graph[g]]})

    def _graph_changed(self, t: float, up: np.ndarray) -> None:
        """Log the new effective graph and the followers the leader stops or starts to reach."""
        r, s = self.receivers, self.senders
        if not self._first or not up.all():
            self.events.append({"time": float(t), "kind": "graph-change", "channels_up": int(up.sum()),
                                "down": _pairs(r, s, ~up)})
        now = reached(r, s, up, self.n_agents)
        lost, back = self._reached & ~now, now & ~self._reached
        if lost.any():
            self.events.append({"time": float(t), "kind": "unreached", "agents": np.nonzero(lost)[0].tolist()})
        if back.any():
            self.events.append({"time": float(t), "kind": "reached", "agents": np.nonzero(back)[0].tolist()})
        self._reached = now

    # -- the end ---------------------------------------------------------------------------------
    def unreached(self) -> list[int]:
        """Followers the leader does not reach over the final effective graph."""
        return np.nonzero(~self._reached)[0].tolist()


RADIO_STREAM = 0x7AD10  # the radio-loss stream's key beside the scenario seed (its own child stream)


def summary(gate: Gate, times: np.ndarray, states: np.ndarray, cutoff: float) -> dict:
    """What a gated run adds to ``summary.json``: ``events`` and ``network_faults`` (the agents
    whose motors never failed, their consensus time and final error, and the followers the leader
    does not reach at the end, which then never rejoined)."""
    from mjquad.core import metrics

    flying = np.nonzero(~gate.ever_cut)[0]
    out = {"flying": flying.tolist(), "unreached_at_end": gate.unreached()}
    n = min(len(times), len(states))
    if flying.size >= 2 and flying[0] == 0 and n:
        from mjquad.core.result import blocks  # a streamed (memory-mapped) run: a block at a time

        err = np.concatenate([metrics.consensus_error(b[:, flying]) for _, b in blocks(states[:n])])
        ok = np.isfinite(err)
        out["t_c_flying"] = metrics.consensus_time(np.asarray(times[:n])[ok], err[ok], cutoff) if ok.any() else None
        out["final_error_flying"] = float(err[ok][-1]) if ok.any() else None
    return {"events": list(gate.events), "network_faults": out}


def freeze_rows(s, nu, tanc, trig, frozen, fstate, fnu):
    """Frozen sensors: an agent whose sensors froze (``frozen`` flat (2N,): frozen, newly frozen;
    the second half cleared here) keeps the state ``s`` and body rates ``nu`` of the tick they
    froze at (``fstate`` (N, 12), ``fnu`` (N, 3)), with their tangents ``tanc`` (2N) and cosines
    ``trig`` (4, N)."""
    n = s.shape[0]
    for i in range(n):
        if frozen[n + i] != 0:
            frozen[n + i] = 0
            for j in range(12):
                fstate[i, j] = s[i, j]
            for j in range(3):
                fnu[i, j] = nu[i, j]
        if frozen[i] == 0:
            continue
        for j in range(12):
            s[i, j] = fstate[i, j]
        for j in range(3):
            nu[i, j] = fnu[i, j]
        phi, theta = s[i, 3], s[i, 4]
        tanc[i], tanc[n + i] = math.tan(phi), math.tan(theta)
        trig[0, i], trig[1, i], trig[2, i], trig[3, i] = math.cos(phi), math.sin(phi), math.cos(theta), math.sin(theta)
