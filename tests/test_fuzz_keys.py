"""Fuzzing every scenario key over its whole type (hypothesis, fixed seed): floats from -1e308 to
1e308 with nan, inf and subnormals, integers past 2**63, strings with path separators and control
characters, lists and wrong types, one key or two at a time, through ``mjquad run --set``, a
scenario file (``mjquad scenario check``, which estimates without running, and ``mjquad run``)
and ``mjquad.run``. Whatever the value: exit 0, 1, 2 or 130 (the API: a Result or a one-line
ConfigError); no traceback; no warning text on stderr; nothing left behind on exit 2 (not even
a hidden streaming folder); a finished run's summary holds only finite numbers or nulls; no case
over its 20 s guard. A few hundred cases in the quick suite, thousands under ``-m slow``.

Runs are capped at a few control ticks (``--duration 0.02`` last on the command line, or the
API's ``duration``); a fuzzed duration is reached through ``scenario check``.
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import shutil
import signal
import tempfile
import warnings
from pathlib import Path

import pytest
from hypothesis import HealthCheck, Phase, event, given, seed, settings
from hypothesis import strategies as st

import mjquad
from mjquad.cli import main
from mjquad.core.errors import MjquadError
from mjquad.scenario import fields
from mjquad.scenario.schema import FaultConfig
from mjquad.scenario.toml import every_key

OK_CODES = {0, 1, 2, 130}
GUARD_S = 20


KEYS = [(path, spec, model) for path, spec, model, _ in every_key()]  # every described key
FAULT_KEYS = fields.specs(FaultConfig)

# --- values over each kind's whole type, as TOML literals --------------------------------------
FLOATS = st.floats(width=64, allow_nan=True, allow_infinity=True, allow_subnormal=True)
INTS = st.integers(min_value=-(2**65), max_value=2**65) | st.sampled_from([2**63 - 1, 2**63, -(2**63), -(2**63) - 1])
TEXT = st.text(alphabet=st.sampled_from(list("ab/\\.:-_ 0\x00\x01\x1b\t\n\r\u00e9\u2028\U0001f600")), max_size=12)


def _float_literal(x: float) -> str:
    if math.isnan(x):
        return "nan"
    if math.isinf(x):
        return "inf" if x > 0 else "-inf"
    return repr(x)


def _str_literal(s: str) -> str:
    return json.dumps(s)  # a TOML basic string (\uXXXX escapes included)


def _literal_of(kind: str, spec: fields.Spec | None = None):
    names = spec.names() if spec is not None else None
    floats = FLOATS.map(_float_literal)
    scalar = {"float": floats, "int": INTS.map(str), "bool": st.sampled_from(["true", "false"]),
              "str": (st.sampled_from(list(names)) if names else st.nothing()).map(_str_literal) | TEXT.map(_str_literal)}
    lists = {"floats": st.lists(floats, max_size=4).map(lambda xs: f"[{', '.join(xs)}]"),
             "matrix": st.lists(st.lists(floats, min_size=3, max_size=3).map(lambda r: f"[{', '.join(r)}]"),
                                max_size=5).map(lambda rows: f"[{', '.join(rows)}]"),
             "strs": st.lists(TEXT.map(_str_literal), max_size=3).map(lambda xs: f"[{', '.join(xs)}]")}
    graphs = st.one_of(
        st.sampled_from(["a", "f", "k", "ring:3", "ring:1000000", "ring:1000001", "rgg:60:3", "rgg:200000:0.5",
                         "rgg:100000:4", "rgg:5:1e300", "rgg:3:nan", "/etc/passwd", "../x", "ring:-1"]),
        INTS.map(lambda n: f"ring:{n}"),
        st.tuples(INTS, FLOATS).map(lambda t: f"rgg:{t[0]}:{t[1]!r}")).map(_str_literal)
    gains = st.sampled_from(["thesis-f-0.5", "designed", "k2=1e308,1e308;k4=1,1,1,1", "k2=nan;k4=1",
                             "k2=0.2,0.3;k4=1e-320,1,1,1"]).map(_str_literal)
    if kind in scalar:
        return scalar[kind]
    if kind in lists:
        return lists[kind]
    if kind == "tables":  # [[faults]]: one table of fuzzed keys
        items = st.dictionaries(st.sampled_from(sorted(FAULT_KEYS)), st.just(None), max_size=4).flatmap(
            lambda d: st.fixed_dictionaries({k: _literal_of(FAULT_KEYS[k].kind, FAULT_KEYS[k]) for k in d}))
        return items.map(lambda d: "[{" + ", ".join(f"{k} = {v}" for k, v in d.items()) + "}]")
    return graphs if spec is not None and "topology" in spec.doc.lower() else graphs | gains


def _in_range(spec: fields.Spec):
    """A value inside the key's declared range (deeper code than a refusal reaches), or nothing."""
    low = spec.low if spec.low is not None else -1e6
    high = spec.high if spec.high is not None else 1e6
    if spec.kind == "int":
        return st.integers(int(max(low, -(2**63))), int(min(high, 2**63 - 1))).map(str)
    if spec.kind in ("float", "floats"):
        x = st.floats(low, high, exclude_min=spec.open_low).map(_float_literal)
        return x if spec.kind == "float" else st.lists(x, min_size=3, max_size=3).map(lambda xs: f"[{', '.join(xs)}]")
    return st.nothing()


