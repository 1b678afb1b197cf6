"""The thesis's chapter-6 experiments (and the packet-loss sweep beyond it) on either plant.

Each function returns a list of rows (dicts of plain numbers) that ``mjquad reproduce`` and the
issue notes print as tables. Runs are independent and go through a process pool.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from mjquad.scenario import config as sc_mod
from mjquad.core.parallel import pool_map
from mjquad.scenario.config import LossConfig, Scenario
from mjquad.thesis.constants import D_SPREAD as THESIS_D_SPREAD
from mjquad.thesis.constants import FAILURE_TAU as THESIS_FAILURE_TAU


def summarize_run(sc: Scenario) -> dict:
    """Run one scenario and keep its scalar summary plus a 1 Hz consensus-error trace."""
    from mjquad.sim import loop as sim

    r = sim.run(sc)
    s = r.summary()
    keep = ("status", "status_time", "reason", "t_c", "l2_norm", "final_error", "max_error", "max_tilt_deg",
            "min_separation", "wall_time", "sim_time", "plant")
    out = {k: s.get(k) for k in keep}
    step = max(1, int(round(sc.record_rate)))
    out["e_c"] = r.consensus_error[::step].tolist()
    out["channels"] = {k: np.asarray(v).tolist() for k, v in r.channels.items()}
    out["converged"] = r.status == "completed" and s["t_c"] is not None
    late = r.times >= 0.5 * r.times[-1]
    out["late_tilt_deg"] = float(np.degrees(np.abs(r.states[late][:, 1:, 3:5]).max())) if late.any() else None
    out["late_error"] = float(r.consensus_error[late].max()) if late.any() else None
    return out


def run_all(scenarios: list[Scenario], workers: int | None = None, progress: bool = False, label: str = "runs") -> list[dict]:
    return pool_map(summarize_run, scenarios, workers, label, progress)


def _base(name: str, plant: str, duration: float, rate: float | None) -> Scenario:
    """A preset on ``plant`` for ``duration`` [s]; ``rate`` [Hz] (quick mode): the control rate, and
    the physics rate of the reference plant (MuJoCo keeps its 1 kHz)."""
    sc = dataclasses.replace(sc_mod.preset(name), plant=plant, duration=duration)
    if rate is None:
        return sc
    physics = rate if plant == "reference" else sc.physics_rate
    return dataclasses.replace(sc, control_rate=rate, physics_rate=physics, record_rate=min(sc.record_rate, rate))


def _tv(base: Scenario, **delay) -> Scenario:
    d = dataclasses.replace(base.network.delay, **delay)
    return dataclasses.replace(base, network=dataclasses.replace(base.network, delay=d))


def nominal_delay_sweep(taus, plant="mujoco", duration=100.0, initial_history="hold", rate=None, **kw) -> list[dict]:
    """6.2.1: Theorem 2 gains (tau = 0.1, d = 0.01) under sinusoidal delays with nominal ``taus``.
    ``initial_history="zero"`` is Simulink's Transport Delay before t = tau."""
    base = _base("thesis-tv-sine", plant, duration, rate)
    base = dataclasses.replace(base, network=dataclasses.replace(base.network, initial_history=initial_history))
    rows = run_all([_tv(base, tau=t) for t in taus], label="6.2.1 nominal delay", **kw)
    return [{"tau": t, **r} for t, r in zip(taus, rows)]


def failure_delay(lo: float, hi: float, plant="mujoco", duration=100.0, resolution=0.01, rate=None, **kw) -> dict:
    """Smallest nominal delay in ``[lo, hi]`` at which the 6.2.1 run stops converging, by bisection."""
    base = _base("thesis-tv-sine", plant, duration, rate)
    ok_lo = run_all([_tv(base, tau=lo)], **kw)[0]["converged"]
    if not ok_lo:
        return {"tau_fail": lo, "bracket": [None, lo]}
    while hi - lo > resolution + 1e-12:
        mids = np.linspace(lo, hi, 4)[1:3]  # two probes per round: one per core
        res = [r["converged"] for r in run_all([_tv(base, tau=float(m)) for m in mids], **kw)]
        if res[0] and res[1]:
            lo = float(mids[1])
        elif res[0]:
            lo, hi = float(mids[0]), float(mids[1])
        else:
            hi = float(mids[0])
    return {"tau_fail": hi, "bracket": [lo, hi]}


def bound_sweep(bounds, tau=0.1, plant="mujoco", duration=100.0, rate=None, **kw) -> list[dict]:
    """6.2.2: the same controller at fixed ``tau`` with sinusoidal bound ``d`` swept."""
    base = _base("thesis-tv-sine", plant, duration, rate)
    rows = run_all([_tv(base, tau=tau, bound=d) for d in bounds], label="6.2.2 delay bound", **kw)
    return [{"d": d, **r} for d, r in zip(bounds, rows)]


