"""One description per scenario key: the :class:`Spec` that validation, TOML reading, the commented
TOML writer, ``mjquad scenario show`` and the CLI's help and choices are all derived from.

A config dataclass declares each key once with :func:`entry`::

    duration: float = entry(120.0, "float", "simulated time", "s", low=0.0, open_low=True)

and calls :func:`check` in ``__post_init__``. Accepted names may be a callable (a registry,
looked up when a value is checked), so plug-ins registered after import are accepted too.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import math
import typing
from typing import Any, Callable, Iterable

import numpy as np

from mjquad.core.errors import ConfigError, require_finite

# Kinds: str, float, int, bool, floats (a list of numbers), matrix (a list of rows of numbers),
# table (a sub-table: a nested config), any (checked by the owner: topology, gains), strs (a list
# of strings), tables (an array of tables, TOML's [[key]]: a tuple of ``Spec.item`` configs).
KINDS = ("str", "float", "int", "bool", "floats", "matrix", "table", "any", "strs", "tables")


@dataclasses.dataclass(frozen=True)
class Spec:
    """How one key is read, checked and written.

    ``low``/``high``: inclusive bounds (``open_low``: exclusive); ``choices``: accepted names, or a
    callable returning them; ``optional``: None is accepted (written commented out, with
    ``example``); ``file``: the value is a path to a file the scenario refers to; ``why``: the
    physical reason for the range.
    """

    kind: str
    doc: str
    unit: str = ""
    choices: tuple[str, ...] | Callable[[], Iterable[str]] | None = None
    low: float | None = None
    high: float | None = None
    open_low: bool = False
    optional: bool = False
    example: Any = None
    file: bool = False
    item: Any = None  # kind "tables": the config dataclass of one table
    why: str = ""  # the physical reason for low/high, said when a value is outside them

    def names(self) -> tuple[str, ...] | None:
        """The accepted names now (a registry's names include the user's entries)."""
        if self.choices is None:
            return None
        return tuple(self.choices() if callable(self.choices) else self.choices)

    def comment(self) -> str:
        """The one-line comment of the TOML writer: accepted names, doc, [unit]."""
        names = self.names()
        head = f"{', '.join(names)}: " if names else ""
        unit = f" [{self.unit}]" if self.unit else ""
        return f"{head}{self.doc}{unit}"

    def help(self) -> str:
        """The CLI flag's help text."""
        return f"{self.doc}{f' [{self.unit}]' if self.unit else ''}"


def entry(default=dataclasses.MISSING, kind: str = "float", doc: str = "", unit: str = "", *, factory=None, **spec):
    """A dataclass field carrying its :class:`Spec` (``metadata["spec"]``)."""
    assert kind in KINDS, kind
    meta = {"spec": Spec(kind, doc, unit, **spec)}
    if factory is not None:
        return dataclasses.field(default_factory=factory, metadata=meta)
    return dataclasses.field(default=default, metadata=meta)


def specs(cls) -> dict[str, Spec]:
    """The described keys of a config dataclass (class or instance), in declaration order."""
    return {f.name: f.metadata["spec"] for f in dataclasses.fields(cls) if "spec" in f.metadata}


def path_of(section: str, key: str) -> str:
    return f"{section}.{key}" if section else key


# --------------------------------------------------------------------------- checking Python values
def as_tuple(x):
    """Lists (TOML arrays) and arrays to tuples, recursively, so that configs compare and hash."""
    if isinstance(x, np.ndarray):
        x = x.tolist()
    if isinstance(x, (list, tuple)):
        return tuple(as_tuple(v) for v in x)
    return x


def check(obj, section: str) -> None:
    """Check every described field of ``obj`` (a config dataclass) against its Spec; lists become
    tuples. Raises a one-line ConfigError naming ``section.key``, the value and what is accepted."""
    for key, spec in specs(obj).items():
        value = getattr(obj, key)
        if spec.kind in ("floats", "matrix", "strs", "tables") and isinstance(value, (list, np.ndarray)):
            value = as_tuple(value)
            object.__setattr__(obj, key, value)
        check_value(path_of(section, key), value, spec)


