"""Run a preset on MuJoCo, print its metrics and write the paper figures.

    python examples/run_preset.py [--duration S] [--out DIR]
"""

import argparse

import mjquad
from mjquad.viz import plots

p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
p.add_argument("--duration", type=float, default=120.0, help="simulated time [s]")
p.add_argument("--out", default="mjquad-out/example-run", help="result directory")
a = p.parse_args()

result = mjquad.run("thesis-f", duration=a.duration)
s = result.summary()
print(f"thesis-f on {s['plant']}: {s['status']}, t_c = {s['t_c']} s, final error {s['final_error']:.4g} m")
result.save(a.out, force=True)
for path in plots.plot_all(result, a.out):
    print("wrote", path)
