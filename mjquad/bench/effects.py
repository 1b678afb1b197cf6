"""Cost of the realistic effects in the closed loop (``mjquad bench --only effects``): thesis-f
(4 agents, 1 kHz) with each of aerodynamics' terms, wind, sensing, mismatch, the law's options
(station-keeping, integrals, disturbance observers) and the se3 flight stack alone and the effects
all together, against the same loop without them; and crazyflie-f (rotors, limits, lag) with each
flight stack (se3, mellinger, pid) against crazyflie-f without one. Measured alternately in one
run, in blocks of 100 ticks. Microseconds of the thread's CPU time per control tick (tick plus its physics steps), the
minimum over blocks (on a shared machine the CPU time of the least disturbed block is the
steadiest figure), and the ratio to the ideal loop."""

from __future__ import annotations

import dataclasses
import time

from mjquad.scenario import config as scenario
from mjquad.scenario.presets import REALISTIC_PI_OPTIONS
from mjquad.scenario import schema as S
from mjquad.sim import loop as sim

_SENSING = S.SensingConfig(position_noise=0.005, attitude_noise=0.0087, velocity_noise=0.02, rate_noise=0.01,
                           rate=100.0, latency=0.01)


def cases(sim_seconds: float) -> dict:
    base = dataclasses.replace(scenario.preset("thesis-f"), duration=sim_seconds)
    wind = S.WindConfig(mean=(2.0, 0.0, 0.0), sigma=0.5)
    one = {
        "ideal": {},
        "body_drag": {"aero": S.AeroConfig(body_drag=True)},
        "rotor_drag": {"aero": S.AeroConfig(rotor_drag=True)},
        "ground_effect": {"aero": S.AeroConfig(ground_effect=True)},
        "downwash": {"aero": S.AeroConfig(downwash=True)},
        "dryden_wind+body_drag": {"aero": S.AeroConfig(body_drag=True), "wind": wind},
        "sensing": {"sensing": _SENSING},
        "mismatch": {"mismatch": S.MismatchConfig(mass=0.05, spread=0.02)},
        # the law's options (control/options.py)
        "controller_options": {"controller_options": REALISTIC_PI_OPTIONS},
        # the law as a 50 Hz outer loop over the se3 stack at 500 Hz (control/flight.py)
        "flight_stack_se3": {"flight_stack": S.FlightStackConfig(kind="se3")},
        # the same, the law flying an onboard reference that the stack tracks
        "flight_stack_se3_reference": {"flight_stack": S.FlightStackConfig(kind="se3", setpoints="reference")},
        "all": {"aero": S.AeroConfig(rotor_drag=True, body_drag=True, ground_effect=True, downwash=True),
                "wind": wind, "sensing": _SENSING, "mismatch": S.MismatchConfig(inertia=(0.05, 0.05, 0.05))},
    }
    out = {k: dataclasses.replace(base, **v) for k, v in one.items()}
    # the firmware's stacks fly the Crazyflie: against crazyflie-f without a stack (rotors, limits, lag)
    cf = dataclasses.replace(scenario.preset("crazyflie-f"), duration=sim_seconds)
    out["crazyflie_ideal"] = cf
    for kind in ("se3", "mellinger", "pid"):
        out[f"crazyflie_stack_{kind}"] = dataclasses.replace(cf, flight_stack=S.FlightStackConfig(kind=kind))
    return out


def _baseline(name: str) -> str:
    return "crazyflie_ideal" if name.startswith("crazyflie") else "ideal"


def bench(repeats: int = 3, sim_seconds: float = 2.0, block: int = 100) -> dict:
    runs = cases(sim_seconds)
    loops = {name: sim._Loop(sim.resolve(sc), None) for name, sc in runs.items()}
    n_blocks = max(1, loops["ideal"].n_ticks // block)
    best = {k: float("inf") for k in runs}
    clock = time.thread_time
    for b in range(n_blocks * max(repeats, 1)):
        for name, lp in loops.items():
            if b and b % n_blocks == 0:  # a fresh run for the next repeat
                lp = loops[name] = sim._Loop(sim.resolve(runs[name]), None)
            k0 = (b % n_blocks) * block
            steps = runs[name].steps_per_control
            t0 = clock()
            for k in range(k0, k0 + block):
                lp.tick(k)
                lp.plant.step(steps)
            best[name] = min(best[name], (clock() - t0) / block * 1e6)
    return {name: {"us_per_tick": us, "baseline": _baseline(name), "ratio_to_ideal": us / best[_baseline(name)],
                   "extra_us": us - best[_baseline(name)]} for name, us in best.items()}
