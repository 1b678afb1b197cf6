"""The thesis law's stages, written once in loop form over one fleet's rows.

The compiled tick (:mod:`mjquad.sim.kernel`) compiles these functions and composes them; the
law called from Python (:class:`mjquad.control.thesis.ThesisController`, the predictor, a safety
filter's torque map, analysis) calls the same functions through :func:`form`, which hands back
the kernel's compiled form once the kernel has registered it in :data:`mjquad.core.compiled.COMPILED`, else the
function as written (no numba, ``MJQUAD_NO_COMPILE=1``: the same floats, interpreted).

Arrays, thesis order (Appendix A.2): a state row ``[x y z, phi theta psi, xd yd zd, phid thetad
psid]`` (12,); a chain row ``[z zd, x xd v vd, y yd w wd]`` (10,). The angles' tangents and
cosines come precomputed (the tick keeps them per history slot). Loops, ``math`` and array
indexing only: the compiled tick compiles exactly this code. Never imports mujoco.
"""

from __future__ import annotations

from mjquad.core.compiled import form  # noqa: F401  (the classes call stages.form)


def chain_rows(x, tp, tt, cp, ct, g, out, o):
    """The chain coordinates of state rows ``x`` (R, 12) into ``out[o:o + R]`` (10 columns), from
    their tan phi ``tp``, tan theta ``tt``, cos phi ``cp`` and cos theta ``ct`` (R,) each:
    ``v = g tan theta``, ``w = -g tan phi`` and their rates (3.30)-(3.34)."""
    for q in range(x.shape[0]):
        r = o + q
        out[r, 0], out[r, 1] = x[q, 2], x[q, 8]
        out[r, 2], out[r, 3] = x[q, 0], x[q, 6]
        out[r, 4] = g * tt[q]
        out[r, 5] = g * x[q, 10] / (ct[q] * ct[q])
        out[r, 6], out[r, 7] = x[q, 1], x[q, 7]
        out[r, 8] = -g * tp[q]
        out[r, 9] = -g * x[q, 9] / (cp[q] * cp[q])


def graph_rows(chains, off, n, receivers, weights, starts, has_in, diff, net):
    """The graph sum ``net`` (N, 10), ``sum_j a_ij (s_i(t - tau) - s_j(t - tau_ij))``
    of ``chains - off`` over the receiver-sorted channels, from the chain rows (N current, then
    the N delivered own rows, then one per channel); the channels' ``receivers`` and ``weights``
    (E,), the agents that hear any (``has_in``) and where their channels start (``starts``).
    ``diff`` (E, 10): scratch."""
    e = receivers.size
    for c in range(e):
        w = weights[c]
        own, sender = n + receivers[c], 2 * n + c
        for j in range(10):
            diff[c, j] = ((chains[own, j] - off[own, j]) - (chains[sender, j] - off[sender, j])) * w
    for i in range(n):
        for j in range(10):
            net[i, j] = 0.0
    for h in range(has_in.size):
        a, b = starts[h], (starts[h + 1] if h + 1 < starts.size else e)
        for j in range(10):
            v = 0.0
            for c in range(a, b):
                v += diff[c, j]
            net[has_in[h], j] = v


def virtual_rows(chains, off, net, L, K, has_ff, ff, virtual):
    """The virtual inputs ``l (s - D) - k net`` (N, 3) [z, y, x] of (4.2)/(4.7): ``chains[:N]``
    less the offsets ``off[:N]`` through the local gains ``L`` (10, 3), the graph sum through the
    network gains ``K``; ``has_ff``: each follower's ``ff`` (N, 3) added (a virtual leader's input
    beyond its local law, turning offsets' highest derivative, a safety filter's correction)."""
    for i in range(virtual.shape[0]):
        for col in range(3):
            al, ak = 0.0, 0.0
            for j in range(10):
                al += (chains[i, j] - off[i, j]) * L[j, col]
                ak += net[i, j] * K[j, col]
            virtual[i, col] = al - ak
            if has_ff and i > 0:
                virtual[i, col] += ff[i, col]


