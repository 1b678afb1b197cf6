"""``mjquad run`` and ``mjquad demo``: simulate a scenario and write its result directory.

The result directory holds ``summary.json`` (schema ``mjquad.result/1``: status, metrics, seed,
versions, wall time), ``trajectory.npz``, ``scenario.toml``, the fully resolved scenario, and
``inputs/``, copies of the files it refers to: ``mjquad run DIR/scenario.toml`` reproduces the run
bit for bit, wherever DIR was moved. ``--set KEY=VALUE`` sets any scenario key. Exit codes: 0 ran; 1 ran but
diverged or never settled (``--strict`` only); 2 bad input (nothing written); 130 interrupted
(Ctrl-C; the partial result is saved with status ``interrupted``).
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime
import json
import math
import os
import sys
from pathlib import Path

from mjquad.scenario import config as scenario_mod
from mjquad.core.errors import ConfigError
from mjquad.core.result import Result, check_output_dir
from mjquad.network.topology import CATALOG_CASES

EXIT_OK, EXIT_FAILED, EXIT_INTERRUPTED = 0, 1, 130
DEFAULT_CHECKPOINT = 60.0  # s of wall time between checkpoints: a kill loses at most about this much work
CHECKPOINT_HELP = ("seconds of wall time between checkpoints of the run's whole state, from which --resume "
                   "finishes a killed run (default 60; 0: none)")
_OVERRIDE_DESTS: set[str] = set()  # the scenario flags' destinations (refused with --resume)
INPUTS = "inputs"  # the result directory's copies of the scenario's input files
STREAM_HELP = ("write the samples to DIR/trajectory/*.npy in chunks as the run goes (flat memory for any duration; "
               "on by itself past 1 GiB of samples)")


def _spec(key: str):
    """The description of a scenario key (``network.delay.model``)."""
    section, _, leaf = key.rpartition(".")
    return scenario_mod.table_specs(section)[leaf]


def add_scenario_overrides(p: argparse.ArgumentParser) -> None:
    """Flags that change one field of the scenario (shared by run and demo); choices and help
    come from the scenario keys' descriptions and the plug-in registries."""
    g = p.add_argument_group("scenario overrides")
    g.add_argument("--plugin", action="append", default=[], metavar="MODULE",
                   help="import MODULE (a module name, or a .py file) first: the controllers, delay and loss models, "
                   "vehicles or plants it registers are known by name (repeatable)")
    g.add_argument("--set", dest="set", action="append", default=[], metavar="KEY=VALUE",
                   help="set any scenario key, as in a TOML file (repeatable; after the other flags): "
                   "--set network.delay.tau=0.7 --set initial.positions='[[0,0,0],[1,0,1]]'")
    g.add_argument("--fault", action="append", default=[], metavar="KIND@TIME[:UNTIL[:TARGETS[:SILENCE]]]",
                   help="add a fault to the schedule (repeatable): link-down@10:40:3,1 (channel 1 -> 3 down from 10 "
                   "to 40 s; more links joined by /), motor-failure@30::2 (agent 2 from 30 s on; 30::2/0: its rotor 0 only, rotor actuation), outage@5:6, "
                   "leader-loss@20, sensor-freeze@8:9:1; SILENCE drop (default) or hold")
    plant = _spec("plant")
    g.add_argument("--plant", choices=_Choices(plant), help=plant.help())
    g.add_argument("--delay", "--tau", dest="delay", type=float, metavar="S",
                   help="actual (nominal) delay tau [s]; the gains are not changed")
    g.add_argument("--delay-model", choices=_Choices(_spec("network.delay.model")), help="per-channel delay model")
    g.add_argument("--bound", type=float, metavar="S", help="time-varying part's bound d [s] (sine, random)")
    g.add_argument("--delay-rate", type=float, metavar="HZ", help="redraw rate of the random delay [Hz]")
    g.add_argument("--trace", metavar="CSV", help="delay trace file (time, delay rows) for --delay-model trace")
    g.add_argument("--loss", type=float, metavar="P", help="message loss rate in [0, 1]; implies --semantics packet")
    g.add_argument("--loss-model", choices=("bernoulli", "gilbert"), default=None,
                   help="independent (bernoulli, default) or bursty Gilbert-Elliott loss at rate --loss")
    g.add_argument("--burst", type=float, metavar="N", help="mean burst length of gilbert loss [messages] (default 5)")
    for flag, key in (("--semantics", "network.semantics"), ("--initial-history", "network.initial_history"),
                      ("--torque-map", "fleet.torque_map")):
        spec = _spec(key)
        g.add_argument(flag, choices=_Choices(spec), help=spec.help())
    g.add_argument("--message-rate", type=float, metavar="HZ", help="packet rate [Hz]; must divide the control rate")
    g.add_argument("--gains", metavar="G", help="gain preset, 'designed' (Theorem 1 at the delay) or 'k2=a,b;k4=a,b,c,d'")
    g.add_argument("--topology", metavar="T", help="catalog name (a-k, ring:N) or adjacency file")
    for flag, key, metavar, kind in (("--duration", "duration", "S", float), ("--physics-rate", "physics_rate", "HZ", float),
                                     ("--control-rate", "control_rate", "HZ", float),
                                     ("--record-rate", "record_rate", "HZ", float), ("--cutoff", "cutoff", "M", float),
                                     ("--seed", "seed", None, int)):
        g.add_argument(flag, type=kind, metavar=metavar, help=_spec(key).help())
    g.add_argument("--thesis-derivatives", action="store_true", help="erratum 1: delayed v', w' from current angles, as Appendix A.3")
    g.add_argument("--limits", action="store_true", help="realistic rotor limits (the thesis presets run unlimited)")


