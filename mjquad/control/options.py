"""Options of the thesis law for real vehicles: leader station-keeping and integral action.

The thesis's local gains put a pole at zero on every chain (``l2[0] = l4[0] = 0``): the leader has
no position feedback and nothing integrates a steady disturbance, so on a real vehicle (drag,
wind, a heavier plant, an offset centre of mass) the leader drifts and the followers settle off
it. Both options act on the law's virtual inputs, in its chain coordinates:

* ``station_pole = p`` moves the leader's zero pole to ``-p`` on each chain: its local gains
  become those of ``(s + p) s^-1 det(sI - A - B l)`` (z: poles ``-p, -1``; x, y: ``-p, -1, -2, -3``
  with the thesis gains), acting on the leader's position minus its station (its initial position).
* ``station_integral = (ki_z, ki_xy)`` adds integral action to the station-keeping: the leader's
  chains become ``s (s^n - l s^...) + ki`` (checked stable when built).
* ``integral_gain = (ki_z, ki_xy)`` subtracts ``ki sum_t e dt`` from each follower's virtual input
  of each chain, where ``e`` is its delayed consensus error on the chain's position (the graph sum
  the law already forms): PI consensus. Every integral sum is clamped (anti-windup) where its term
  reaches ``integral_limit`` [z chain, x and y chains], in the chain's input units: a z chain's
  input is an acceleration (``z'' = u' + d``: 3 m/s^2 cancels a 30 % heavier vehicle); an x or y
  chain's is ``g`` times an angular acceleration (``v'' = g theta''``: 100 m/s^4 cancels about
  10 rad/s^2, a 1.4 cm centre-of-mass offset on the Hummingbird).

* ``disturbance_bandwidth = (w_a, w_u)`` estimates each agent's steady disturbances with
  extended-state observers on its own measured state, and cancels them. At the force level the
  observer runs on the chain velocities (``z'' = u' + d_z``, ``x'' = v + d_x``, ``y'' = w + d_y``;
  drag, wind, a mass error). At the torque level it runs on the tilt rates (``v'' = u' + d_v``,
  ``w'' = u' + d_w``; a centre-of-mass offset, a rotor mismatch). Each observer has the double pole
  ``-w`` [rad/s]. The law then acts on ``v + d_x``, the tilt that balances the force, instead of
  on ``v``: the term ``l_v d_x``. It subtracts ``d_z``, ``d_v`` and ``d_w`` from the inputs
  (0: off).

With every option off the law is the thesis's, bit for bit (:class:`ThesisController` does not
build these terms). This module never imports mujoco.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from mjquad.core.errors import ConfigError

# chain-coordinate columns (mjquad.control.thesis): z zd, x xd v vd, y yd w wd
_Z, _ZD, _X, _XD, _V, _VD, _Y, _YD, _W, _WD = range(10)
POSITIONS = (_Z, _Y, _X)  # the position column of each virtual input's chain [z, y, x]
_CHAINS = ((_Z, _ZD), (_Y, _YD, _W, _WD), (_X, _XD, _V, _VD))  # the columns of each virtual input's chain
MAX_POLE = 10.0  # 1/s: past the thesis's fastest local pole (-3) by a margin; the attitude loop is faster still
MAX_INTEGRAL_GAIN = 10.0
MAX_BANDWIDTH = 100.0  # rad/s: an Euler-stepped observer needs w dt << 1 (10 ms ticks at least 100 Hz)
MAX_BAND = 1000.0  # m: a run stops when the consensus error passes 1000 m
MAX_LIMIT = 1000.0  # m/s^2 (z: a hundred g), m/s^4 (x, y: 100 rad/s^2 of angular acceleration)


@dataclasses.dataclass(frozen=True)
class ThesisOptions:
    """The thesis law's options, keys of the ``[controller]`` table (all off: the thesis law)."""

    station_pole: float = dataclasses.field(default=0.0, metadata={
        "doc": "leader station-keeping: the leader's zero pole of each chain moved to -station_pole, acting on "
               "its position minus its initial position (0: off, the thesis's leader, no position feedback)",
        "unit": "1/s"})
    station_integral: tuple[float, ...] = dataclasses.field(default=(0.0, 0.0), metadata={
        "doc": "integral action of the station-keeping [z chain, x and y chains] on the leader's station error "
               "(needs station_pole > 0; 0: off)", "unit": "1/s^3, 1/s^5"})
    integral_gain: tuple[float, ...] = dataclasses.field(default=(0.0, 0.0), metadata={
        "doc": "PI consensus: integral action [z chain, x and y chains] on each follower's delayed consensus "
               "error (0: off)", "unit": "1/s^3, 1/s^5"})
    integral_limit: tuple[float, ...] = dataclasses.field(default=(3.0, 100.0), metadata={
        "doc": "anti-windup: each integral term is clamped at this size [z chain, x and y chains], in the chain's "
               "input units", "unit": "m/s^2, m/s^4"})

    integral_band: float = dataclasses.field(default=0.5, metadata={
        "doc": "anti-windup: errors are clipped to +-integral_band before they are integrated, so that the "
               "transient of a large initial error winds the integral up slowly", "unit": "m"})

    disturbance_bandwidth: tuple[float, ...] = dataclasses.field(default=(0.0, 0.0), metadata={
        "doc": "disturbance estimate: the bandwidths of the observers [force level on the velocities, torque "
               "level on the tilt rates] whose estimates the law cancels (0: off)", "unit": "rad/s"})

    def __post_init__(self):
        p = self.station_pole
        if isinstance(p, bool) or not isinstance(p, (int, float)) or not 0.0 <= p <= MAX_POLE:
            raise ConfigError(f"controller.station_pole = {p!r}: expected a pole in [0, {MAX_POLE:g}] 1/s (0: off)")
        for key in ("station_integral", "integral_gain"):
            ki = getattr(self, key)
            ok = isinstance(ki, (tuple, list)) and len(ki) == 2 and all(
                isinstance(x, (int, float)) and not isinstance(x, bool) and 0.0 <= x <= MAX_INTEGRAL_GAIN for x in ki)
            if not ok:
                raise ConfigError(f"controller.{key} = {ki!r}: expected 2 gains [z, x and y] in "
                                  f"[0, {MAX_INTEGRAL_GAIN:g}] (0: off)")
            object.__setattr__(self, key, tuple(float(x) for x in ki))
        w = self.disturbance_bandwidth
        if not (isinstance(w, (tuple, list)) and len(w) == 2 and all(
                isinstance(x, (int, float)) and not isinstance(x, bool) and 0.0 <= x <= MAX_BANDWIDTH for x in w)):
            raise ConfigError(f"controller.disturbance_bandwidth = {w!r}: expected 2 bandwidths [force, torque] in "
                              f"[0, {MAX_BANDWIDTH:g}] rad/s (0: off)")
        object.__setattr__(self, "disturbance_bandwidth", tuple(float(x) for x in w))
        if any(self.station_integral) and p == 0.0:
            raise ConfigError(f"controller.station_integral = {list(self.station_integral)!r}: needs station_pole > 0 "
                              "(an integral on the leader's position without position feedback is unstable)")
        lim = self.integral_limit
        if not (isinstance(lim, (tuple, list)) and len(lim) == 2 and all(
                isinstance(x, (int, float)) and not isinstance(x, bool) and 0.0 < x <= MAX_LIMIT for x in lim)):
            raise ConfigError(f"controller.integral_limit = {lim!r}: expected 2 limits [z in m/s^2, x and y in m/s^4] "
                              f"in (0, {MAX_LIMIT:g}]")
        object.__setattr__(self, "station_pole", float(p))
        object.__setattr__(self, "integral_limit", tuple(float(x) for x in lim))
        band = self.integral_band
        if isinstance(band, bool) or not isinstance(band, (int, float)) or not 0.0 < band <= MAX_BAND:
            raise ConfigError(f"controller.integral_band = {band!r}: expected an error in (0, {MAX_BAND:g}] m")
        object.__setattr__(self, "integral_band", float(band))

    def check_rate(self, control_rate: float) -> None:
        """The observers are stepped once a control tick (Euler): each bandwidth at most half the rate."""
        for name, w in zip(("force", "torque"), self.disturbance_bandwidth):
            if w > 0.5 * control_rate:
                raise ConfigError(f"controller.disturbance_bandwidth = {list(self.disturbance_bandwidth)!r}: the {name} "
                                  f"observer is stepped once a control tick; expected at most {0.5 * control_rate:g} "
                                  "rad/s (half the control rate)")

    @property
    def active(self) -> bool:
        """Whether any option changes the thesis law."""
        return self.station_pole > 0.0 or any(self.integral_gain) or any(self.disturbance_bandwidth)


