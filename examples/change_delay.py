"""Fly thesis-f's gains (designed for tau = 0.5 s) at other actual delays and compare with the
exact delay margin of those gains.

    python examples/change_delay.py [--duration S] [--delays 0.5 1.0 1.6]
"""

import argparse

import mjquad

p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
p.add_argument("--duration", type=float, default=120.0, help="simulated time [s]")
p.add_argument("--delays", type=float, nargs="+", default=[0.5, 1.0, 1.6], help="actual delays [s]")
a = p.parse_args()

margin = mjquad.delay_margin("f", "thesis-f-0.5").margin
print(f"exact delay margin of thesis-f-0.5 on graph f: {margin:.3f} s")
for tau in a.delays:
    r = mjquad.run("thesis-f", duration=a.duration, **{"network.delay.tau": tau})
    s = r.summary()
    side = "below" if tau < margin else "above"
    print(f"tau = {tau:.2f} s ({side} the margin): {s['status']}, t_c = {s['t_c']}, "
          f"final error {s['final_error']:.3g} m")
