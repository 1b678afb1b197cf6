"""The scenario's public names in one place (``from mjquad.scenario import config``).

The package is split by job: :mod:`~mjquad.scenario.fields` (one description per key, and what is
derived from it), :mod:`~mjquad.scenario.schema` (the frozen config dataclasses),
:mod:`~mjquad.scenario.presets`, :mod:`~mjquad.scenario.toml` (files in and out) and
:mod:`~mjquad.scenario.overrides` (key-path overrides, ``--set``).
"""

from __future__ import annotations

from mjquad.network.delays import DELAY_MODELS
from mjquad.network.loss import LOSS_MODELS
from mjquad.scenario.overrides import key_spec, override, override_assignments, parse_assignment
from mjquad.scenario.presets import DEFAULT_PRESET, PRESETS, preset
from mjquad.scenario.schema import (
    INITIAL_PRESETS, LEADER_MOTIONS, DelayConfig, FaultConfig, FleetConfig, GainsConfig, GraphConfig, InitialConfig, LeaderConfig,
    LossConfig, NetworkConfig, RadioConfig, Scenario, SwitchingConfig, build_gains, build_topology, models_taking,
)
from mjquad.scenario.schema import FormationConfig, ObserverConfig, SafetyConfig
from mjquad.scenario.toml import (
    SCENARIO_SCHEMA, apply, from_dict, input_files, load_toml, read_text, table_specs, to_toml,
)

__all__ = [
    "DELAY_MODELS", "LOSS_MODELS", "INITIAL_PRESETS", "LEADER_MOTIONS", "DelayConfig", "FaultConfig", "FleetConfig", "GainsConfig",
    "GraphConfig", "InitialConfig", "LeaderConfig", "LossConfig", "NetworkConfig", "RadioConfig", "Scenario",
    "SwitchingConfig", "build_gains",
    "build_topology", "models_taking", "DEFAULT_PRESET", "PRESETS", "preset", "SCENARIO_SCHEMA", "apply", "from_dict", "input_files",
    "load_toml", "read_text", "table_specs", "to_toml", "key_spec", "override", "override_assignments",
    "parse_assignment", "FormationConfig", "ObserverConfig", "SafetyConfig", "from_spec",
]


def from_spec(spec) -> Scenario:
    """A :class:`Scenario` as given, a scenario TOML file (a ``Path`` or a name ending ``.toml``), or a preset name."""
    from pathlib import Path

    if isinstance(spec, Scenario):
        return spec
    if isinstance(spec, Path) or (isinstance(spec, str) and spec.endswith(".toml")):
        return load_toml(spec)
    return preset(spec)
