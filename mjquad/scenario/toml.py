"""Scenario files: TOML in (:func:`load_toml`, :func:`from_dict`, :func:`apply`) and a complete,
commented TOML file out (:func:`to_toml`), both derived from the keys' :class:`fields.Spec`.

A file either starts from a preset (``base = "thesis-f"``) and gives only what changes, or gives
every required key. Relative file paths are taken from the file's folder.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

from mjquad.core.errors import ConfigError
from mjquad.network.delays import DELAY_MODELS
from mjquad.network.loss import LOSS_MODELS
from mjquad.scenario import fields
from mjquad.scenario.fields import Spec, line
from mjquad.scenario.presets import PRESETS
from mjquad.scenario.schema import (
    GRAPH_TABLE_KEYS, DelayConfig, FleetConfig, GainsConfig, GraphConfig, InitialConfig, LeaderConfig, LossConfig,
    NetworkConfig, RadioConfig, Scenario, SwitchingConfig, FormationConfig, SafetyConfig,
)
from mjquad.scenario.schema import REALISM_TABLES, AeroConfig, MismatchConfig, ObserverConfig, SensingConfig, WindConfig
from mjquad.scenario.schema import FlightStackConfig

SCENARIO_SCHEMA = "mjquad.scenario/1"

# Keys a file may hold that are not scenario fields.
FILE_KEYS = {
    "schema": Spec("str", f"the file format, {SCENARIO_SCHEMA!r}"),
    "base": Spec("str", "a preset to start from", choices=lambda: tuple(PRESETS)),
}
# Table path -> the config class whose fields are its keys.
SECTIONS = {"": Scenario, "network": NetworkConfig, "network.delay": DelayConfig, "network.loss": LossConfig,
            "fleet": FleetConfig, "initial": InitialConfig, "leader": LeaderConfig, "topology": GraphConfig,
            "gains": GainsConfig, "aero": AeroConfig, "wind": WindConfig, "sensing": SensingConfig,
            "mismatch": MismatchConfig, "network.radio": RadioConfig, "network.switching": SwitchingConfig,
            "formation": FormationConfig, "safety": SafetyConfig, "observer": ObserverConfig,
            "flight_stack": FlightStackConfig}
_MODEL_REGISTRIES = {"network.delay": DELAY_MODELS, "network.loss": LOSS_MODELS}
_REQUIRED = ("topology", "gains", "duration", "network.delay.model", "network.delay.tau", "initial")


def _controller_names() -> tuple:
    from mjquad.control.registry import CONTROLLERS

    return CONTROLLERS.names()


def table_specs(section: str, model: str | None = None) -> dict[str, Spec]:
    """The keys of one table and their Specs; ``model``: the delay or loss model (or for
    ``controller``, the controller) whose own parameters the table also takes."""
    out = dict(fields.specs(SECTIONS[section])) if section != "controller" else {}
    if section == "":
        out = {**FILE_KEYS, **out}
    elif section == "topology":
        out.update(GRAPH_TABLE_KEYS)
    elif section == "controller":  # name, then the named controller's own options
        from mjquad.scenario.schema import controller_options_class

        out = {"name": fields.specs(Scenario)["controller"]}
        cls = controller_options_class(model) if isinstance(model, str) and model in _controller_names() else None
        if cls is not None:
            out.update(fields.param_specs(cls))
    elif section in _MODEL_REGISTRIES and isinstance(model, str) and model in _MODEL_REGISTRIES[section]:
        out.update(fields.param_specs(_MODEL_REGISTRIES[section].get(model), shared=set(out)))
    return out


def every_key() -> list[tuple[str, Spec, str | None, object]]:
    """(key path, Spec, the delay or loss model it belongs to or None, default) of every key of
    every table, every registered model's own parameters included, in table order: what the
    reference pages list and the fuzzer draws."""
    out, seen = [], set()
    for section, cls in SECTIONS.items():
        defaults = {f.name: (f.default if f.default is not dataclasses.MISSING else
                             f.default_factory() if f.default_factory is not dataclasses.MISSING else None)
                    for f in dataclasses.fields(cls)}
        for model in [None, *(_MODEL_REGISTRIES.get(section) or ())]:
            for key, spec in table_specs(section, model).items():
                path = fields.path_of(section, key)
                if spec.kind == "table" or path in seen or path in FILE_KEYS:
                    continue
                seen.add(path)
                out.append((path, spec, model, defaults.get(key, spec.example)))
    from mjquad.scenario.schema import controller_options_class

    for name in _controller_names():  # a [controller] table's own keys, those of each controller's Options
        cls = controller_options_class(name)
        for key, spec in (fields.param_specs(cls) if cls is not None else {}).items():
            path = f"controller.{key}"
            if path not in seen:
                seen.add(path)
                out.append((path, spec, None, fields.defaults(cls)[key]))
    return out


# --------------------------------------------------------------------------- reading
def _relative(path: str, base_dir: Path | None) -> str:
    p = Path(path)
    return str(base_dir / p) if base_dir is not None and not p.is_absolute() else path


def _catalog() -> tuple:
    from mjquad.network.topology import CATALOG_CASES

    return CATALOG_CASES


def _topology_of(v, base_dir: Path | None):
    if isinstance(v, str):
        return _relative(v, base_dir) if v not in _catalog() and not v.startswith(("ring:", "rgg:")) else v
    t = fields.read_table(fields.read("topology", v, Spec("table", "")), "topology", table_specs("topology"))
    name = t.get("name", "inline")
    if "adjacency" in t:
        if "edges" in t or "agents" in t:
            raise ConfigError("topology: give either adjacency or agents and edges, not both")
        return GraphConfig(name, t["adjacency"])
    if "edges" not in t or "agents" not in t:
        raise ConfigError("topology.edges: missing; a [topology] table needs adjacency, or agents and edges")
    return GraphConfig.from_edges(t["agents"], t["edges"], name)


def _gains_of(v):
    if isinstance(v, str):
        return v
    g = fields.read_table(fields.read("gains", v, Spec("table", "")), "gains", table_specs("gains"))
    cfg = GainsConfig(**g)
    if cfg.preset is not None:
        return cfg.preset  # the same object a preset scenario holds
    if cfg == GainsConfig(designed=True):
        return "designed"
    return cfg


def _controller_of(base: Scenario, v) -> tuple[str, tuple]:
    """(name, options) from ``controller = NAME`` (a new name: its options anew) or a
    ``[controller]`` table (name and the controller's own keys, changing the base's options)."""
    if not isinstance(v, dict):
        name = fields.read_table({"controller": v}, "", {"controller": fields.specs(Scenario)["controller"]})["controller"]
        return name, (base.controller_options if name == base.controller else ())
    name = v.get("name", base.controller)
    vals = fields.read_table(v, "controller", table_specs("controller", name))
    name = vals.pop("name", base.controller)
    if name not in _controller_names():
        raise ConfigError(f"controller.name = {name!r}: expected one of {', '.join(_controller_names())}")
    params = {**(dict(base.controller_options) if name == base.controller else {}), **vals}
    return name, tuple(sorted(params.items()))


def _model_config(base, table: dict, section: str, base_dir: Path | None):
    """``base`` (a DelayConfig or LossConfig) changed by a ``[network.delay]``/``[network.loss]``
    table: shared keys replace fields, the model's own keys go to ``params`` (all of them anew
    when the table changes the model)."""
    model = table.get("model", base.model)
    specs = table_specs(section, model)
    vals = fields.read_table(table, section, specs)
    for key, v in vals.items():
        if specs[key].file and isinstance(v, str):
            vals[key] = _relative(v, base_dir)
    shared = fields.specs(base)
    own = {k: vals.pop(k) for k in list(vals) if k not in shared}
    if not vals and not own:
        return base
    params = own if vals.get("model", base.model) != base.model else {**dict(base.params), **own}
    return dataclasses.replace(base, **vals, params=params)


def apply(base: Scenario, data: dict, base_dir: Path | None = None) -> Scenario:
    """``base`` changed by the (parsed TOML) tables in ``data``, validated as a file is.

    A ``[topology]`` or ``[gains]`` table replaces the whole topology or gains.
    """
    data = dict(data)
    controller = _controller_of(base, data.pop("controller")) if "controller" in data else None
    top = fields.read_table(data, "", table_specs(""))
    if controller is not None:
        top["controller"], top["controller_options"] = controller
    top.pop("schema", None)
    top.pop("base", None)
    net = fields.read_table(top.pop("network", {}), "network", table_specs("network"))
    delay = _model_config(base.network.delay, net.pop("delay", {}), "network.delay", base_dir)
    loss = _model_config(base.network.loss, net.pop("loss", {}), "network.loss", base_dir)
    for sub in ("radio", "switching"):  # plain sub-tables: their keys change the base's
        if sub in net:
            vals = fields.read_table(net.pop(sub), f"network.{sub}", table_specs(f"network.{sub}"))
            net[sub] = dataclasses.replace(getattr(base.network, sub), **vals)
    changes = {}
    for name in ("fleet", "initial", "leader", *REALISM_TABLES, "observer", "formation", "safety", "flight_stack"):
        vals = fields.read_table(top.pop(name, {}), name, table_specs(name))
        if name == "initial" and "positions" in vals and "preset" not in vals:
            vals["preset"] = None
        changes[name] = dataclasses.replace(getattr(base, name), **vals)
    if "topology" in top:
        top["topology"] = _topology_of(top["topology"], base_dir)
    if "gains" in top:
        top["gains"] = _gains_of(top["gains"])
    changes["network"] = dataclasses.replace(base.network, delay=delay, loss=loss, **net)
    return dataclasses.replace(base, **top, **changes)


def _has(data: dict, path: str) -> bool:
    node = data
    for part in path.split("."):
        if not isinstance(node, dict) or part not in node:
            return False
        node = node[part]
    return True


def _check_required(data: dict) -> None:
    for path in _REQUIRED:
        if not _has(data, path):
            raise ConfigError(f"{path}: missing; a scenario file without 'base' needs {', '.join(_REQUIRED)} "
                              "(start from 'mjquad scenario show thesis-f')")
    delay = data["network"]["delay"]
    model = delay["model"]
    if isinstance(model, str) and model in DELAY_MODELS:  # an unknown one: DelayConfig names the known ones
        for key in fields.missing_params(DELAY_MODELS.get(model), delay):  # its keys without a default
            raise ConfigError(f"network.delay.{key}: missing; the {model} delay model needs it")


def from_dict(data: dict, base_dir: Path | None = None) -> Scenario:
    """A :class:`Scenario` from parsed TOML (relative file paths are taken from ``base_dir``)."""
    if not isinstance(data, dict):
        raise ConfigError(f"scenario = {data!r}: expected a table of keys")
    if "schema" in data and data["schema"] != SCENARIO_SCHEMA:
        raise ConfigError(f"schema = {data['schema']!r}: expected {SCENARIO_SCHEMA!r}")
    if "base" in data:
        if data["base"] not in PRESETS:
            raise ConfigError(f"base = {data['base']!r}: expected a preset: {', '.join(PRESETS)}")
        base = PRESETS[data["base"]]
    else:
        # unknown keys and wrong types before 'missing' (a [controller] table is read by apply)
        fields.read_table({k: v for k, v in data.items() if not (k == "controller" and isinstance(v, dict))}, "",
                          table_specs(""))
        _check_required(data)
        base = Scenario(name="custom")
    return apply(base, data, base_dir)


def read_text(path: str | Path, what: str = "scenario file") -> str:
    """A file's UTF-8 text, or a one-line ConfigError (missing, unreadable, not UTF-8, empty)."""
    p = Path(path)
    try:
        raw = p.read_bytes()
    except FileNotFoundError:
        raise ConfigError(f"{what} {str(p)!r}: not found") from None
    except OSError as exc:
        raise ConfigError(f"{what} {str(p)!r}: cannot be read ({exc.strerror})") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{what} {str(p)!r}: not UTF-8 text (byte {raw[exc.start]:#04x} at offset {exc.start})") from None
    if not text.strip():
        raise ConfigError(f"{what} {str(p)!r}: empty; expected a TOML scenario (start from 'mjquad scenario show thesis-f')")
    return text


def load_toml(path: str | Path) -> Scenario:
    """Read and validate a scenario TOML file (see ``mjquad scenario show``)."""
    import tomllib

    text = read_text(path)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"scenario file {str(path)!r}: invalid TOML: {exc}") from None
    return from_dict(data, Path(path).resolve().parent)


# --------------------------------------------------------------------------- writing
def _lines(obj, section: str, files: dict, skip=()) -> list[str]:
    """A table's described keys as commented lines; ``files`` replaces file paths by key path."""
    out = []
    for key, spec in fields.specs(obj).items():
        if spec.kind in ("table", "tables") or key in skip:
            continue
        value = files.get(fields.path_of(section, key), getattr(obj, key))
        out.append(line(key, value, spec.comment(), spec.example))
    return out


def _param_lines(cfg, section: str, files: dict) -> list[str]:
    """The own parameters of a registered model, after the shared keys."""
    registry = _MODEL_REGISTRIES[section]
    own = fields.param_specs(registry.get(cfg.model), shared=set(fields.specs(cfg)))
    values = dict(cfg.params)
    if not own:
        return []
    out = [f"# the {cfg.model} model's own parameters"]
    for key, spec in own.items():
        value = files.get(f"{section}.{key}", values.get(key))
        out.append(line(key, value, spec.comment(), spec.example))
    return out


def _toml_topology(spec, files: dict) -> list[str]:
    if isinstance(spec, GraphConfig):
        return ["", "[topology]  # inline graph: adjacency[i][j] > 0 when agent i receives from agent j (0 = leader)",
                line("name", spec.name), "adjacency = [", *[f"  {fields.literal(row)}," for row in spec.adjacency], "]"]
    return [line("topology", files.get("topology", spec), fields.specs(Scenario)["topology"].doc)]


def _gain_lines(cfg: GainsConfig, keys) -> list[str]:
    sp = fields.specs(GainsConfig)
    return [line(k, getattr(cfg, k), sp[k].comment(), sp[k].example) for k in keys]


def _toml_gains(spec, resolved=None) -> list[str]:
    from mjquad.control.gains import PRESETS as GAIN_PRESETS

    out = ["", "[gains]  # exactly one of: preset; k2 and k4 (+ l2, l4, yaw_pd); designed = true"]
    if isinstance(spec, str) and spec in GAIN_PRESETS:
        out += _gain_lines(GainsConfig(preset=spec), ["preset"])
    elif isinstance(spec, str) and spec != "designed":
        from mjquad.control.gains import parse_gains

        g = parse_gains(spec)
        out += _gain_lines(GainsConfig(k2=tuple(g.k2), k4=tuple(g.k4)), ["k2", "k4"])
    else:
        cfg = GainsConfig(designed=True) if spec == "designed" else spec
        out += _toml_gains_table(cfg)
    if resolved is not None and not (isinstance(spec, str) and spec in GAIN_PRESETS):
        out += [f"# resolved: k2 = {fields.literal(resolved.k2)}, k4 = {fields.literal(resolved.k4)}"]
    return out


def _toml_gains_table(cfg: GainsConfig) -> list[str]:
    if cfg.preset is not None:
        return _gain_lines(cfg, ["preset"])
    if not cfg.designed:
        return _gain_lines(cfg, ["k2", "k4", "l2", "l4", "yaw_pd"])
    return _gain_lines(cfg, ["designed", "theorem", "tau", "theta", "gamma", "s", "method"])


def _toml_controller(sc: Scenario) -> list[str]:
    """A ``[controller]`` table where options are set (else ``controller = NAME`` is a top-level line)."""
    if not sc.controller_options:
        return []
    from mjquad.scenario.schema import controller_options_class

    opts = sc.controller_settings()
    specs = table_specs("controller", sc.controller)
    out = ["", "[controller]  # the control law and its own options", line("name", sc.controller, specs["name"].comment())]
    for key in fields.param_specs(controller_options_class(sc.controller)):
        out.append(line(key, getattr(opts, key), specs[key].comment(), specs[key].example))
    return out


def _toml_network(nc: NetworkConfig, files: dict) -> list[str]:
    return [
        "", "[network]  # the delayed-message layer", *_lines(nc, "network", files),
        "", "[network.delay]", *_lines(nc.delay, "network.delay", files), *_param_lines(nc.delay, "network.delay", files),
        "", "[network.loss]  # needs semantics = \"packet\"", *_lines(nc.loss, "network.loss", files),
        *_param_lines(nc.loss, "network.loss", files),
        "", "[network.radio]  # links only within range; log-distance path loss", *_lines(nc.radio, "network.radio", files),
        "", "[network.switching]", *_lines(nc.switching, "network.switching", files),
    ]


def _toml_vehicles(sc: Scenario, files: dict) -> list[str]:
    return [
        "", "[fleet]", *_lines(sc.fleet, "fleet", files),
        "", "[initial]  # a preset, or explicit positions [m] (and euler_deg [deg]) per agent, leader first",
        *_lines(sc.initial, "initial", files),
        "", "[leader]", *_lines(sc.leader, "leader", files),
        *[x for name in REALISM_TABLES for x in ("", f"[{name}]", *_lines(getattr(sc, name), name, files))],
        "", "[observer]  # position-only measurement, velocities from an onboard observer", *_lines(sc.observer, "observer", files),
        "", "[formation]  # offsets from the leader; unset shape and offsets: none", *_lines(sc.formation, "formation", files),
        "", "[safety]  # collision avoidance on delayed information", *_lines(sc.safety, "safety", files),
        # written only when set: a scenario without a stack keeps its TOML text (and its sweep hashes)
        *(("", "[flight_stack]  # the law's setpoints tracked onboard", *_lines(sc.flight_stack, "flight_stack", files))
          if sc.flight_stack != FlightStackConfig() else ()),
    ]


def to_toml(sc: Scenario, gains=None, files: dict | None = None) -> str:
    """A complete, commented TOML file that :func:`load_toml` reads back into ``sc`` exactly.

    ``gains``: the resolved :class:`mjquad.control.gains.Gains`, recorded as a comment for designed
    or explicit gains (the file stays the source of truth). ``files``: key path -> the path to write
    instead of the scenario's own (a result directory's copies of its input files).
    """
    files = files or {}
    inline = isinstance(sc.topology, GraphConfig)
    top = _lines(sc, "", files, skip=("topology", "gains", *(("controller",) if sc.controller_options else ())))
    if not inline:  # the topology line sits with the run's other top-level keys, after the name
        top[1:1] = _toml_topology(sc.topology, files)
    lines = [
        f"# mjquad scenario {fields.literal(sc.name)}. Every key is written; units in the comments.",
        "# Run it with 'mjquad run FILE.toml'; check it with 'mjquad scenario check FILE.toml'.",
        line("schema", SCENARIO_SCHEMA),
        *top,
        *(_toml_topology(sc.topology, files) if inline else []),
        *_toml_gains(sc.gains, gains),
        *_toml_controller(sc),
        *_toml_network(sc.network, files),
        *_toml_vehicles(sc, files),
        *_toml_faults(sc.faults, files),
    ]
    return "\n".join(lines) + "\n"


def _toml_faults(faults: tuple, files: dict) -> list[str]:
    """The fault schedule as ``[[faults]]`` tables (last: an array of tables closes no other table)."""
    if not faults:
        return ["", "# [[faults]]  # none; each: time, kind, until, links or agent, silence (mjquad scenario keys)"]
    out = []
    for f in faults:
        out += ["", "[[faults]]", *_lines(f, "faults", files)]
    return out


def input_files(sc: Scenario) -> dict[str, str]:
    """Key path -> path of every file the scenario refers to (an adjacency file, a delay trace,
    a registered model's file parameters), topology first."""
    out = {}
    if isinstance(sc.topology, str) and sc.topology not in _catalog() and not sc.topology.startswith("ring:"):
        out["topology"] = sc.topology
    for section, cfg in (("network.delay", sc.network.delay), ("network.loss", sc.network.loss)):
        own = dict(cfg.params)
        for key, spec in table_specs(section, cfg.model).items():
            value = own.get(key, getattr(cfg, key, None))
            if spec.file and isinstance(value, str):
                out[f"{section}.{key}"] = value
    return out