def station_gains(local: tuple, pole: float) -> np.ndarray:
    """A chain's local gains ``l`` (``u' = l [x, x', ...]``, ``l[0] = 0``) with the zero pole of
    ``s^n - l[n-1] s^(n-1) - ... - l[0]`` moved to ``-pole``."""
    c = np.concatenate([[1.0], -np.asarray(local, dtype=float)[::-1]])  # monic, highest power first
    if c[-1] != 0.0:
        raise ConfigError(f"controller.station_pole: the local gains {list(local)!r} have no pole at zero to move")
    rest = np.polydiv(c, [1.0, 0.0])[0]  # the other poles' polynomial
    return -np.polymul(rest, [1.0, pole])[1:][::-1]


# LawTerms.par: its flags and figures, for terms_step
_STATION, _INTEGRAL, _BAND, _DT, _FA0, _FA1, _FU0, _FU1, _OBS_A, _OBS_U, _STARTED = range(11)
PAR_SIZE = 11


def terms_step(s, s_law, net, par, L0, ref, ki, cap, lv, sums, speed_hat, force, rate_hat, torque, last, out):
    """The options' addition ``out`` (N, 3) [z, y, x] to the virtual inputs, from the law's current
    chain coordinates ``s`` and ``s_law`` (``s - offsets``) and its graph sum ``net`` (N, 10); steps
    the integral ``sums`` and the observers (state, in place) in loops over the agents. ``par``:
    :data:`PAR_SIZE` flags and figures (its ``_STARTED`` entry is state). Plain Python where
    :class:`LawTerms` is called; the compiled tick compiles this same function."""
    n = s.shape[0]
    for i in range(n):
        for c in range(3):
            out[i, c] = 0.0
    for i in range(n):
        for c in range(3):
            e = net[i, POSITIONS[c]]  # the leader's row is zero: it hears nobody
            if i == 0 and par[_STATION] != 0.0:
                v = 0.0
                for j in range(10):
                    v += (s_law[0, j] - ref[j]) * L0[j, c]
                out[0, c] = v
                e = s_law[0, POSITIONS[c]] - ref[POSITIONS[c]]
            if par[_INTEGRAL] != 0.0:  # errors clipped first: a large transient winds up slowly
                band, lim = par[_BAND], cap[i, c]
                x = sums[i, c] + min(max(e, -band), band) * par[_DT]
                sums[i, c] = min(max(x, -lim), lim)
                out[i, c] -= ki[i, c] * sums[i, c]
    if par[_OBS_A] == 0.0 and par[_OBS_U] == 0.0:
        return
    dt = par[_DT]
    for i in range(n):
        if par[_STARTED] == 0.0:  # the observers start at the first tick's measurement
            speed_hat[i, 0], speed_hat[i, 1], speed_hat[i, 2] = s[i, _ZD], s[i, _YD], s[i, _XD]
            rate_hat[i, 0], rate_hat[i, 1] = s[i, _WD], s[i, _VD]
        else:
            if par[_OBS_A] != 0.0:  # z'' = u'_z + d_z, y'' = w + d_y, x'' = v + d_x
                for c in range(3):
                    speed = s[i, _ZD] if c == 0 else s[i, _YD] if c == 1 else s[i, _XD]
                    accel = last[i, 0] if c == 0 else s[i, _W] if c == 1 else s[i, _V]
                    inn = speed - speed_hat[i, c]
                    speed_hat[i, c] += dt * (accel + force[i, c] + par[_FA0] * inn)
                    force[i, c] += dt * par[_FA1] * inn
            if par[_OBS_U] != 0.0:  # w'' = u'_y + d_w, v'' = u'_x + d_v
                for c in range(2):
                    inn = (s[i, _WD] if c == 0 else s[i, _VD]) - rate_hat[i, c]
                    rate_hat[i, c] += dt * (last[i, 1 + c] + torque[i, c] + par[_FU0] * inn)
                    torque[i, c] += dt * par[_FU1] * inn
        out[i, 0] -= force[i, 0]
        for c in range(2):
            out[i, 1 + c] += lv[i] * force[i, 1 + c] - torque[i, c]
    par[_STARTED] = 1.0