def _value(spec: fields.Spec):
    """Mostly the key's own type (often inside its range); sometimes another kind's value."""
    own = _literal_of(spec.kind, spec)
    other = st.sampled_from(["float", "int", "bool", "str", "floats", "matrix"]).flatmap(_literal_of)
    return st.one_of(own, own, _in_range(spec), _in_range(spec), other)


def _assignment():
    return st.sampled_from(KEYS).flatmap(lambda k: st.tuples(st.just(k[0]), _value(k[1]), st.just(k[2])))


def _case():
    return st.lists(_assignment(), min_size=1, max_size=2)


def _with_models(pairs) -> list[tuple[str, str]]:
    """The assignments, each model parameter preceded by its model."""
    out = []
    for key, value, model in pairs:
        section = key.rpartition(".")[0]
        if model is not None and not any(k == f"{section}.model" for k, _ in out):
            out.append((f"{section}.model", _str_literal(model)))
        out.append((key, value))
    return out


def _toml(pairs: list[tuple[str, str]], base: str) -> str:
    top, tables = [], {}
    for key, value in pairs:
        section, _, leaf = key.rpartition(".")
        (tables.setdefault(section, []) if section else top).append(f"{leaf} = {value}")
    text = f'base = "{base}"\n' + "\n".join(top) + "\n"
    for section, lines in tables.items():
        text += f"[{section}]\n" + "\n".join(lines) + "\n"
    return text


# --- the checks -------------------------------------------------------------------------------
class _Hang(Exception):
    pass


def _alarm(signum, frame):
    raise _Hang(f"no answer within {GUARD_S} s")


@contextlib.contextmanager
def _guard():
    old = signal.signal(signal.SIGALRM, _alarm)
    signal.alarm(GUARD_S)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)


def _call(argv: list[str]) -> tuple[int, str]:
    err = io.StringIO()
    with _guard(), contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()), \
            warnings.catch_warnings():
        warnings.simplefilter("default")  # a warning is printed (and so caught below), never hidden
        try:
            rc = main(argv)
        except SystemExit as exc:  # argparse exits with 2 on bad flags
            rc = exc.code if isinstance(exc.code, int) else 2
    return rc, err.getvalue()


def _no_non_finite(text: str) -> None:
    def refuse(token):
        raise AssertionError(f"summary.json holds {token}")

    json.loads(text, parse_constant=refuse)


def _quiet(err: str) -> None:
    assert "Traceback" not in err, err
    assert "Warning" not in err and "WARNING" not in err, err  # numpy's, Python's or MuJoCo's