class _Choices:
    """argparse choices read from a key's Spec when parsed (a registry's later entries count)."""

    def __init__(self, spec):
        self.spec = spec

    def __contains__(self, value) -> bool:
        return value in self.spec.names()

    def __iter__(self):
        return iter(self.spec.names())


def apply_overrides(sc: scenario_mod.Scenario, a: argparse.Namespace) -> scenario_mod.Scenario:
    changes = {k: getattr(a, k) for k in ("plant", "gains", "topology", "duration", "physics_rate", "control_rate",
                                          "record_rate", "cutoff", "seed") if getattr(a, k, None) is not None}
    if changes.get("topology") and Path(changes["topology"]).is_file():
        changes["topology"] = str(Path(changes["topology"]).resolve())  # the saved scenario.toml reruns from anywhere
    if changes.get("topology") and sc.initial.preset == "table-5.1" and changes["topology"] not in CATALOG_CASES:
        changes["initial"] = scenario_mod.InitialConfig(preset="sphere-5.6")
    sc = dataclasses.replace(sc, **changes)
    sc = dataclasses.replace(sc, network=_network_overrides(sc.network, a))
    fleet = {}
    if a.torque_map:
        fleet["torque_map"] = a.torque_map
    if a.thesis_derivatives:
        fleet["derivative_source"] = "current"
    if a.limits:
        fleet["actuator_limits"] = True
    if fleet:
        sc = dataclasses.replace(sc, fleet=dataclasses.replace(sc.fleet, **fleet))
    if getattr(a, "fault", None):
        from mjquad.scenario.schema import FaultConfig

        added = tuple(FaultConfig.parse(f, len(sc.faults) + k) for k, f in enumerate(a.fault))
        sc = dataclasses.replace(sc, faults=sc.faults + added)
    return scenario_mod.override_assignments(sc, getattr(a, "set", None) or [])


