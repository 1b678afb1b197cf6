"""The delayed-message layer between vehicles (4.2), (4.7).

Every agent publishes its state each control tick. Each directed channel ``j -> i`` has a delay
``tau_ij(t)`` given by a delay model; a receiver sees neighbour ``j`` at ``t - tau_ij(t)`` and
itself at ``t - tau`` (the nominal delay) for the network term. Between publish instants values are
interpolated linearly (Simulink's transport delay does the same). Before ``t = 0`` the history holds
the initial state (``initial_history="hold"``: the agents hovered there before the run) or zeros
(``"zero"``, Simulink's default output before ``t = tau``). The ring buffer is sized from the
largest delay the model can produce, capped by the run's duration when it is given: a delay longer
than the run delivers nothing but the initial fill (every read falls before ``t = 0``), so no slot is
kept for time that will not be simulated, and the results are those of the uncapped buffer. This
module never imports mujoco.

Each step (an interpolated read, a packet's send and receipt with its queue, a silent channel's
rows) is written once in loop form (:mod:`mjquad.network.stages`): the compiled tick runs those
functions on the network's own arrays, and :class:`Network` calls the same ones from Python.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from mjquad.core.errors import ConfigError, require_positive
from mjquad.network.delays import ConstantDelay, DelayModel
from mjquad.network import stages
from mjquad.network.loss import LossModel

INITIAL_HISTORIES = ("hold", "zero")


@dataclasses.dataclass(frozen=True)
class Delivery:
    """What the receivers see at one instant (``delays``: the age of what each channel shows).

    Attributes:
        stacked: ``(..., N + E, 12)``: the N own states at ``t - tau``, then the E channels' sender
            states as received (one gather serves both).
        n_agents: N.
        delays: ``(E,)`` the channel delays used [s].
    """

    stacked: np.ndarray
    n_agents: int
    delays: np.ndarray

    @property
    def own(self) -> np.ndarray:
        """``(..., N, 12)`` each agent's own state at ``t - tau``."""
        return self.stacked[..., : self.n_agents, :]

    @property
    def neighbours(self) -> np.ndarray:
        """``(..., E, 12)`` each channel's sender state as received by its receiver."""
        return self.stacked[..., self.n_agents :, :]


class History:
    """Ring buffer of states ``(N, 12)`` published every ``period`` seconds, read at arbitrary
    past times (:func:`mjquad.network.stages.read_rows`). ``initial`` fills every sample before ``t = 0``."""

    def __init__(self, initial: np.ndarray, period: float, horizon: float):
        self.period = float(period)
        self.size = int(math.ceil(horizon / self.period - 1e-9)) + 2
        self.shape = initial.shape
        self.initial = np.array(initial, dtype=float)
        self.buffer = np.repeat(self.initial[None], self.size, axis=0)
        self.latest = -1  # index of the newest published sample

    def write(self, k: int, states: np.ndarray) -> None:
        self.buffer[k % self.size] = states
        self.latest = k

    def read(self, times: np.ndarray, agents: np.ndarray) -> np.ndarray:
        """States of ``agents`` (R,) at ``times`` (R,) [s], linearly interpolated -> (R, 12)."""
        out = np.empty((len(agents), 12))
        if stages.form(stages.read_rows)(self.buffer, self.initial, np.asarray(agents, dtype=np.int64),
                                         np.asarray(times, dtype=float), self.period, self.latest, out):
            raise RuntimeError("history read ahead of the newest published sample")
        return out

    def sample(self, k: int, agents: np.ndarray) -> np.ndarray:
        """Published sample ``k`` (the initial fill for k < 0) of ``agents`` -> (R, 12)."""
        if k > self.latest:
            raise RuntimeError("history read ahead of the newest published sample")
        return self.buffer[k % self.size, agents] if k >= 0 else self.initial[agents]


def _whole_periods(delay: DelayModel, period: float) -> int | None:
    """The lag in publish periods of a constant delay that is a whole number of them, else None."""
    if not isinstance(delay, ConstantDelay):
        return None
    lag = delay.tau / period
    return int(round(lag)) if abs(lag - round(lag)) < 1e-7 else None


SEMANTICS = ("signal", "packet")