def check_value(path: str, v, spec: Spec) -> None:
    """One value against its Spec (Python types: numpy numbers are numbers)."""
    if v is None:
        if not spec.optional:
            raise ConfigError(f"{path}: missing; expected {accepted(spec)}")
        return
    kind = spec.kind
    if kind == "str":
        if not isinstance(v, str):
            raise ConfigError(f"{path} = {v!r}: expected {accepted(spec)}")
        if spec.file and "\0" in v:  # no file system names one: the operating system refuses the path
            raise ConfigError(f"{path} = {v!r}: expected a file path without NUL characters")
    elif kind == "bool":
        if not isinstance(v, (bool, np.bool_)):
            raise ConfigError(f"{path} = {v!r}: expected true or false")
    elif kind == "int":
        if isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, np.integer)):
            raise ConfigError(f"{path} = {v!r}: expected {accepted(spec)}")
    elif kind == "float":
        require_finite(path, v)
    elif kind == "floats":
        if not isinstance(v, tuple):
            raise ConfigError(f"{path} = {v!r}: expected {accepted(spec)}")
        for k, x in enumerate(v):
            check_value(f"{path}[{k}]", x, dataclasses.replace(spec, kind="float", optional=False))
        return
    elif kind == "matrix":
        if not isinstance(v, tuple) or not all(isinstance(r, tuple) for r in v):
            raise ConfigError(f"{path} = {v!r}: expected {accepted(spec)}")
        for k, row in enumerate(v):
            check_value(f"{path}[{k}]", row, dataclasses.replace(spec, kind="floats"))
        return
    elif kind == "strs":
        if not isinstance(v, tuple) or not all(isinstance(x, str) for x in v):
            raise ConfigError(f"{path} = {v!r}: expected {accepted(spec)}")
        return
    elif kind == "tables":
        if not isinstance(v, tuple) or not all(isinstance(x, spec.item) for x in v):
            raise ConfigError(f"{path} = {v!r}: expected {accepted(spec)}")
        return
    _check_range(path, v, spec)


def _check_range(path: str, v, spec: Spec) -> None:
    names = spec.names()
    if names is not None and v not in names:
        raise ConfigError(f"{path} = {v!r}: expected one of {', '.join(names)}")
    if spec.kind not in ("float", "int"):
        return
    x = int(v) if spec.kind == "int" else float(v)  # an integer compared exactly (2**63 is not 2**63 - 1)
    too_low = spec.low is not None and (x <= spec.low if spec.open_low else x < spec.low)
    too_high = spec.high is not None and x > spec.high
    if too_low or too_high:
        raise ConfigError(f"{path} = {v!r}: expected {accepted(spec)}{f' ({spec.why})' if spec.why else ''}")


def accepted(spec: Spec) -> str:
    """What a key accepts, in words: 'a number > 0 Hz', 'one of a, b', 'a list of numbers [s]'."""
    unit = f" {spec.unit}" if spec.unit else ""
    names = spec.names()
    if names is not None:
        return f"one of {', '.join(names)}"
    what = {"str": "a string", "bool": "true or false", "int": "an integer", "float": "a number",
            "floats": "a list of numbers", "matrix": "a list of rows of numbers, e.g. [[0, 0, 0], [10, 0, 10]]",
            "table": "a table", "any": "a value", "strs": "a list of strings",
            "tables": "an array of tables"}[spec.kind]
    if spec.kind in ("floats", "matrix") and spec.high is not None:
        what = "a list of rows of numbers" if spec.kind == "matrix" else what
        return f"{what} each {accepted(dataclasses.replace(spec, kind='float'))[len('a number '):]}"
    if spec.kind in ("float", "int"):
        g = (lambda x: f"{int(x)}") if spec.kind == "int" else (lambda x: f"{x:g}")
        if spec.low is not None and spec.high is not None:
            return f"{what} in {'(' if spec.open_low else '['}{g(spec.low)}, {g(spec.high)}]{unit}"
        if spec.low is not None:
            return f"{what} {'>' if spec.open_low else '>='} {g(spec.low)}{unit}"
        return f"{what}{unit}" if not unit else f"{what} [{spec.unit}]"
    if spec.kind == "floats" and unit:
        return f"{what} [{spec.unit}]"
    return what


