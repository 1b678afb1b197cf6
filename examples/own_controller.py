"""Fly your own controller through mjquad's delayed network, then plot and render it like any run.

The controller below is a plain delayed PD consensus, not the thesis law: each vehicle accelerates
toward the delayed positions its neighbours sent (weights a_ij), damps its own velocity, turns
that acceleration into thrust and a tilt, and asks the exact torque map for the body torques.

    python examples/own_controller.py [--duration S] [--out DIR]
"""

import argparse

import numpy as np

import mjquad
from mjquad.control.protocol import Wrench
from mjquad.control.registry import CONTROLLERS
from mjquad.control.torque import body_torque


@CONTROLLERS.register("delayed-pd", replace=True)
class DelayedPD:
    """a = kp sum_j a_ij (p_j(t - tau_ij) - p_i(t - tau)) - kd v_i; attitude PD to the tilt that gives a."""

    def __init__(self, ctx, kp=0.15, kd=0.8, k_att=(16.0, 8.0)):
        self.ctx, self.kp, self.kd, self.k_att = ctx, kp, kd, k_att
        self.rx, self.tx = ctx.topology.receivers, ctx.topology.senders
        self.w = ctx.topology.weights[:, None]

    def __call__(self, t, state, delivery, body_rates):
        n, g, (ka, kb) = self.ctx.n_agents, self.ctx.gravity, self.k_att
        pull = self.w * (delivery.neighbours[:, 0:3] - delivery.own[self.rx, 0:3])
        acc = np.zeros((n, 3))
        np.add.at(acc, self.rx, self.kp * pull)  # graph sum over the edge list: no loop over agents
        acc -= self.kd * state[:, 6:9]
        eta, eta_d, psi = state[:, 3:6], state[:, 9:12], state[:, 5]
        ax = np.cos(psi) * acc[:, 0] + np.sin(psi) * acc[:, 1]  # acceleration in the yaw frame
        ay = -np.sin(psi) * acc[:, 0] + np.cos(psi) * acc[:, 1]
        want = np.stack([-np.arctan2(ay, g + acc[:, 2]), np.arctan2(ax, g + acc[:, 2]), np.zeros(n)], axis=1)
        eta_dd = ka * (want - eta) - kb * eta_d
        thrust = self.ctx.mass * (g + acc[:, 2]) / (np.cos(eta[:, 0]) * np.cos(eta[:, 1]))
        return Wrench.of(thrust, body_torque(eta, eta_d, eta_dd, body_rates, self.ctx.inertia, "exact"))


if __name__ == "__main__":
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--duration", type=float, default=120.0, help="simulated time [s]")
    p.add_argument("--out", default="mjquad-out/example-own-controller", help="result directory")
    p.add_argument("--no-render", action="store_true", help="skip the still image (EGL rendering)")
    a = p.parse_args()

    result = mjquad.run("thesis-f", controller="delayed-pd", duration=a.duration)
    s = result.summary()
    print(f"delayed-pd on thesis-f (tau = {s['delay']} s): {s['status']}, t_c = {s['t_c']}, "
          f"final error {s['final_error']:.4g} m, peak tilt {s['max_tilt_deg']:.1f} deg")
    result.save(a.out, force=True)
    from mjquad.viz import plots

    for path in plots.plot_all(result, a.out):
        print("wrote", path)
    if not a.no_render:
        from mjquad.viz import render

        print("wrote", render.render_still(result, a.duration / 2, f"{a.out}/still.png"))
