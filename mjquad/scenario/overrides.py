"""Key-path overrides: ``override(sc, {"network.delay.tau": 0.7})`` and ``--set KEY=VALUE``.

Each key path is checked against the keys' descriptions (an unknown key names the keys of its
table), and the values go through the same reading and validation as a scenario file's.
"""

from __future__ import annotations

import dataclasses
import tomllib
from pathlib import Path
from typing import Any, Iterable, Mapping

import numpy as np

from mjquad.core.errors import ConfigError
from mjquad.scenario.fields import Spec
from mjquad.scenario.schema import GainsConfig, GraphConfig, Scenario
from mjquad.scenario.toml import FILE_KEYS, apply, table_specs

# Top-level keys whose value may be a string or a sub-table of their own keys.
_TABLE_OR_VALUE = ("topology", "gains", "controller")


def _model(sc: Scenario, section: str, changes: Mapping[str, Any]):
    cfg = sc.network.delay if section == "network.delay" else sc.network.loss
    return changes.get(f"{section}.model", cfg.model)


def key_spec(sc: Scenario, key: str, changes: Mapping[str, Any] | None = None) -> Spec:
    """The Spec of a key path (``network.delay.tau``), or a one-line ConfigError naming the keys
    of the table it is not in. ``changes``: other overrides (a new delay model's parameters)."""
    parts = key.split(".")
    changes = changes or {}
    section = ""
    for i, part in enumerate(parts):
        path = ".".join(parts[: i + 1])
        model = _model(sc, section, changes) if section in ("network.delay", "network.loss") else None
        if section == "controller":
            model = changes.get("controller.name", changes.get("controller", sc.controller))
        table = {k: v for k, v in table_specs(section, model).items() if not (section == "" and k in FILE_KEYS)}
        if part not in table:
            where = f"table [{section}]" if section else "top level"
            raise ConfigError(f"{path}: unknown key; the {where} has {', '.join(table)}")
        spec = table[part]
        last = i == len(parts) - 1
        if last:
            return spec
        if spec.kind == "table" or (section == "" and part in _TABLE_OR_VALUE):
            section = path
            continue
        raise ConfigError(f"{key}: {path} is a value, not a table")
    raise AssertionError(key)


def _plain(v):
    """Python values as parsed TOML holds them: lists, floats, ints, strings, bools."""
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, (list, tuple)):
        return [_plain(x) for x in v]
    if isinstance(v, dict):
        return {k: _plain(x) for k, x in v.items()}
    if isinstance(v, Path):
        return str(v)
    return v


def override(sc: Scenario, changes: Mapping[str, Any], base_dir: Path | None = None) -> Scenario:
    """``sc`` with key-path ``changes`` applied, validated as a scenario file is.

    ``override(sc, {"network.delay.tau": 0.7, "fleet.torque_map": "thesis"})``. A delay or loss
    model's own parameters are keys of its table (``network.delay.low``); ``topology`` and
    ``gains`` take a string, a :class:`GraphConfig`/:class:`GainsConfig`, or their table's keys
    (``topology.adjacency``), which then replace the whole table. Relative file paths are taken
    from ``base_dir`` (default: the working directory).
    """
    data: dict = {}
    objects = {}
    for key, value in changes.items():
        if not isinstance(key, str) or not key:
            raise ConfigError(f"override {key!r}: expected a key path such as network.delay.tau")
        if key in _TABLE_OR_VALUE and isinstance(value, (GraphConfig, GainsConfig)):
            objects[key] = value
            continue
        key_spec(sc, key, changes)
        *parents, leaf = key.split(".")
        node = data
        for part in parents:
            node = node.setdefault(part, {})
            if not isinstance(node, dict):
                raise ConfigError(f"{key}: conflicts with the override of {part}")
        if isinstance(node.get(leaf), dict):
            raise ConfigError(f"{key}: conflicts with the overrides of its keys")
        node[leaf] = _plain(value)
    out = apply(sc, data, base_dir) if data else sc
    return dataclasses.replace(out, **objects) if objects else out


def parse_assignment(text: str, sc: Scenario | None = None) -> tuple[str, Any]:
    """``KEY=VALUE`` -> (key, value): the value read as a TOML value (``0.7``, ``[[0, 0, 0]]``,
    ``true``, ``"x"``), else as a bare string; a string key keeps its text as written."""
    key, sep, raw = text.partition("=")
    key, raw = key.strip(), raw.strip()
    if not sep or not key:
        raise ConfigError(f"--set {text!r}: expected KEY=VALUE, e.g. --set network.delay.tau=0.7")
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        return key, raw
    if sc is not None and not isinstance(value, (str, list, dict)):
        if key_spec(sc, key).kind in ("str", "any"):
            return key, raw  # --set name=2024 names the run "2024"
    return key, value


def override_assignments(sc: Scenario, assignments: Iterable[str]) -> Scenario:
    """``sc`` with ``--set KEY=VALUE`` assignments applied, in order (a later one wins)."""
    changes: dict[str, Any] = {}
    for text in assignments:
        key, value = parse_assignment(text, sc)
        changes.pop(key, None)
        changes[key] = value
    return override(sc, changes) if changes else sc