def _network_overrides(nc: scenario_mod.NetworkConfig, a: argparse.Namespace) -> scenario_mod.NetworkConfig:
    trace = str(Path(a.trace).resolve()) if a.trace is not None else None  # reruns from any folder
    delay = {k: v for k, v in (("model", a.delay_model), ("tau", a.delay), ("bound", a.bound), ("rate", a.delay_rate),
                               ("trace", trace)) if v is not None}
    changes = {}
    if delay:
        changes["delay"] = dataclasses.replace(nc.delay, **delay)
    if a.loss_model is not None and a.loss is None:
        raise ConfigError(f"--loss-model {a.loss_model}: give the loss rate with --loss P")
    if a.burst is not None and a.loss_model != "gilbert":
        raise ConfigError(f"--burst {a.burst:g}: applies only to --loss-model gilbert")
    if a.loss is not None:
        if a.loss_model == "gilbert":
            changes["loss"] = scenario_mod.LossConfig.bursty(a.loss, 5.0 if a.burst is None else a.burst)
        else:
            changes["loss"] = scenario_mod.LossConfig(model="bernoulli", p=a.loss)
        changes["semantics"] = "packet"
    for key in ("semantics", "message_rate", "initial_history"):
        if getattr(a, key) is not None:
            changes[key] = getattr(a, key)
    out = dataclasses.replace(nc, **changes) if changes else nc
    _check_applies(out, a)
    return out


def _check_applies(nc: scenario_mod.NetworkConfig, a: argparse.Namespace) -> None:
    """Refuse flags that the resulting network would silently ignore."""
    model = nc.delay.model
    for flag, value, key in (("--trace", a.trace, "trace"), ("--bound", a.bound, "bound"),
                             ("--delay-rate", a.delay_rate, "rate")):
        takers = scenario_mod.models_taking(scenario_mod.DELAY_MODELS, key)
        if value is not None and model not in takers:
            shown = value if isinstance(value, str) else f"{value:g}"
            either = " or ".join([", ".join(takers[:-1]), takers[-1]] if len(takers) > 1 else takers)
            raise ConfigError(f"{flag} {shown}: applies only to --delay-model {either} (the delay model is {model})")
    if a.message_rate is not None and nc.semantics != "packet":
        raise ConfigError(f"--message-rate {a.message_rate:g}: applies only to --semantics packet (messages are packets)")


def load_scenario(spec: str) -> scenario_mod.Scenario:
    """A preset name or a scenario TOML file."""
    if spec in scenario_mod.PRESETS:
        return scenario_mod.preset(spec)
    if Path(spec).suffix == ".toml" or Path(spec).exists():
        loader = getattr(scenario_mod, "load_toml", None)
        if loader is None:
            raise ConfigError(f"scenario {spec!r}: scenario files are not supported yet; use a preset")
        return loader(spec)
    raise ConfigError(f"scenario {spec!r}: unknown preset; expected one of {', '.join(scenario_mod.PRESETS)} or a .toml file")


def print_summary(summary: dict, out: Path, stream=None) -> None:
    tc = summary.get("t_c")
    lines = [
        f"scenario     {summary.get('scenario')}  (plant {summary.get('plant')}, topology {summary.get('topology')}, delay {summary.get('delay')} s)",
        f"status       {summary['status']}" + (f" at t = {summary['status_time']:.3f} s" + (f": {summary['reason']}" if summary.get("reason") else "")
           if summary["status"] != "completed" else ""),
        f"t_c          {'never settles' if tc is None else f'{tc:.2f} s'}  (cutoff {summary['cutoff']} m)",
        f"l2-norm      {summary['l2_norm']:.4f} m s^0.5" if summary.get("l2_norm") is not None else "l2-norm      n/a",
        f"final error  {summary['final_error']:.4g} m" if summary.get("final_error") is not None else "final error  n/a",
        f"max tilt     {summary['max_tilt_deg']:.2f} deg" if summary.get("max_tilt_deg") is not None else "max tilt     n/a",
        f"sim time     {summary['sim_time']:.2f} s in {summary['wall_time']:.2f} s wall",
        f"result       {out}/summary.json, {out}/{'trajectory/' if (out / 'trajectory').is_dir() else 'trajectory.npz'}, "
        f"{out}/scenario.toml",
    ]
    nf = summary.get("network_faults")
    if nf is not None:  # a run with faults, radio range or switching graphs
        tcf = nf.get("t_c_flying")
        lines.insert(3, f"t_c flying   {'never settles' if tcf is None else f'{tcf:.2f} s'}  (agents {nf['flying']}; "
                        f"{len(summary.get('events', []))} network events in summary.json"
                        + (f"; never reached again: {nf['unreached_at_end']})" if nf["unreached_at_end"] else ")"))
    print("\n".join(lines), file=stream or sys.stdout)