def _check_run(rc: int, err: str, out: Path, context) -> None:
    assert rc in OK_CODES, (rc, err, context)
    _quiet(err)
    left = [p.name for p in out.parent.glob(f".{out.name}.*")]
    if rc == 2:
        assert len(err.strip().splitlines()) == 1, (err, context)  # one line naming the value
        assert not out.exists() or not any(out.iterdir()), f"exit 2 left {sorted(out.iterdir())}"
        assert left == [], f"exit 2 left {left}"
    elif rc in (0, 1) and context[0] == "run":
        _no_non_finite((out / "summary.json").read_text())
        assert left == [], f"a finished run left {left}"


def _cli_case(pairs, route: str) -> None:
    tmp = Path(tempfile.mkdtemp(prefix="fuzzkeys-"))
    try:
        out = tmp / "r"
        assignments = _with_models(pairs)
        if route == "set":
            sets = [a for k, v in assignments for a in ("--set", f"{k}={v}")]
            argv = ["run", "thesis-f", *sets, "--out", str(out), "--duration", "0.02", "-q"]
        else:
            path = tmp / "s.toml"
            path.write_text(_toml(assignments, "thesis-f"), encoding="utf-8", errors="surrogatepass")
            argv = ["scenario", "check", str(path)] if route == "check" else \
                ["run", str(path), "--out", str(out), "--duration", "0.02", "-q"]
        rc, err = _call(argv)
        event(f"{argv[0]} exit {rc}")
        _check_run(rc, err, out, (argv[0], assignments))
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def _api_case(pairs) -> None:
    import tomllib

    flat = {}
    for key, literal in _with_models(pairs):
        try:
            flat[key] = tomllib.loads(f"v = {literal}")["v"]
        except tomllib.TOMLDecodeError:
            return  # not a value Python can hold: the CLI cases cover the text
    flat["duration"] = 0.02
    err = io.StringIO()
    with _guard(), contextlib.redirect_stderr(err), warnings.catch_warnings():
        warnings.simplefilter("default")
        try:
            r = mjquad.run("thesis-f", **flat)
            event(f"api {r.status}")
        except MjquadError as exc:  # ConfigError, TopologyError: the one-line errors of bad input
            assert "\n" not in str(exc).strip(), exc
            event(f"api {type(exc).__name__}")
            r = None
    _quiet(err.getvalue())
    if r is not None:
        _no_non_finite(json.dumps(r.summary()))


ROUTES = st.sampled_from(["set", "check", "run-file", "api"])
# no "explain" phase: its line tracer slows a run tenfold, past the guard
PHASES = (Phase.explicit, Phase.reuse, Phase.generate, Phase.shrink)


@pytest.fixture(scope="module", autouse=True)
def _compiled_once():
    """The compiled tick's first compilation (tens of seconds on a cold cache) is not a case's
    cost: both of its forms are compiled before the guard starts counting."""
    for transmission in ("site", "xfrc"):
        mjquad.run("thesis-f", duration=0.02, **{"fleet.transmission": transmission})


def _one(pairs, route) -> None:
    if route != "check" and any(k == "duration" for k, _, _ in pairs):
        route = "check"  # a fuzzed duration is estimated, never run (a run is capped at a few ticks)
    if route == "api":
        _api_case(pairs)
    else:
        _cli_case(pairs, "file" if route == "run-file" else route)


@seed(20261220)
@settings(max_examples=300, deadline=None, database=None, suppress_health_check=list(HealthCheck), phases=PHASES)
@given(pairs=_case(), route=ROUTES)
def test_every_key_over_its_whole_type_exits_cleanly(pairs, route):
    _one(pairs, route)


@pytest.mark.slow
@seed(20261221)
@settings(max_examples=3000, deadline=None, database=None, suppress_health_check=list(HealthCheck), phases=PHASES)
@given(pairs=_case(), route=ROUTES)
def test_every_key_over_its_whole_type_exits_cleanly_thousands(pairs, route):
    _one(pairs, route)


def test_the_fuzzer_reaches_every_key():
    """Every described key is drawn from (a key added later is fuzzed with no change here)."""
    paths = {k for k, _, _ in KEYS}
    for must in ("duration", "seed", "wind.sigma", "safety.distance", "network.delay.frequencies", "faults",
                 "topology", "initial.positions", "observer.bandwidth", "network.loss.p"):
        assert must in paths, must
    assert len(paths) > 120
