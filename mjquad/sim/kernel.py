"""The fused control tick: state extraction, publish, delivery, the thesis law, the torque map and
the command write (site motors, xfrc_applied, or rotors through the mixer with its box, policy
and spin-up/down lag), compiled with numba, for every run: MuJoCo's plant in place, any other
plant driven through the Plant protocol from Python each tick (:func:`stepped_arrays`), the
kernel's own law (:class:`~mjquad.control.thesis.ThesisController`,
``signal`` or ``packet`` semantics (packets with losses and channel queues: :func:`packet_send`,
:func:`packet_receive` on the network's own arrays, :meth:`Network.packet_arrays`), a physical or
virtual leader, either ``derivative_source``, N >= 2), with formation offsets in the world
frame, turning with a physical leader's delivered heading (:func:`turn_offsets`) or with a virtual
leader (their rows from Python, a chunk ahead), the flight stacks, the law's options, the safety filter
(Python updates its correction between chunks, at its update ticks) and the separation and contact monitors (:func:`watch`: the separation each tick in the
monitor's own array; the chunk stops for Python's contact monitor at the ticks where the fleet's
contact sensor finds a contact, or one was open), the channel gate of a signal network (faults,
radio range and shadowing, switching graphs: Python updates the gate at the ticks it can change, the kernel
applies its masks and cuts: :func:`gate_rows`, :func:`cut_wrench`, :func:`cut_rotors`) and
sensing (:func:`sense`: the law and the network fly the sensors' samples, the record keeps the
true state; :func:`freeze`), the position observer (:func:`estimate`, :func:`advance`), wind
and aerodynamics (:func:`aero_wrench` onto the free joints; the wind's rows from Python, a chunk
ahead).

Why: a tick in numpy was about 150 small calls (about 140 us for 4 vehicles, 7x bare ``mj_step``).
Here a tick is one compiled call from the free joints to the command (:func:`k_run`, a one-tick
chunk); in chunks, none from Python at all.

Whole chunks of ticks, one record tick to the next, run in one compiled call (:func:`k_run`,
:meth:`FusedTick.run_chunks`): MuJoCo's C ``mj_step`` is called from the compiled code (the
bindings' ``_address`` of the model and data) through :mod:`mjquad.sim.guard`, so an ``mju_error``
stops the run with status ``failed`` instead of ending the process. Python runs once a chunk: the delay sampler (tick
by tick, in order), the record, the progress bar. Ticked from Python (a watched run, a learning
environment, no compiled chunks), a tick is a one-tick chunk of the same code. A controller stage
the kernel does not compile (:func:`python_stage`: a user's controller) is called from Python
between the halves of :func:`k_run` (a one-tick chunk that stops before it, then one from the
command write on), each tick.

Floats: numba's math (libm's atan2, asin, tan, sin, cos) and sums in their written order; nothing
of numpy's SIMD loops or a BLAS is emulated. The same code run as Python (``MJQUAD_NO_COMPILE=1``)
agrees to rounding (tests/test_kernel.py: relative 1e-9 over seconds of flight); the same run on
the same machine gives the same bits.
The tangents and cosines of delayed rows are those computed when the row was published (kept
beside the history): a delayed state is a published state, so they are the same numbers; an
interpolated delivery computes them afresh.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import os

import mujoco
import numpy as np

try:
    import numba
    from llvmlite import ir
    from numba.core import types
    from numba.core import cgutils
    from numba.core import errors as numba_errors
    from numba.core.imputils import impl_ret_borrowed
    from numba.extending import intrinsic
    from numba.np.arrayobj import make_array, populate_array
    from numba.typed import List
except ImportError as exc:  # numba missing, or built against another numpy: this code runs as Python
    numba, NUMBA_MISSING = None, exc
else:
    NUMBA_MISSING = None

from mjquad.control import flight
from mjquad.control.flight import GeometricStack, PidStack, StackController
from mjquad.control import observer as position_observer
from mjquad.control import options as law_options
from mjquad.control import stages
from mjquad.control.mixer import AT_LIMIT_RTOL
from mjquad.control.protocol import Wrench
from mjquad.control.safety import SafetyFilter, cbf_correction
from mjquad.core import compiled as stage_forms
from mjquad.core.errors import ConfigError, StageFailure
from mjquad.control.thesis import ThesisController
from mjquad.network import faults
from mjquad.network import stages as net_stages
from mjquad.network.layer import Delivery
from mjquad.sim import guard
from mjquad.vehicles import sensors as sensors_mod
from mjquad.vehicles import wind as wind_mod
from mjquad.vehicles.aero import DOWNWASH_RANGE

_DOWNWASH_RANGE2 = DOWNWASH_RANGE ** 2

NO_COMPILE_ENV = "MJQUAD_NO_COMPILE"

# One switch runs this module's code as plain Python, for debugging (pdb, prints): the environment
# variable MJQUAD_NO_COMPILE=1, set by the CLI's --no-compile; read when the module is imported.
# Without numba the same code runs as Python too (mjquad.sim.loop says so on stderr, once).
COMPILED = numba is not None and os.environ.get(NO_COMPILE_ENV, "0") in ("", "0")


def _njit(**options):
    """numba.njit(**options), or the function itself when not COMPILED."""
    return numba.njit(**options) if COMPILED else (lambda fn: fn)


# the safety filter's arithmetic (control/safety.py), compiled; the filter calls it between chunks
cbf = _njit(cache=True)(cbf_correction)
# a geometric flight stack's arithmetic and its onboard reference (control/flight.py), compiled
geometric_update = _njit(cache=True)(flight.geometric_update)
pid_update = _njit(cache=True)(flight.pid_update)  # the firmware's PID cascade's
# radio shadowing's loss probabilities (network/faults.py), compiled
loss_probabilities = _njit(cache=True)(faults.loss_probabilities)
reference_advance = _njit(cache=True)(flight.reference_advance)
reference_demand = _njit(cache=True)(flight.reference_demand)
# the thesis law's options (control/options.py: station-keeping, integral action, observers), compiled
terms_step = _njit(cache=True)(law_options.terms_step)
# the sensors (vehicles/sensors.py) and the position observer (control/observer.py), compiled
sense = _njit(cache=True)(sensors_mod.sense_rows)
freeze = _njit(cache=True)(faults.freeze_rows)  # frozen sensors (network/faults.py Gate.sensed)
estimate = _njit(cache=True)(position_observer.estimate_rows)
advance = _njit(cache=True)(position_observer.advance_rows)


def _stages(*fns):
    """The loop-form stages ``fns`` compiled, and registered in :data:`mjquad.core.compiled.COMPILED`
    (where the classes that call them from Python find them: ``form``)."""
    out = tuple(_njit(cache=True)(fn) for fn in fns)
    if COMPILED:
        stage_forms.COMPILED.update({stage_forms.key(fn): c for fn, c in zip(fns, out)})
    return out


# the network's stages (network/stages.py), the wind's and the thesis law's (control/stages.py)
read_rows, count_reads, packet_send, packet_receive, gate_rows = _stages(
    net_stages.read_rows, net_stages.count_reads, net_stages.send_rows, net_stages.receive_rows,
    net_stages.gate_rows)
(gust_rows,) = _stages(wind_mod.gust_rows)  # the wind's recursion (vehicles/wind.py), called by Python a chunk ahead
chain_rows, graph_sum, virtual_inputs, inverse, torques, setpoints = _stages(
    stages.chain_rows, stages.graph_rows, stages.virtual_rows, stages.inverse_rows, stages.torque_rows,
    stages.setpoint_rows)
_PACKET, _EVERY, _MPERIOD, _QUEUED, _SERVICE, _CAPACITY = (net_stages.PACKET, net_stages.EVERY, net_stages.MPERIOD,
                                                           net_stages.QUEUED, net_stages.SERVICE, net_stages.CAPACITY)

# what numba raises when it cannot type or lower a function
COMPILE_ERRORS = (numba_errors.NumbaError,) if numba is not None else ()

_OK, _NON_FINITE, _TILT, _AHEAD = 0, 1, 2, 3
STATE_COLUMNS = 12  # a plant stepped from Python hands the tick its (N, 12) thesis state as qpos
REASONS = {_NON_FINITE: "non-finite state", _TILT: "roll or pitch beyond 85 deg"}


if COMPILED:
    @intrinsic
    def _guarded(typingctx, fn, model, data, n, ctx):
        """``fn(model, data, n, ctx)``: :func:`mjquad.sim.guard.guarded_step` at address ``fn`` (all
        integers), returning its code (0, or 1 on an mju_error)."""

        def codegen(context, builder, signature, llargs):
            ptr, i64 = ir.IntType(8).as_pointer(), ir.IntType(64)
            f = builder.inttoptr(llargs[0], ir.FunctionType(ir.IntType(32), [ptr, ptr, i64, ptr]).as_pointer())
            m, d, count, c = llargs[1:]
            code = builder.call(f, [builder.inttoptr(m, ptr), builder.inttoptr(d, ptr), count, builder.inttoptr(c, ptr)])
            return builder.sext(code, i64)

        return types.int64(fn, model, data, n, ctx), codegen


@_njit(cache=True)
def angles(qpos, ang, tanc):
    """quat_to_euler of the free joints: ``ang`` = [psi (N), phi (N), theta (N)] (the arcsine's
    argument clipped to [-1, 1]), ``tanc`` = [tan phi, tan theta]."""
    n = qpos.shape[0]
    for i in range(n):
        w, x, y, z = qpos[i, 3], qpos[i, 4], qpos[i, 5], qpos[i, 6]
        ang[n + i] = math.atan2(2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y))
        ang[i] = math.atan2(2.0 * (x * y + w * z), 1.0 - 2.0 * (y * y + z * z))
        a = 2.0 * (w * y - x * z)
        ang[2 * n + i] = math.asin(min(max(a, -1.0), 1.0)) if a == a else a  # NaN passes through
    for i in range(2 * n):
        tanc[i] = math.tan(ang[n + i])


@_njit(cache=True)
def _diverging(s, grounded, max_tilt):
    """The tick's divergence code from the (N, 12) state ``s``, of the agents whose motors run
    (``grounded[n + i]`` != 0: agent i's failed at the previous tick; it may tumble)."""
    n = s.shape[0]
    total = 0.0
    tilt = 0.0
    for i in range(n):
        if grounded[n + i] != 0:
            continue
        for j in range(12):
            total += s[i, j]
        tilt = max(tilt, abs(s[i, 3]), abs(s[i, 4]))
    if not math.isfinite(total):
        return _NON_FINITE
    if tilt > max_tilt:
        return _TILT
    return _OK


@_njit(cache=True)
def assemble(qpos, qvel, ang, tanc, s, nu, trig, max_tilt, grounded):
    """The (N, 12) thesis state from the free joints and the angles ``ang`` = [psi, phi, theta]
    (N each) with ``tanc`` = [tan phi, tan theta]; ``trig`` = [cos phi, sin phi, cos theta,
    sin theta] (libm's, computed once a tick for the law); a divergence code (:func:`_diverging`)."""
    n = qpos.shape[0]
    for i in range(n):
        phi, theta, psi = ang[n + i], ang[2 * n + i], ang[i]
        for j in range(3):
            s[i, j] = qpos[i, j]
            s[i, 6 + j] = qvel[i, j]
            nu[i, j] = qvel[i, 3 + j]
        s[i, 3], s[i, 4], s[i, 5] = phi, theta, psi
        cp, sp, ct = math.cos(phi), math.sin(phi), math.cos(theta)
        trig[0, i], trig[1, i], trig[2, i], trig[3, i] = cp, sp, ct, math.sin(theta)
        p, q, r = nu[i, 0], nu[i, 1], nu[i, 2]
        a = sp * q + cp * r
        s[i, 9] = p + tanc[n + i] * a
        s[i, 10] = cp * q - sp * r
        s[i, 11] = a / ct
    return _diverging(s, grounded, max_tilt)


@_njit(cache=True)
def assemble_state(x, rates, ang, tanc, s, nu, trig, max_tilt, grounded):
    """A plant stepped from Python (:func:`stepped_arrays`): its (N, 12) thesis state ``x`` and body
    rates ``rates`` (N, 3) as the tick's state, with ``ang``, ``tanc`` and ``trig`` as
    :func:`angles` and :func:`assemble` make them; a divergence code, as assemble's."""
    n = x.shape[0]
    for i in range(n):
        for j in range(12):
            s[i, j] = x[i, j]
        for j in range(3):
            nu[i, j] = rates[i, j]
        phi, theta = x[i, 3], x[i, 4]
        ang[i], ang[n + i], ang[2 * n + i] = x[i, 5], phi, theta
        tanc[i], tanc[n + i] = math.tan(phi), math.tan(theta)
        trig[0, i], trig[1, i], trig[2, i], trig[3, i] = math.cos(phi), math.sin(phi), math.cos(theta), math.sin(theta)
    return _diverging(s, grounded, max_tilt)


@_njit(cache=True)
def publish_sample(s, tanc, trig, hist, hist_tan, slot, k_src, initial, initial_tan, readers, stacked, tan_stacked):
    """Write state, tangents and cosines [tan phi, tan theta, cos phi, cos theta] into history
    slot ``slot``; deliver published sample ``k_src`` (the initial fill when negative) of
    ``readers`` (a constant delay of whole periods) with its tangents and cosines."""
    n = s.shape[0]
    for i in range(n):
        for j in range(12):
            hist[slot, i, j] = s[i, j]
        hist_tan[slot, 0, i] = tanc[i]
        hist_tan[slot, 1, i] = tanc[n + i]
        hist_tan[slot, 2, i] = trig[0, i]
        hist_tan[slot, 3, i] = trig[2, i]
    size = hist.shape[0]
    for r in range(readers.size):
        a = readers[r]
        if k_src >= 0:
            src = k_src % size
            for j in range(12):
                stacked[r, j] = hist[src, a, j]
            for j in range(4):
                tan_stacked[j, r] = hist_tan[src, j, a]
        else:
            for j in range(12):
                stacked[r, j] = initial[a, j]
            for j in range(4):
                tan_stacked[j, r] = initial_tan[j, a]


@_njit(cache=True, inline="always")
def publish_interpolate(s, k, hist, initial, readers, times, period, last_read, reordered, stacked, targ, tan_stacked):
    """Write state into slot k; History.read of ``readers`` at ``times`` (:func:`read_rows`); the
    reordered count; ``targ`` = [phi, theta] of the delivered rows (for their tangents), their
    cosines into rows 2 and 3 of ``tan_stacked``; a code (_AHEAD)."""
    n = s.shape[0]
    slot = k % hist.shape[0]
    for i in range(n):
        for j in range(12):
            hist[slot, i, j] = s[i, j]
    count_reads(times, n, last_read, reordered)
    if read_rows(hist, initial, readers, times, period, k, stacked):
        return _AHEAD
    for r in range(readers.size):
        targ[0, r], targ[1, r] = stacked[r, 3], stacked[r, 4]
        tan_stacked[2, r], tan_stacked[3, r] = math.cos(stacked[r, 3]), math.cos(stacked[r, 4])
    return _OK


# ------------------------------------------------------------------ aerodynamics and wind
# the aero table (F "aero"): flags, constants, the (4, 18) H-force maps, rotor hubs, A^-1
_AB, _AR, _AG, _AD, _AINV_KT, _AFLOOR, _ARAD, _AC1R2, _AC2, _AC3, _ADZMIN, _AHOLD, _ASRC = range(13)
_ANEGCD, _AMS, _AHUB, _ARZ, _AAINV = 13, 16, 88, 100, 112
AERO_SIZE = 128  # + the (N,) weights after it: see aero_table


def aero_table(aero, hold: int, source: int, inverse) -> np.ndarray:
    """The kernel's constants of a :class:`mjquad.vehicles.aero.Aerodynamics` (its public view,
    :meth:`Aerodynamics.constants`); ``source``: where the rotor thrusts come from (0: the lag's
    state, 1: the rotor commands, 2: the exact rotor image of the commanded wrench, 3: that of the
    site motors' clipped commands); ``inverse``: A^-1 (4, 4) for sources 2 and 3."""
    c = aero.constants()
    t = np.zeros(AERO_SIZE + c["weight"].size)
    t[_AB], t[_AR], t[_AG], t[_AD] = c["body"], c["rotor"], c["ground"], c["down"]
    t[_AINV_KT], t[_AFLOOR], t[_ARAD], t[_AC1R2] = c["inv_kT"], c["floor"], c["radius"], c["c1r2"]
    t[_AC2], t[_AC3], t[_ADZMIN], t[_AHOLD], t[_ASRC] = c["c2"], c["c3"], c["dz_min"], hold, source
    t[_ANEGCD:_ANEGCD + 3] = c["neg_cd"]
    t[_AMS:_AMS + 72] = c["Ms"].ravel()
    t[_AHUB:_AHUB + 12] = c["hubs"].ravel()
    t[_ARZ:_ARZ + 12] = c["rz"].ravel()
    if inverse is not None:
        t[_AAINV:_AAINV + 16] = np.asarray(inverse, dtype=float).ravel()
    t[AERO_SIZE:] = c["weight"]
    return t


@_njit(cache=True)
def aero_wrench(k, s, xmat, wind, thrust_src, act, ctrl, lag_act, crange, tab, held, qfrc):
    """Aerodynamics.joint_wrench of tick k onto the free joints (``qfrc`` (N, 6): world force,
    body torque, as MujocoPlant.apply_joint_wrench) from the true state ``s``, the vehicles'
    ``xmat`` rows (N, 9), the tick's ``wind`` (N, 3) and the rotor thrusts; ``held`` (N, 5): each
    rotor's ground-effect gain and the downwash force, re-evaluated every ``tab[_AHOLD]`` ticks.
    Returns the first agent whose wrench is not finite, or -1."""
    n = s.shape[0]
    body, rotor, ground, down = tab[_AB] != 0.0, tab[_AR] != 0.0, tab[_AG] != 0.0, tab[_AD] != 0.0
    refresh = k % int(tab[_AHOLD]) == 0
    if down and refresh:
        _downwash(s, tab, held)
    th, m = np.empty(4), np.empty(18)  # one allocation each a tick, not a vehicle
    for i in range(n):
        R = xmat[i]
        va0, va1, va2 = s[i, 6] - wind[i, 0], s[i, 7] - wind[i, 1], s[i, 8] - wind[i, 2]
        b0 = va0 * R[0] + va1 * R[3] + va2 * R[6]  # R^T v_air
        b1 = va0 * R[1] + va1 * R[4] + va2 * R[7]
        b2 = va0 * R[2] + va1 * R[5] + va2 * R[8]
        f0 = f1 = f2 = t0 = t1 = t2 = 0.0
        if body:
            sp = math.sqrt(b0 * b0 + b1 * b1 + b2 * b2)
            f0, f1, f2 = sp * tab[_ANEGCD] * b0, sp * tab[_ANEGCD + 1] * b1, sp * tab[_ANEGCD + 2] * b2
        if rotor or ground:
            _thrusts(i, thrust_src, act, ctrl, lag_act, crange, tab, th)
        if rotor:
            m[:] = 0.0
            for r in range(4):
                w = math.sqrt(max(th[r], 0.0) * tab[_AINV_KT])
                for j in range(18):
                    m[j] += w * tab[_AMS + 18 * r + j]
            f0 += m[0] * b0 + m[1] * b1 + m[2] * b2
            f1 += m[3] * b0 + m[4] * b1 + m[5] * b2
            f2 += m[6] * b0 + m[7] * b1 + m[8] * b2
            t0, t1, t2 = m[9] * b0 + m[10] * b1 + m[11] * b2, m[12] * b0 + m[13] * b1 + m[14] * b2, \
                m[15] * b0 + m[16] * b1 + m[17] * b2
        if ground:
            if refresh:
                _ground_gain(i, s, R, tab, held)
            g0 = g1 = g2 = 0.0
            for r in range(4):
                x = th[r] * held[i, r]
                g0 += x * tab[_ARZ + 3 * r]
                g1 += x * tab[_ARZ + 3 * r + 1]
                g2 += x * tab[_ARZ + 3 * r + 2]
            t0, t1, f2 = t0 + g0, t1 + g1, f2 + g2
        qfrc[i, 0] = R[0] * f0 + R[1] * f1 + R[2] * f2
        qfrc[i, 1] = R[3] * f0 + R[4] * f1 + R[5] * f2
        qfrc[i, 2] = R[6] * f0 + R[7] * f1 + R[8] * f2
        if down:
            qfrc[i, 2] += held[i, 4]
        qfrc[i, 3], qfrc[i, 4], qfrc[i, 5] = t0, t1, t2
    for i in range(n):
        if not math.isfinite(qfrc[i, 0] + qfrc[i, 1] + qfrc[i, 2] + qfrc[i, 3] + qfrc[i, 4] + qfrc[i, 5]):
            return i
    return -1


@_njit(cache=True)
def _thrusts(i, src, act, ctrl, lag_act, crange, tab, th):
    """MujocoPlant.rotor_thrusts of vehicle i: the lag's state, the commands, or the rotor image
    of the wrench (the site motors' clipped to their ranges)."""
    if src == 0:
        for r in range(4):
            th[r] = lag_act[4 * i + r]
    elif src == 1:
        for r in range(4):
            th[r] = ctrl[i, r]
    else:
        w0, w1, w2, w3 = act[i, 0], act[i, 1], act[i, 2], act[i, 3]
        if src == 3:
            w0 = min(max(w0, crange[i, 0]), crange[i, 1])
            w1 = min(max(w1, crange[i, 2]), crange[i, 3])
            w2 = min(max(w2, crange[i, 4]), crange[i, 5])
            w3 = min(max(w3, crange[i, 6]), crange[i, 7])
        for r in range(4):
            j = _AAINV + 4 * r
            th[r] = tab[j] * w0 + tab[j + 1] * w1 + tab[j + 2] * w2 + tab[j + 3] * w3


@_njit(cache=True)
def _ground_gain(i, s, R, tab, held):
    """Aerodynamics.ground_gain of vehicle i into ``held[i, 0:4]``."""
    rad = tab[_ARAD]
    for r in range(4):
        j = _AHUB + 3 * r
        hub_z = s[i, 2] + (R[6] * tab[j] + R[7] * tab[j + 1] + R[8] * tab[j + 2])
        h = max(hub_z - tab[_AFLOOR], 0.5 * rad)
        q = (rad / (4.0 * h)) ** 2
        held[i, r] = q / (1.0 - q)


@_njit(cache=True)
def _downwash(s, tab, held):
    """Aerodynamics.downwash into ``held[:, 4]``: the wakes of the vehicles above each one."""
    n = s.shape[0]
    c2, c3, dz_min, c1r2 = tab[_AC2], tab[_AC3], tab[_ADZMIN], tab[_AC1R2]
    for i in range(n):
        total = 0.0
        for j in range(n):
            dz = s[j, 2] - s[i, 2]
            dx, dy = s[j, 0] - s[i, 0], s[j, 1] - s[i, 1]
            dxy2 = dx * dx + dy * dy
            if not (dz > 0.0 and dxy2 < _DOWNWASH_RANGE2):
                continue
            dz = max(dz, dz_min)
            beta = c2 * dz + c3
            f = c1r2 / (dz * dz) * math.exp(-0.5 * dxy2 / (beta * beta))
            total += min(f, tab[AERO_SIZE + j])
        held[i, 4] = -total


@_njit(cache=True)
def radio_changed(qpos, receivers, senders, chan, radio):
    """Whether radio range (``radio[0]`` [m]) changes any channel's mask: up = base and in range."""
    e = receivers.size
    for c in range(e):
        a, b = receivers[c], senders[c]
        d0, d1, d2 = qpos[a, 0] - qpos[b, 0], qpos[a, 1] - qpos[b, 1], qpos[a, 2] - qpos[b, 2]
        up = chan[2 * e + c] != 0 and math.sqrt(d0 * d0 + d1 * d1 + d2 * d2) <= radio[0]
        if up != (chan[c] != 0):
            return True
    return False


@_njit(cache=True)
def cut_wrench(act, grounded):
    """The loop's _cut: a failed vehicle's commands zero (``grounded[i]`` == 2: its motors failed;
    1: a single rotor stopped, :func:`cut_rotors`)."""
    n = act.shape[0]
    for i in range(n):
        if grounded[i] == 2:
            for j in range(4):
                act[i, j] = 0.0


@_njit(cache=True)
def cut_rotors(grounded, rotor_cut, ctrl, mix, dynprm):
    """MujocoPlant.cut_rotors after the command write: the stopped rotors get a zero command and
    spin down with the spin-down constant."""
    n = ctrl.shape[0]
    for i in range(n):
        if grounded[i] == 0:
            continue
        for r in range(4):
            if rotor_cut[i, r] != 0:
                ctrl[i, r] = 0.0
                if mix[_UPDOWN] != 0.0:
                    dynprm[4 * i + r, 0] = mix[_DOWN]


@_njit(cache=True, inline="always")
def consensus(s, stacked, tanc, trig, tan_stacked, g, receivers, weights, starts, has_in, chains, diff, off, net,
              current, readers):
    """ConsensusController.terms: the chain coordinates of the current rows (``chains[:n]``) and
    the delivered ones (``chains[n:]``), and the graph sum ``net`` (N, 10) of ``s - offsets``.
    ``current``: the delivered rows' ``vd``, ``wd`` from the current pitch, roll and rates of the
    agent each row reads (``readers``; derivative_source = "current", erratum 1)."""
    n = s.shape[0]
    chain_rows(s, tanc[:n], tanc[n:], trig[0], trig[2], g, chains, 0)
    chain_rows(stacked, tan_stacked[0], tan_stacked[1], tan_stacked[2], tan_stacked[3], g, chains, n)
    if current:
        for q in range(stacked.shape[0]):
            a = readers[q]
            chains[n + q, 5], chains[n + q, 9] = chains[a, 5], chains[a, 9]
    graph_sum(chains, off, n, receivers, weights, starts, has_in, diff, net)


@_njit(cache=True, inline="always")
def law(s, nu, stacked, tanc, trig, tan_stacked, g, L, K, receivers, weights, starts, has_in, kp, kd, mass, inertia,
        thesis_map, u, virtual, act, chains, diff, has_ff, ff, off, net, T, current, readers):
    """ThesisController for one fleet, its stages (:mod:`mjquad.control.stages`) compiled: the
    chain rows and graph sum, the virtual inputs (``has_ff``: a virtual leader's feedforward ``ff``
    (N, 3) added to each follower's), the options' addition (``T``: the options' arrays,
    :class:`mjquad.control.options.LawTerms`; empty rows: none), whose state :func:`terms_step`
    steps, then told the virtual inputs applied; (5.1)-(5.4) and the torque map. ``off``
    ``(2N + E, 10)``: formation offsets of the chain rows (zeros: none), which the local law and
    the graph sum act on (``s - offsets``), the inverse maps (5.2)-(5.4) not."""
    t_par, t_L0, t_ref, t_ki, t_cap, t_lv, t_sums, t_speed, t_force, t_rate, t_torque, t_last, t_out, s_law = T
    n = s.shape[0]
    consensus(s, stacked, tanc, trig, tan_stacked, g, receivers, weights, starts, has_in, chains, diff, off, net,
              current, readers)
    virtual_inputs(chains, off, net, L, K, has_ff, ff, virtual)
    if t_ki.shape[0] > 0:
        for i in range(n):
            for j in range(10):
                s_law[i, j] = chains[i, j] - off[i, j]
        terms_step(chains[:n], s_law, net, t_par, t_L0, t_ref, t_ki, t_cap, t_lv, t_sums, t_speed, t_force, t_rate,
                   t_torque, t_last, t_out)
        for i in range(n):
            for col in range(3):
                virtual[i, col] += t_out[i, col]
                t_last[i, col] = virtual[i, col]
    inverse(s, chains, virtual, trig, g, kp, kd, u)
    torques(s, nu, u, trig, mass, inertia, thesis_map, act)


# A flight stack's figures (stk_par): its gains table (flight.GeometricStack.table, 10 x 3, or
# flight.PidStack.table, 24 x 3) in the first 72, then these scalars (K_p (3,), the pid's position
# loop period); its counters (stkcfg): on, ticks a stack update, ticks a law update, flies the
# onboard reference, started, the kind (0 geometric, 1 pid), pid updates a position update, pid
# updates so far. Its state (stk_int, stk_prev: (4, M, 3)): a geometric stack's position and
# attitude integrals in levels 0 and 1 and its last rates in stk_prev's level 0; a pid stack's
# four PIDs' integrals and last measurements, its held demand in stk_dem.
_SP_TABLE = 72
_SP_MASS, _SP_G, _SP_DT, _SP_GYRO, _SP_H, _SP_INERTIA, _SP_STATION, _SP_HAS_STATION = 72, 73, 74, 75, 76, 77, 80, 83
_SP_KP, _SP_SLOW = 84, 87
STACK_PAR = 88
_STK_ON, _STK_EVERY, _STK_OUTER, _STK_REF, _STK_STARTED, _STK_KIND, _STK_POS_EVERY, _STK_COUNT = range(8)


@_njit(cache=True)
def stack_step(k, s, nu, stacked, tanc, trig, tan_stacked, g, L, K, receivers, weights, starts, has_in, chains, diff,
               off, net, cfg, par, law_sp, sp, ref, ints, prevs, demand, held, act, current, readers):
    """StackController for one fleet at tick k: the onboard reference advanced (where it flies
    one); on the law's ticks the thesis setpoints on the sensed rows (the reference's position and
    velocity in them), and the reference's new acceleration; on the stack's ticks its wrench
    (:func:`flight.geometric_update` or :func:`flight.pid_update`) into ``held``; ``act`` the held wrench."""
    n = s.shape[0]
    first, flies = cfg[_STK_STARTED] == 0, cfg[_STK_REF] != 0
    kp = par[_SP_KP:_SP_KP + 3]
    if flies:
        if first:
            for i in range(n):
                for a in range(3):
                    ref[i, a], ref[i, 3 + a], ref[i, 6 + a] = s[i, a], s[i, 6 + a], 0.0
        else:
            reference_advance(ref, par[_SP_H])
    if first or k % cfg[_STK_OUTER] == 0:
        consensus(s, stacked, tanc, trig, tan_stacked, g, receivers, weights, starts, has_in, chains, diff, off, net,
                  current, readers)
        if flies:  # the law's current rows fly the reference's position and velocity
            for i in range(n):
                chains[i, 0], chains[i, 1] = ref[i, 2], ref[i, 5]
                chains[i, 2], chains[i, 3] = ref[i, 0], ref[i, 3]
                chains[i, 6], chains[i, 7] = ref[i, 1], ref[i, 4]
        setpoints(chains, net, off, L, K, s, ref, flies, kp, par[_SP_STATION:_SP_STATION + 3],
                  par[_SP_HAS_STATION] != 0.0, law_sp)
        if flies:
            reference_demand(kp, law_sp, ref)
    src = law_sp
    if flies:  # the stack tracks the reference (r, r', a) with the law's yaw and tracking
        for i in range(n):
            for c in range(9):
                sp[i, c] = ref[i, c]
            sp[i, 9], sp[i, 10] = law_sp[i, 9], law_sp[i, 10]
        src = sp
    if (first or k % cfg[_STK_EVERY] == 0) and cfg[_STK_KIND] == 0:
        geometric_update(_rows(par[0:30], 3), par[_SP_MASS], par[_SP_G], par[_SP_DT], par[_SP_INERTIA:_SP_INERTIA + 3],
                         par[_SP_GYRO] != 0.0, s, nu, src, ints[0], ints[1], prevs[0], held)
    elif first or k % cfg[_STK_EVERY] == 0:
        pid_update(_rows(par[0:_SP_TABLE], 3), par[_SP_DT], par[_SP_SLOW], cfg[_STK_POS_EVERY],
                   cfg[_STK_COUNT:_STK_COUNT + 1], s, nu, src, ints, prevs, demand, held)
    cfg[_STK_STARTED] = 1
    for i in range(n):
        for c in range(4):
            act[i, c] = held[i, c]


@_njit(cache=True)
def write_ctrl(act, ctrl):
    """Site motors: ctrl = [T, tau_B]."""
    for i in range(act.shape[0]):
        for j in range(4):
            ctrl[i, j] = act[i, j]


# The mixer's figures in the workspace (:func:`mixer_table`): A^-1 row by row (its column 0: each
# rotor's share of the collective thrust), the rotor limits, then flags and scalars.
_INV, _FMAX = 0, 16
_ROTORS, _LIMITED, _CLIP, _TMAX, _UPDOWN, _UP, _DOWN = range(20, 27)
MIX_SIZE = 27


def mixer_table(mixer, lag) -> np.ndarray:
    """The workspace's mixer entry for a :class:`~mjquad.control.mixer.Mixer` (None: site motors
    or xfrc, no rotors) and a spin-up/spin-down lag ``(up, down)`` [s] (or None)."""
    t = np.zeros(MIX_SIZE)
    if mixer is None:
        return t
    t[_INV:_INV + 16] = np.asarray(mixer.inverse, dtype=float).ravel()
    t[_FMAX:_FMAX + 4] = mixer.f_max
    t[_ROTORS], t[_LIMITED], t[_CLIP], t[_TMAX] = 1.0, float(mixer.limited), float(mixer.policy == "clip"), mixer.thrust_max
    if lag is not None:
        t[_UPDOWN], t[_UP], t[_DOWN] = 1.0, lag[0], lag[1]
    return t


@_njit(cache=True)
def _largest_step(base, d, mix):
    """mixer._largest_step for one vehicle: the largest s in [0, 1] keeping base + s d in the box."""
    s = math.inf
    for r in range(4):
        if d[r] > 0.0:
            s = min(s, (mix[_FMAX + r] - base[r]) / d[r])
        elif d[r] < 0.0:
            s = min(s, (0.0 - base[r]) / d[r])
    return min(max(s, 0.0), 1.0)


@_njit(cache=True)
def write_rotors(act, mix, ctrl, lag_act, dynprm):
    """Rotor mode: control.mixer.Mixer's rotor thrusts for each wrench ``act`` into ``ctrl``
    (N, 4), exact where inside the box, else the policy (clip, or yaw-first: thrust clipped, then
    the largest roll/pitch, then yaw fraction); with a spin-up/down lag, each rotor's time
    constant (``dynprm[:, 0]``) by its command against its thrust ``lag_act``, as MujocoPlant.apply."""
    n = act.shape[0]
    for i in range(n):
        w0, w1, w2, w3 = act[i, 0], act[i, 1], act[i, 2], act[i, 3]
        ok = True
        for r in range(4):
            j = _INV + 4 * r
            v = w0 * mix[j] + w1 * mix[j + 1] + w2 * mix[j + 2] + w3 * mix[j + 3]
            ctrl[i, r] = v
            if not (v >= 0.0 and v <= mix[_FMAX + r]):
                ok = False
        if ok or mix[_LIMITED] == 0.0:
            continue
        if mix[_CLIP] != 0.0:
            for r in range(4):
                ctrl[i, r] = min(max(ctrl[i, r], 0.0), mix[_FMAX + r])
            continue
        thrust = min(max(w0, 0.0), mix[_TMAX])
        base, d = np.empty(4), np.empty(4)
        for r in range(4):
            j = _INV + 4 * r
            base[r] = thrust * mix[j]
            d[r] = w1 * mix[j + 1] + w2 * mix[j + 2]
        b = _largest_step(base, d, mix)
        for r in range(4):
            base[r] = base[r] + b * d[r]
            d[r] = w3 * mix[_INV + 4 * r + 3]
        a = _largest_step(base, d, mix)
        for r in range(4):
            ctrl[i, r] = min(max(base[r] + a * d[r], 0.0), mix[_FMAX + r])
    if mix[_UPDOWN] != 0.0:
        for i in range(n):
            for r in range(4):
                dynprm[4 * i + r, 0] = mix[_UP] if ctrl[i, r] >= lag_act[4 * i + r] else mix[_DOWN]


@_njit(cache=True)
def _turn(k0, k1, k2, c, sn, v0, v1, v2):
    """Rodrigues: v turned by the angle (cos c, sin sn) about the unit axis k."""
    kv = k0 * v0 + k1 * v1 + k2 * v2
    x0, x1, x2 = k1 * v2 - k2 * v1, k2 * v0 - k0 * v2, k0 * v1 - k1 * v0
    return (v0 * c + x0 * sn + k0 * kv * (1.0 - c), v1 * c + x1 * sn + k1 * kv * (1.0 - c),
            v2 * c + x2 * sn + k2 * kv * (1.0 - c))


@_njit(cache=True)
def write_xfrc(act, qpos, qvel, half_hold, xfrc):
    """The wrench in world axes at each body's centre of mass: force ``R' e3 T``, torque
    ``R' tau_B``, with ``R'`` the attitude ``half_hold`` seconds ahead at the current body rate
    (``half_hold = 0``: the pose now; MuJoCo normalises the quaternion the same way).

    Why ahead: xfrc_applied is held in world axes over the step, while a site motor turns with
    the body inside RK4's substeps; the mid-hold attitude matches their average to second order.
    """
    for i in range(act.shape[0]):
        w, x, y, z = qpos[i, 3], qpos[i, 4], qpos[i, 5], qpos[i, 6]
        nrm = math.sqrt(w * w + x * x + y * y + z * z)
        w, x, y, z = w / nrm, x / nrm, y / nrm, z / nrm
        r00, r01, r02 = 1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)
        r10, r11, r12 = 2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)
        r20, r21, r22 = 2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)
        thrust, t0, t1, t2 = act[i, 0], act[i, 1], act[i, 2], act[i, 3]
        f0, f1, f2 = 0.0, 0.0, thrust
        p, q, r = qvel[i, 3], qvel[i, 4], qvel[i, 5]
        rate = math.sqrt(p * p + q * q + r * r)
        if half_hold > 0.0 and rate > 0.0:
            c, sn = math.cos(rate * half_hold), math.sin(rate * half_hold)
            f0, f1, f2 = _turn(p / rate, q / rate, r / rate, c, sn, f0, f1, f2)
            t0, t1, t2 = _turn(p / rate, q / rate, r / rate, c, sn, t0, t1, t2)
        xfrc[i, 0] = r00 * f0 + r01 * f1 + r02 * f2
        xfrc[i, 1] = r10 * f0 + r11 * f1 + r12 * f2
        xfrc[i, 2] = r20 * f0 + r21 * f1 + r22 * f2
        xfrc[i, 3] = r00 * t0 + r01 * t1 + r02 * t2
        xfrc[i, 4] = r10 * t0 + r11 * t1 + r12 * t2
        xfrc[i, 5] = r20 * t0 + r21 * t1 + r22 * t2