def inverse_rows(s, chains, virtual, trig, g, kp, kd, u):
    """(5.1)-(5.4): the thesis inputs ``u`` (N, 4) ``[T/m, phi_dd, theta_dd, psi_dd]`` from the
    virtual inputs (N, 3), the current chain rows ``chains[:N]`` and ``trig`` (4, N) (cos phi,
    sin phi, cos theta, sin theta); the yaw loop's gains ``kp``, ``kd``."""
    gg = g * g
    for i in range(u.shape[0]):
        v, vd, w, wd = chains[i, 4], chains[i, 5], chains[i, 8], chains[i, 9]
        u[i, 0] = (virtual[i, 0] + g) / (trig[0, i] * trig[2, i])
        u[i, 1] = (virtual[i, 1] - 2.0 * wd * wd * w / (gg + w * w)) / -(g + w * w / g)
        u[i, 2] = (virtual[i, 2] - 2.0 * vd * vd * v / (gg + v * v)) / (g + v * v / g)
        u[i, 3] = -kp * s[i, 5] - kd * s[i, 11]


def torque_rows(s, nu, u, trig, mass, inertia, thesis_map, act):
    """The wrench ``act`` (N, 4) ``[T, tau_B]`` [N, N m] that realises the thesis inputs ``u``:
    ``T = m u1``, and the body torque that gives ``eta_dd = u[:, 1:4]`` on a rigid body with
    diagonal ``inertia`` (3,) [kg m^2] at Euler rates ``s[:, 9:12]`` and body rates ``nu`` (N, 3):
    ``tau_B = I (W eta_dd + Wdot eta_d) + nu x I nu``; ``thesis_map``: ``W^T`` times that, (3.13)
    as printed (erratum 2). ``trig`` (4, N): cos phi, sin phi, cos theta, sin theta."""
    for i in range(act.shape[0]):
        act[i, 0] = mass * u[i, 0]
        cp, sp, ct, st = trig[0, i], trig[1, i], trig[2, i], trig[3, i]
        dphi, dtheta, dpsi = s[i, 9], s[i, 10], s[i, 11]
        a1, a2, a3 = u[i, 1], u[i, 2], u[i, 3]
        # nu_dot = W eta_dd + Wdot eta_d (W and Wdot of core/rotation.py written out)
        nd0 = a1 - st * a3 - ct * dtheta * dpsi
        nd1 = cp * a2 + ct * sp * a3 - sp * dphi * dtheta + (ct * cp * dphi - st * sp * dtheta) * dpsi
        nd2 = -sp * a2 + ct * cp * a3 - cp * dphi * dtheta - (st * cp * dtheta + ct * sp * dphi) * dpsi
        n0, n1, n2 = nu[i, 0], nu[i, 1], nu[i, 2]
        h0, h1, h2 = inertia[0] * n0, inertia[1] * n1, inertia[2] * n2  # angular momentum, body axes
        t0 = inertia[0] * nd0 + (n1 * h2 - n2 * h1)
        t1 = inertia[1] * nd1 + (n2 * h0 - n0 * h2)
        t2 = inertia[2] * nd2 + (n0 * h1 - n1 * h0)
        if thesis_map:
            t0, t1, t2 = t0, cp * t1 - sp * t2, -st * t0 + ct * sp * t1 + ct * cp * t2
        act[i, 1], act[i, 2], act[i, 3] = t0, t1, t2


def setpoint_rows(chains, net, off, L, K, s, ref, flies, kp, station, has_station, law_sp):
    """The law as an outer loop (:meth:`mjquad.control.thesis.ThesisController.setpoints`): each
    vehicle's demand the z chain's law on x, y and z, ``a = l_2 [p, v] - k_2 net``, sent as the
    position setpoint ``p + a / K_p`` with its own velocity (``ref``'s (N, 9) where it ``flies``
    the onboard reference); the leader (agent 0) holds ``station`` (3,) where ``has_station``,
    else its position, velocity 0; yaw 0, every vehicle tracked. ``law_sp`` (N, 11): setpoint
    rows (:data:`mjquad.control.flight.SP_COLS`). ``kp`` (3,): the stack's position gain [1/s^2]."""
    lz, lzd, kz, kzd = L[0, 0], L[1, 0], K[0, 0], K[1, 0]
    for i in range(s.shape[0]):
        for a in range(3):
            c = 2 if a == 0 else 6 if a == 1 else 0  # the x, y, z chains' first coordinate
            acc = lz * (chains[i, c] - off[i, c]) + lzd * (chains[i, c + 1] - off[i, c + 1]) - kz * net[i, c] \
                - kzd * net[i, c + 1]
            p = ref[i, a] if flies else s[i, a]
            if i == 0:
                law_sp[i, a] = station[a] if has_station else p
                law_sp[i, 3 + a] = 0.0
            else:
                law_sp[i, a] = p + acc / kp[a]
                law_sp[i, 3 + a] = ref[i, 3 + a] if flies else s[i, 6 + a]
            law_sp[i, 6 + a] = 0.0
        law_sp[i, 9], law_sp[i, 10] = 0.0, 1.0