def _hurwitz(coeffs: np.ndarray) -> bool:
    return bool(np.all(np.real(np.roots(coeffs)) < 0.0))


class LawTerms:
    """The options' additions to the virtual inputs, ``(N, 3)`` a tick (state: the integral sums,
    ``(N, 3)`` [z, y, x], updated in place: a checkpoint keeps them).

    Args:
        options: the :class:`ThesisOptions` (active).
        l2, l4: the law's local gains; n_agents: N; dt: the control period [s];
        station: ``(3,)`` the leader's station [m] (its initial position).
    """

    def __init__(self, options: ThesisOptions, l2, l4, n_agents: int, dt: float, station):
        self.dt = float(dt)
        n = int(n_agents)
        self.station = options.station_pole > 0.0
        self.L0 = np.zeros((10, 3))  # the leader's extra local gains (its new law minus the thesis's)
        self.ref = np.zeros(10)
        if self.station:
            p = options.station_pole
            for col, local in zip(range(3), (l2, l4, l4)):
                new = station_gains(local, p)
                self.L0[list(_CHAINS[col]), col] = new - np.asarray(local, dtype=float)
            self.ref[[_X, _Y, _Z]] = np.asarray(station, dtype=float)
        follow, lead = options.integral_gain, options.station_integral
        self.ki = np.tile([follow[0], follow[1], follow[1]], (n, 1))  # (N, 3): followers, then the leader's row
        self.ki[0] = [lead[0], lead[1], lead[1]]
        self.integral = bool(self.ki.any())
        if any(lead):
            self._check_leader(l2, l4, options)
        with np.errstate(divide="ignore"):
            lim = options.integral_limit
            self.cap = np.where(self.ki > 0, np.array([lim[0], lim[1], lim[1]]) / np.where(self.ki > 0, self.ki, 1.0),
                                np.inf)
        self.band = options.integral_band
        self.sums = np.zeros((n, 3))
        wa, wu = options.disturbance_bandwidth
        self.gains = np.array([[2.0 * wa, wa * wa], [2.0 * wu, wu * wu]])  # (L1, L2) of each observer level
        self.observe = (wa > 0.0, wu > 0.0)
        options.check_rate(1.0 / dt)
        self.lv = np.full(n, float(l4[2]))  # each agent's local gain on the tilt v (and w)
        if self.station:
            self.lv[0] = station_gains(l4, options.station_pole)[2]
        # flags and figures for terms_step; its _STARTED entry: the observers started (state)
        self.par = np.array([float(self.station), float(self.integral), self.band, self.dt, self.gains[0, 0],
                             self.gains[0, 1], self.gains[1, 0], self.gains[1, 1], float(self.observe[0]),
                             float(self.observe[1]), 0.0])
        self.step = terms_step  # the compiled tick sets its compiled form
        self.speed_hat = np.zeros((n, 3))  # [zd, yd, xd] estimates
        self.force = np.zeros((n, 3))  # [d_z, d_y, d_x] [m/s^2]
        self.rate_hat = np.zeros((n, 2))  # [wd, vd] estimates
        self.torque = np.zeros((n, 2))  # [d_w, d_v] [m/s^4]
        self.last = np.zeros((n, 3))  # the virtual inputs applied at the last tick

    def _check_leader(self, l2, l4, options: ThesisOptions) -> None:
        """The leader's chains with station-keeping and the integral must be stable on their own."""
        for name, local, ki in (("z", l2, options.station_integral[0]), ("x and y", l4, options.station_integral[1])):
            if ki == 0.0:
                continue
            law = station_gains(local, options.station_pole)
            poly = np.concatenate([[1.0], -law[::-1], [ki]])  # s^(n+1) - l s^n ... + ki
            if not _hurwitz(poly):
                raise ConfigError(f"controller.station_integral = {list(options.station_integral)!r}: the leader's {name} "
                                  f"chain with station_pole = {options.station_pole:g} and this integral gain is "
                                  "unstable; expected a smaller gain or a faster station pole")

    def __call__(self, s: np.ndarray, s_law: np.ndarray, net: np.ndarray) -> np.ndarray:
        """The addition to the virtual inputs from the law's current chain coordinates ``(N, 10)``
        ``s`` (and ``s_law``, formation: ``s - offsets``) and its graph sum ``(N, 10)``; steps the
        integral and the observers (:meth:`applied` gives them the inputs this tick applies)."""
        out = np.empty((s_law.shape[-2], 3))
        c = np.ascontiguousarray
        self.step(c(s, dtype=float), c(s_law, dtype=float), c(net, dtype=float), self.par, self.L0, self.ref, self.ki,
                  self.cap, self.lv, self.sums, self.speed_hat, self.force, self.rate_hat, self.torque, self.last, out)
        return out

    def applied(self, virtual: np.ndarray) -> None:
        """The virtual inputs ``(N, 3)`` this tick applies: what the observers' models are driven by."""
        self.last[:] = virtual