# ------------------------------------------------------------------------------------ one workspace
# Every buffer of a run lives in one float and one int array, sliced by offsets inside the
# compiled code: numba unboxes each argument of a call (about 60 ns an array), so a tick passes a
# handful of arrays, not forty.
_F = ("ang", "tanc", "s", "nu", "stacked", "tan_stacked", "u", "virtual", "act", "chains",
      "diff", "params", "LK", "weights", "initial", "initial_tan", "times", "targ", "last_read", "d", "trig", "ff", "mix", "pk",
      "offsets", "sep", "prev_vel", "last_nbr", "last_tan", "radio", "truth", "truth_nu", "ring", "bias", "noise",
      "wind", "aero", "held", "crange", "fstate", "fnu", "obs", "obs_shown", "obs_sensed", "obs_par", "dv",
      "stk_par", "law_sp", "stk_sp", "ref", "stk_int", "stk_prev", "stk_dem", "stk_held", "net",
      "t_par", "t_L0", "t_ref", "t_ki", "t_cap", "t_lv", "t_sums", "t_speed", "t_force", "t_rate", "t_torque", "t_last",
      "t_out", "s_law", "f_base", "shadow")
_I = ("counts", "readers", "receivers", "starts", "has_in", "sent", "delivered", "reordered", "dropped", "queued",
      "overflow", "lostrow", "pairs", "watch", "chan", "blocked", "gatecfg", "grounded", "rotor_cut", "senders", "scfg", "acfg", "frozen", "ocfg",
      "stkcfg", "f_rows")