def _inputs(sc) -> dict[str, tuple[Path, str]]:
    """Key path -> (file the scenario refers to, its copy's path in the result directory)."""
    out: dict[str, tuple[Path, str]] = {}
    names: dict[Path, str] = {}
    for key, path in scenario_mod.input_files(sc).items():
        src = Path(path).resolve()
        if src not in names:
            name, k = src.name, 2
            while name in names.values():  # two files of one name: the later one is renamed
                name, k = f"{src.stem}-{k}{src.suffix}", k + 1
            names[src] = name
        out[key] = (src, f"{INPUTS}/{names[src]}")
    return out


def _topology_label(sc, topo) -> str:
    """The topology's name in the summary; a file by its name only, so a moved result reruns to
    the same summary."""
    return Path(sc.topology).name if "topology" in scenario_mod.input_files(sc) else topo.name


MAX_MEMORY_HELP = ("refuse a run whose pre-flight estimate needs more memory than SIZE (8G, 512M, bytes); "
                   "default $MJQUAD_MAX_MEMORY, else half the available memory")


def _preflight(sc, topo, out: Path, stream: bool, max_memory):
    """Refuse, with one line, a run that memory, the disk or MuJoCo cannot hold (the estimate of
    :mod:`mjquad.sim.preflight`, with the streaming this command would choose), before any output;
    returns the estimate (:func:`_print_notes` says its notes once nothing else can refuse)."""
    from mjquad.sim import preflight

    auto = preflight.streamed_by_cli(preflight.estimate(sc, topology=topo))
    return preflight.check(sc, topology=topo, stream=out if stream or auto else False, max_memory=max_memory)


def _print_notes(est) -> None:
    """The estimate's notes and a long run's expected wall time, on stderr."""
    for note in (*est.notes, est.eta_line()):
        if note:
            print(f"mjquad: note: {note}", file=sys.stderr)


def execute(sc, out: Path, force: bool, progress: bool, stream: bool = False, max_memory=None,
            checkpoint: float | None = None) -> Result:
    """Run ``sc`` and save it to ``out`` (checked before the run, so bad input writes nothing).

    With ``stream`` (``--stream``), or on its own when the recording would exceed
    :data:`mjquad.sim.recorder.AUTO_STREAM_BYTES` (said on stderr), the samples are written into a
    temporary sibling of ``out`` chunk by chunk as the run goes and renamed into place at the end.

    The files the scenario refers to (adjacency file, delay trace) are copied into
    ``out/inputs/`` and the saved ``scenario.toml`` points at the copies by relative path, so the
    result directory reruns bit for bit wherever it is moved. An interrupted run (Ctrl-C) is saved
    too, with status ``interrupted``.
    """
    from mjquad.sim import loop as sim  # mujoco import only once arguments are valid

    check_output_dir(out, force)
    _report_leftovers(out)
    topo = scenario_mod.build_topology(sc.topology)
    estimate = _preflight(sc, topo, out, stream, max_memory)  # what memory, disk or MuJoCo cannot hold: refused now
    gains = scenario_mod.build_gains(sc, topo)  # a designed gain solves its LMI here, before any output
    files = _files(sc, gains)  # the bytes this run reads, read now: an unreadable file is refused before the run
    _print_notes(estimate)
    stream = stream or _auto_stream(sc, topo)
    started = datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")
    # Every run streams into a hidden sibling of out, so that a kill leaves what it ran
    # (mjquad result check); one the user did not ask to stream is packed into trajectory.npz.
    result = sim.run(sc, gains=gains, progress=progress, stream=out, max_memory=max_memory,
                     checkpoint=DEFAULT_CHECKPOINT if checkpoint is None else checkpoint,
                     info={"pack": not stream, "started": started})
    return _save(result, sc, topo, files, out, force, not stream, started)


