"""Design gains for your own graph (Theorem 1), check them, and fly them on MuJoCo.

Five vehicles in two tiers: the leader (0) talks to 1 and 2; 3 and 4 each hear both 1 and 2.
``a[i][j] = 1`` when agent i receives from agent j.

    python examples/design_own_graph.py [--duration S] [--tau S]
"""

import argparse
import dataclasses

import numpy as np

import mjquad
from mjquad.network import topology
from mjquad.scenario import config as sc

p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
p.add_argument("--duration", type=float, default=120.0, help="simulated time [s]")
p.add_argument("--tau", type=float, default=0.3, help="design and actual delay [s]")
a = p.parse_args()

adjacency = np.zeros((5, 5))
for i, j in [(1, 0), (2, 0), (3, 1), (3, 2), (4, 1), (4, 2)]:
    adjacency[i, j] = 1.0
graph = topology.from_adjacency(adjacency, "two-tier")

bound = mjquad.tau_max(graph)
print(f"Theorem 1: tau_max = {bound.tau_max:.3f} s on {graph.name}")
gains = mjquad.design_gains(graph, a.tau)
margin = mjquad.delay_margin(graph, gains)
print(f"gains at tau = {a.tau} s: k2 = {np.round(gains.k2, 4)}, k4 = {np.round(gains.k4, 4)}; "
      f"exact delay margin {margin.margin:.3f} s")

scenario = dataclasses.replace(
    mjquad.preset("thesis-f"), name="two-tier", duration=a.duration,
    topology=sc.GraphConfig("two-tier", adjacency.tolist()),
    gains=sc.GainsConfig(k2=gains.k2, k4=gains.k4),
    initial=sc.InitialConfig(preset="sphere-5.6"),
).with_delay(a.tau)
s = mjquad.run(scenario).summary()
print(f"MuJoCo, 5 vehicles, tau = {a.tau} s: {s['status']}, t_c = {s['t_c']}, final error {s['final_error']:.3g} m")
