"""The cost of the channel gate (faults, radio range): thesis-f with it against thesis-f without,
in the same run (medians of ``repeats``)."""

from __future__ import annotations

import dataclasses
import statistics

from mjquad.bench.design import median_seconds
from mjquad.scenario import config as scenario
from mjquad.sim import loop as sim


def bench(repeats: int = 3, sim_seconds: float = 10.0) -> dict:
    """Wall time per simulated second of thesis-f: plain, with a link down for the whole run
    (the gate on, masking two channels), and with a radio range every channel stays within
    (a distance per channel per tick); the ratios are the gate's cost."""
    sc = dataclasses.replace(scenario.preset("thesis-f"), duration=sim_seconds)
    link = dataclasses.replace(sc, faults=(scenario.FaultConfig(time=0.0, kind="link-down", links=((3, 1), (3, 2))),))
    radio = scenario.override(sc, {"network.radio.range": 100.0})
    runs = {"plain": sc, "link": link, "radio": radio}
    times = {k: [] for k in runs}
    for _ in range(repeats):  # alternated rounds: a load that drifts (a shared machine) hits all alike
        for k, scn in runs.items():
            times[k].append(median_seconds(lambda: sim.run(scn), 1) / sim_seconds)
    plain, faulted, ranged = (statistics.median(times[k]) for k in runs)
    return {
        "scenario": "thesis-f",
        "sim_seconds": sim_seconds,
        "plain_wall_per_sim_s": plain,
        "link_down_wall_per_sim_s": faulted,
        "radio_range_wall_per_sim_s": ranged,
        "link_down_ratio_to_plain": faulted / plain,
        "radio_range_ratio_to_plain": ranged / plain,
    }
