"""mjquad: a MuJoCo testbed for quadcopter fleets under networked, delayed consensus control.

The public Python API::

    import mjquad

    result = mjquad.run("thesis-f", duration=30, **{"network.delay.tau": 0.7})
    print(result.summary()["t_c"])
    sc = mjquad.preset("thesis-f")                 # a Scenario (frozen dataclasses)
    sc = mjquad.load_scenario("my.toml")
    gains = mjquad.design_gains("f", tau=0.5)      # Theorem 1's LMI (cvxpy + Clarabel)
    print(mjquad.tau_max("e").tau_max, mjquad.delay_margin("f", gains).margin)

Layers (a folder each; a lower one never imports an upper one): ``core`` < ``network`` <
``control`` < ``design`` < ``vehicles`` < ``scenario`` < ``sim`` < ``viz`` < ``thesis`` <
``bench`` < ``cli``. ``core``, ``network``, ``control`` and ``design`` never import mujoco.
Importing mjquad is cheap and has no side effects: every name below is loaded on first use.
"""

from __future__ import annotations

__version__ = "0.1.0"

# name -> (module, attribute): loaded on first access (PEP 562), so `import mjquad` pulls in
# neither mujoco nor cvxpy and sets nothing.
_LAZY = {
    "Scenario": ("mjquad.scenario.config", "Scenario"),
    "Result": ("mjquad.viz.render", "Result"),  # through the renderer, which gives it frames() and video()
    "preset": ("mjquad.api", "preset"),
    "presets": ("mjquad.api", "presets"),
    "load_scenario": ("mjquad.api", "load_scenario"),
    "run": ("mjquad.api", "run"),
    "run_many": ("mjquad.api", "run_many"),
    "design_gains": ("mjquad.api", "design_gains"),
    "tau_max": ("mjquad.api", "tau_max"),
    "delay_margin": ("mjquad.api", "delay_margin"),
    "topology": ("mjquad.api", "topology"),
}

__all__ = ["__version__", *_LAZY]


def __getattr__(name: str):
    if name in _LAZY:
        import importlib

        module, attr = _LAZY[name]
        value = getattr(importlib.import_module(module), attr)
        globals()[name] = value  # cache: later lookups skip this hook
        return value
    raise AttributeError(f"module 'mjquad' has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(_LAZY))
