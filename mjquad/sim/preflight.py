"""Pre-flight: what a run will cost, estimated from its scenario before anything is built.

:func:`estimate` returns an :class:`Estimate` (frozen): the physics steps and control ticks, the
samples the recorder keeps (rows x bytes per row of times, states, inputs, actuators, delays and
lost flags), the network's history slots and bytes, the MuJoCo model (bodies, actuators, bytes, the
time dm_control takes to compose it), the working memory of the result's metrics, the graph's own
arrays, and the memory all of them need, with an expected wall time. :func:`check` refuses, with one line naming the cost
and the knob that lowers it, a run that

- needs more memory than the limit (:func:`memory_limit`: ``--max-memory SIZE``, else the
  ``MJQUAD_MAX_MEMORY`` environment variable, else half of ``MemAvailable`` in ``/proc/meminfo``,
  else 4 GiB when that cannot be read),
- streams more samples than :data:`DISK_FRACTION` of the free disk where they are written, or
- asks MuJoCo for a fleet dm_control cannot compose in :data:`MAX_COMPOSE_S` seconds (the
  reference plant, (3.24) in numpy, has no such cost).

Streamed samples (``stream=True``, ``mjquad run --stream``, or the CLI on its own past
``recorder.AUTO_STREAM_BYTES``) do not count against memory, only the chunk the recorder holds
before it writes (:data:`STREAM_CHUNK_ROWS` rows, :data:`STREAM_CHUNK_BYTES` at most); they count
against the free disk space where they are written instead (:data:`DISK_FRACTION` of it).

A delay longer than the run: no message is ever delivered; the run is not refused (a short
smoke-test run under the presets' delays is legitimate), but the history is sized by the run's
duration, never by the delay (:class:`mjquad.network.layer.Network`), and :attr:`Estimate.notes`
says so.

The per-vehicle constants below were measured once (2026-12-13, mujoco 4.0.1, dm_control 1.0.52, on
the project's 2-core CPU machine, hummingbird vehicle, RK4 at 1 kHz) with ``scripts/preflight_costs.py``;
they are estimates, good to a factor of about two, and the wall time is only shown, never enforced.
This module never imports mujoco.
"""

from __future__ import annotations

import dataclasses
import math
import os
import re
import shutil
import tempfile
from pathlib import Path

from mjquad.core.errors import ConfigError

F8 = 8  # bytes of one float64
STATE, INPUTS, ACTUATORS = 12, 4, 4  # floats per agent of a state, the thesis inputs, the wrench

# --- measured constants (see the module docstring) -------------------------------------------
# Measured by scripts/preflight_costs.py for N = 4, 16, 64, 256, 1024 vehicles:
#   compose [s]   0.07, 0.18, 0.75, 4.1, 28.5      (dm_control attach + to_xml + MjModel compile)
#   peak RSS [MB] 18, 28, 73, 251, 973              (dm_control's Python MJCF tree dominates)
#   mj_step [ms]  0.022, 0.13, 0.82, 12.7, 368      (RK4; site-actuator Jacobians grow as N^2)
#   control tick  ~0.25 ms at N = 4, ~0.4 ms at N = 64 (Python: sense, publish, deliver, control, record)
MUJOCO_BODIES_PER_VEHICLE = 2  # the attachment frame (free joint) and the hull; + the world body
MUJOCO_ACTUATORS_PER_VEHICLE = 4  # thrust and three body torques (site motors)
MUJOCO_BYTES_PER_VEHICLE = 950_000  # peak memory composing adds per vehicle (MJCF tree, MjModel, MjData)
MUJOCO_BASE_BYTES = 15_000_000  # the arena (floor, lights, cameras) and MuJoCo's fixed buffers
MUJOCO_COMPOSE_S_PER_VEHICLE = 0.012  # dm_control compose + compile, per vehicle ...
MUJOCO_COMPOSE_S_QUADRATIC = 1.5e-5  # ... and the part that grows as N^2
MUJOCO_STEP_S = (10e-6, 4e-6, 2e-7)  # one mj_step: a + b N + c N^2
# fleet.transmission = "xfrc" (no actuators): mj_step 0.07, 0.09, 0.37, 2.1, 17.6 ms at N = 4 ... 1024
# on this machine under a load of 7 (about twice the idle figures): linear, no site Jacobians
MUJOCO_XFRC_STEP_S = (10e-6, 8e-6, 0.0)
REFERENCE_STEP_S = (40e-6, 0.3e-6)  # one RK4 step of (3.24) in numpy: a + b N
# The graph's own arrays once a run is built (topology, network counters and masks, the law's
# edge lists), beyond the history: measured with tracemalloc on ring:100000 (200k channels) and
# rgg:2000:3 (380k channels), reference plant: ~97 B a channel and ~184 B an agent, rounded up.
GRAPH_BYTES_PER_CHANNEL = 128
GRAPH_BYTES_PER_AGENT = 256
TICK_S = (200e-6, 0.8e-6)  # one control tick besides the physics: a + b (N + E)

