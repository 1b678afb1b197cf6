"""The network's stages, written once in loop form over one fleet's rows.

The compiled tick (:mod:`mjquad.sim.kernel`) compiles these functions; :class:`mjquad.network.layer.Network`
and :class:`~mjquad.network.layer.History` called from Python (a safety filter's beacons, the
network's own tests) call the same ones through :func:`form`, which hands back the kernel's
compiled form once the kernel has registered it in :data:`mjquad.core.compiled.COMPILED`, else the function as
written. Loops, ``math`` and array indexing only. Never imports mujoco.

A packet network's arrays ``P`` (:class:`mjquad.network.layer.PacketArrays`, then its ages):
``(content (S, N, 12), stamp (S,), arrival (S, E), pending (S, E), newest (E,), held (E, 12),
senders (E,), free_at (E,) or empty: no queues, age (E,))``; its figures ``pk`` (6,), indexed by
the constants below.
"""

from __future__ import annotations

import math

import numpy as np

from mjquad.core.compiled import form  # noqa: F401  (the classes call stages.form)

# pk: packets on, control ticks a message, the message period [s], queues on, a queued message's
# transmission time [s], a queue's capacity
PACKET, EVERY, MPERIOD, QUEUED, SERVICE, CAPACITY = range(6)
# a gate's flags (the tick's gatecfg): gated, the next tick due, radio, keep last, first tick, all up
GATED, NEXT, RANGED, KEEP, FIRST, ALL_UP = range(6)


def read_rows(hist, initial, readers, times, period, latest, stacked):
    """History.read: the states of agents ``readers`` (R,) at ``times`` (R,) [s] into ``stacked``
    (R, 12), linearly interpolated between the published samples of the ring ``hist`` (H, N, 12)
    (sample k in slot k mod H; ``initial`` (N, 12) before the first), a time within 1e-7 periods
    of a sample snapped to it. Returns True, reading nothing, where a time lies past the newest
    sample ``latest``. (The places are computed twice, a check pass then the reads: the same
    numbers, rather than kept in arrays allocated a tick.)"""
    size, m = hist.shape[0], readers.size
    any_frac = False
    for sweep in range(2):
        for r in range(m):
            pr = times[r] / period
            snapped = np.rint(pr)
            if abs(pr - snapped) < 1e-7:
                pr = snapped
            k0 = int(math.floor(pr))
            p = pr - k0
            if sweep == 0:
                if k0 > latest:
                    return True
                any_frac = any_frac or p != 0.0
                continue
            a, k1 = readers[r], min(k0 + 1, latest)
            r0, r1 = k0 % size, k1 % size  # used only where k0, k1 >= 0 (else the initial fill)
            for j in range(12):
                v = hist[r0, a, j] if k0 >= 0 else initial[a, j]
                if any_frac:
                    w = hist[r1, a, j] if k1 >= 0 else initial[a, j]
                    v = v + p * (w - v)
                stacked[r, j] = v
    return False


def count_reads(times, n, last_read, reordered):
    """A signal's ``reordered`` counter (E,): channel c's read earlier than its last
    (``d tau / dt > 1``); ``times`` (N + E,): the reads' times, own rows first (only the N own
    rows: none counted); ``last_read`` (E,) updated."""
    for c in range(times.size - n):
        if times[n + c] < last_read[c]:
            reordered[c] += 1
        last_read[c] = times[n + c]


def send_rows(s, k, t, P, pk, d, lost, sent, dropped, queued, overflow, gated, chan, blocked):
    """Network._send of message ``k // every`` (its states ``s`` (N, 12)), ``lost`` (E,) by the loss
    model and delays ``d`` (E,) [s]; a full queue drops, a queued message waits. ``gated``: a
    silent channel (``chan[c]`` 0) carries nothing, counted ``blocked``, not dropped."""
    content, stamp, arrival, pending, newest, held, senders, free_at, age = P
    m = k // int(pk[EVERY])
    slot = m % stamp.size
    for i in range(s.shape[0]):
        for j in range(12):
            content[slot, i, j] = s[i, j]
    stamp[slot] = m
    for c in range(senders.size):
        gone, a = lost[c] != 0, t + d[c]
        up = not gated or chan[c] != 0
        if not up:
            blocked[c] += 1
            gone = True
        if pk[QUEUED] != 0.0:  # the channel's FIFO queue
            service = pk[SERVICE]
            ahead = math.ceil(max(free_at[c] - t, 0.0) / service - 1e-9)
            full = (not gone) and ahead >= pk[CAPACITY]
            start = max(free_at[c], t)
            if not gone and not full:
                free_at[c] = start + service
                if start - t > 1e-12:
                    queued[c] += 1
            if full:
                overflow[c] += 1
            a = a + (start - t)
            gone = gone or full
        arrival[slot, c] = math.inf if gone else a
        pending[slot, c] = not gone
        sent[c] += 1
        if gone and up:
            dropped[c] += 1


