"""Measure the per-vehicle costs that mjquad/sim/preflight.py's constants hold.

    MUJOCO_GL=egl .venv/bin/python scripts/preflight_costs.py [N ...]

For each fleet size N (default 4 16 64 256), in a fresh process: the time dm_control takes to
compose and MuJoCo to compile the fleet, the peak resident memory it adds, the compiled model's
bodies, actuators and buffer bytes, and the time of one RK4 mj_step; then the reference plant's
step and a whole control tick (sense, publish, deliver, control, record) on both plants.
"""

from __future__ import annotations

import json
import subprocess
import sys

CHILD = r"""
import json, resource, sys, time
import mujoco
from mjquad.vehicles import fleet as F
n = int(sys.argv[1])
rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
pos, eul = F.default_layout(n)
t0 = time.perf_counter()
fl = F.build(F.FleetSpec(positions=pos, euler=eul))
compose = time.perf_counter() - t0
data = fl.make_data()
rss1 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
k = max(20, 20000 // n)
t0 = time.perf_counter()
mujoco.mj_step(fl.model, data, nstep=k)
step = (time.perf_counter() - t0) / k
print(json.dumps({"n": n, "compose_s": compose, "rss_bytes": (rss1 - rss0) * 1024, "nbody": fl.model.nbody,
                  "nu": fl.model.nu, "model_bytes": fl.model.nbuffer, "data_bytes": data.nbuffer, "step_s": step}))
"""

TICKS = r"""
import dataclasses, json
from mjquad.scenario import config as S
from mjquad.sim import loop
out = []
for plant in ("reference", "mujoco"):
    for topo in ("f", "ring:16", "ring:64"):
        sc = dataclasses.replace(S.preset("thesis-ring6"), topology=topo, plant=plant, duration=2.0)
        r = loop.run(sc)
        out.append({"plant": plant, "topology": topo, "ticks": 2001, "wall_s": r.meta["wall_time"]})
print(json.dumps(out))
"""


def main(sizes: list[int]) -> None:
    for n in sizes:
        p = subprocess.run([sys.executable, "-c", CHILD, str(n)], capture_output=True, text=True, timeout=1800)
        print(p.stdout.strip() or p.stderr.strip()[-500:], flush=True)
    p = subprocess.run([sys.executable, "-c", TICKS], capture_output=True, text=True, timeout=1800)
    print(p.stdout.strip() or p.stderr.strip()[-2000:], flush=True)


if __name__ == "__main__":
    main([int(a) for a in sys.argv[1:]] or [4, 16, 64, 256])