MAX_COMPOSE_S = 120.0  # a MuJoCo fleet that takes longer to compose is refused (about 2400 vehicles)
ETA_NOTICE_S = 600.0  # the CLI prints the expected wall time on stderr beyond this
STREAM_CHUNK_ROWS = 4096  # rows a streaming recorder holds before it writes them out (recorder.CHUNK_ROWS) ...
STREAM_CHUNK_BYTES = 4 << 20  # ... and at most this many bytes of them (recorder.CHUNK_BYTES)
DISK_FRACTION = 0.9  # streamed samples may fill this much of the free space where they are written
MEMORY_ENV = "MJQUAD_MAX_MEMORY"
MEMORY_FRACTION = 0.5  # of MemAvailable
FALLBACK_MEMORY = 4 * 2**30  # when /proc/meminfo cannot be read


# --------------------------------------------------------------------------- sizes
_UNITS = {"": 1, "b": 1, "k": 2**10, "m": 2**20, "g": 2**30, "t": 2**40, "p": 2**50}
_SIZE = re.compile(r"^\s*((?:\d+\.?\d*|\.\d+)(?:e[+-]?\d+)?)\s*([kmgtp]?)(?:i?b)?\s*$", re.IGNORECASE)


def parse_size(text, what: str = "--max-memory") -> int:
    """Bytes of a size such as ``8G``, ``512M``, ``1.5GiB`` or ``1073741824`` (binary units)."""
    if isinstance(text, (int, float)) and not isinstance(text, bool):
        value = float(text)
    else:
        m = _SIZE.match(str(text))
        value = float(m.group(1)) * _UNITS[m.group(2).lower()] if m else math.nan
    if not math.isfinite(value) or value < 1:
        raise ConfigError(f"{what} {text!r}: expected a memory size such as 8G, 512M or 1073741824 (bytes)")
    return int(value)


def size_text(n: float) -> str:
    """``1536`` -> ``1.5 KiB``; any size, however large."""
    x = float(min(n, 2**1000))
    for unit in ("B", "KiB", "MiB", "GiB", "TiB", "PiB"):
        if x < 1024 or unit == "PiB":
            break
        x /= 1024
    if unit == "B":
        return f"{int(n)} B"
    return f"{number_text(x, 3)} {unit}"


def number_text(x: float, digits: int = 6) -> str:
    """``1e+07`` -> ``1e7``: a short number for one-line messages."""
    s = f"{float(x):.{digits}g}"
    return re.sub(r"e([+-])0*(\d)", lambda m: f"e{'-' if m.group(1) == '-' else ''}{m.group(2)}", s)


def duration_text(s: float) -> str:
    """Wall time in words: ``45 s``, ``12 min``, ``3.4 h``, ``2.1 days``, ``1e9 years``."""
    if s < 120:
        return f"{s:.0f} s" if s >= 1 else f"{s:.2g} s"
    if s < 7200:
        return f"{s / 60:.0f} min"
    if s < 2 * 86400:
        return f"{s / 3600:.1f} h"
    if s < 2 * 365 * 86400:
        return f"{s / 86400:.1f} days"
    return f"{number_text(s / (365.25 * 86400), 3)} years"