def _files(sc, gains) -> dict[str, str | bytes]:
    """scenario.toml (pointing at the copies) and the bytes of each file the scenario refers to."""
    inputs = _inputs(sc)
    files: dict[str, str | bytes] = {
        "scenario.toml": scenario_mod.to_toml(sc, gains, files={key: rel for key, (_, rel) in inputs.items()})}
    for key, (src, rel) in inputs.items():
        try:
            files[rel] = src.read_bytes()
        except OSError as exc:
            raise ConfigError(f"{key} = {str(src)!r}: cannot be read ({exc.strerror}); expected a file") from None
    return files


def _save(result: Result, sc, topo, files: dict, out: Path, force: bool, pack: bool, started: str) -> Result:
    """The run's files (scenario.toml, its inputs) with its result into ``out``, in one atomic step."""
    result.meta.update(topology=_topology_label(sc, topo), started=started, scenario_file="scenario.toml",
                       _files=files)
    result.save(out, force=force, pack=pack)
    return result


def resume(out: Path, progress: bool, max_memory=None, checkpoint: float | None = None) -> tuple[Result, Path]:
    """Finish the run a kill left beside ``out`` (``mjquad run --resume``): from its last
    checkpoint (none: from its start, in the same folder), to the uninterrupted run's result."""
    from mjquad.cli import result as result_cli
    from mjquad.core.result import PARTIAL, is_result_dir
    from mjquad.sim import loop as sim

    folder = out if out.name.startswith(".") and (out / PARTIAL).is_file() else None
    if folder is None:
        if is_result_dir(out):
            raise ConfigError(f"--resume {str(out)!r}: already a finished result (mjquad result check {out})")
        notes = [(p, *result_cli.describe(p)) for p in result_cli.leftovers(out) if (p / PARTIAL).is_file()]
        live = [text for _, text, alive in notes if alive is not False]
        dead = [p for p, _, alive in notes if alive is False]
        if not dead and result_cli.finish_save(out) is not None:  # killed before its rename: whole already
            return Result.load(out), out
        if not dead:
            why = f"; {live[-1]}" if live else f" (no .{out.name}.*.tmp folder with a {PARTIAL})"
            raise ConfigError(f"--resume {str(out)!r}: no killed run to resume there{why}")
        folder = dead[-1]
    info = json.loads((folder / PARTIAL).read_text())
    out = Path(info.get("out", out))
    check_output_dir(out, False)
    sc = load_scenario(str(folder / "scenario.toml"))
    topo = scenario_mod.build_topology(sc.topology)
    gains = scenario_mod.build_gains(sc, topo)
    pack = bool(info.get("pack", True))
    started = info.get("started") or datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")
    files = _files(sc, gains)
    result = sim.run(sc, gains=gains, progress=progress, resume=folder, max_memory=max_memory,
                     checkpoint=DEFAULT_CHECKPOINT if checkpoint is None else checkpoint,
                     info={"pack": pack, "started": started})
    return _save(result, sc, topo, files, out, False, pack, started), out


def _report_leftovers(out: Path) -> None:
    """A line on stderr for each folder a killed run left beside ``out`` (never kept silently)."""
    from mjquad.cli import result as result_cli

    for p in result_cli.leftovers(out):
        text, alive = result_cli.describe(p)
        if alive is False:
            print(f"mjquad: {out.parent / text} (mjquad result check {out})", file=sys.stderr)


def _auto_stream(sc, topo) -> bool:
    """True (and a line on stderr) when the in-memory recording would exceed AUTO_STREAM_BYTES."""
    from mjquad.sim import recorder

    need = recorder.recording_bytes(sc, topo)
    if need <= recorder.AUTO_STREAM_BYTES:
        return False
    print(f"mjquad: the recording would hold {need / 2**30:.3g} GiB (> {recorder.AUTO_STREAM_BYTES / 2**30:g} GiB); "
          "streaming it to disk as the run goes (--stream)", file=sys.stderr)
    return True


