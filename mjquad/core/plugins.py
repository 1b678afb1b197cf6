"""Users' plug-in modules (``--plugin MODULE`` on the commands that run scenarios).

A plug-in is a module that registers what mjquad then knows by name: a controller
(``mjquad.control.registry.CONTROLLERS``), a delay or loss model (``DELAY_MODELS``,
``LOSS_MODELS``), a vehicle or a plant (``mjquad.vehicles.registry``). Loading it is importing it:
a dotted module name found on ``sys.path`` (the current directory included), or the path of a
``.py`` file, imported as the module ``mjquad_plugin_<stem>`` (so that what it defines pickles to
a sweep's worker processes, which load the same plug-ins first). A module loads once per process.
"""

from __future__ import annotations

import importlib
import importlib.util
import re
import sys
from pathlib import Path
from types import ModuleType

from mjquad.core.errors import ConfigError


def module_name(spec: str) -> str:
    """The name the plug-in ``spec`` is imported as."""
    if spec.endswith(".py"):
        return "mjquad_plugin_" + re.sub(r"\W", "_", Path(spec).stem)
    return spec


def load(spec: str) -> ModuleType:
    """Import the plug-in ``spec`` (a module name or a ``.py`` file); a one-line ConfigError naming
    it where it cannot be found or raises while it is imported."""
    if not isinstance(spec, str) or not spec.strip():
        raise ConfigError(f"--plugin {spec!r}: expected a module name or a .py file")
    name = module_name(spec)
    if name in sys.modules:
        return sys.modules[name]
    try:
        if spec.endswith(".py"):
            path = Path(spec)
            if not path.is_file():
                raise ConfigError(f"--plugin {spec!r}: no such file")
            found = importlib.util.spec_from_file_location(name, path.resolve())
            module = importlib.util.module_from_spec(found)
            sys.modules[name] = module
            try:
                found.loader.exec_module(module)
            except BaseException:
                del sys.modules[name]
                raise
            return module
        if str(Path.cwd()) not in sys.path and "" not in sys.path:
            sys.path.insert(0, str(Path.cwd()))  # as `python -m` would: a module beside the user
        return importlib.import_module(name)
    except ConfigError:
        raise
    except ModuleNotFoundError as exc:
        if exc.name and (name == exc.name or name.startswith(exc.name + ".")):
            raise ConfigError(f"--plugin {spec!r}: no module named {exc.name!r} (expected an importable module "
                              "or a .py file)") from None
        raise ConfigError(f"--plugin {spec!r}: importing it raised ModuleNotFoundError: {exc}") from None
    except Exception as exc:  # the plug-in's own error, in one line that names it
        raise ConfigError(f"--plugin {spec!r}: importing it raised {type(exc).__name__}: "
                          f"{' '.join(str(exc).split())}") from None


def load_all(specs) -> list[ModuleType]:
    return [load(s) for s in specs or ()]


def from_argv(argv: list[str]) -> list[str]:
    """The ``--plugin`` values of a command line (``--plugin M`` or ``--plugin=M``), read before
    argparse so that what they register is a valid choice of the flags that name models."""
    out = []
    for i, a in enumerate(argv):
        if a == "--plugin" and i + 1 < len(argv):
            out.append(argv[i + 1])
        elif a.startswith("--plugin="):
            out.append(a.split("=", 1)[1])
    return out