def sine_vs_random(bound=0.05, tau=0.1, plant="mujoco", duration=100.0, rate=None, **kw) -> list[dict]:
    """6.2.3: sinusoidal vs bounded random delay with the same bound."""
    base = _base("thesis-tv-sine", plant, duration, rate)
    cases = [("sine", _tv(base, model="sine", tau=tau, bound=bound)), ("random", _tv(base, model="random", tau=tau, bound=bound))]
    rows = run_all([c for _, c in cases], label="6.2.3 delay type", **kw)
    return [{"model": m, **r} for (m, _), r in zip(cases, rows)]


def theorem_comparison(gain_sets: dict, plant="mujoco", duration=100.0, rate=None, **kw) -> list[dict]:
    """6.3: gain sets (name -> gains spec) under tau = 0.1 s, d = 0.01 s sinusoidal delays."""
    base = _base("thesis-tv-sine", plant, duration, rate)
    rows = run_all([dataclasses.replace(base, gains=g) for g in gain_sets.values()], label="6.3 theorems", **kw)
    return [{"gains": name, **r} for name, r in zip(gain_sets, rows)]


def loss_sweep(rates, burst=5.0, plant="mujoco", duration=120.0, message_rate=None, rate=None, **kw) -> list[dict]:
    """Packet loss on ``thesis-f``: Bernoulli and Gilbert-Elliott (mean burst ``burst`` messages),
    messages at ``message_rate`` [Hz] (None: the control rate)."""
    base = _base("thesis-f", plant, duration, rate)
    cases = []
    for model in ("bernoulli", "gilbert"):
        for p in rates:
            loss = LossConfig(model="bernoulli", p=p) if model == "bernoulli" else LossConfig.bursty(p, burst)
            net = dataclasses.replace(base.network, semantics="packet", loss=loss, message_rate=message_rate)
            cases.append((model, p, dataclasses.replace(base, network=net)))
    rows = run_all([c for *_, c in cases], label="packet loss", **kw)
    return [{"model": m, "p": p, **r} for (m, p, _), r in zip(cases, rows)]


def semantics_comparison(message_rates, plant="mujoco", duration=120.0, rate=None, **kw) -> list[dict]:
    """``signal`` vs ``packet`` on ``thesis-f`` at its constant delay. A packet at rate r is held up
    to 1/r, i.e. on average 1/(2r) older than the signal: each packet run is paired with a signal
    run at ``tau + 1/(2r)`` that the rate explains."""
    base = _base("thesis-f", plant, duration, rate)
    tau = base.network.delay.tau
    runs = [base]
    for r in message_rates:
        runs.append(dataclasses.replace(base, network=dataclasses.replace(base.network, semantics="packet", message_rate=r)))
        runs.append(_tv(base, tau=tau + 0.5 / r))
    rows = run_all(runs, label="semantics", **kw)
    out = [{"semantics": "signal", "message_rate": None, "tau": tau, **rows[0]}]
    for i, r in enumerate(message_rates):
        out.append({"semantics": "packet", "message_rate": r, "tau": tau, **rows[1 + 2 * i]})
        out.append({"semantics": "signal", "message_rate": None, "tau": tau + 0.5 / r, **rows[2 + 2 * i]})
    return out


def main(argv=None) -> int:
    """``python -m mjquad.experiments OUT.json [--plant P]``: every chapter-6 table of the notes."""
    import argparse
    import json

    p = argparse.ArgumentParser(prog="python -m mjquad.experiments", description=main.__doc__)
    p.add_argument("out", help="JSON file to write")
    p.add_argument("--plant", default="mujoco", choices=("mujoco", "reference"))
    p.add_argument("--workers", type=int, default=None)
    a = p.parse_args(argv)
    kw = dict(plant=a.plant, workers=a.workers, progress=True)
    slim = lambda rows: [{k: v for k, v in r.items() if k != "e_c"} for r in rows]  # noqa: E731
    out = {}
    out["semantics"] = slim(semantics_comparison([1000.0, 100.0, 20.0], **kw))
    out["nominal"] = slim(nominal_delay_sweep([0.01, 0.05, 0.1, 0.15, 0.2, 0.25, 0.3, 0.35, 0.4], **kw))
    out["nominal_zero_history"] = slim(nominal_delay_sweep([0.01, 0.1, 0.2, 0.25, 0.3], initial_history="zero", **kw))
    out["failure"] = failure_delay(0.2, 0.6, **kw)
    out["bound"] = slim(bound_sweep([0.01, 0.02, 0.03, 0.04, 0.05, 0.06, 0.07, 0.08, 0.09], **kw))
    out["type"] = slim(sine_vs_random(**kw))
    out["theorems"] = slim(theorem_comparison({"Theorem 1 (Table 6.1)": "thesis-e-0.1", "Theorem 2 (Table 6.1)": "thesis-tv-e"}, **kw))
    out["loss_1kHz"] = slim(loss_sweep([0.0, 0.1, 0.2, 0.3, 0.4, 0.5], **kw))
    out["loss_10Hz"] = slim(loss_sweep([0.0, 0.1, 0.2, 0.3, 0.4, 0.5], burst=20.0, message_rate=10.0, **kw))
    with open(a.out, "w") as f:
        json.dump(out, f, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