# --------------------------------------------------------------------------- reading TOML values
def read(path: str, v, spec: Spec):
    """A parsed TOML value checked against its Spec's kind; returns the value configs hold
    (numbers as float, arrays as tuples). Ranges and names are checked by the config itself."""
    kind = spec.kind
    if kind == "str" and not isinstance(v, str):
        raise ConfigError(f"{path} = {v!r}: expected a string{(' (' + ', '.join(spec.names()) + ')') if spec.names() else ''}")
    if kind == "bool" and not isinstance(v, bool):
        raise ConfigError(f"{path} = {v!r}: expected true or false")
    if kind == "int" and (isinstance(v, bool) or not isinstance(v, int)):
        raise ConfigError(f"{path} = {v!r}: expected {accepted(spec)}")
    if kind == "float":
        return _number(path, v, spec.unit)
    if kind == "floats":
        return _numbers(path, v, spec.unit)
    if kind == "matrix":
        if not isinstance(v, list) or not all(isinstance(r, list) for r in v):
            raise ConfigError(f"{path} = {v!r}: expected a list of rows of numbers, e.g. [[0, 0, 0], [10, 0, 10]]")
        return tuple(_numbers(f"{path}[{k}]", r, spec.unit) for k, r in enumerate(v))
    if kind == "table" and not isinstance(v, dict):
        raise ConfigError(f"{path} = {v!r}: expected a table [{path}]")
    if kind == "strs":
        if not isinstance(v, list) or not all(isinstance(x, str) for x in v):
            raise ConfigError(f"{path} = {v!r}: expected a list of strings")
        return tuple(v)
    if kind == "tables":
        return _tables(path, v, spec.item)
    return as_tuple(v) if kind == "any" else v


def _tables(path: str, v, item) -> tuple:
    """An array of tables (``[[path]]``) read into a tuple of ``item`` configs."""
    if not isinstance(v, list) or not all(isinstance(t, dict) for t in v):
        raise ConfigError(f"{path} = {v!r}: expected an array of tables [[{path}]] (or --set {path}='[{{...}}]')")
    out = []
    for k, t in enumerate(v):
        try:
            out.append(item(**read_table(t, f"{path}[{k}]", specs(item))))
        except ConfigError as exc:  # the item's own checks say "path[]": name the table's index
            raise ConfigError(str(exc).replace(f"{path}[]", f"{path}[{k}]")) from None
    return tuple(out)


def _number(path: str, v, unit: str) -> float:
    if not isinstance(v, (int, float)) or isinstance(v, bool):
        raise ConfigError(f"{path} = {v!r}: expected a number{(' [' + unit + ']') if unit else ''}")
    return require_finite(path, v)


def _numbers(path: str, v, unit: str) -> tuple:
    if not isinstance(v, list):
        raise ConfigError(f"{path} = {v!r}: expected a list of numbers{(' [' + unit + ']') if unit else ''}")
    return tuple(_number(f"{path}[{k}]", x, unit) for k, x in enumerate(v))


def read_table(data: dict, section: str, table: dict[str, Spec]) -> dict:
    """The checked values of one TOML table (an unknown key names the accepted ones)."""
    out = {}
    for key, v in data.items():
        path = path_of(section, key)
        if key not in table:
            raise ConfigError(f"{path}: unknown key; expected one of {', '.join(table)}")
        out[key] = read(path, v, table[key])
    return out