def make_media(result: Result, out: Path, video: bool, plots: bool, progress: bool) -> list[Path]:
    """The video (``out/video.mp4``) and figures (PNG in ``out``) of a saved run."""
    made = []
    if plots:
        from mjquad.viz import plots as plots_mod

        made += plots_mod.plot_all(result, out)
    if video:
        from mjquad.viz import render

        made.append(render.render_video(result, out / "video.mp4", progress=progress))
    return made


def _exit_code(result: Result, strict: bool) -> int:
    if result.status == "interrupted":
        return EXIT_INTERRUPTED
    if strict and (result.status != "completed" or result.metrics()["t_c"] is None):
        return EXIT_FAILED
    return EXIT_OK


NO_COMPILE_HELP = ("run the compiled tick's code as plain Python, for debugging (pdb, prints; tens of times "
                   "slower); the same as MJQUAD_NO_COMPILE=1")


def _no_compile(a: argparse.Namespace) -> None:
    """--no-compile: set the switch before the compiled tick's module is first imported."""
    if a.no_compile:
        os.environ["MJQUAD_NO_COMPILE"] = "1"
        if "mjquad.sim.kernel" in sys.modules and sys.modules["mjquad.sim.kernel"].COMPILED:
            raise ConfigError("--no-compile: the compiled tick is already loaded in this process; "
                              "set MJQUAD_NO_COMPILE=1 before it starts")


def checkpoint_seconds(value: str) -> float:
    """``--checkpoint``'s seconds of wall time, or the one-line ConfigError."""
    try:
        x = float(value)
    except ValueError:
        x = math.nan
    if not (math.isfinite(x) and 0.0 <= x <= 86400.0):
        raise ConfigError(f"--checkpoint {value!r}: expected seconds of wall time in [0, 86400] (0: no checkpoints)")
    return x


def _resume_refusals(a: argparse.Namespace) -> None:
    """--resume takes the killed run's own scenario: a scenario, --out or an override is refused."""
    given = [a.scenario] if a.scenario is not None else []
    given += [flag for flag, on in (("--out", a.out), ("--force", a.force), ("--stream", a.stream)) if on]
    given += [f"--{k.replace('_', '-')}" for k in sorted(_OVERRIDE_DESTS) if getattr(a, k, None) not in (None, False, [])]
    if given:
        raise ConfigError(f"--resume {a.resume!r}: finishes the killed run as it was; {' '.join(given)} "
                          "cannot be given with it")


def cmd_run(a: argparse.Namespace) -> int:
    _no_compile(a)
    checkpoint = checkpoint_seconds(a.checkpoint) if a.checkpoint is not None else None
    if a.resume is not None:
        _resume_refusals(a)
        result, out = resume(Path(a.resume), progress=not a.quiet, max_memory=a.max_memory, checkpoint=checkpoint)
    else:
        if a.scenario is None:
            raise ConfigError("mjquad run: expected a scenario (a preset or a .toml file), or --resume DIR")
        sc = apply_overrides(load_scenario(a.scenario), a)
        out = Path(a.out) if a.out else Path("mjquad-out") / sc.name
        result = execute(sc, out, a.force, progress=not a.quiet, stream=a.stream, max_memory=a.max_memory,
                         checkpoint=checkpoint)
    done = result.status != "interrupted"
    made = make_media(result, out, a.video and done, a.plots and done, progress=not a.quiet)
    summary = json.loads((out / "summary.json").read_text())
    print(json.dumps(summary, indent=2)) if a.json else print_summary(summary, out)
    for path in made if not a.json else ():
        print(f"wrote        {path}")
    return _exit_code(result, a.strict)