(ANG, TANC, S, NU, STACKED, TAN_STACKED, U, VIRTUAL, ACT, CHAINS, DIFF, PARAMS, LK, WEIGHTS, INITIAL,
 INITIAL_TAN, TIMES, TARG, LAST_READ, D, TRIG, FF, MIX, PK, OFFSETS, SEP, PREV_VEL, LAST_NBR, LAST_TAN,
 RADIO, TRUTH, TRUTH_NU, RING, BIAS, NOISE, WIND, AERO, HELD, CRANGE, FSTATE, FNU, OBS, OBS_SHOWN, OBS_SENSED,
 OBS_PAR, DV, STK_PAR, LAW_SP, STK_SP, REF, STK_INT, STK_PREV, STK_DEM, STK_HELD, NET, T_PAR, T_L0, T_REF, T_KI, T_CAP,
 T_LV, T_SUMS, T_SPEED, T_FORCE, T_RATE, T_TORQUE, T_LAST, T_OUT, S_LAW, F_BASE, SHADOW) = range(len(_F))
(COUNTS, READERS, RECEIVERS, STARTS, HAS_IN, SENT, DELIVERED, REORDERED, DROPPED, QUEUED, OVERFLOW, LOSTROW, PAIRS,
 WATCH, CHAN, BLOCKED, GATECFG, GROUNDED, ROTOR_CUT, SENDERS, SCFG, ACFG, FROZEN, OCFG, STKCFG, F_ROWS) = range(len(_I))
_PROBLEM, _CONSENSUS, _MJ_ERROR, _CONTACT, _GATE = 4, 5, 6, 7, 8
# gatecfg: gated, the next tick due, radio, keep last, first tick, all up (network/stages.py)
_GATED, _NEXT, _RANGED, _KEEP, _FIRST, _ALL_UP = (net_stages.GATED, net_stages.NEXT, net_stages.RANGED, net_stages.KEEP,
                                                 net_stages.FIRST, net_stages.ALL_UP)