@dataclasses.dataclass(frozen=True)
class PacketArrays:
    """A packet network's state as views of its own arrays, for a compiled tick that sends and
    receives in place (:meth:`Network.packet_arrays`; ``S`` message slots, ``E`` channels).

    Attributes:
        content: ``(S, N, 12)`` the states each slot's message carries; stamp: ``(S,)`` its
            message index (-1: empty); arrival: ``(S, E)`` when it reaches each receiver [s]
            (inf: lost); pending: ``(S, E)`` not yet arrived; newest: ``(E,)`` the newest stamp
            each receiver holds (-1: none); held: ``(E, 12)`` that message's sender state;
            senders: ``(E,)``.
        message_every: control ticks between messages; message_period: [s].
        free_at: ``(E,)`` when each channel's queue has sent all it holds [s] (empty: no queues);
            service: a queued message's transmission time [s]; capacity: messages a queue holds.
    """

    content: np.ndarray
    stamp: np.ndarray
    arrival: np.ndarray
    pending: np.ndarray
    newest: np.ndarray
    held: np.ndarray
    senders: np.ndarray
    message_every: int
    message_period: float
    free_at: np.ndarray
    service: float
    capacity: int


class Network:
    """Channels ``senders[e] -> receivers[e]`` with delay and loss models, fed every control tick.

    Two semantics:

    * ``signal`` (the thesis's mathematics, Simulink's variable transport delay): the receiver
      evaluates neighbour j's published history at ``t - tau_ij(t)``, interpolated linearly. A
      continuous signal has no packets to lose, so a loss model requires ``packet``.
    * ``packet``: every ``message_period`` each channel carries a message stamped with its send
      time, arriving at ``t_send + tau_ij(t_send)`` unless the loss model drops it. A receiver
      uses the newest stamp that has arrived and discards older arrivals (reordered).

    Either way the receiver's own state enters the network term at ``t - tau`` (nominal delay) from
    its own memory, which never crosses the network.

    Counters per channel (arrays ``(E,)``): ``sent``, ``delivered`` (arrived), ``dropped`` (lost),
    ``reordered`` (arrived older than what the receiver had, discarded; in ``signal`` semantics: a
    read earlier than the previous one, i.e. ``d tau / dt > 1``), and ``age`` of the newest
    delivered message [s].

    Args:
        receivers, senders: ``(E,)`` agent indices of each directed channel.
        n_agents: N.
        delay: a :class:`DelayModel`.
        period: publish (control) period [s].
        initial_state: ``(N, 12)`` states at ``t = 0`` (one fleet: fleets side by side are separate runs).
        initial_history: ``"hold"`` or ``"zero"`` (module docstring).
        rng: the run's generator; delay and loss models get independent child streams of it.
        loss: a :class:`LossModel` or None.
        semantics: ``"signal"`` or ``"packet"``.
        message_period: packet send period [s], a whole multiple of ``period`` (default: period).
        duration: the run's length [s], or None: caps the history and the packets in flight (a
            delay longer than the run is not refused; nothing arrives during it).
        capacity, channel_rate: a per-channel FIFO queue (packet semantics): a channel transmits
            ``channel_rate`` messages a second [Hz]; a message waits while those ahead of it are
            sent (it then arrives ``tau`` after it leaves: late), and one that finds ``capacity``
            messages queued (the one being sent included) is dropped. Counters ``queued``
            (messages that waited) and ``overflow`` (dropped full; also counted in ``dropped``).
    """

    def __init__(
        self,
        receivers,
        senders,
        n_agents: int,
        delay: DelayModel,
        period: float,
        initial_state: np.ndarray,
        initial_history: str = "hold",
        rng: np.random.Generator | None = None,
        loss: LossModel | None = None,
        semantics: str = "signal",
        message_period: float | None = None,
        duration: float | None = None,
        capacity: int | None = None,
        channel_rate: float | None = None,
    ):
        if initial_history not in INITIAL_HISTORIES:
            raise ConfigError(
                f"network.initial_history = {initial_history!r}: expected one of {', '.join(INITIAL_HISTORIES)}"
            )
        if semantics not in SEMANTICS:
            raise ConfigError(f"network.semantics = {semantics!r}: expected one of {', '.join(SEMANTICS)}")
        if loss is not None and semantics == "signal":
            raise ConfigError("network.loss needs network.semantics = 'packet': a continuous signal has no packets to lose")
        self.period = require_positive("network.period", period, "s")
        self.receivers = np.asarray(receivers, dtype=np.intp)
        self.senders = np.asarray(senders, dtype=np.intp)
        self.n_agents = int(n_agents)
        self.n_channels = self.receivers.size
        self.delay, self.loss, self.semantics = delay, loss, semantics
        self.own_delay = float(delay.nominal)
        delay_rng, loss_rng = (rng if rng is not None else np.random.default_rng(0)).spawn(2)
        self._delays = delay.sampler(self.n_channels, delay_rng)
        self._lost = loss.sampler(self.n_channels, loss_rng) if loss is not None else None
        init = np.asarray(initial_state, dtype=float)
        if init.shape != (self.n_agents, 12):
            raise ConfigError(f"initial_state has shape {init.shape}; expected ({self.n_agents}, 12)")
        seed = init if initial_history == "hold" else np.zeros_like(init)
        self.duration = math.inf if duration is None else require_positive("duration", duration, "s")
        horizon = self.own_delay if semantics == "packet" else max(delay.max_delay, self.own_delay)
        self.history = History(seed, self.period, min(horizon, self.duration))
        self._readers = np.concatenate([np.arange(self.n_agents), self.senders])  # own rows, then channels
        self._times = np.empty(self._readers.size)
        self._lag = _whole_periods(delay, self.period) if semantics == "signal" else None
        self.counters = {k: np.zeros(self.n_channels, dtype=np.int64) for k in ("sent", "delivered", "dropped", "reordered")}
        self.age = np.zeros(self.n_channels)
        self._last_read = np.full(self.n_channels, -np.inf)
        self._up = self._hold = self._extra_lost = None  # set_channels(): faults, range, switching
        e = self.n_channels
        self._chan = np.zeros((3, e), dtype=np.int64)  # up, hold (and a spare row), as the gate's stage reads them
        self._gate = np.zeros(6, dtype=np.int64)  # the gate's flags (stages.GATED ..)
        self._last_nbr, self._last_tan = np.zeros((e, 12)), np.zeros((e, 4))  # each channel's last row carried
        self._spare = np.zeros(e, dtype=np.int64)  # the counters a network without queues or gate does not keep
        self._queue_rate = None
        wait = 0.0
        if capacity is not None or channel_rate is not None:
            wait = self._init_queue(capacity, channel_rate)
        if semantics == "packet":
            self._init_packets(seed, message_period, min(delay.max_delay + wait, self.duration))

    def _init_queue(self, capacity, channel_rate) -> float:
        """Per-channel queues; returns the longest wait a message can have [s]."""
        if self.semantics != "packet":
            raise ConfigError("network.capacity, network.channel_rate: need network.semantics = 'packet' (queues hold packets)")
        if capacity is None or channel_rate is None:
            raise ConfigError("network.capacity, network.channel_rate: give both (a queue of capacity messages, "
                              "emptied at channel_rate messages a second)")
        if isinstance(capacity, bool) or int(capacity) != capacity or capacity < 1:
            raise ConfigError(f"network.capacity = {capacity!r}: expected an integer >= 1 (messages)")
        self._queue_rate = require_positive("network.channel_rate", channel_rate, "Hz")
        self.capacity = int(capacity)
        self._free_at = np.full(self.n_channels, -np.inf)  # when each channel has sent all it holds [s]
        self.counters["queued"] = np.zeros(self.n_channels, dtype=np.int64)
        self.counters["overflow"] = np.zeros(self.n_channels, dtype=np.int64)
        return self.capacity / self._queue_rate

    # -- packets ---------------------------------------------------------------------------------
    def _init_packets(self, seed: np.ndarray, message_period: float | None, max_delay: float) -> None:
        mp = self.period if message_period is None else require_positive("network.message_rate (period)", message_period, "s")
        ratio = mp / self.period
        if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
            raise ConfigError(
                f"network.message_rate = {1 / mp:g} Hz: must divide the control rate {1 / self.period:g} Hz by a whole number"
            )
        self.message_every = int(round(ratio))
        self.message_period = mp
        slots = int(math.ceil(max_delay / mp - 1e-9)) + 2
        flat = seed
        self._content = np.repeat(flat[None], slots, axis=0)  # (S, N, 12) states as sent
        self._stamp = np.full(slots, -1, dtype=np.int64)  # absolute message index held in each slot
        self._arrival = np.full((slots, self.n_channels), np.inf)  # inf: lost or empty
        self._pending = np.zeros((slots, self.n_channels), dtype=bool)
        self._newest = np.full(self.n_channels, -1, dtype=np.int64)  # newest stamp each receiver holds
        self._held = flat[self.senders].copy()  # (E, 12): its content (the initial fill before any)

    def message_draws(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """The draws of a message sent at ``t`` (in send order): ``(E,)`` lost by the loss model,
        and ``(E,)`` the channels' delays [s]."""
        lost = self._lost() if self._lost is not None else np.zeros(self.n_channels, dtype=bool)
        return lost, self._delays(t)

    def packet_arrays(self) -> PacketArrays:
        """Views of the packet state (packet semantics), updated in place by the
        caller from now on; ``age`` is then set by the caller (:attr:`age`)."""
        if self.semantics != "packet":
            raise ValueError("packet_arrays: a packet network only")
        queued = self._queue_rate is not None
        return PacketArrays(self._content, self._stamp, self._arrival, self._pending, self._newest, self._held,
                            self.senders, self.message_every, self.message_period,
                            self._free_at if queued else np.zeros(0), 1.0 / self._queue_rate if queued else 0.0,
                            self.capacity if queued else 0)

    def packet_views(self) -> tuple[tuple, np.ndarray]:
        """The stages' view of the packet state (``P``: :meth:`packet_arrays`, then the ages) and
        figures (``pk``: the PACKET.. entries of :mod:`mjquad.network.stages`), which the stages
        write in place."""
        pa = self.packet_arrays()
        P = (pa.content, pa.stamp, pa.arrival, pa.pending, pa.newest, pa.held, np.asarray(pa.senders, dtype=np.int64),
             pa.free_at, self.age)
        return P, np.array([1.0, pa.message_every, pa.message_period, float(pa.free_at.size > 0), pa.service,
                            pa.capacity])

    def _send(self, t: float, k: int, states: np.ndarray) -> None:
        lost, delay = self.message_draws(t)
        lost = np.asarray(lost, dtype=np.int64)
        if self._up is not None and self._extra_lost is not None:  # radio losses on the channels up count as drops
            lost = lost | (self._extra_lost & self._up)
        c, spare = self.counters, self._spare
        P, pk = self.packet_views()
        stages.form(stages.send_rows)(np.ascontiguousarray(states, dtype=float), int(k), float(t), P, pk,
                                      np.asarray(delay, dtype=float), lost, c["sent"], c["dropped"],
                                      c.get("queued", spare), c.get("overflow", spare), self._up is not None,
                                      self._chan.ravel(), c.get("blocked", spare))

    def _receive(self, t: float) -> np.ndarray:
        n, e = self.n_agents, self.n_channels
        rows, targ, tangents = np.empty((n + e, 12)), np.empty((2, n + e)), np.empty((4, n + e))
        P, pk = self.packet_views()
        stages.form(stages.receive_rows)(float(t), P, pk, self.counters["delivered"], self.counters["reordered"], n,
                                         rows, targ, tangents, self._up is not None, self._chan.ravel(),
                                         self.counters.get("blocked", self._spare))
        return rows[n:]

    # -- public ----------------------------------------------------------------------------------
    def publish(self, t: float, states: np.ndarray) -> None:
        """Every agent broadcasts ``states`` (N, 12) at time ``t`` (a multiple of the period)."""
        k = int(round(t / self.period))
        states = np.asarray(states, dtype=float)
        self.history.write(k, states)
        if self.semantics == "packet":
            if k % self.message_every == 0:
                self._send(t, k, states)
        else:
            self.counters["sent"] += 1

    def deliver(self, t: float) -> Delivery:
        """Own states at ``t - tau`` and, per channel, what the receiver has of its sender."""
        if self.semantics == "packet":
            own = self.history.read(np.full(self.n_agents, t - self.own_delay), self._readers[: self.n_agents])
            nbr = self._receive(t)
            return self._gated(Delivery(np.concatenate([own, nbr], axis=-2), self.n_agents, self.age.copy()))
        d = self._delays(t)
        if self._up is None:  # a gated signal's are the gate's (those up)
            self.counters["delivered"] += 1
        self.age = d
        if self._lag is not None:  # a constant delay of whole periods: one indexed read, no interpolation
            return self._gated(Delivery(self.history.sample(int(round(t / self.period)) - self._lag, self._readers), self.n_agents, d))
        self._times[: self.n_agents] = t - self.own_delay
        self._times[self.n_agents :] = t - d
        stages.form(stages.count_reads)(self._times, self.n_agents, self._last_read, self.counters["reordered"])
        return self._gated(Delivery(self.history.read(self._times, self._readers), self.n_agents, d))

    # -- channel masks (mjquad.network.faults.Gate) ----------------------------------------------
    def set_channels(self, up: np.ndarray, hold: np.ndarray, lost: np.ndarray | None = None,
                     keep_last: bool = True) -> None:
        """From now on only the channels ``up`` (E,) carry messages; a silent channel shows its
        receiver's own delayed state (its graph term vanishes: the edge leaves the graph) unless
        ``hold`` (E,), where it shows the last message it carried (stale). ``lost`` (E,): this
        tick's extra message losses (packet semantics: radio path loss). ``keep_last``: track
        the last message of each channel (needed only where a channel may hold). Counter
        ``blocked``: messages a silent channel did not carry. The same ``up`` and ``hold``
        objects as last time cost nothing (the gate hands them on unchanged)."""
        self._extra_lost = lost
        if up is self._up and hold is self._hold:
            return
        if self._up is None:
            self.counters["blocked"] = np.zeros(self.n_channels, dtype=np.int64)
            self._gate[stages.GATED], self._gate[stages.FIRST] = 1, 1  # the first gated delivery keeps every row
        self._up, self._hold = np.asarray(up, dtype=bool), np.asarray(hold, dtype=bool)
        self._chan[0], self._chan[1] = self._up, self._hold
        self._gate[stages.KEEP], self._gate[stages.ALL_UP] = int(keep_last), int(self._up.all())

    def _gated(self, d: Delivery) -> Delivery:
        """``d`` with the silent channels' rows replaced (own state, or the last one carried), in
        place (:func:`mjquad.network.stages.gate_rows`): every delivery's stacked array is a fresh one."""
        if self._up is None:
            return d
        tangents = np.zeros((4, d.stacked.shape[0]))  # the rows' tangents: the compiled tick's, unused here
        stages.form(stages.gate_rows)(self.n_agents, self.receivers, self._gate, self._chan.ravel(),
                                      self.counters["blocked"], self.counters["delivered"], d.stacked, tangents,
                                      self._last_nbr, self._last_tan, self.semantics == "signal")
        return d

    @property
    def sent(self) -> np.ndarray:
        return self.counters["sent"]

    @property
    def readers(self) -> np.ndarray:
        """(N + E,) the agent whose state each delivered row holds: own rows 0..N-1, then each channel's sender."""
        return self._readers

    @property
    def lag(self) -> int | None:
        """A constant delay of whole control periods (signal semantics), else None (interpolated reads)."""
        return self._lag

    def delays_at(self, t: float) -> np.ndarray:
        """(E,) the channels' delays [s] at time ``t`` (the delay model's sampler: call it in time order)."""
        return self._delays(t)

    @property
    def delay_block(self):
        """The sampler's vectorised form ``block(times, out)`` (same draws, same order), or None."""
        return getattr(self._delays, "block", None)

    def bind(self, counters: dict, last_read: np.ndarray) -> None:
        """Keep ``counters`` (name -> (E,) int array) and the channels' last-read times ``(E,)``
        in the given arrays from now on (a compiled tick's workspace): their values are copied in."""
        for name, arr in counters.items():
            arr[:] = self.counters[name]
            self.counters[name] = arr
        last_read[:] = self._last_read
        self._last_read = last_read

    def channel_report(self) -> dict:
        """Per-channel arrays for the result: receivers, senders, counters and final age [s]."""
        return {"receivers": self.receivers, "senders": self.senders, **{k: v.copy() for k, v in self.counters.items()},
                "age": self.age.copy()}