# --------------------------------------------------------------------------- the memory limit
def available_memory(meminfo: str = "/proc/meminfo") -> int | None:
    """``MemAvailable`` [bytes], or None where it cannot be read."""
    try:
        with open(meminfo, encoding="ascii") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        return None
    return None


def memory_limit(max_memory=None) -> tuple[int, str]:
    """(limit [bytes], where it comes from): ``max_memory`` (a size or bytes), else
    ``$MJQUAD_MAX_MEMORY``, else half of the available memory, else 4 GiB."""
    if max_memory is not None:
        return parse_size(max_memory), "--max-memory"
    env = os.environ.get(MEMORY_ENV, "").strip()
    if env:
        return parse_size(env, MEMORY_ENV), MEMORY_ENV
    avail = available_memory()
    if avail is None:
        return FALLBACK_MEMORY, "the 4 GiB default: /proc/meminfo unreadable; set --max-memory"
    return int(avail * MEMORY_FRACTION), f"{MEMORY_FRACTION:.0%} of available memory; set --max-memory"


# --------------------------------------------------------------------------- the estimate
@dataclasses.dataclass(frozen=True)
class Estimate:
    """What one run costs (counts exact, bytes and seconds estimated).

    Attributes:
        plant: the plant name; n_agents, n_channels: N and E of the topology (``topology``: its label).
        duration, physics_rate, control_rate, record_rate: the run [s, Hz].
        physics_steps, control_ticks: how many of each the run takes.
        record_rows, row_bytes: recorded samples and the bytes of one (time, states, inputs,
            actuators, delays, lost flags); ``sample_bytes`` = their product, the whole run.
        stream: samples are streamed to disk; ``held_sample_bytes`` is what stays in memory.
        history_slots, history_bytes: the network's ring buffers (publish history, packets in
            flight, random-delay draws).
        metrics_bytes: the peak working memory of the result's metrics, computed once the run ends
            (``min_separation`` compares every pair of vehicles: it grows as N^2).
        model_bodies, model_actuators, model_bytes, compose_s: the MuJoCo model (0 for other plants).
        memory_bytes: everything above that is held in memory.
        wall_s: the expected wall time [s] (compose + steps + ticks).
        notes: one-line remarks (a delay longer than the run).
    """

    plant: str
    topology: str
    n_agents: int
    n_channels: int
    duration: float
    physics_rate: float
    control_rate: float
    record_rate: float
    physics_steps: int
    control_ticks: int
    record_rows: int
    row_bytes: int
    stream: bool
    history_slots: int
    history_bytes: int
    delay_draws_bytes: int
    metrics_bytes: int
    model_bodies: int
    model_actuators: int
    model_bytes: int
    compose_s: float
    wall_s: float
    notes: tuple[str, ...] = ()
    graph_bytes: int = 0

    @property
    def sample_bytes(self) -> int:
        return self.record_rows * self.row_bytes

    @property
    def held_sample_bytes(self) -> int:
        if not self.stream:
            return self.sample_bytes
        return min(self.record_rows, STREAM_CHUNK_ROWS, max(1, STREAM_CHUNK_BYTES // self.row_bytes)) * self.row_bytes

    @property
    def network_bytes(self) -> int:
        return self.history_bytes + self.delay_draws_bytes

    @property
    def memory_bytes(self) -> int:
        return self.held_sample_bytes + self.network_bytes + self.model_bytes + self.metrics_bytes + self.graph_bytes

    def lines(self, limit: tuple[int, str] | None = None) -> list[str]:
        """The estimate as text (``mjquad scenario check``)."""
        n = number_text
        held = "streamed to disk, one chunk held" if self.stream else "held in memory"
        out = [
            f"estimate: {n(self.duration)} s on the {self.plant} plant, {self.n_agents} agents, {self.n_channels} channels",
            f"  steps     {self.physics_steps:,} physics steps at {n(self.physics_rate)} Hz, "
            f"{self.control_ticks:,} control ticks at {n(self.control_rate)} Hz",
            f"  samples   {self.record_rows:,} rows at {n(self.record_rate)} Hz x {self.row_bytes:,} B = "
            f"{size_text(self.sample_bytes)} ({held})",
            f"  network   {self.history_slots:,} history slots, {size_text(self.network_bytes)}; the graph's arrays "
            f"{size_text(self.graph_bytes)}",
            f"  metrics   ~{size_text(self.metrics_bytes)} at the end (pairwise separation of {self.n_agents} vehicles)",
        ]
        if self.plant == "mujoco":
            out.append(f"  model     {self.n_agents} vehicles: {self.model_bodies:,} bodies, {self.model_actuators:,} "
                       f"actuators, ~{size_text(self.model_bytes)}, composed in ~{duration_text(self.compose_s)}")
        mem = f"  memory    ~{size_text(self.memory_bytes)}"
        if limit is not None:
            mem += f" of a {size_text(limit[0])} limit ({limit[1].split(';')[0]})"
        out += [mem, f"  time      ~{duration_text(self.wall_s)} of wall time (a rough estimate)"]
        out += [f"  note      {note}" for note in self.notes]
        return out

    def eta_line(self) -> str | None:
        """The stderr line for a run expected to take longer than :data:`ETA_NOTICE_S`, else None."""
        if self.wall_s <= ETA_NOTICE_S:
            return None
        return (f"{self.physics_steps:.3g} physics steps and {self.control_ticks:.3g} control ticks on the {self.plant} "
                f"plant: expect ~{duration_text(self.wall_s)} of wall time (Ctrl-C stops and saves the partial result)")

    def refusal(self, limit: tuple[int, str]) -> str | None:
        """The one-line reason this run is refused under ``limit``, or None."""
        n = number_text
        if self.plant == "mujoco" and self.compose_s > MAX_COMPOSE_S:
            return (f"topology {self.topology} on the mujoco plant: composing {self.n_agents} vehicles with dm_control "
                    f"takes ~{duration_text(self.compose_s)} and ~{size_text(self.model_bytes)} "
                    f"({self.model_bodies:,} bodies, {self.model_actuators:,} actuators); use --plant reference or fewer agents")
        cap, source = limit
        if self.memory_bytes <= cap:
            return None
        parts = {"samples": self.held_sample_bytes, "network": self.network_bytes, "model": self.model_bytes,
                 "metrics": self.metrics_bytes, "graph": self.graph_bytes}
        worst = max(parts, key=parts.get)
        in_all = f" ({size_text(self.memory_bytes)} in all)" if parts[worst] < 0.9 * self.memory_bytes else ""
        over = f"over the {size_text(cap)} limit ({source})"
        if worst == "samples":
            return (f"duration {n(self.duration)} s at record_rate {n(self.record_rate)} Hz needs "
                    f"{size_text(self.held_sample_bytes)} of samples{in_all}, "
                    f"{over}; lower record_rate, shorten the run, or stream with --stream")
        if worst == "metrics":
            pairs = self.n_agents * (self.n_agents - 1) // 2
            return (f"topology {self.topology}: the result's metrics need ~{size_text(self.metrics_bytes)} "
                    f"(min_separation compares all {pairs:,} pairs of {self.n_agents} vehicles){in_all}, {over}; "
                    "use fewer agents")
        if worst == "graph":
            return (f"topology {self.topology}: its {self.n_agents:,} agents and {self.n_channels:,} channels need "
                    f"~{size_text(self.graph_bytes)} of network and controller arrays{in_all}, {over}; "
                    "use fewer agents or links")
        if worst == "network" and self.delay_draws_bytes > self.history_bytes:
            return (f"the random delay redrawn over {n(self.duration)} s on {self.n_channels} channels needs "
                    f"{size_text(self.delay_draws_bytes)}{in_all}, {over}; lower network.delay.rate or shorten the run")
        if worst == "network":
            return (f"the network history needs {self.history_slots:,} slots of {self.n_agents} agents "
                    f"({size_text(self.history_bytes)}) at control_rate {n(self.control_rate)} Hz{in_all}, {over}; "
                    "lower the delay or control_rate, or shorten the run")
        return (f"topology {self.topology} on the mujoco plant: {self.n_agents} vehicles need "
                f"~{size_text(self.model_bytes)} of MuJoCo model{in_all}, {over}; use --plant reference or fewer agents")


def _topology_label(sc) -> str:
    return sc.topology if isinstance(sc.topology, str) else f"inline {sc.topology.name}"


def _history(sc, n_agents: int, n_channels: int, delay) -> tuple[int, int, list[str]]:
    """(slots, bytes, notes) of the network's buffers, sized as :class:`Network` sizes them."""
    period = 1.0 / sc.control_rate
    own, largest = float(delay.nominal), float(delay.max_delay)
    notes = []
    if own > sc.duration:
        notes.append(f"network.delay.tau = {number_text(own)} s is longer than the run ({number_text(sc.duration)} s): "
                     "no message is delivered during it; the history is sized by the run, not the delay")
    packet = sc.network.semantics == "packet"
    horizon = min(own if packet else max(largest, own), sc.duration)
    slots = math.ceil(horizon / period - 1e-9) + 2
    row = n_agents * STATE * F8
    total = slots * row
    if packet:
        mp = period if sc.network.message_rate is None else 1.0 / sc.network.message_rate
        messages = math.ceil(min(largest, sc.duration) / mp - 1e-9) + 2
        total += messages * (row + F8 + n_channels * (F8 + 1))
        slots += messages
    return slots, total, notes


def _delay_draws(sc, n_channels: int) -> int:
    """Bytes of a random delay's held draws (it keeps every redraw of the run)."""
    if sc.network.delay.model != "random":
        return 0
    draws = min(sc.duration * sc.network.delay.rate, 2.0**62)  # beyond: refused all the same, without overflow
    return (math.floor(draws) + 1) * n_channels * F8


def _metrics_bytes(n_agents: int, rows: int) -> int:
    """Peak bytes of :func:`mjquad.core.metrics.min_separation` (mirrors it; update both together):
    up to ``DENSE_SEPARATION_MAX`` vehicles every pair, about 32 MB of differences per chunk of
    frames (at least one) and the pair indices; above, a k-d tree per frame, linear in N."""
    from mjquad.core import metrics

    n2 = n_agents * n_agents
    if n_agents < 2:
        return 0
    if n_agents > getattr(metrics, "DENSE_SEPARATION_MAX", math.inf):
        return n_agents * 128  # the frame's positions, the tree and the (N, 2) distances and indices
    frames = min(max(1, 2**22 // (n2 * 3)), rows)
    # differences (3 floats), distances, the upper-triangle copy, and the two index arrays of the pairs
    return frames * n2 * (3 * F8 + F8 + F8 // 2) + n2 * F8


def estimate(scenario, *, plant: str | None = None, topology=None, stream: bool = False) -> Estimate:
    """The :class:`Estimate` of running ``scenario`` (on ``plant``, default the scenario's).

    ``topology``: the scenario's, when already built; ``stream``: samples go to disk in chunks.
    """
    sc = scenario
    if topology is None:
        from mjquad.scenario.config import build_topology

        topology = build_topology(sc.topology)
    plant = plant or sc.plant
    n, e = int(topology.n_agents), int(topology.n_channels)
    ticks = int(round(sc.duration * sc.control_rate))
    steps = ticks * sc.steps_per_control
    rows = ticks // sc.controls_per_record + 2  # every record tick and the final one (the recorder's sizing)
    row_bytes = F8 + n * (STATE + INPUTS + ACTUATORS) * F8 + e * (F8 + 1)
    slots, hist_bytes, notes = _history(sc, n, e, sc.network.delay.build())
    if plant == "mujoco":
        xfrc = sc.fleet.transmission_for(n) == "xfrc"
        bodies = 1 + MUJOCO_BODIES_PER_VEHICLE * n
        actuators = 0 if xfrc else MUJOCO_ACTUATORS_PER_VEHICLE * n
        model_bytes = MUJOCO_BASE_BYTES + MUJOCO_BYTES_PER_VEHICLE * n
        compose = MUJOCO_COMPOSE_S_PER_VEHICLE * n + MUJOCO_COMPOSE_S_QUADRATIC * n * n
        a, b, c = MUJOCO_XFRC_STEP_S if xfrc else MUJOCO_STEP_S
        step_s = a + b * n + c * n * n
    else:  # the reference plant (and a user's plant, of unknown cost: counted like it)
        bodies = actuators = model_bytes = 0
        compose = 0.0
        a, b = REFERENCE_STEP_S
        step_s = a + b * n
    wall = compose + float(steps) * step_s + float(ticks) * (TICK_S[0] + TICK_S[1] * (n + e))
    return Estimate(
        plant=plant, topology=_topology_label(sc), n_agents=n, n_channels=e, duration=float(sc.duration),
        physics_rate=float(sc.physics_rate), control_rate=float(sc.control_rate), record_rate=float(sc.record_rate),
        physics_steps=steps, control_ticks=ticks, record_rows=rows, row_bytes=row_bytes, stream=bool(stream),
        history_slots=slots, history_bytes=hist_bytes, delay_draws_bytes=_delay_draws(sc, e), metrics_bytes=_metrics_bytes(n, rows),
        model_bodies=bodies,
        model_actuators=actuators, model_bytes=model_bytes, compose_s=compose, wall_s=wall, notes=tuple(notes),
        graph_bytes=GRAPH_BYTES_PER_CHANNEL * e + GRAPH_BYTES_PER_AGENT * n,
    )


def disk_free(target) -> tuple[int, Path] | None:
    """(free bytes, the folder measured) of the file system that ``target`` is (or would be) on."""
    p = Path(target).absolute()
    while not p.exists() and p != p.parent:
        p = p.parent
    try:
        return shutil.disk_usage(p).free, p
    except OSError:
        return None


def stream_target(stream) -> Path | None:
    """The folder whose file system receives streamed samples: an output directory's parent,
    the temporary folder for ``True``, None when not streaming."""
    if stream is None or stream is False:
        return None
    if stream is True:
        return Path(tempfile.gettempdir())
    return Path(stream).absolute().parent


def streamed_by_cli(est: Estimate) -> bool:
    """Whether ``mjquad run`` streams this run's samples on its own (beyond
    ``mjquad.sim.recorder.AUTO_STREAM_BYTES``; never where that recorder is absent)."""
    try:
        from mjquad.sim.recorder import AUTO_STREAM_BYTES
    except ImportError:  # pragma: no cover - a build without the streaming recorder
        return False
    return est.sample_bytes > AUTO_STREAM_BYTES


def check(scenario, *, plant: str | None = None, topology=None, stream=False, max_memory=None) -> Estimate:
    """The :class:`Estimate`, or a one-line :class:`ConfigError` if the run is refused (module docstring).

    ``stream``: False, True (streamed to a temporary folder) or the output directory the samples
    are streamed beside; ``max_memory``: a size (``"8G"``) or bytes, overriding the default limit.
    """
    est = estimate(scenario, plant=plant, topology=topology, stream=bool(stream))
    why = est.refusal(memory_limit(max_memory))
    if why:
        raise ConfigError(why)
    target = stream_target(stream)
    free = disk_free(target) if target is not None else None
    if free is not None and est.sample_bytes > DISK_FRACTION * free[0]:
        raise ConfigError(
            f"duration {number_text(est.duration)} s at record_rate {number_text(est.record_rate)} Hz streams "
            f"{size_text(est.sample_bytes)} of samples to disk, over the {size_text(free[0])} free under {free[1]}; "
            "lower record_rate or shorten the run")
    return est