# scfg: the sensors' figures and state (Sensors.cfg)
_SENSED, _SPERIOD, _LATENCY, _TAKEN, _HELD, _DEPTH, _NOISY, _BAD = (sensors_mod.SENSED, sensors_mod.PERIOD,
                                                                   sensors_mod.LATENCY, sensors_mod.TAKEN, sensors_mod.HELD,
                                                                   sensors_mod.DEPTH, sensors_mod.NOISY, sensors_mod.BAD)
_SENSORS = 9  # the sensors' output is not finite (agent scfg[_BAD]): status failed, as StageFailure
_AERO = 10  # the aerodynamic wrench is not finite (agent acfg[1]): likewise
_OBSERVER = 11  # the observer's estimate is not finite (agent ocfg[1]): likewise
_CALL = 12  # k_run stopped before a Python controller stage (its back half goes on after it)
_WHOLE, _FRONT, _BACK = 0, 1, 2  # k_run's call: whole ticks; a tick up to a Python stage; the tick's rest after it
_COMMAND = 13  # the Python controller stage's command is not finite: status failed, as StageFailure


def _shapes(n: int, e: int, n_in: int, n_pairs: int = 0, gated: bool = False, depth: int = 0,
            freezes: bool = False, observed: bool = False, stacked: bool = False,
            terms: bool = False, turned: bool = False, shadowed: bool = False) -> tuple[dict, dict]:
    """The workspace's buffers; ``n_pairs``: the agent pairs a separation monitor watches (0: none);
    ``gated``: a channel gate (faults, radio range, switching graphs); ``depth``: the sensors'
    samples in flight (0: no sensing); ``freezes``: a sensor may freeze (a fault); ``observed``:
    the law flies a position observer's estimates; ``stacked``: the law is an outer loop over flight
    stacks; ``terms``: the law has options (station-keeping, integral action, observers);
    ``turned``: formation offsets turn with a physical leader's delivered heading; ``shadowed``:
    radio shadowing loses messages (a uniform draw a channel a tick)."""
    m = n + e
    g = e if gated else 0
    t = n if depth or freezes or observed else 0
    o = n if observed else 0
    h = n if stacked else 0
    o2 = n if terms else 0
    f = {"ang": (3 * n,), "tanc": (2 * n,), "s": (n, 12),
         "nu": (n, 3), "stacked": (m, 12), "tan_stacked": (4, m), "u": (n, 4), "virtual": (n, 3), "act": (n, 4),
         "chains": (n + m, 10), "diff": (e, 10), "params": (10,), "LK": (2, 10, 3), "weights": (e,),
         "initial": (n, 12), "initial_tan": (4, n), "times": (m,), "targ": (2, m), "last_read": (e,), "d": (e,),
         "trig": (4, n), "ff": (n, 3), "mix": (MIX_SIZE,), "pk": (6,),
         "offsets": (n + m, 10), "sep": (4,), "prev_vel": (2, n, 3) if n_pairs else (0, n, 3),
         "last_nbr": (g, 12), "last_tan": (g, 4), "radio": (3,), "truth": (t, 12), "truth_nu": (t, 3),
         "ring": (depth, n, 12), "bias": (12,), "noise": (n, 12), "wind": (n, 3), "aero": (AERO_SIZE + n,),
         "held": (n, 5), "crange": (n, 4, 2), "fstate": (t, 12), "fnu": (t, 3),
         "obs": (o, 6), "obs_shown": (o, 6), "obs_sensed": (o, 6), "obs_par": (5,), "dv": (n, 3),
         "stk_par": (STACK_PAR,), "law_sp": (h, flight.SP_COLS), "stk_sp": (h, flight.SP_COLS), "ref": (h, 9),
         "stk_int": (4, h, 3), "stk_prev": (4, h, 3), "stk_dem": (h, 4), "stk_held": (h, 4), "net": (n, 10),
         "t_par": (law_options.PAR_SIZE,), "t_L0": (10, 3), "t_ref": (10,), "t_ki": (o2, 3), "t_cap": (o2, 3),
         "t_lv": (o2,), "t_sums": (o2, 3), "t_speed": (o2, 3), "t_force": (o2, 3), "t_rate": (o2, 2),
         "t_torque": (o2, 2), "t_last": (o2, 3), "t_out": (o2, 3), "s_law": (o2, 10),
         "f_base": (n if turned else 0, 3), "shadow": (e if shadowed else 0,)}
    i = {"counts": (2,), "readers": (m,), "receivers": (e,), "starts": (n_in,), "has_in": (n_in,),
         "sent": (e,), "delivered": (e,), "reordered": (e,), "dropped": (e,), "queued": (e,), "overflow": (e,),
         "lostrow": (e,), "pairs": (2, n_pairs), "watch": (2,), "chan": (3, g), "blocked": (g,), "gatecfg": (6,),
         "grounded": (2, n), "rotor_cut": (n, 4), "senders": (g,), "scfg": (8,), "acfg": (2,), "frozen": (2, n), "ocfg": (2,), "stkcfg": (8,),
         "f_rows": (n + m if turned else 0,)}
    return f, i


def _pack(shapes: dict, order: tuple, dtype) -> tuple[np.ndarray, np.ndarray, dict]:
    """One array holding every buffer, the offsets (len(order) + 1), and named views of it."""
    offsets = np.zeros(len(order) + 1, dtype=np.int64)
    for j, name in enumerate(order):
        offsets[j + 1] = offsets[j] + math.prod(shapes[name])
    ws = np.zeros(int(offsets[-1]), dtype=dtype)
    views = {name: ws[offsets[j]: offsets[j + 1]].reshape(shapes[name]) for j, name in enumerate(order)}
    return ws, offsets, views


@_njit(cache=True)
def _v1(ws, off, j):
    return ws[off[j]: off[j + 1]]


if COMPILED:
    @intrinsic
    def _rows(typingctx, a, cols):
        """The contiguous 1-D ``a`` viewed as ``(a.size // cols, cols)``: what ``a.reshape((-1,
        cols))`` gives, without its runtime call (numba's reshape calls a C helper, about 60 ns: a
        tick takes some twenty such views)."""
        if not (isinstance(a, types.Array) and a.ndim == 1 and a.layout == "C" and isinstance(cols, types.Integer)):
            return None
        ret = types.Array(a.dtype, 2, "C")

        def codegen(context, builder, signature, args):
            src = make_array(signature.args[0])(context, builder, args[0])
            out = make_array(ret)(context, builder)
            intp = context.get_value_type(types.intp)
            ncols = context.cast(builder, args[1], signature.args[1], types.intp)
            shape = cgutils.pack_array(builder, [builder.sdiv(src.nitems, ncols), ncols], ty=intp)
            strides = cgutils.pack_array(builder, [builder.mul(ncols, src.itemsize), src.itemsize], ty=intp)
            populate_array(out, data=src.data, shape=shape, strides=strides, itemsize=src.itemsize, meminfo=src.meminfo,
                           parent=src.parent)
            return impl_ret_borrowed(context, builder, ret, out._getvalue())

        return ret(a, cols), codegen
else:
    def _rows(a, cols):  # the intrinsic's plain form
        return a.reshape(-1, cols)


@_njit(cache=True)
def _v2(ws, off, j, cols):
    return _rows(ws[off[j]: off[j + 1]], cols)