def cmd_demo(a: argparse.Namespace) -> int:
    _no_compile(a)
    sc = apply_overrides(scenario_mod.preset(scenario_mod.DEFAULT_PRESET), a)
    out = Path(a.out)
    # The demo may replace its own earlier output, never anything else.
    force = a.force or (out.is_dir() and (out / "summary.json").is_file())
    result = execute(sc, out, force, progress=not a.quiet, stream=a.stream, max_memory=a.max_memory)
    done = result.status != "interrupted"
    made = make_media(result, out, video=done and not a.no_video, plots=done, progress=not a.quiet)
    summary = json.loads((out / "summary.json").read_text())
    print_summary(summary, out)
    for path in made:
        print(f"wrote        {path}")
    return _exit_code(result, a.strict)


def register(sub) -> None:
    p = sub.add_parser(
        "run",
        help="simulate a scenario (preset or TOML file) and write its result directory",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="examples:\n  mjquad run thesis-f --out runs/f\n  mjquad run thesis-f --plant reference --out runs/f-ref\n"
        "  mjquad run thesis-f --delay 1.2 --out runs/f-1.2\n"
        "  mjquad run thesis-f --set network.delay.tau=0.7 --set fleet.torque_map=thesis --out runs/f-0.7\n"
        "  mjquad scenario show thesis-f > my.toml && mjquad run my.toml --out runs/my\n"
        "  mjquad run runs/f/scenario.toml --out runs/f-again     # the same run, bit for bit\n"
        "exit codes: 0 ran (also when it diverged: see status in summary.json), 1 diverged or\n"
        "did not settle with --strict, 2 bad input (nothing written), 130 interrupted (Ctrl-C:\n"
        "the partial result is saved with status 'interrupted').",
    )
    p.add_argument("scenario", nargs="?", help=f"a preset ({', '.join(scenario_mod.PRESETS)}) or a scenario .toml file")
    p.add_argument("--out", "-o", metavar="DIR", help="result directory (default mjquad-out/<scenario>)")
    p.add_argument("--force", action="store_true", help="overwrite a non-empty --out directory")
    p.add_argument("--strict", action="store_true", help="exit 1 if the run diverged or never settled")
    p.add_argument("--json", action="store_true", help="print summary.json instead of the table")
    p.add_argument("--quiet", "-q", action="store_true", help="no progress bar")
    p.add_argument("--video", action="store_true", help="also render DIR/video.mp4 (EGL, off-screen)")
    p.add_argument("--plots", action="store_true", help="also write the figures as PNG into DIR")
    p.add_argument("--stream", action="store_true", help=STREAM_HELP)
    p.add_argument("--max-memory", metavar="SIZE", help=MAX_MEMORY_HELP)
    p.add_argument("--no-compile", action="store_true", help=NO_COMPILE_HELP)
    p.add_argument("--checkpoint", metavar="SECONDS", help=CHECKPOINT_HELP)
    p.add_argument("--resume", metavar="DIR", help="finish the run a kill left beside DIR (its --out) from its last "
                   "checkpoint, to the uninterrupted run's result (mjquad result check DIR)")
    before = {x.dest for x in p._actions}
    add_scenario_overrides(p)
    _OVERRIDE_DESTS.update({x.dest for x in p._actions} - before)
    p.set_defaults(func=cmd_run)

    d = sub.add_parser(
        "demo",
        help="the main job: thesis-f on MuJoCo; video, plots, summary.json, metrics",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="example:\n  mjquad demo --out mjquad-out/demo",
    )
    d.add_argument("--out", "-o", metavar="DIR", default="mjquad-out/demo", help="output directory (default mjquad-out/demo)")
    d.add_argument("--force", action="store_true", help="overwrite a non-empty --out that is not an earlier result")
    d.add_argument("--strict", action="store_true", help="exit 1 if the run diverged or never settled")
    d.add_argument("--quiet", "-q", action="store_true", help="no progress bar")
    d.add_argument("--no-video", action="store_true", help="skip the video (plots and metrics only)")
    d.add_argument("--stream", action="store_true", help=STREAM_HELP)
    d.add_argument("--max-memory", metavar="SIZE", help=MAX_MEMORY_HELP)
    d.add_argument("--no-compile", action="store_true", help=NO_COMPILE_HELP)
    add_scenario_overrides(d)
    d.set_defaults(func=cmd_demo)
