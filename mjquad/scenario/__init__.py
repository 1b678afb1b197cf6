"""Scenarios: one description per field, validation, presets and TOML files in and out.
"""