# --------------------------------------------------------------------------- a plug-in's parameters
def param_specs(cls, shared: Iterable[str] = ()) -> dict[str, Spec]:
    """The Specs of a plug-in class's own parameters (its dataclass init fields not in ``shared``):
    kind from the type hint, ``doc``, ``unit`` and ``file`` from the field's metadata."""
    return dict(_param_specs(cls, tuple(shared)))


@functools.lru_cache(maxsize=256)
def _param_specs(cls, shared: tuple[str, ...]) -> dict[str, Spec]:
    """:func:`param_specs`, once a class: every scenario built or replaced checks its plug-ins'
    options, and reading a class's type hints costs about half a millisecond."""
    try:
        hints = typing.get_type_hints(cls)
    except Exception:  # an unresolvable annotation: accept any TOML value for it
        hints = {}
    out = {}
    for f in dataclasses.fields(cls):
        if not f.init or f.name in shared:
            continue
        kind, optional = _kind_of(hints.get(f.name, Any))
        example = None if f.default is dataclasses.MISSING else f.default
        out[f.name] = Spec(kind, f.metadata.get("doc", "") or f"{cls.__name__} parameter", f.metadata.get("unit", ""),
                           optional=optional, example=example, file=bool(f.metadata.get("file")))
    return out


def _kind_of(hint) -> tuple[str, bool]:
    """(kind, optional) of a type hint: float, int, bool, str, tuple[float, ...], tuple of tuples."""
    args = typing.get_args(hint)
    if type(None) in args:
        rest = [a for a in args if a is not type(None)]
        return (_kind_of(rest[0])[0] if len(rest) == 1 else "any"), True
    simple = {float: "float", int: "int", bool: "bool", str: "str"}
    if hint in simple:
        return simple[hint], False
    if hint is tuple or typing.get_origin(hint) is tuple:
        inner = [a for a in args if a is not Ellipsis]
        nested = inner and (inner[0] is tuple or typing.get_origin(inner[0]) is tuple)
        return ("matrix" if nested else "floats"), False
    return "any", False


def missing_params(cls, given: Iterable[str]) -> list[str]:
    """Init fields of ``cls`` without a default that ``given`` lacks."""
    have = set(given)
    return [f.name for f in dataclasses.fields(cls) if f.init and f.name not in have
            and f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING]


def defaults(cls) -> dict:
    """The defaults of ``cls``'s init fields that have one."""
    out = {}
    for f in dataclasses.fields(cls):
        if f.init and f.default is not dataclasses.MISSING:
            out[f.name] = f.default
        elif f.init and f.default_factory is not dataclasses.MISSING:
            out[f.name] = f.default_factory()
    return out


# --------------------------------------------------------------------------- writing TOML
def literal(v) -> str:
    """A TOML literal: floats by repr (exact round trip), strings JSON-escaped, lists inline."""
    if isinstance(v, (bool, np.bool_)):
        return "true" if v else "false"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        x = float(v)
        if not math.isfinite(x):
            raise ConfigError(f"value {x!r}: TOML scenario files hold finite numbers only")
        return repr(x)
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False).replace("\x7f", "\\u007f")  # TOML wants DEL escaped too
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(literal(x) for x in v) + "]"
    raise ConfigError(f"value {v!r}: cannot be written to a scenario file")


def line(key: str, value, comment: str = "", example=None) -> str:
    """``key = value  # comment``; a None value is written commented out (with ``example``)."""
    if value is None:
        shown = "" if example is None else f" = {literal(example)}"
        return f"# {key}{shown}  # {comment}" if shown else f"# {key}: {comment}"
    return f"{key} = {literal(value)}  # {comment}" if comment else f"{key} = {literal(value)}"


def lines(obj, skip: Iterable[str] = ()) -> list[str]:
    """Every described, non-table key of ``obj`` as a commented TOML line."""
    out = []
    for key, spec in specs(obj).items():
        if spec.kind in ("table", "tables") or key in skip:
            continue
        out.append(line(key, getattr(obj, key), spec.comment(), spec.example))
    return out
