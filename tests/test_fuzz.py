"""Fuzzing the command line and scenario files (hypothesis, fixed seed): whatever the input, the
exit code is 0, 1, 2 or 130, no traceback escapes, nothing is left behind on exit 2, and no case
hangs (each call runs under a 20 s alarm).

Calls go in-process through ``mjquad.cli.main``: an exception that escapes it is what a user would
see as a traceback, so it fails the test. Runs are capped at a few control ticks (the cap comes
last on the command line, so it wins over a fuzzed ``--duration``); long durations, huge rates and
delays are fuzzed through ``scenario check``, which estimates without running.
"""

from __future__ import annotations

import contextlib
import io
import math
import shutil
import signal
import tempfile
from pathlib import Path

from hypothesis import HealthCheck, given, seed, settings
from hypothesis import strategies as st

from mjquad.cli import main

EDGE_NUMBERS = ["0", "-1", "1e-12", "0.001", "0.5", "1", "7", "1e3", "1e6", "1e12", "1e300", "-1e300", "nan", "inf",
                "-inf", "99999999999999999999", "abc", "", "0x10", "1,2"]
NUMERIC_FLAGS = ["--delay", "--bound", "--delay-rate", "--loss", "--burst", "--message-rate", "--physics-rate",
                 "--control-rate", "--record-rate", "--cutoff", "--seed", "--max-memory"]
CHOICE_FLAGS = {"--plant": ["mujoco", "reference", "nope", ""], "--delay-model": ["constant", "sine", "random", "trace", "x"],
                "--semantics": ["signal", "packet", "?"], "--loss-model": ["bernoulli", "gilbert", "none"],
                "--torque-map": ["exact", "thesis", "bad"], "--initial-history": ["hold", "zero", "x"],
                "--topology": ["a", "k", "ring:3", "ring:0", "ring:-4", "ring:1e9", "ring:20000", "z", "/nonexistent"],
                "--gains": ["thesis-f-0.5", "designed", "k2=1;k4=1", "k2=0.2,0.3;k4=1,1,1,1", "nope"]}
SET_KEYS = ["duration", "network.delay.tau", "network.delay.model", "network.delay.bound", "network.loss.p",
            "network.semantics", "control_rate", "physics_rate", "record_rate", "seed", "cutoff", "gravity",
            "fleet.vehicle", "controller", "initial.positions", "leader.motion", "leader.radius", "no.such.key",
            "topology", "gains.k2"]
SET_VALUES = EDGE_NUMBERS + ['"thesis"', "[[0,0,0],[1,0,1]]", "[1, 2]", "true", '"helix"', '"ring:5"', "[]", "{}"]
FLAG_ONLY = ["--thesis-derivatives", "--limits", "--stream", "--strict"]
PRESETS = ["thesis-f", "thesis-ring6", "thesis-tv-random", "thesis-helix", "no-such-preset"]
OK_CODES = {0, 1, 2, 130}


class _Hang(Exception):
    pass


def _alarm(signum, frame):
    raise _Hang("no answer within 20 s")


def _call(argv: list[str]) -> tuple[int, str]:
    err = io.StringIO()
    old = signal.signal(signal.SIGALRM, _alarm)
    signal.alarm(20)
    try:
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            try:
                rc = main(argv)
            except SystemExit as exc:  # argparse exits with 2 on bad flags
                rc = exc.code if isinstance(exc.code, int) else 2
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)
    return rc, err.getvalue()


def _options():
    numeric = st.tuples(st.sampled_from(NUMERIC_FLAGS), st.sampled_from(EDGE_NUMBERS)).map(list)
    choice = st.sampled_from(sorted(CHOICE_FLAGS)).flatmap(lambda f: st.sampled_from(CHOICE_FLAGS[f]).map(lambda v: [f, v]))
    sets = st.tuples(st.sampled_from(SET_KEYS), st.sampled_from(SET_VALUES)).map(lambda kv: ["--set", f"{kv[0]}={kv[1]}"])
    flag = st.sampled_from(FLAG_ONLY).map(lambda f: [f])
    return st.lists(st.one_of(numeric, choice, sets, flag), max_size=4).map(lambda xs: [a for x in xs for a in x])


def _check_outcome(rc: int, err: str, out: Path) -> None:
    assert rc in OK_CODES, (rc, err)
    assert "Traceback" not in err, err
    if rc == 2:
        assert len(err.strip().splitlines()) == 1, err  # one line naming the value
        assert not out.exists() or not any(out.iterdir()), f"exit 2 left {sorted(out.iterdir())}"


@seed(20261213)
@settings(max_examples=150, deadline=None, database=None, suppress_health_check=list(HealthCheck))
@given(preset=st.sampled_from(PRESETS), options=_options())
def test_fuzzed_run_exits_cleanly(preset, options):
    tmp = Path(tempfile.mkdtemp(prefix="fuzz-"))
    try:
        out = tmp / "r"
        # the cap comes last: a few ticks whatever the fuzzed flags say
        rc, err = _call(["run", preset, *options, "--out", str(out), "--duration", "0.02", "-q"])
        _check_outcome(rc, err, out)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def _toml_value(v: str) -> str:
    try:
        x = float(v)
    except ValueError:
        return v if v.startswith(("[", "{", '"')) or v in ("true", "false") else f'"{v}"'
    return f'"{v}"' if not math.isfinite(x) or v in ("0x10", "") else v


@seed(20261213)
@settings(max_examples=150, deadline=None, database=None, suppress_health_check=list(HealthCheck))
@given(base=st.sampled_from(PRESETS[:-1] + ["no-such-preset"]),
       keys=st.lists(st.tuples(st.sampled_from(SET_KEYS), st.sampled_from(SET_VALUES)), max_size=4),
       garbage=st.sampled_from(["", "\n[network\n", "duration = = 3\n", "\x00\x01", "[fleet]\nvehicle = 3\n"]))
def test_fuzzed_scenario_file_check_exits_cleanly(base, keys, garbage):
    tmp = Path(tempfile.mkdtemp(prefix="fuzz-"))
    try:
        tables: dict[str, list[str]] = {}
        for key, value in keys:
            section, _, leaf = key.rpartition(".")
            tables.setdefault(section, []).append(f"{leaf} = {_toml_value(value)}")
        text = f'base = "{base}"\n' + "\n".join(tables.pop("", [])) + "\n"
        for section, lines in tables.items():
            text += f"[{section}]\n" + "\n".join(lines) + "\n"
        path = tmp / "s.toml"
        path.write_text(text + garbage, encoding="utf-8", errors="surrogateescape")
        rc, err = _call(["scenario", "check", str(path)])
        assert rc in OK_CODES, (rc, err, text)
        assert "Traceback" not in err, err
        if rc == 2:
            assert len(err.strip().splitlines()) == 1, (err, text)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
