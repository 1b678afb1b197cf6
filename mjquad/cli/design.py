"""``mjquad taumax | design | margin | scan``: the thesis LMIs from the command line."""

from __future__ import annotations

import argparse
import json
import math

import numpy as np

from mjquad.control.flight import STACKS as FLIGHT_STACKS
from mjquad.core.errors import ConfigError, require_nonnegative, require_positive

_TOPOLOGY_HELP = "catalog name (a-k, ring:N) or a text file with the N x N adjacency matrix (leader first)"


def _theta(text: str) -> tuple[float, ...]:
    try:
        values = tuple(float(x) for x in text.split(","))
    except ValueError:
        raise ConfigError(f"--theta {text!r}: expected 5 comma-separated numbers > 0") from None
    if len(values) != 5:
        raise ConfigError(f"--theta {text!r}: expected 5 comma-separated numbers theta_1..theta_5")
    for i, x in enumerate(values, 1):
        require_positive(f"theta_{i}", x)
    return values


def _parser(sub, name: str, help_: str, example: str) -> argparse.ArgumentParser:
    return sub.add_parser(
        name, help=help_, description=help_, epilog=f"example:\n  {example}",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--topology", required=True, metavar="T", help=_TOPOLOGY_HELP)
    p.add_argument("--json", action="store_true", help="print one JSON object")


def register(sub) -> None:
    p = _parser(sub, "taumax", "largest delay for which the Theorem 1 LMI is feasible (1 ms resolution)",
                "mjquad taumax --topology e --json")
    _common(p)
    p.add_argument("--theta", default="1,1,1,1,1", help="theta_1..theta_5 (default 1,1,1,1,1)")
    p.add_argument("--method", choices=("decomposed", "full"), default="decomposed",
                   help="decomposed: two LMIs at the extreme eigenvalues of L (thesis); full: (4.18) over "
                        "the whole fleet, also for directed follower links (beyond the thesis)")
    p.set_defaults(func=_taumax)

    p = _parser(sub, "design", "network gains k2, k4 from Theorem 1 (or Theorem 2 with --time-varying); with --loss P, "
                "the largest delay certified under packet loss P (tau_max) and, with --tau, gains designed for it",
                "mjquad design --topology f --tau 0.5 --json\n  "
                "mjquad design --topology e --tau 0.1 --time-varying --gamma 0.01 --s 0.18\n  "
                "mjquad design --topology f --loss 0.3 --message-rate 20 --json\n  "
                "mjquad design --topology f --loss 0.3 --message-rate 20 --gains thesis-f-0.5")
    _common(p)
    p.add_argument("--tau", type=float, help="design delay [s], > 0 (needed without --loss)")
    p.add_argument("--loss", type=float, metavar="P", help="per-message loss probability in [0, 1), the receiver holding "
                   "the last message (mjquad.design.loss)")
    p.add_argument("--message-rate", type=float, metavar="HZ",
                   help="with --loss: messages a second per channel (default 1000, the control rate)")
    p.add_argument("--duration", type=float, metavar="S",
                   help="with --loss: the run length whose loss runs are bounded (default 120)")
    p.add_argument("--confidence", type=float,
                   help="with --loss: probability that no loss run in --duration exceeds the bound (default 0.99)")
    p.add_argument("--gains", metavar="G", help="with --loss: certify this gain set (preset or 'k2=..;k4=..') "
                   "instead of the best over all gains")
    p.add_argument("--time-varying", action="store_true", help="Theorem 2 (4.19) instead of Theorem 1")
    p.add_argument("--gamma", type=float, help="Theorem 2's gamma, > 0")
    p.add_argument("--s", type=float, help="Theorem 2's S = s I, s >= 0")
    p.add_argument("--theta", default="1,1,1,1,1", help="theta_1..theta_5 (default 1,1,1,1,1)")
    p.set_defaults(func=_design)

    p = _parser(sub, "margin", "exact delay margin of a gain set (every eigenvalue of L)",
                "mjquad margin --topology e --gains thesis-e-0.5 --json\n  "
                "mjquad margin --topology f --gains 'k2=0.23,0.33;k4=0.79,1.42,0.70,0.12'\n  "
                "mjquad margin --topology f --gains thesis-f-0.5 --motor-tau 0,0.0125,0.025,0.05,0.1,0.15")
    _common(p)
    p.add_argument("--gains", required=True, metavar="G", help="preset name or 'k2=a,b;k4=a,b,c,d'")
    p.add_argument("--motor-tau", default="0", metavar="S",
                   help="first-order actuator lag [s] in front of every chain (thrust and torques), >= 0; "
                        "a comma-separated list prints the margin for each (default 0: ideal actuators)")
    p.add_argument("--observer", metavar="D,B",
                   help="the loop flown on an onboard observer's estimates (position measured only): its LMI gains "
                        "for decay D and bandwidth B [1/s] (e.g. 2,10), and the loop's margin (separation)")
    p.add_argument("--flight-stack", metavar="KIND", choices=FLIGHT_STACKS[1:],
                   help="the margin of the whole loop: the law's setpoint form over this onboard stack of --vehicle "
                        "(its published gains), with --motor-tau (and --outer-rate, --rotor-drag)")
    p.add_argument("--outer-rate", type=float, metavar="HZ",
                   help="with --flight-stack: the law's rate [Hz], > 0; its sample-and-hold is then in the margin "
                        "(the whole loop as a sampled-data system)")
    p.add_argument("--rotor-drag", action="store_true",
                   help="with --flight-stack: the vehicle's rotor drag at hover ([aero] rotor_drag) as a linear drag "
                        "on x and y")
    p.add_argument("--vehicle", default="hummingbird", metavar="NAME",
                   help="the vehicle whose stack gains, mass and inertia --flight-stack uses (default hummingbird)")
    p.set_defaults(func=_margin)

    p = _parser(sub, "tune", "gains with the largest exact delay margin (or fastest decay), started from Theorem 1's "
                "design and reported beside it, with t_c of both on MuJoCo",
                "mjquad tune --topology f --json\n  mjquad tune --topology e --tau 0.3 --objective decay --no-run\n  "
                "mjquad tune --topology f --motor-tau 0.05 --min-decay 0.08")
    _common(p)
    p.add_argument("--tau", type=float, default=0.5, help="operating delay [s], > 0, where the LMI design is made, "
                   "the decay rate is measured and t_c is run (default 0.5)")
    p.add_argument("--objective", default="margin", help="margin: largest exact margin at no slower decay; decay: "
                   "fastest decay at no smaller margin (default margin)")
    p.add_argument("--motor-tau", type=float, default=0.0, metavar="S",
                   help="first-order actuator lag [s] in the margin, the decay and the MuJoCo runs (rotors), >= 0")
    p.add_argument("--min-decay", type=float, help="objective margin: decay rate to keep [1/s], > 0 "
                   "(default: the LMI design's)")
    p.add_argument("--min-margin", type=float, help="objective decay: exact margin to keep [s], > 0 "
                   "(default: the LMI design's)")
    p.add_argument("--no-run", action="store_true", help="skip the two MuJoCo runs (t_c reported as null)")
    p.set_defaults(func=_tune)

    # Declared here, not in mjquad.design.scans: importing scans imports the LMI module and cvxpy
    # (about a second), which `mjquad --help` must not pay.
    p = _parser(
        sub, "scan", "theta-pair tau_max scan (Figs 5.27-5.38) or Theorem 2 (gamma, s) feasibility scan (Fig 6.1)",
        "mjquad scan theta --topology e --out scans/theta\n  "
        "mjquad scan gamma-s --topology e --tau 0.1 --out scans/gamma_s --gammas log:1e-3:1:13 --ss 0:1:21\n  "
        "mjquad scan loss --topology f --out scans/loss --ps 0:0.9:10 --message-rate 20 --gains thesis-f-0.5",
    )
    p.add_argument("kind", choices=("theta", "gamma-s", "loss"))
    p.add_argument("--topology", default="e", metavar="T", help="catalog name or adjacency file (default e)")
    p.add_argument("--out", required=True, help="directory for <scan>.npz and <scan>.png")
    p.add_argument("--values", default="0.5:1.5:11", help="theta grid (default 0.5:1.5:11)")
    p.add_argument("--tau", type=float, default=0.1, help="gamma-s: delay [s] (default 0.1)")
    p.add_argument("--gammas", default="log:1e-3:1:13", help="gamma-s: gamma grid (default log:1e-3:1:13)")
    p.add_argument("--ss", default="0:1:21", help="gamma-s: s grid (default 0:1:21)")
    p.add_argument("--ps", default="0:0.9:10", help="loss: loss probability grid (default 0:0.9:10)")
    p.add_argument("--message-rate", type=float, default=1000.0, help="loss: messages a second (default 1000)")
    p.add_argument("--gains", metavar="G", help="loss: also certify this gain set (preset or 'k2=..;k4=..')")
    p.add_argument("--workers", type=int, default=None, help="processes (default: all cores)")
    p.set_defaults(func=_scan)


def _floats(text: str, what: str) -> list[float]:
    """``a,b,c`` or ``start:stop:count`` (linear) or ``log:start:stop:count``."""
    parts = text.split(":")
    try:
        if parts[0] == "log" and len(parts) == 4:
            return list(np.geomspace(float(parts[1]), float(parts[2]), int(parts[3])))
        if len(parts) == 3:
            return list(np.linspace(float(parts[0]), float(parts[1]), int(parts[2])))
        return [float(x) for x in text.split(",")]
    except ValueError:
        raise ConfigError(f"{what} {text!r}: expected a,b,c or start:stop:count or log:start:stop:count") from None


SCAN_FILES = {f"{name}.{ext}" for name in ("theta_scan", "gamma_s_scan", "loss_scan") for ext in ("npz", "png")}


def _holds_only_scans(path) -> bool:
    return all(p.name in SCAN_FILES for p in path.iterdir())


def _scan(args) -> int:
    from mjquad.core.result import check_output_dir
    from mjquad.design import scans  # cvxpy: only when a scan runs
    from mjquad.network.topology import resolve

    if args.workers is not None and args.workers < 1:
        raise ConfigError(f"--workers = {args.workers}: expected an integer >= 1")
    # an empty folder, or one holding only earlier scans' files; never a folder of the user's own files
    check_output_dir(args.out, force=True, accept=_holds_only_scans, kind="an mjquad scan")
    top = resolve(args.topology)
    if args.kind == "theta":
        scan = scans.theta_scan(top, _floats(args.values, "--values"), workers=args.workers, progress=True)
    elif args.kind == "loss":
        from mjquad.control.gains import parse_gains

        g = parse_gains(args.gains) if args.gains is not None else None
        scan = scans.loss_scan(top, _floats(args.ps, "--ps"), args.message_rate, gains=g, workers=args.workers,
                               progress=True)
    else:
        scan = scans.gamma_s_scan(top, args.tau, _floats(args.gammas, "--gammas"), _floats(args.ss, "--ss"),
                                  workers=args.workers, progress=True)
    for path in scan.save(args.out):
        print(path)
    return 0


def _print(args, payload: dict, lines: list[str]) -> int:
    print(json.dumps(payload) if args.json else "\n".join(lines))
    return 0


def _taumax(args) -> int:
    from mjquad.design import lmi as design
    from mjquad.network import topology

    top = topology.resolve(args.topology)
    r = design.tau_max(top, theta=_theta(args.theta), method=args.method)
    ms = lambda x: f"{x * 1000:.0f} ms"  # noqa: E731
    lines = [
        f"topology {top.name} ({r.method}): tau_max = {ms(r.tau_max)}",
        f"  z (n = 2):     {ms(r.z.tau_max)}",
        f"  x, y (n = 4):  {ms(r.xy.tau_max)}",
    ]
    if r.tau_max == 0.0:
        lines.append(f"  note: already infeasible at {ms(design.TAU_RESOLUTION)} (the grid): tau_max is below it")
    return _print(args, r.as_dict(), lines)


def _design(args) -> int:
    from mjquad.design import lmi as design
    from mjquad.network import topology

    if args.loss is not None:
        return _design_loss(args)
    if any(getattr(args, k) is not None for k in ("gains", "message_rate", "duration", "confidence")):
        raise ConfigError("--gains, --message-rate, --duration and --confidence go with --loss P")
    if args.tau is None:
        raise ConfigError("--tau: the design delay is needed (or --loss P for the delay certified under loss)")
    require_positive("--tau", args.tau, "s")
    theorem, gamma, s = 1, None, None
    if args.time_varying:
        if args.gamma is None or args.s is None:
            raise ConfigError("--time-varying needs --gamma G (> 0) and --s S (>= 0)")
        theorem, gamma, s = 2, require_positive("--gamma", args.gamma), require_nonnegative("--s", args.s)
    elif args.gamma is not None or args.s is not None:
        raise ConfigError("--gamma and --s belong to Theorem 2; add --time-varying")
    top = topology.resolve(args.topology)
    g = design.design_gains(top, args.tau, theorem=theorem, theta=_theta(args.theta), gamma=gamma, s=s)
    d = g.as_dict()
    return _print(args, d, [f"k2 = {d['k2']}", f"k4 = {d['k4']}", f"l2 = {d['l2']}", f"l4 = {d['l4']}",
                            f"theorem {theorem}, tau = {args.tau:g} s, topology {top.name}"])


def _margin(args) -> int:
    from mjquad.control import gains
    from mjquad.design import margin
    from mjquad.network import topology

    lags = _lags(args.motor_tau)
    observer = _observer(args.observer) if args.observer is not None else None
    top = topology.resolve(args.topology)
    g = gains.parse_gains(args.gains)
    if args.flight_stack is not None:
        return _cascade_margin(args, top, g, lags)
    for flag, given in (("--outer-rate", args.outer_rate is not None), ("--rotor-drag", args.rotor_drag)):
        if given:
            raise ConfigError(f"{flag}: a setting of the whole loop's margin; it needs --flight-stack KIND")
    if len(lags) > 1:
        if observer is not None:
            raise ConfigError("--observer takes one --motor-tau value")
        return _margin_table(args, [margin.delay_margin(top, g, s) for s in lags])
    r = margin.delay_margin(top, g, lags[0])
    d = r.as_dict()
    if observer is not None:
        from mjquad.design.observer import observer_loop_margin

        loop_margin, _ = observer_loop_margin(top, g, observer, lags[0])
        d["observer"], d["observer_loop_margin"] = observer.as_dict(), loop_margin
        if not args.json:
            poles = ", ".join(f"{p.real:.4g}{p.imag:+.4g}j" for p in observer.poles)
            print(f"observer (position only; decay {observer.decay:g}, bandwidth {observer.bandwidth:g} 1/s): "
                  f"l1 = {observer.l1:.6g} 1/s, l2 = {observer.l2:.6g} 1/s^2, poles {poles}; the loop on its "
                  f"estimates: margin {loop_margin:.4f} s (the plain loop's: separation)")
    fmt = lambda x, w: "inf (stable for every delay)" if not math.isfinite(x) else f"{x:.4f} s at {w:.4f} rad/s"  # noqa: E731
    lag = f" with a {r.motor_tau:g} s actuator lag" if r.motor_tau else ""
    lines = [f"exact delay margin of {r.gains} on {top.name}{lag}: {fmt(r.margin, min((r.z, r.xy), key=lambda m: m.margin).omega)}",
             f"  z:    {fmt(r.z.margin, r.z.omega)}", f"  x, y: {fmt(r.xy.margin, r.xy.omega)}"]
    if not d["stable_at_zero"]:
        lines.append("  warning: unstable without delay (margin 0)")
    if d["stability_switches"]:
        lines.append("  note: stability switches (a band of larger delays is stable again)")
    return _print(args, d, lines)


def _cascade_margin(args, top, g, lags) -> int:
    """``mjquad margin --flight-stack``: the law's setpoint form over the stack, per axis."""
    from mjquad.control import flight
    from mjquad.design import margin
    from mjquad.vehicles.registry import VEHICLES

    if len(lags) > 1 or args.observer is not None:
        raise ConfigError("--flight-stack takes one --motor-tau value and no --observer")
    if args.outer_rate is not None and not (0.0 < args.outer_rate < math.inf):
        raise ConfigError(f"--outer-rate {args.outer_rate!r}: expected a rate > 0 [Hz]")
    v = VEHICLES.get(args.vehicle)
    stack = flight.stack_gains(args.flight_stack, v.name, v.mass, v.inertia)
    drag = _rotor_drag(v) if args.rotor_drag else (0.0, 0.0, 0.0)
    r = margin.cascade_margin(top, g, stack, v.inertia, lags[0], v.mass, drag=drag)
    fmt = lambda m: "inf (stable for every delay)" if not math.isfinite(m.margin) else f"{m.margin:.4f} s at {m.omega:.4f} rad/s"  # noqa: E731
    d = {"topology": top.name, "gains": g.name, "flight_stack": args.flight_stack, "vehicle": v.name,
         "motor_tau": lags[0], "margin": r["margin"], "axis": r["axis"], "stack_gains": stack.source,
         "drag": list(drag), **{a: {"margin": r[a].margin, "omega": r[a].omega, "stable_at_zero": r[a].stable_at_zero}
                                for a in "xyz"}}
    lines = [f"exact delay margin of {g.name} on {top.name} over {v.name}'s {args.flight_stack} stack"
             f"{f' with a {lags[0]:g} s motor lag' if lags[0] else ''}"
             f"{f', rotor drag {drag[0]:.3g} 1/s' if args.rotor_drag else ''}: {fmt(r[r['axis']])} ({r['axis']})",
             *(f"  {a}: {fmt(r[a])}" for a in "xyz")]
    if args.outer_rate is None:
        lines.append("  (the law's setpoint form, kept up continuously: --outer-rate HZ adds its sample-and-hold)")
    else:
        try:
            s = margin.sampled_cascade_margin(top, g, stack, v.inertia, lags[0], args.outer_rate, v.mass, drag=drag)
        except ValueError as e:
            raise ConfigError(str(e)) from None
        d["sampled"] = {"outer_rate": args.outer_rate, "margin": s["margin"], "axis": s["axis"],
                        **{a: s[a] for a in "xyz"}}
        lines += [f"with the law at {args.outer_rate:g} Hz (its sample-and-hold): {s['margin']:.4f} s ({s['axis']})",
                  *(f"  {a}: {s[a]:.4f} s" if s[a] is not None else f"  {a}: above {s['margin']:.4f} s (beyond the "
                    "analysis's reach)" for a in "xyz")]
    if not all(r[a].stable_at_zero for a in "xyz"):
        lines.append("  warning: unstable without delay (margin 0)")
    return _print(args, d, lines)


def _rotor_drag(v) -> tuple:
    """The vehicle's linear drag at hover [1/s] per axis from its rotors' H-force ([aero] rotor_drag)."""
    from mjquad.scenario import schema
    from mjquad.vehicles import aero

    cfg = schema.AeroConfig(rotor_drag=True)
    model = aero.Aerodynamics(cfg, aero.params_for(v.name, cfg, v.rotors.positions), 1, v.mass, 9.8)
    return tuple(float(x) for x in aero.hover_damping(model, v.mass, 9.8))


def _lags(text: str) -> list[float]:
    try:
        values = [float(x) for x in str(text).split(",")]
    except ValueError:
        raise ConfigError(f"--motor-tau {text!r}: expected a lag in seconds >= 0 or a comma-separated list") from None
    return [require_nonnegative("--motor-tau", x, "s") for x in values]


def _margin_table(args, results) -> int:
    """One row per actuator lag: the margin and which subsystem sets it."""
    if args.json:
        print(json.dumps([r.as_dict() for r in results]))
        return 0
    sec = lambda x: "inf" if not math.isfinite(x) else f"{x:.4f}"  # noqa: E731
    r0 = results[0]
    lines = [f"exact delay margin of {r0.gains} on {r0.topology} vs actuator lag",
             "| motor_tau [s] | margin [s] | z [s] | x, y [s] |", "|---|---|---|---|"]
    lines += [f"| {r.motor_tau:g} | {sec(r.margin)} | {sec(r.z.margin)} | {sec(r.xy.margin)} |" for r in results]
    print("\n".join(lines))
    return 0


def _tune(args) -> int:
    from mjquad.design import tune
    from mjquad.network import topology

    top = topology.resolve(args.topology)
    r = tune.tune(top, args.tau, objective=args.objective, motor_tau=args.motor_tau,
                  min_decay=args.min_decay, min_margin=args.min_margin)
    t_c = {"lmi": None, "tuned": None} if args.no_run else _mujoco_t_c(r, top)
    d = r.as_dict()
    d["lmi"]["t_c"], d["tuned"]["t_c"] = t_c["lmi"], t_c["tuned"]
    if args.json:
        print(json.dumps(d))
        return 0
    sec = lambda x: "-" if x is None else f"{x:.3f} s"  # noqa: E731
    kept = (f"decay >= {r.constraint:.4f} 1/s" if r.objective == "margin" else f"margin >= {r.constraint:.4f} s")
    lines = [f"topology {top.name}, tau = {r.tau:g} s" + (f", motor lag {r.motor_tau:g} s" if r.motor_tau else "")
             + f", objective {r.objective} ({kept})",
             "| gains | k2 | k4 | exact margin | decay [1/s] | t_c on MuJoCo |", "|---|---|---|---|---|---|"]
    for name, a in (("lmi", r.lmi), ("tuned", r.tuned)):
        k2 = ", ".join(f"{x:.4f}" for x in a.gains.k2)
        k4 = ", ".join(f"{x:.4f}" for x in a.gains.k4)
        lines.append(f"| {name} | {k2} | {k4} | {sec(a.margin)} | {a.decay:.4f} | {sec(t_c[name])} |")
    lines.append(f"Theorem 1's tau_max on {top.name}: {r.lmi_tau_max * 1000:.0f} ms")
    print("\n".join(lines))
    return 0


def _mujoco_t_c(result, top) -> dict:
    """``{"lmi": t_c, "tuned": t_c}`` [s] (None: not settled) of both gain sets on MuJoCo: thesis-f's
    initial conditions (Table 5.1) for four agents, (5.6)'s circle otherwise, at the operating
    delay; per-rotor actuation behind the lag when there is one."""
    from mjquad.scenario import config as C
    from mjquad.sim import loop

    sc = C.override(C.preset("thesis-f" if top.n_agents == 4 else "thesis-ring6"),
                    {"topology": top.name, "network.delay.tau": result.tau})
    if result.motor_tau > 0:
        sc = C.override(sc, {"fleet.actuation": "rotors", "fleet.motor_tau": result.motor_tau})
    runs = [loop.run(sc, gains=a.gains) for a in (result.lmi, result.tuned)]
    return {name: r.summary()["t_c"] for name, r in zip(("lmi", "tuned"), runs)}


def _observer(text: str):
    from mjquad.design.observer import design_observer

    try:
        decay, bandwidth = (float(x) for x in text.split(","))
    except ValueError:
        raise ConfigError(f"--observer {text!r}: expected DECAY,BANDWIDTH in 1/s, e.g. 2,10") from None
    return design_observer(decay, bandwidth)


def _design_loss(args) -> int:
    """``design --loss P``: tau_max certified under loss (the best gains, or ``--gains``), and gains at ``--tau``."""
    from mjquad.control import gains as gains_mod
    from mjquad.design import lmi as design
    from mjquad.design import loss as loss_mod
    from mjquad.network import topology

    if args.time_varying or args.gamma is not None or args.s is not None:
        raise ConfigError("--loss extends Theorem 1 (constant delay); drop --time-varying, --gamma and --s")
    if args.tau is not None:
        require_positive("--tau", args.tau, "s")
    fixed = gains_mod.parse_gains(args.gains) if args.gains is not None else None
    if fixed is not None and args.tau is not None:
        raise ConfigError("--gains certifies a given gain set; --tau designs one: give one of them")
    top = topology.resolve(args.topology)
    given = lambda value, default: default if value is None else value  # noqa: E731
    bound = loss_mod.loss_bound(top, args.loss, given(args.message_rate, loss_mod.MESSAGE_RATE),
                                given(args.duration, loss_mod.DURATION), given(args.confidence, loss_mod.CONFIDENCE))
    r = design.tau_max(top, theta=_theta(args.theta), loss=bound, gains=fixed)
    d = {**r.as_dict(), "designed": None}
    lines = [f"topology {top.name}, loss p = {bound.p:g} at {bound.message_rate:g} Hz (held): loss runs up to "
             f"{bound.run} messages ({bound.age * 1000:.0f} ms) certified for {bound.duration:g} s at confidence "
             f"{bound.confidence:g}",
             f"  tau_max = {r.tau_max * 1000:.0f} ms" + (f" for gains {fixed.name}" if fixed else " (best gains)")
             + f" (z {r.z.tau_max * 1000:.0f} ms, x, y {r.xy.tau_max * 1000:.0f} ms)"]
    if args.tau is not None:
        g = design.design_gains(top, args.tau, theta=_theta(args.theta), loss=bound)
        d["designed"] = g.as_dict()
        lines += [f"  gains at tau = {args.tau:g} s: k2 = {list(g.k2)}", f"                      k4 = {list(g.k4)}"]
    return _print(args, d, lines)