def receive_rows(t, P, pk, delivered, reordered, n, stacked, targ, tan_stacked, gated, chan, blocked):
    """Network._receive at ``t``: each receiver keeps the newest stamp arrived (older arrivals
    counted as reordered); its sender state goes into row ``n + c`` of ``stacked`` with its angles
    (``targ`` (2, N + E)) and their cosines (rows 2 and 3 of ``tan_stacked``); the messages' ages
    [s]. ``gated``: the messages in flight on a silent channel are lost with it (counted ``blocked``)."""
    content, stamp, arrival, pending, newest, held, senders, free_at, age = P
    size = stamp.size
    for c in range(senders.size):
        if gated and chan[c] == 0:
            for sl in range(size):
                if pending[sl, c]:
                    pending[sl, c] = False
                    blocked[c] += 1
        best = -1
        for sl in range(size):
            if pending[sl, c] and arrival[sl, c] <= t + 1e-9:
                pending[sl, c] = False
                delivered[c] += 1
                if stamp[sl] < newest[c]:
                    reordered[c] += 1
                best = max(best, stamp[sl])
        if best > newest[c]:
            sl = best % size
            for j in range(12):
                held[c, j] = content[sl, senders[c], j]
            newest[c] = best
        age[c] = t - (newest[c] * pk[MPERIOD] if newest[c] >= 0 else 0.0)
        for j in range(12):
            stacked[n + c, j] = held[c, j]
        targ[0, n + c], targ[1, n + c] = held[c, 3], held[c, 4]
        tan_stacked[2, n + c], tan_stacked[3, n + c] = math.cos(held[c, 3]), math.cos(held[c, 4])


def gate_rows(n, receivers, cfg, chan, blocked, delivered, stacked, tan_stacked, last, last_tan, signal):
    """Network._gated on the delivered rows (N + E, 12) and their tangents (4, N + E), with the
    ``delivered`` and ``blocked`` counters of a ``signal`` (a packet network's are its sends' and
    receipts'): a silent channel (``chan[c]`` 0: up, ``chan[E + c]``: hold; flat (3, E)) shows its
    receiver's own delayed row, or with hold the last row it carried (``last`` (E, 12),
    ``last_tan`` (E, 4)), kept where ``cfg[KEEP]``; ``cfg``: the gate's flags (the constants above)."""
    e = receivers.size
    keep, all_up = cfg[KEEP] != 0, cfg[ALL_UP] != 0
    for c in range(e if signal else 0):
        delivered[c] += chan[c]
        if not all_up and chan[c] == 0:
            blocked[c] += 1
    first = keep and cfg[FIRST] != 0  # the first gated tick: every channel's row is its last
    cfg[FIRST] = 0 if keep else cfg[FIRST]
    for c in range(e):
        r = n + c
        if chan[c] != 0 or first:
            if keep:
                for j in range(12):
                    last[c, j] = stacked[r, j]
                for j in range(4):
                    last_tan[c, j] = tan_stacked[j, r]
            if chan[c] != 0:
                continue
        if chan[e + c] != 0:
            for j in range(12):
                stacked[r, j] = last[c, j]
            for j in range(4):
                tan_stacked[j, r] = last_tan[c, j]
        else:
            a = receivers[c]
            for j in range(12):
                stacked[r, j] = stacked[a, j]
            for j in range(4):
                tan_stacked[j, r] = tan_stacked[j, a]
