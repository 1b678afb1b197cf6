"""Scenarios: one description per field, validation, presets and TOML files in and out.

The public names live in :mod:`mjquad.scenario.config` (``Scenario``, ``preset``, ``load_toml``,
``to_toml``, ``override``, ...).
"""