@_njit(cache=True)
def _v3(ws, off, j, cols):
    a = ws[off[j]: off[j + 1]]
    return a.reshape((4, a.size // (4 * cols), cols))  # four levels of rows (a chunk's views: made once)


@_njit(cache=True)
def views(F, fo, I, io):
    """The workspace's named views, made once (a chunk of ticks reuses them; each view of a
    workspace array costs a reshape and two atomic reference-count updates)."""
    s = _v2(F, fo, S, 12)
    n, m, lk = s.shape[0], _v1(I, io, READERS).size, _v1(F, fo, LK)
    law_views = (s, _v2(F, fo, NU, 3), _v2(F, fo, STACKED, 12), _v1(F, fo, TANC), _v2(F, fo, TRIG, n),
                 _v2(F, fo, TAN_STACKED, m), _v1(F, fo, PARAMS), _rows(lk[:30], 3), _rows(lk[30:], 3),
                 _v1(I, io, RECEIVERS), _v1(F, fo, WEIGHTS), _v1(I, io, STARTS), _v1(I, io, HAS_IN), _v2(F, fo, U, 4),
                 _v2(F, fo, VIRTUAL, 3), _v2(F, fo, ACT, 4), _v2(F, fo, CHAINS, 10), _v2(F, fo, DIFF, 10),
                 _v2(F, fo, FF, 3), _v1(F, fo, MIX), _v2(F, fo, OFFSETS, 10))
    front_views = (_v1(F, fo, ANG), _v1(I, io, SENT), _v1(I, io, DELIVERED), _v1(I, io, READERS),
                   _v2(F, fo, INITIAL, 12), _v2(F, fo, INITIAL_TAN, n), _v1(F, fo, TIMES), _v1(F, fo, D),
                   _v1(F, fo, LAST_READ), _v1(I, io, REORDERED), _v2(F, fo, TARG, m), _v1(F, fo, PK),
                   _v1(I, io, DROPPED), _v1(I, io, QUEUED), _v1(I, io, OVERFLOW), _v1(I, io, LOSTROW),
                   _v1(I, io, GATECFG), _v1(I, io, CHAN), _v1(I, io, BLOCKED), _v1(I, io, GROUNDED), _v2(I, io, ROTOR_CUT, 4),
                   _v2(F, fo, LAST_NBR, 12), _v2(F, fo, LAST_TAN, 4), _v2(F, fo, TRUTH, 12), _v2(F, fo, TRUTH_NU, 3),
                   _v1(F, fo, RING), _v1(F, fo, BIAS), _v2(F, fo, NOISE, 12), _v1(I, io, SCFG),
                   _v2(F, fo, WIND, 3), _v1(F, fo, AERO), _v2(F, fo, HELD, 5), _v1(F, fo, CRANGE), _v1(I, io, ACFG),
                   _v1(I, io, FROZEN), _v2(F, fo, FSTATE, 12), _v2(F, fo, FNU, 3),
                   _v2(F, fo, OBS, 6), _v2(F, fo, OBS_SHOWN, 6), _v2(F, fo, OBS_SENSED, 6), _v1(F, fo, OBS_PAR), _v1(I, io, OCFG),
                   _v1(I, io, STKCFG), _v1(F, fo, STK_PAR), _v2(F, fo, LAW_SP, 11), _v2(F, fo, STK_SP, 11),
                   _v2(F, fo, REF, 9), _v3(F, fo, STK_INT, 3), _v3(F, fo, STK_PREV, 3), _v2(F, fo, STK_DEM, 4),
                   _v2(F, fo, STK_HELD, 4), _v2(F, fo, NET, 10), _v1(F, fo, T_PAR), _v2(F, fo, T_L0, 3),
                   _v1(F, fo, T_REF), _v2(F, fo, T_KI, 3), _v2(F, fo, T_CAP, 3), _v1(F, fo, T_LV), _v2(F, fo, T_SUMS, 3),
                   _v2(F, fo, T_SPEED, 3), _v2(F, fo, T_FORCE, 3), _v2(F, fo, T_RATE, 2), _v2(F, fo, T_TORQUE, 2),
                   _v2(F, fo, T_LAST, 3), _v2(F, fo, T_OUT, 3), _v2(F, fo, S_LAW, 10),
                   _v2(F, fo, F_BASE, 3), _v1(I, io, F_ROWS), _v1(F, fo, RADIO), _v1(F, fo, SHADOW))
    return law_views, front_views


@_njit(cache=True)
def shadow_losses(qpos, receivers, senders, radio, u, lost):
    """Gate.update's shadowing: channel c's message lost (``lost[c]`` set) where its uniform draw
    ``u[c]`` falls below the loss probability at the distance between its vehicles (``qpos``'s
    positions: the true ones, as the gate sees them); a silent channel loses it anyway."""
    e = receivers.size
    d, p = np.empty(e), np.empty(e)
    for c in range(e):
        a, b = receivers[c], senders[c]
        d0, d1, d2 = qpos[a, 0] - qpos[b, 0], qpos[a, 1] - qpos[b, 1], qpos[a, 2] - qpos[b, 2]
        d[c] = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
    loss_probabilities(d, radio, p)
    for c in range(e):
        if u[c] < p[c]:
            lost[c] = 1


@_njit(cache=True)
def turn_offsets(yaw, base, rows, off):
    """FormationTerms for a physical leader: every chain row's offset its vehicle's slot ``base``
    (N, 3) [m] turned by ``yaw`` [rad] about z (``rows`` (2N + E,): each row's vehicle), its
    derivatives zero (the heading held)."""
    c, s = math.cos(yaw), math.sin(yaw)
    for r in range(rows.size):
        a = rows[r]
        off[r, 0] = base[a, 2]
        off[r, 2] = c * base[a, 0] - s * base[a, 1]
        off[r, 6] = s * base[a, 0] + c * base[a, 1]


@_njit(cache=True)
def _any(warnings, fatal):
    """Whether any of MuJoCo's warning counters ``warnings[fatal]`` rose (mjwarnings.FATAL)."""
    for i in fatal:
        if warnings[i] > 0:
            return True
    return False


@_njit(cache=True)
def consensus_error(s):
    """metrics.consensus_error of one (N, 12) state (the mean follower distance to the leader [m]),
    to rounding (its terms summed in another order): the loop's divergence check, and a learning
    environment's reward a tick at a time (a numpy call costs it 5.6 us a tick, this 0.2 us)."""
    total = 0.0
    for i in range(1, s.shape[0]):
        d0, d1, d2 = s[i, 0] - s[0, 0], s[i, 1] - s[0, 1], s[i, 2] - s[0, 2]
        total += math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
    return total / (s.shape[0] - 1)


@_njit(cache=True)
def separation(qpos, pairs, sep, t):
    """SeparationMonitor.tick on the free joints' positions: ``pairs`` the monitor's flat (2, P)
    agent pairs, ``sep`` its ``acc`` = [closest distance, its time, ticks below, distance]."""
    p = pairs.size // 2
    best = math.inf
    for c in range(p):
        a, b = pairs[c], pairs[p + c]
        d0, d1, d2 = qpos[a, 0] - qpos[b, 0], qpos[a, 1] - qpos[b, 1], qpos[a, 2] - qpos[b, 2]
        best = min(best, d0 * d0 + d1 * d1 + d2 * d2)
    m = math.sqrt(best)
    if m < sep[0]:
        sep[0], sep[1] = m, t
    if m < sep[3]:
        sep[2] += 1.0


@_njit(cache=True)
def watch(qpos, qvel, pairs, sep, prev_vel, watching, found, t):
    """The monitors of one tick: the separation, and whether the contact monitor must look
    (the contact sensor's ``found`` > 0, or ``watching[1]``: a contact open at the previous tick);
    else ContactMonitor's velocity shift (``prev_vel``: flat (2, N, 3)). True: Python's turn."""
    separation(qpos, pairs, sep, t)
    if found[0] != 0.0 or watching[1] != 0:
        return True
    n = qpos.shape[0]
    for i in range(n):
        for j in range(3):
            prev_vel[3 * i + j] = prev_vel[3 * (n + i) + j]
            prev_vel[3 * (n + i) + j] = qvel[i, j]
    return False


@_njit(cache=True, inline="always")
def _lead_joint(qpos, qvel, lead_q, lead_v, j):
    """A virtual leader's free joint (agent 0) set to its rows of the tick ``j`` of a chunk."""
    for c in range(7):
        qpos[0, c] = lead_q[j, c]
    for c in range(6):
        qvel[0, c] = lead_v[j, c]


@_njit(cache=True, inline="always")
def _load(j, k, lag, packet, d_buf, delays, lostrow, lost, ff, dv, lead_ff, offsets, lead_off, scfg, noise_row, noise,
          wind_row, winds, shadow_row, shadows):
    """Tick k's inputs that Python drew for its chunk (row ``j`` of each; an empty array: none)
    into the workspace: the channels' delays (interpolated deliveries), the messages' losses, a
    virtual leader's feedforward (plus a safety filter's held correction ``dv``) and the offsets
    turning with it, the sensors' draw of a sample tick, the wind, the radio shadowing's draws."""
    if lag < 0:
        d_buf[:] = delays[j]
    if packet:
        for c in range(lostrow.size):
            lostrow[c] = lost[j, c]
    if lead_ff.shape[0] > 0:
        for i in range(ff.shape[0]):
            for c in range(3):
                ff[i, c] = lead_ff[j, i, c] + dv[i, c]
        if lead_off.shape[0] > 0:
            for c in range(offsets.size):
                offsets[c] = lead_off[j, c]
    if scfg[_SENSED] != 0 and k % scfg[_SPERIOD] == 0 and scfg[_NOISY] != 0:
        noise_row[:, :] = noise[j]
    if winds.shape[0] > 0:
        wind_row[:, :] = winds[j]
    if shadows.shape[0] > 0:
        shadow_row[:] = shadows[j]


@_njit(cache=True, nogil=True)  # other threads run while a chunk steps: fleets on threads, one MjData each
def k_run(bound, b, ka, kb, lead, r, base, seen, call):
    """Ticks ``ka..kb`` of fleet ``b`` of ``bound`` (:func:`bind`: the run's arrays and figures, held
    where a call does not unbox them), each from the free joints to the command: the state and its divergence
    code; the sensors and the observer; publish and deliver (a whole-period constant delay reads
    published rows and their tangents, an interpolated read computes them; packets; the gate's
    masks); the law and the command write; the aerodynamics. MuJoCo's ``mj_step`` is called
    ``nstep`` times between ticks (and before ``ka`` when ``lead``) through
    :mod:`mjquad.sim.guard` (at address ``step``, its context at address ``ctx``: an mju_error
    stops the chunk, _MJ_ERROR). ``call``: _WHOLE; or, where the controller stage is Python's,
    _FRONT: tick ``ka`` (a one-tick chunk) stops before it (_CALL), and _BACK: its rest, from the
    command Python wrote into the workspace's ``act`` (``u``, ``virtual``) on.

    ``delays[k - base]`` the channels' delays of tick k (interpolated deliveries; a whole-period
    constant delay: ``delays[0]``). A virtual leader (``lead_q`` not empty): agent 0's free joint
    set to ``lead_q[k - base]``, ``lead_v[k - base]`` before tick k, the feedforward
    ``lead_ff[k - base]`` (N, 3), and formation offsets that turn with it ``lead_off[k - base]``
    (flat ``(2N + E) * 10``; empty: the workspace's constant ones), plus a safety filter's held
    correction (the workspace's ``dv``; without a leader Python writes it into ``ff``); sensing:
    ``noise[k - base]`` the sensors' draw of a sample tick; ``winds[k - base]`` the wind at each
    vehicle (empty: none); ``shadows[k - base]`` the radio shadowing's uniform draws (empty:
    none); ``xmat``, ``qfrc``: the vehicles' rotation matrices and free-joint forces
    (:func:`aero_wrench`). The per-tick rows start at tick ``base`` (``ka``, but for a chunk
    called again after a stop for contacts, below).

    Monitored runs (``watch[0]``): each tick's :func:`watch` first; where the contact monitor must
    look, the chunk stops at that tick (_CONTACT) before its law, and is called again from it with
    ``seen`` (that tick's monitors and gate done). A gated run stops (_GATE) likewise at the ticks
    its gate may change: a fault instant or graph switch (``gatecfg[_NEXT]``), or a channel
    crossing radio range (:func:`radio_changed`).

    Record ticks (``k % every == 0`` or ``k == last``): with ``rec`` = the Recorder's (times,
    states, inputs, actuators, delays, lost) arrays, row ``r`` onwards is written here as
    Recorder.add writes it, and a consensus error beyond ``limit`` stops the chunk (_CONSENSUS);
    with empty arrays the chunk stops at its first record tick for Python to record.
    Returns (code, the tick it stopped at, the next row)."""
    (qpos, qvel, F, fo, I, io, hist, hist_tan, lag, rate, own_delay, period, max_tilt, warnings, fatal, out, half_hold,
     xfrc_mode, lag_act, dynprm, P, delays, lost, step, ctx, model, data, nstep, every, last, rec, overdue, limit,
     lead_q, lead_v, lead_ff, lead_off, found, noise, xmat, qfrc, winds, shadows) = bound[b]
    V, W = views(F, fo, I, io)
    # unpacked once a chunk and used in the loop as they are, the stages written out here: inside the
    # loop a view taken from a tuple, or handed to an inlined function, costs a pair of atomic
    # reference-count updates a tick wherever it is used in one branch only (numba's pruning
    # leaves those; about 13 ns a view, measured)
    (s, nu, stacked, tanc, trig, tan_stacked, p, Lm, Km, receivers, weights, starts, has_in, u, virtual, act,
     chains, diff, ff, mix, off) = V
    (ang, sent, delivered, readers, initial, initial_tan, times, d, last_read, reordered, targ, pk, dropped, queued,
     overflow, lostrow, cfg, chan, blocked, grounded, rotor_cut, last_nbr, last_tan, truth, truth_nu, ring, bias,
     noise_now, scfg, wind, tab, held, crange, acfg, frozen, fstate, fnu, obs, obs_shown, obs_sensed, obs_par, ocfg,
     stk, stk_par, law_sp, stk_sp, ref, stk_int, stk_prev, stk_dem, stk_held, net, t_par, t_L0, t_ref, t_ki, t_cap,
     t_lv, t_sums, t_speed, t_force, t_rate, t_torque, t_last, t_out, s_law, f_base, f_rows, radio, shadow) = W
    offsets, dv = _v1(F, fo, OFFSETS), _v2(F, fo, DV, 3)  # dv: a safety filter's held correction (zeros: none)
    n, m = qpos.shape[0], readers.size
    packet = pk[_PACKET] != 0.0
    leader = lead_q.shape[0] > 0
    watching, pairs, sep, prev_vel = _v1(I, io, WATCH), _v1(I, io, PAIRS), _v1(F, fo, SEP), _v1(F, fo, PREV_VEL)
    senders = _v1(I, io, SENDERS)
    state = truth if truth.shape[0] > 0 else s  # what is recorded: the true state
    crows = _rows(crange, 8)
    for k in range(ka, kb + 1):
        if (k > ka or lead) and _guarded(step, model, data, nstep, ctx) != 0:
            return _MJ_ERROR, k, r  # mju_error in the steps after tick k - 1: the message is in ctx
        j, t = k - base, k / rate
        if leader:
            _lead_joint(qpos, qvel, lead_q, lead_v, j)
        if not (seen and k == ka):
            if watching[0] != 0 and watch(qpos, qvel, pairs, sep, prev_vel, watching, found, t):
                return _CONTACT, k, r
            if cfg[_GATED] != 0 and (k >= cfg[_NEXT] or (cfg[_RANGED] != 0 and radio_changed(
                    qpos, receivers, senders, chan, radio))):
                return _GATE, k, r  # a fault instant, a graph switch or a channel in or out of range
        gated = cfg[_GATED] != 0
        if call != _BACK:  # up to the controller stage (the law's own half where it is the kernel's)
            _load(j, k, lag, packet, d, delays, lostrow, lost, ff, dv, lead_ff, offsets, lead_off, scfg, noise_now,
                  noise, wind, winds, shadow, shadows)
            if qpos.shape[1] == STATE_COLUMNS:  # a plant stepped from Python: its state as it gave it
                code = assemble_state(qpos, qvel, ang, tanc, s, nu, trig, max_tilt, grounded)
            else:  # MuJoCo's free joints
                angles(qpos, ang, tanc)
                code = assemble(qpos, qvel, ang, tanc, s, nu, trig, max_tilt, grounded)
            if code != _OK:
                return code, k, r
            if _any(warnings, fatal):
                return _PROBLEM, k, r
            if scfg[_SENSED] != 0:  # the law and the network see the sensors' state from here on
                scfg[_BAD] = sense(k, s, nu, tanc, trig, truth, truth_nu, ring, bias, noise_now, scfg)
                if scfg[_BAD] >= 0:
                    return _SENSORS, k, r
            elif truth.shape[0] > 0:  # a sensor may freeze: the record keeps the truth
                truth[:, :] = s
                truth_nu[:, :] = nu
            if gated and truth.shape[0] > 0:
                freeze(s, nu, tanc, trig, frozen, fstate, fnu)
            if ocfg[0] != 0:
                estimate(s, obs, obs_shown, obs_sensed)
            if not packet:  # a signal: every channel carries every tick (a gated one: those up)
                for c in range(sent.size):
                    sent[c] += 1
                    if not gated:
                        delivered[c] += 1
            if lag >= 0:  # a whole-period constant delay on a signal: published rows and their tangents
                publish_sample(s, tanc, trig, hist, hist_tan, k % hist.shape[0], k - lag, initial, initial_tan, readers,
                               stacked, tan_stacked)
            else:
                for i in range(n):
                    times[i] = t - own_delay
                if packet:  # own rows from the history, the channels' from the newest message arrived
                    if k % int(pk[_EVERY]) == 0:
                        if shadow.size > 0:  # radio shadowing: this tick's losses at the true distances
                            shadow_losses(qpos, receivers, P[6], radio, shadow, lostrow)
                        packet_send(s, k, t, P, pk, d, lostrow, sent, dropped, queued, overflow, gated, chan, blocked)
                    code = publish_interpolate(s, k, hist, initial, readers[:n], times[:n], period, last_read, reordered,
                                               stacked, targ, tan_stacked)
                    if code != _OK:
                        return code, k, r
                    packet_receive(t, P, pk, delivered, reordered, n, stacked, targ, tan_stacked, gated, chan, blocked)
                else:
                    for c in range(m - n):
                        times[n + c] = t - d[c]
                    code = publish_interpolate(s, k, hist, initial, readers, times, period, last_read, reordered, stacked,
                                               targ, tan_stacked)
                    if code != _OK:
                        return code, k, r
                for c in range(m):  # the delivered rows' tangents (their cosines: publish_interpolate)
                    tan_stacked[0, c], tan_stacked[1, c] = math.tan(targ[0, c]), math.tan(targ[1, c])
            if gated:
                gate_rows(n, receivers, cfg, chan, blocked, delivered, stacked, tan_stacked, last_nbr, last_tan, not packet)
            if f_rows.size > 0:  # offsets turned with the physical leader's heading as its own row delivers it
                turn_offsets(stacked[0, 5], f_base, f_rows, off)
            if call == _FRONT:  # the controller stage is Python's: it runs now, then the tick's back half
                return _CALL, k, r
            current = p[9] != 0.0  # derivative_source = "current"
            if stk[_STK_ON] != 0:  # the law as an outer loop over each vehicle's flight stack
                stack_step(k, s, nu, stacked, tanc, trig, tan_stacked, p[0], Lm, Km, receivers, weights, starts,
                           has_in, chains, diff, off, net, stk, stk_par, law_sp, stk_sp, ref, stk_int, stk_prev, stk_dem,
                           stk_held, act, current, readers)
            else:
                law(s, nu, stacked, tanc, trig, tan_stacked, p[0], Lm, Km, receivers, weights, starts, has_in, p[1],
                    p[2], p[3], p[4:7], p[7] != 0.0, u, virtual, act, chains, diff, p[8] != 0.0, ff, off, net,
                    (t_par, t_L0, t_ref, t_ki, t_cap, t_lv, t_sums, t_speed, t_force, t_rate, t_torque, t_last, t_out,
                     s_law), current, readers)
        # the command write of act [T, tau]: the fault cuts, then the site motors, xfrc_applied or the
        # rotors through the mixer
        if gated:
            cut_wrench(act, grounded)
        if xfrc_mode:
            write_xfrc(act, qpos, qvel, half_hold, out)
        elif mix[_ROTORS] != 0.0:
            write_rotors(act, mix, out, lag_act, dynprm)
            if gated:
                cut_rotors(grounded, rotor_cut, out, mix, dynprm)
        else:
            write_ctrl(act, out)
        if gated:  # the next tick's divergence check skips the vehicles whose motors fail now
            for i in range(n):
                grounded[n + i] = grounded[i]
        if ocfg[0] != 0:  # the observer's period
            ocfg[1] = advance(act, obs, obs_sensed, obs_par)
            if ocfg[1] >= 0:
                return _OBSERVER, k, r
        if acfg[0] != 0:  # the aerodynamic wrench of tick k from the true state
            acfg[1] = aero_wrench(k, state, xmat, wind, int(tab[_ASRC]), act, out, lag_act, crows, tab, held, qfrc)
            if acfg[1] >= 0:
                return _AERO, k, r
        if k % every == 0 or k == last:
            if rec[0].size == 0:
                return _OK, k, r
            _row(rec, r, t, state, u, act, mix, P[8] if packet else (delays[j] if lag < 0 else delays[0]),
                 overdue, out, lag_act, wind, obs_shown)
            r += 1
            if consensus_error(state) > limit:
                return _CONSENSUS, k, r
    return _OK, kb, r



@_njit(cache=True)
def _row(rec, r, t, s, u, act, mix, d, overdue, ctrl, lag_act, wind, shown):
    """Recorder._row of a tick (its true state ``s``) with its command and delivery, and the extra
    columns it has (empty arrays: none): the rotors' commands, thrusts (the lag's state, else the
    commands) and whether any is at its box (Mixer.at_limit), the wind, the observer's shown
    estimate minus the truth."""
    times, states, inputs, actuators, delays, lost, commands, thrusts, saturated, winds, errors = rec
    times[r] = t
    if commands.shape[0] > 0:
        lagged = lag_act.size > 0
        for i in range(s.shape[0]):
            at = False
            for j in range(4):
                f, f_max = ctrl[i, j], mix[_FMAX + j]
                commands[r, i, j] = f
                thrusts[r, i, j] = lag_act[4 * i + j] if lagged else f
                tol = AT_LIMIT_RTOL * f_max
                at = at or f <= tol or f >= f_max - tol
            saturated[r, i] = at
    if winds.shape[0] > 0:
        for i in range(s.shape[0]):
            for j in range(3):
                winds[r, i, j] = wind[i, j]
    if errors.shape[0] > 0:
        for i in range(s.shape[0]):
            for j in range(3):
                errors[r, i, j] = shown[i, j] - s[i, j]
                errors[r, i, 3 + j] = shown[i, 3 + j] - s[i, 6 + j]
    for i in range(s.shape[0]):
        for j in range(12):
            states[r, i, j] = s[i, j]
        for j in range(4):
            inputs[r, i, j] = u[i, j]
            actuators[r, i, j] = act[i, j]
    for c in range(d.size):
        delays[r, c] = d[c]
        lost[r, c] = d[c] > overdue


def _entry(fn, *args):
    """``fn`` compiled for the types of ``args`` (without calling it), as its entry point: the
    compiled wrapper without the dispatcher's per-call type resolution (about a third of the cost
    of a call here). The tick passes arguments of exactly these types every time."""
    if not COMPILED:
        return fn
    sig = tuple(numba.typeof(a) for a in args)  # a bound list's: its item type, read without a compiled call
    entry = _ENTRIES.get((fn, sig))
    if entry is None:
        # compile's own return: an overload loaded from numba's disk cache may be keyed by the cached
        # signature's types (a strided 'A' array's flags), so fn.overloads[sig] can miss it
        entry = _ENTRIES[fn, sig] = fn.compile(sig)
    return entry


_ENTRIES: dict = {}  # (fn, the arguments' numba types) -> entry point


def _bind_list(fixed):
    out = List() if COMPILED else []
    out.append(fixed)
    return out


# ``fixed``, the arguments of k_run that stay through a run, in a one-item typed list: a call of the
# compiled entry unboxes the list (one pointer), not some fifty arrays (about 5 us a call, twice a
# tick from Python); compiled and cached, so that no process compiles the list's methods itself
bind = _njit(cache=True)(_bind_list)


_NO_ROWS = (tuple(np.zeros((0,) * d) for d in (1, 3, 3, 3, 2)) + (np.zeros((0, 0), dtype=bool),)
            + (np.zeros((0, 0, 0)), np.zeros((0, 0, 0)), np.zeros((0, 0), dtype=bool), np.zeros((0, 0, 0)),
               np.zeros((0, 0, 0))))
_ROW_EXTRAS = ("rotor_commands", "rotor_thrusts", "saturated", "wind", "observer_error")  # the kernel writes them
_NO_PACKETS = (np.zeros((0, 0, 12)), np.zeros(0, np.int64), np.zeros((0, 0)), np.zeros((0, 0), dtype=bool),
               np.zeros(0, np.int64), np.zeros((0, 12)), np.zeros(0, np.int64), np.zeros(0), np.zeros(0))


def _packet_views(net) -> tuple[tuple, np.ndarray]:
    """``(P, pk)``: a packet network's :meth:`Network.packet_views`, its ages a fresh float array
    the kernel writes in place from now on; a signal's: empty arrays and zeros."""
    if net.semantics != "packet":
        return _NO_PACKETS, np.zeros(6)
    net.age = np.array(net.age, dtype=float)
    return net.packet_views()


def _address(obj) -> int:
    """A MuJoCo model's or data's address for compiled code (0: none, a plant stepped from Python)."""
    return 0 if obj is None else obj._address


def _recorder_rows(rec):
    """The in-memory Recorder's row arrays for :func:`k_run` (times, states, inputs, actuators,
    delays, lost, then the extra columns it writes: :data:`_ROW_EXTRAS`, empty where absent), or
    None for any other recorder (streamed, or with other extra columns)."""
    from mjquad.sim.recorder import Recorder

    if type(rec) is not Recorder or not set(rec.extras) <= set(_ROW_EXTRAS):
        return None
    return (rec.times, rec.states, rec.inputs, rec.actuators, rec.delays, rec.lost,
            *(rec.extras[name] if name in rec.extras else empty for name, empty in zip(_ROW_EXTRAS, _NO_ROWS[6:])))


def law_of(ctrl):
    """(the law, the safety filter around it or None, the flight stack's controller over it or
    None): a filter around the thesis controller is Python's, between chunks, the law inside it
    compiled; a law over flight stacks is compiled with them."""
    if type(ctrl) is StackController and type(ctrl.stack) in (GeometricStack, PidStack):
        return ctrl.outer, None, ctrl
    if type(ctrl) is SafetyFilter and ctrl.fast:
        return ctrl.inner, ctrl, None
    return ctrl, None, None


_PROTOCOL = ("state", "body_rates", "apply", "step", "set_agent_state")  # the Plant protocol's methods


def stepped(plant) -> bool:
    """Whether the tick drives ``plant`` through the Plant protocol from Python: any plant but
    MuJoCo's own (whose arrays it reads and writes in place), including a MujocoPlant subclass
    that overrides a method of the protocol (the tick would bypass it)."""
    from mjquad.vehicles.mujoco_plant import MujocoPlant

    return not isinstance(plant, MujocoPlant) or any(getattr(type(plant), m) is not getattr(MujocoPlant, m)
                                                     for m in _PROTOCOL)


def stepped_arrays(plant):
    """The arrays a plant stepped from Python shares with the tick (a :class:`PlantArrays`): its
    (N, 12) state as ``qpos`` and its body rates (N, 3) as ``qvel``, copied in before each tick's
    front half; the wrench ``[T, tau]`` (N, 4) as ``ctrl``, applied before its steps; no MuJoCo
    model. Laid out as a MuJoCo plant's views, so that both share the compiled entries."""
    from mjquad.vehicles.mujoco_plant import PlantArrays

    n = plant.n_agents
    q = np.array(plant.state(), dtype=np.float64)
    v = np.array(plant.body_rates(), dtype=np.float64)
    return PlantArrays(q, v, np.zeros((n, 4)), None, np.zeros(2 * 7, np.int32)[::2], np.zeros(0, np.int64), None, None,
                       act=np.zeros(0), dynprm=np.zeros((0, 10)), xmat=np.zeros((n, 18))[:, :9], qfrc=np.zeros((n, 6)))


def python_stage(ctrl, net, gate=None):
    """The controller to call from Python between the halves of :func:`k_run`, or None
    where the kernel computes it: the thesis law (under a fast safety filter, over flight stacks,
    with its options) with offsets it turns itself. A user's controller, a subclass, a filter or
    stack around another law, and offsets turning with a virtual leader on packets or behind a
    gate (their turn follows the messages' ages) are Python's."""
    law = law_of(ctrl)[0]
    return None if type(law) is ThesisController and _offsets_compiled(law, net, gate) else ctrl


def _offsets_compiled(ctrl, net, gate) -> bool:
    """Constant offsets; offsets that turn with a physical leader (the kernel turns them with its
    delivered heading, :func:`turn_offsets`); or with a virtual leader on a signal network without
    a gate (their rows follow from the leader's motion and the drawn delays, a chunk ahead; on
    packets they would turn with the messages' ages)."""
    terms = ctrl.formation
    return (terms is None or terms.static or terms.leader is None
            or (net.semantics == "signal" and gate is None))


def _thrust_source(pa, plant) -> int:
    """Where the aerodynamics read the rotor thrusts (MujocoPlant.rotor_thrusts): 0 the lag's
    state, 1 the rotor commands, 2 the rotor image of the commanded wrench, 3 of the site
    motors' commands clipped to their ranges."""
    if pa.mixer is not None:
        return 0 if pa.act is not None and pa.act.size else 1
    return 3 if pa.ctrl is not None and plant.fleet.spec.actuator_limits else 2


@dataclasses.dataclass(frozen=True)
class Timing:
    """A run's clock and stop limits, for :class:`FusedTick`.

    Attributes:
        control_rate: ticks per second [Hz]; steps_per_control: physics steps a tick;
        physics_dt: the physics step [s]; controls_per_record: ticks between records;
        n_ticks: the last tick (the run's duration times the control rate);
        max_tilt: roll or pitch that stops a run [rad]; max_error: consensus error that stops it [m].
    """

    control_rate: float
    steps_per_control: int
    physics_dt: float
    controls_per_record: int
    n_ticks: int
    max_tilt: float
    max_error: float


class FusedTick:
    """One run's workspace and its tick, compiled (module docstring), built from public views: the
    plant's arrays (:meth:`MujocoPlant.arrays`), the network, the law's arrays
    (:meth:`ThesisController.arrays`), the clock and the loop's ``record(k, t, s, cmd, d, reason)``.

    The network's counters and its last-read times become views of the workspace
    (:meth:`Network.bind`: the kernel updates them; ``channel_report`` reads them as before).

    ``tick(k)`` is ``back(k, *front(k))``: ``front`` runs tick k up to a Python controller stage
    (returning :data:`CALL` there; the whole tick otherwise), ``back`` the stage and the rest; a
    learning environment calls them apart, its observation taken between."""

    CALL = _CALL

    def __init__(self, plant, net, law, timing: Timing, record, leader=None, feedforward=None, monitors=None,
                 gate=None, sensors=None, wind=None, aero=None, observer=None, formation=None, safety=None,
                 stack=None, terms=None, python=None, label: str = ""):
        """``python``: a controller stage in Python (a user's controller, or one the kernel does not
        compile: :func:`python_stage`), called each tick between :func:`k_run` and
        its back half with the sensed state, the delivery and the body rates; then ``law`` holds only the graph
        and vehicle figures (:meth:`LawArrays.inert`), the ticks go from Python, and ``label``
        names the controller in a non-finite command's status. ``leader``: a virtual leader's motion (``state(times)``), with the law's
        ``feedforward(times)`` (``ThesisController.feedforward``), or None. ``monitors``: the
        run's ``(SeparationMonitor, ContactMonitor or None)`` (mjquad.vehicles.contacts), or None;
        their running figures become views of the workspace, as the network's counters. ``gate``:
        the run's :class:`mjquad.network.faults.Gate`, updated from Python at the ticks it may
        change (its radio shadowing's draws a chunk ahead, the losses here: :func:`shadow_losses`).
        ``sensors``: the run's :class:`mjquad.vehicles.sensors.Sensors` (its ring of samples
        becomes a view of the workspace; Python draws its noise in sample order). ``wind``: the
        loop's ``wind_rows(ka, kb, out)`` (the wind at ticks ka..kb, called for ticks in order), or None;
        ``aero``: ``(Aerodynamics, ticks between its position factors)``, or None. ``observer``:
        the run's :class:`mjquad.control.observer.PositionObserver` (its estimates become views
        of the workspace), or None. ``formation``: the law's
        :class:`mjquad.control.formation.FormationTerms` where its offsets turn with a virtual
        leader (their rows a chunk ahead, as the leader's), or None. ``safety``: the
        :class:`mjquad.control.safety.SafetyFilter` around the law, or None: chunks end at its
        update ticks, where Python computes the new correction from that tick's state, delivery
        and virtual inputs (the kernel adds it to the followers' virtual inputs from the next tick
        on; its ``dv`` becomes a view of the workspace). ``stack``: the
        :class:`mjquad.control.flight.StackController` over the law (its geometric stack's
        integrals become views of the workspace), or None. ``terms``: the law's
        :class:`mjquad.control.options.LawTerms` (its state becomes views of the workspace), or None."""
        self.plant, self.net, self.record = plant, net, record
        self.leader, self.feedforward = leader, feedforward
        # offsets turning with a virtual leader: rows from Python, a chunk ahead; with a physical
        # leader the kernel turns them itself, each tick, with the heading delivered
        self.turning = formation if formation is not None and not formation.static and formation.leader is not None else None
        turned = formation is not None and not formation.static and formation.leader is None
        shadowed = gate is not None and gate.radio is not None and gate.radio.shadowing > 0.0  # packets only
        self.stepped = stepped(plant)
        if self.stepped and aero is not None:
            raise ConfigError(f"[aero]: plant {plant.name!r} is driven through the Plant protocol; the compiled "
                              "aerodynamics act on MujocoPlant's own arrays (plant = 'mujoco', no method overridden)")
        pa = stepped_arrays(plant) if self.stepped else plant.arrays()
        n, e = net.n_agents, net.n_channels
        self.n, self.max_tilt, self.rate = n, float(timing.max_tilt), float(timing.control_rate)
        self.max_error = float(timing.max_error)  # m: the consensus error that stops a run
        self.own_delay, self.period = float(net.own_delay), float(net.period)
        separation, self.contacts = monitors if monitors is not None else (None, None)
        depth = 0 if sensors is None else sensors.ring.shape[0]
        freezes = gate is not None and gate.schedule is not None and bool(gate.schedule.freeze.any())
        shapes = _shapes(n, e, law.has_in.size, 0 if separation is None else separation.pairs.shape[1], gate is not None,
                         depth, freezes, observer is not None, stack is not None, terms is not None, turned,
                         shadowed)
        self.F, self.fo, f = _pack(shapes[0], _F, np.float64)
        self.I, self.io, i = _pack(shapes[1], _I, np.int64)
        hist = net.history
        f["initial"][:] = hist.initial
        f["initial_tan"][:] = [[fn(x) for x in hist.initial[:, j]] for fn, j in
                               ((math.tan, 3), (math.tan, 4), (math.cos, 3), (math.cos, 4))]  # libm's, as numba's
        f["LK"][0], f["LK"][1] = law.L, law.K
        f["weights"][:] = law.weights
        f["mix"][:] = mixer_table(pa.mixer, pa.lag)
        f["offsets"][:] = 0.0 if law.offsets is None else law.offsets  # turning: set each tick
        if turned:
            f["f_base"][:], i["f_rows"][:] = formation.formation.offsets, formation.rows
        self.found = np.zeros(1)  # the contact sensor's found (a view of sensordata where watched)
        if separation is not None:
            i["watch"][0], i["pairs"][:] = 1, separation.pairs
            f["sep"][:], separation.acc = separation.acc, f["sep"]
        if self.contacts is not None:
            f["prev_vel"][:], self.contacts.prev_vel = self.contacts.prev_vel, f["prev_vel"]
            self.found = self.contacts.found
        self.sensors = sensors
        if sensors is not None:
            i["scfg"][:] = sensors.cfg
            f["bias"][:] = sensors.bias
            f["ring"][:] = sensors.ring
            sensors.ring = f["ring"]
        if observer is not None:
            f["obs"][:], f["obs_shown"][:] = observer.obs, observer.shown
            f["obs_par"][:] = (observer.l1, observer.l2, observer.h, observer.mass, observer.g)
            observer.obs, observer.shown = f["obs"], f["obs_shown"]
            i["ocfg"][:] = (1, -1)
        truth = sensors is not None or freezes or observer is not None
        self.state = f["truth"] if truth else f["s"]  # the true state, recorded
        self.wind = wind
        if aero is not None:
            model, source = aero[0], _thrust_source(pa, plant)
            f["aero"][:] = aero_table(model, aero[1], source, plant.mixer.inverse if source >= 2 else None)
            f["crange"][:] = pa.model.actuator_ctrlrange.reshape(n, -1, 2)[:, :4] if source == 3 else 0.0
            i["acfg"][:] = (1, -1)
        self.gate = gate
        if gate is not None:  # the first tick updates it
            radio = gate.radio
            i["gatecfg"][:] = (1, 0, int(radio is not None), int(gate.keeps_last), 1, 1)
            i["senders"][:], f["radio"][:] = gate.senders, (np.inf, 2.0, 0.0) if radio is None else radio.figures
            gate.draws = not shadowed  # the kernel draws the shadowing's stream, a chunk ahead
        self.lag_act, self.dynprm = pa.act, pa.dynprm
        kp, kd = law.yaw_pd
        f["params"][:] = (law.g, kp, kd, law.mass, *law.inertia, float(law.thesis_map),
                          float(leader is not None or safety is not None), float(law.derivative_source == "current"))
        if stack is not None:
            self._bind_stack(stack.arrays(), f, i, law)
        if terms is not None:
            self._bind_terms(terms, f)
        self.safety = safety
        if safety is not None:
            safety.solve = cbf
            self._held = bool(safety.dv.any())  # whether the held correction is not zero
            f["dv"][:], safety.dv = safety.dv, f["dv"]
            if leader is None:
                f["ff"][:] = f["dv"]
        i["counts"][:] = (e, law.has_in.size)
        i["readers"][:], i["receivers"][:] = net.readers, law.receivers
        i["starts"][:], i["has_in"][:] = law.starts, law.has_in
        if gate is not None:  # the masks as they stand (all up until the first tick's update) make
            # the "blocked" counter, kept by the kernel from the start (a checkpoint restores it in place)
            net.set_channels(gate.up, gate.hold, gate.lost, gate.keeps_last)
        net.bind({name: i[name] for name in ("sent", "delivered", "reordered", "dropped", "queued", "overflow", "blocked")
                  if name in net.counters}, f["last_read"])
        self.packet = net.semantics == "packet"
        self.P, f["pk"][:] = _packet_views(net)
        self.f, self.i = f, i
        self.hist_tan = np.empty((hist.size, 4, n))  # [tan phi, tan theta, cos phi, cos theta] of each slot
        self.lag = -1 if net.lag is None else int(net.lag)
        self.cmd = Wrench(f["act"], f["u"], f["virtual"])
        self.xfrc = pa.ctrl is None
        self.half_hold = 0.5 * timing.steps_per_control * timing.physics_dt  # the wrench is held this long
        self.out = pa.xfrc if self.xfrc else pa.ctrl
        if not self.stepped:
            plant.bind_body_rates(f["truth_nu"] if truth else f["nu"])  # body_rates() reads the kernel's
        self.every, self.last, self.nstep = timing.controls_per_record, timing.n_ticks, timing.steps_per_control
        self.pa = pa
        self.python, self.label = python, label
        # (nstep=n): no plant frame; a plant driven from Python steps itself (its wrench applied by back)
        self.step = plant.step if self.stepped else functools.partial(mujoco.mj_step, plant.model, plant.data)
        # uncompiled, or where MuJoCo's errors cannot be caught in compiled code (guard.unavailable()),
        # the ticks go from Python, mj_step through the bindings
        self.chunks = COMPILED and guard.address() is not None and python is None and not self.stepped
        self._ctx = guard.context()  # the guarded step's jump buffer and an error's message
        # ticks a chunk when the kernel writes the records: ~1 s of simulation, its delays at most 4 MB
        self.chunk = self.every * max(1, min(int(round(self.rate / self.every)), (1 << 19) // max(1, e * self.every)))
        self._D = np.zeros((self.chunk, e))
        self._L = np.zeros((self.chunk if self.packet else 0, e), dtype=bool)  # the messages' losses a tick
        rows = self.chunk if leader is not None else 0  # a virtual leader's free-joint rows and feedforward a tick
        self._lead = (np.zeros((rows, 7)), np.zeros((rows, 6)), np.zeros((rows, n, 3)),
                      np.zeros((rows if self.turning is not None else 0, (2 * n + e) * 10)))
        self._noise = np.zeros((self.chunk if sensors is not None and sensors.noisy else 0, n, 12))  # a sample tick's draw
        self._winds = np.zeros((self.chunk if wind is not None else 0, n, 3))  # each tick's wind
        self._shadows = np.zeros((self.chunk if shadowed else 0, e))  # each tick's shadowing draws
        self._fatal, self._failure = "", None  # MuJoCo's error in a step from Python; the Python stage's StageFailure
        # the ticks' entry (compiled for a new fleet shape in about a minute), for chunks and for a
        # tick from Python (a one-tick chunk: its inputs in the first row of these) alike; compiled
        # now where chunks run, else at the first tick (the row arrays' types: the recorder's later)
        self._entry_fn = self._tick_call = None  # k_run's entry; a tick's, its arguments bound (_bound)
        if self.chunks:
            self._bound(_NO_ROWS, 0.0, 0.0, self._lead)
        self._tick_function()

    def _bound(self, rows, overdue: float, limit: float, lead) -> functools.partial:
        """:func:`k_run`'s entry with this run's arrays and figures bound (:func:`bind`), made in this
        process (a resumed run has the guard and its arrays at other addresses; never kept by a
        checkpoint): ``call(ka, kb, lead, r, base, seen, mode)``. ``rows``, ``overdue``, ``limit``:
        the kernel's recorder rows and their figures (empty: Python records); ``lead``: a virtual
        leader's rows (empty free-joint rows: Python sets the joint)."""
        pa, hist = self.pa, self.net.history
        bound = bind((pa.qpos, pa.qvel, self.F, self.fo, self.I, self.io, hist.buffer, self.hist_tan, self.lag,
                      float(self.rate), self.own_delay, self.period, self.max_tilt, pa.warnings, pa.fatal, self.out,
                      self.half_hold, self.xfrc, self.lag_act, self.dynprm, self.P, self._D, self._L,
                      guard.address() or 0, self._ctx.ctypes.data, _address(pa.model), _address(pa.data), self.nstep,
                      self.every, self.last, rows, float(overdue), float(limit), *lead, self.found, self._noise,
                      pa.xmat, pa.qfrc, self._winds, self._shadows))
        if self._entry_fn is None:
            self._entry_fn = _entry(k_run, bound, 0, 0, 0, False, 0, 0, False, _WHOLE)
        return functools.partial(self._entry_fn, bound, 0)

    @staticmethod
    def _bind_stack(sa, f: dict, i: dict, law) -> None:
        """A flight stack's figures into the workspace and its state onto it (``sa``:
        :meth:`StackController.arrays`); its inputs ``u`` are not the thesis's: NaN, as recorded."""
        station, st, pid = law.station, sa.stack, type(sa.stack) is PidStack
        f["stk_par"][:sa.gains.size] = sa.gains.ravel()
        f["stk_par"][_SP_MASS:] = (sa.mass, sa.g, sa.dt, float(sa.gyroscopic), sa.tick, *sa.inertia,
                                   *(np.zeros(3) if station is None else station), float(station is not None),
                                   *st.position_gain, st.slow if pid else sa.dt)
        i["stkcfg"][:] = (1, sa.every, sa.outer_every, int(sa.reference), 0, int(pid),
                          st.position_every if pid else 1, int(st.count[0]) if pid else 0)
        ints, prevs = f["stk_int"], f["stk_prev"]
        if pid:  # its state becomes views of the workspace
            ints[:], prevs[:], f["stk_dem"][:] = st.integ, st.prev, st.demand
            st.integ, st.prev, st.demand, st.count = ints, prevs, f["stk_dem"], i["stkcfg"][_STK_COUNT:]
        else:
            for name, view in (("i_position", ints[0]), ("i_attitude", ints[1]), ("last_rates", prevs[0])):
                view[:] = getattr(st, name)
                setattr(st, name, view)
        f["u"][:] = np.nan

    @staticmethod
    def _bind_terms(terms, f: dict) -> None:
        """The law's options' figures into the workspace and their state onto it; the compiled
        tick calls their arithmetic (``terms.step``) compiled."""
        f["t_par"][:], f["t_L0"][:], f["t_ref"][:] = terms.par, terms.L0, terms.ref
        for name, key in (("ki", "t_ki"), ("cap", "t_cap"), ("lv", "t_lv"), ("sums", "t_sums"),
                          ("speed_hat", "t_speed"), ("force", "t_force"), ("rate_hat", "t_rate"),
                          ("torque", "t_torque"), ("last", "t_last")):
            f[key][:] = getattr(terms, name)
            setattr(terms, name, f[key])
        terms.par = f["t_par"]
        terms.step = terms_step

    def _messages(self, ka: int, kb: int) -> None:
        """The loss and delay draws of the messages sent in ticks ka..kb, in send order, into the
        rows of those ticks."""
        every, net, rate = int(self.f["pk"][_EVERY]), self.net, self.rate
        for k in range(-(-ka // every) * every, kb + 1, every):
            self._L[k - ka], self._D[k - ka] = net.message_draws(k / rate)

    def _draws(self, ka: int, kb: int) -> None:
        """The sensors' noise of the sample ticks in ka..kb, drawn in sample order, into those ticks' rows."""
        period, sensors = self.sensors.period, self.sensors
        first = -(-ka // period) * period
        count = len(range(first, kb + 1, period))
        if count:
            self._noise[first - ka:kb - ka + 1:period] = sensors.draws(count)

    def _stage_failure(self, code: int, t: float) -> StageFailure:
        """The StageFailure for a stage's non-finite output (its reason names the stage)."""
        if code == _COMMAND:
            return self._failure
        if code == _SENSORS:
            return StageFailure("the sensors ([sensing])", int(self.i["scfg"][_BAD]), t)
        if code == _OBSERVER:
            return StageFailure("the observer ([observer])", int(self.i["ocfg"][1]), t)
        return StageFailure("the aerodynamics ([aero] and [wind])", int(self.i["acfg"][1]), t)

    def _leader_rows(self, ka: int, kb: int) -> None:
        """The virtual leader's free-joint rows and feedforward of ticks ka..kb (one vectorised call
        each), and formation offsets that turn with it (from the chunk's delays, filled first)."""
        from mjquad.vehicles.mujoco_plant import free_joint_rows

        times = np.arange(ka, kb + 1) / self.rate
        q, v, ff, off = self._lead
        r = times.size
        q[:r], v[:r] = free_joint_rows(self.leader.state(times))
        # the kernel's law's feedforward (a Python controller stage has its own)
        ff[:r] = 0.0 if self.feedforward is None else self.feedforward(times)[:, None, :]
        if self.turning is not None:
            delays = self._D[:r] if self.lag < 0 else np.broadcast_to(self._D[0], (r, self._D.shape[1]))
            rows, ff_formation = self.turning.block(times, delays)
            off[:r] = rows.reshape(r, -1)
            ff[:r] += ff_formation

    def _fill(self, ka: int, kb: int) -> None:
        """The inputs Python draws for ticks ka..kb (a chunk, or the one tick a tick from Python
        runs), in tick order, into their rows: the channels' delays (the sampler called in tick
        order, or its vectorised ``block``; a constant delay: row 0), the messages' draws, a
        virtual leader's rows, the sensors' noise, the wind and the radio shadowing's draws."""
        D, rate, block = self._D, self.rate, self.net.delay_block  # block: a sampler's vectorised form, or None
        if self.packet:
            self._messages(ka, kb)
        elif self.lag >= 0:
            D[0] = self.net.delays_at(ka / rate)  # a constant delay: the same row at every time
        elif block is not None:
            block(np.arange(ka, kb + 1) / rate, D[:kb - ka + 1])
        else:
            for j in range(kb - ka + 1):
                D[j] = self.net.delays_at((ka + j) / rate)
        if self.leader is not None:
            self._leader_rows(ka, kb)
        if self._noise.size:
            self._draws(ka, kb)
        if self.wind is not None:
            self.wind(ka, kb, self._winds)
        if self._shadows.size:
            self._shadows[:kb - ka + 1] = self.gate.shadow_draws(kb - ka + 1)

    def run_chunks(self, bar, rec, start: int = 0, after=None, per_tick: bool = False) -> tuple[str, float | None, str]:
        """The run's ticks, (status, status time [s], reason): in compiled chunks, or one tick at a
        time from Python (:meth:`one`: ``per_tick``, a Python controller stage, a plant stepped
        through the protocol, or no compiled chunks), each tick then a one-tick chunk. The same
        compiled stages run in the same order either way, and :meth:`outcome` reads every chunk's
        code. An in-memory recorder's rows are written by the kernel, about a simulated second a
        chunk; any other recorder is called from Python at each record tick (a chunk ends there).
        Python draws each chunk's inputs (:meth:`_fill`) and updates the progress bar; Ctrl-C is
        seen between chunks. ``rec``: the run's recorder; ``start``: the first tick (a resumed
        run's, its previous tick recorded and not yet stepped); ``after(k)``: called at the end of
        a chunk that ends on a record tick, before its last tick's physics steps (checkpoints, a
        watcher)."""
        every, last = self.every, self.last
        single = per_tick or not self.chunks
        mine = None if single else _recorder_rows(rec)  # None: the recorder is called from Python at each record tick
        if not single:
            run = self._bound(mine if mine is not None else _NO_ROWS, getattr(rec, "overdue", 0.0), self.max_error,
                              self._lead)
        one, ka = self.one, start
        stop = start  # the last tick run: Ctrl-C from here on stops the run there (its record done or not)
        try:
            while True:
                if single:
                    kb = ka
                elif mine is not None:
                    kb = min(last, ka + self.chunk - 1)
                else:
                    kb = min(last, -(-ka // every) * every)
                if self.safety is not None:
                    kb = min(kb, self._next_update(ka))
                if not single:  # a tick from Python draws its own (front)
                    self._fill(ka, kb)
                sub, seen = ka, False  # the chunk goes on from a tick whose contacts Python looked at
                while True:
                    try:
                        if single:
                            code, k, r = one(ka, ka > 0)
                        else:
                            code, k, r = run(sub, kb, sub > 0 and not seen, rec.n if mine is not None else 0, ka, seen,
                                             _WHOLE)
                    except SystemError as e:  # a MuJoCo callback's exception: the chunk's rows are not kept
                        guard.raise_callback_error(e)
                    # no call before these three: CPython sees a pending Ctrl-C at a call, so the kernel's
                    # rows and the stop tick are taken together
                    stop = k
                    if mine is not None:
                        rec.n = r
                    if code != _CONTACT and code != _GATE:
                        break
                    self._look(k, code)
                    sub, seen = k, True
                end = self.outcome(ka, k, code, mine is not None)
                if end is not None:
                    return end
                if mine is not None or k % every == 0 or k == last:
                    bar.update(k / self.rate)
                    if k == last:
                        return "completed", None, ""
                    if after is not None:
                        after(k)
                ka = k + 1
        except KeyboardInterrupt:
            return "interrupted", stop / self.rate, ""

    def outcome(self, ka: int, k: int, code: int, written: bool) -> tuple[str, float, str] | None:
        """What ticks ka..k make of the run, ``code`` the last one's (from the compiled chunks or
        from Python): (status, status time [s], reason) where it stops, else None. Python's part of
        those ticks first: the delivery's ages, the safety filter's, the newest published sample
        and, where the kernel has not ``written`` the rows, tick k's record and consensus check."""
        net, hist, rate, every, last = self.net, self.net.history, self.rate, self.every, self.last
        t = k / rate
        # the ages of the last tick that delivered (a stop before tick k's delivery: k - 1, whose
        # ages the previous chunk left when k is its first); a packet network's are the kernel's
        done = k if code in (_OK, _CONSENSUS, _AERO, _OBSERVER) else k - 1
        if not self.packet and done >= ka:
            net.age = self._D[done - ka if self.lag < 0 else 0].copy()
        # a run stopped in this chunk: the filter's part of the ticks whose laws ran (to `done`)
        why = self._filter(ka, done, True) if code != _OK and done >= ka else ""
        if code == _CONSENSUS:  # its update failing at tick k comes first
            return ("failed", t, why) if why else ("diverged", t, f"consensus error beyond {self.max_error:g} m")
        if code == _MJ_ERROR:  # in the steps after tick k - 1, as the bindings' FatalError there
            hist.latest = k - 1
            return "failed", (k - 1) / rate, guard.reason(self._fatal or guard.message(self._ctx))
        if code in (_SENSORS, _AERO, _OBSERVER, _COMMAND):
            hist.latest = k - 1
            return "failed", t, self.record(k, t, self.state, None, None, str(self._stage_failure(code, t)))
        if code > _OK:
            hist.latest = k - 1
            if code == _AHEAD:
                raise RuntimeError("history read ahead of the newest published sample")
            return "diverged", t, self.record(k, t, self.f["s"], None, None, REASONS.get(code) or self.plant.problem())
        hist.latest = k
        why = self._filter(ka, k, written and (k % every == 0 or k == last))
        if why:
            return "failed", t, why
        if not written and (k % every == 0 or k == last):  # the loop's record (and its extra columns:
            # the rotors') and its consensus check, at a record tick
            reason = self.record(k, t, self.state, self.cmd, Delivery(self.f["stacked"], self.n, net.age), "")
            if reason:
                return "diverged", t, reason
        return None

    def physics(self) -> int:
        """One control period's physics from Python: its code (:data:`_MJ_ERROR` where MuJoCo
        raised, its message kept for the status)."""
        try:
            self.step(self.nstep)
        except mujoco.FatalError as exc:
            self._fatal = str(exc)
            return _MJ_ERROR
        return _OK

    def one(self, k: int, first: bool) -> tuple[int, int, int]:
        """Tick k from Python as a one-tick chunk, the physics from tick k - 1 first where
        ``first``: (its code, k, 0), as a compiled chunk returns."""
        code = self.physics() if first else _OK
        if code == _OK:
            code = self.back(k, *self.front(k))
        return code, k, 0

    def tick(self, k: int) -> tuple[str, float, str] | None:
        """Tick k from Python, its physics not stepped: what it makes of the run (:meth:`outcome`)."""
        return self.outcome(k, k, self.back(k, *self.front(k)), False)

    def _filter(self, ka: int, k: int, recorded: bool) -> str:
        """The safety filter's part of ticks ka..k (:meth:`_safety`), before tick k's record: "" or, where its correction is not finite, the failure's reason (tick k
        recorded with it unless the kernel ``recorded`` the tick already)."""
        if self.safety is None:
            return ""
        try:
            self._safety(ka, k)
        except StageFailure as exc:
            if not recorded:
                self.record(k, k / self.rate, self.state, None, None, str(exc))
            return str(exc)
        return ""

    def _next_update(self, ka: int) -> int:
        """The first tick from ka at which the safety filter updates its correction."""
        calls, every = self.safety._k, self.safety.every
        return ka + (-calls) % every

    def _safety(self, ka: int, k: int, ages: np.ndarray | None = None) -> None:
        """The safety filter's part of ticks ka..k, whose laws flew its held correction (a chunk
        ends at an update tick): its counters, and at an update tick k the new correction from
        tick k's state, delivery (its channels' ``ages``; None: the network's last) and the law's
        own virtual inputs, applied from tick k + 1."""
        sf, f = self.safety, self.f
        dv, n = f["dv"], k - ka + 1
        held = self._held
        update = (sf._k + n - 1) % sf.every == 0
        sf.ticks += n
        sf._k += n
        sf.active += (n - 1) * held
        if update:
            ages = self.net.age if ages is None else ages
            sf._update(k / self.rate, f["s"], Delivery(f["stacked"], self.n, ages), f["virtual"] - dv)
            if self.leader is None:
                f["ff"][:] = dv
            self._held = bool(dv.any())
        sf.active += self._held

    def _look(self, k: int, code: int) -> None:
        """Python's part of tick k where the kernel stopped for it: the contact monitor's tick (it
        found contacts, or one was open) and the gate's (called where nothing changes, it changes
        nothing)."""
        if code == _CONTACT:
            self.contacts.tick(k / self.rate)
            self.i["watch"][1] = int(bool(self.contacts.active))
        if self.gate is not None:
            self._gate_tick(k)

    def _gate_tick(self, k: int) -> None:
        """The gate at tick k from the true positions, its masks onto the network and the workspace."""
        gate, net, i, t = self.gate, self.net, self.i, k / self.rate
        gate.update(t, self.pa.qpos[:, 0:3])
        net.set_channels(gate.up, gate.hold, gate.lost, gate.keeps_last)
        chan, cfg = i["chan"], i["gatecfg"]
        chan[0], chan[1], chan[2] = gate.up, gate.hold, gate.base_up()
        cfg[_ALL_UP] = int(bool(gate.up.all()))
        grounded = i["grounded"]
        grounded[0] = np.where(gate.cut, 2, np.where(gate.rotor_cut.any(axis=1), 1, 0))
        i["rotor_cut"][:] = gate.rotor_cut  # (N, R): R is 1 (none stopped yet) or the rotors
        frozen = i["frozen"]
        frozen[0] = gate.frozen
        frozen[1] |= gate.new_freezes()
        nxt = gate.next_change()  # a tick at or before it (a tick early updates nothing)
        cfg[_NEXT] = max(k + 1, int(math.floor((nxt - 1e-6) * self.rate))) if math.isfinite(nxt) else 1 << 62

    def stage_inputs(self, t: float, d) -> tuple:
        """What a Python controller stage gets at time ``t`` after :func:`k_run` stopped before it
        (``d``: the delays ``front`` drew, or None): copies of the sensed state, the delivery (its
        ages: the messages' on packets, the sampler's delays on a signal) and the body rates."""
        f = self.f
        ages = self.net.age if self.packet else self.net.delays_at(t) if d is None else d
        return f["s"].copy(), Delivery(f["stacked"].copy(), self.n, np.array(ages, dtype=float)), f["nu"].copy()

    def _call(self, k: int, t: float, d) -> int:
        """The Python controller stage of tick k between the halves of :func:`k_run`: called with
        :meth:`stage_inputs`, its command checked and written into the workspace; the back half's
        code."""
        f = self.f
        state, delivery, nu = self.stage_inputs(t, d)
        cmd = self.python(t, state, delivery, nu)
        StageFailure.check(f"the controller ({self.label})", cmd.actuators, t)
        f["act"][:] = cmd.actuators
        f["u"][:] = np.nan if cmd.u is None else cmd.u
        f["virtual"][:] = np.nan if cmd.virtual is None else cmd.virtual
        return self._tick_entry(k, _BACK)

    def _tick_function(self) -> None:
        """``front`` and ``back``, the halves of a tick from Python around its controller stage
        (:func:`k_run`'s, a one-tick chunk each), as closures over this run's buffers (a tick then looks up
        locals, not some thirty attributes)."""
        plant, pa = self.plant, self.pa
        q, v, D, out, rate, fill, leader = pa.qpos, pa.qvel, self._D, self.out, self.rate, self._fill, self.leader
        lead_q, lead_v = self._lead[:2]
        packet, f = self.packet, self.f
        watched, pairs, sep, contacts = self.i["watch"][0] != 0, self.i["pairs"].ravel(), f["sep"], self.contacts
        gate_tick = self._gate_tick if self.gate is not None else None
        # the leader's joint set here, not by the kernel (empty rows)
        no_lead = (lead_q[:0], lead_v[:0], *self._lead[2:])
        call, from_python = self.python is not None, self.stepped
        cuts = self.gate if from_python and self.gate is not None else None

        def front(k: int):
            """Tick k up to its controller stage (all of it where the kernel's law is the stage), as
            a one-tick chunk of :func:`k_run`, its inputs drawn as a chunk's: (the code, the
            channels' delays of a signal network or None)."""
            t = k / rate
            fill(k, k)
            if leader is not None:  # as the chunks set its free joint; a plant from Python is told
                if from_python:
                    plant.set_agent_state(0, leader.state(t))
                else:
                    q[0], v[0] = lead_q[0], lead_v[0]
            if from_python:  # the plant's state and body rates as it gives them
                q[:], v[:] = plant.state(), plant.body_rates()
            if watched:  # the monitors, as in the chunks (the contact monitor every tick)
                separation(q, pairs, sep, t)
                if contacts is not None:
                    contacts.tick(t)
            if gate_tick is not None:
                gate_tick(k)
            return entry(k, _FRONT if call else _WHOLE), (None if packet else D[0].copy())

        def entry(k: int, mode: int) -> int:
            """Tick k (``mode``: the whole tick, or a half around a Python stage) as a one-tick
            chunk of :func:`k_run`: the monitors and the gate done (``seen``), the leader's joint
            set, nothing recorded there; its code."""
            if self._tick_call is None:
                self._tick_call = self._bound(_NO_ROWS, 0.0, 0.0, no_lead)
            return self._tick_call(k, k, False, 0, k, True, mode)[0]

        def back(k: int, code: int, d) -> int:
            """Tick k from its controller stage on (a Python stage called here; its non-finite
            command: :data:`_COMMAND`): the tick's code, for :meth:`outcome`."""
            if code == _CALL:
                try:
                    code = self._call(k, k / rate, d)
                except StageFailure as exc:
                    self._failure = exc
                    return _COMMAND
            if from_python and code == _OK:  # the plant gets the tick's wrench (and a gate's rotor cuts), as on MuJoCo's ctrl
                plant.apply(out[:, 0].copy(), out[:, 1:4].copy())
                if cuts is not None and cuts.rotor_cut.any():
                    plant.cut_rotors(cuts.rotor_cut)
            return code

        self.front, self.back, self._tick_entry = front, back, entry
