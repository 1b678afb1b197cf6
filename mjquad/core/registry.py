"""Registries: the built-ins and the user's plug-ins of one kind, by name.

Each seam (controllers, plants, vehicles, delay models, loss models) keeps one :class:`Registry`
next to the objects it builds. A scenario names an entry (``controller = "thesis"``); a user adds
one with :meth:`Registry.register`, from Python, before the run::

    from mjquad.control.registry import CONTROLLERS

    @CONTROLLERS.register("my-law")
    def make(context):
        return MyLaw(context)

An unknown name is a one-line :class:`ConfigError` naming the key and the accepted names.
"""

from __future__ import annotations

from typing import Generic, Iterator, TypeVar

from mjquad.core.errors import ConfigError

T = TypeVar("T")
_NAME_CHARS = set("abcdefghijklmnopqrstuvwxyz0123456789-_.")


class Registry(Generic[T]):
    """Named entries of one kind; ``key`` is the scenario key that selects one (for messages)."""

    def __init__(self, key: str, what: str):
        self.key = key
        self.what = what
        self._entries: dict[str, T] = {}

    def register(self, name: str, entry: T | None = None, *, replace: bool = False):
        """Add ``entry`` under ``name``; without ``entry``, a decorator. Names are lower-case
        ``[a-z0-9-_.]``; re-registering a name needs ``replace=True``."""
        if not isinstance(name, str) or not name or not set(name) <= _NAME_CHARS:
            raise ConfigError(f"{self.key} name {name!r}: expected lower-case letters, digits, '-', '_' or '.'")

        def add(e: T) -> T:
            if name in self._entries and not replace and self._entries[name] is not e:
                raise ConfigError(f"{self.key} = {name!r}: already registered; pass replace=True to override it")
            self._entries[name] = e
            return e

        return add if entry is None else add(entry)

    def unregister(self, name: str) -> None:
        self._entries.pop(name, None)

    def get(self, name: str) -> T:
        """The entry called ``name``, or ConfigError naming the accepted ones."""
        try:
            return self._entries[name]
        except (KeyError, TypeError):
            raise ConfigError(f"{self.key} = {name!r}: unknown {self.what}; expected one of {', '.join(self)}") from None

    def __contains__(self, name: object) -> bool:
        return name in self._entries

    def __iter__(self) -> Iterator[str]:
        return iter(self._entries)

    def names(self) -> tuple[str, ...]:
        return tuple(self._entries)

    def __repr__(self) -> str:
        return f"Registry({self.key!r}: {', '.join(self)})"

