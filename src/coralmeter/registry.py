"""Named backends: one small registry shape for generators, extractors, backbones, presets and
camera layouts.

An entry is an object or a ``"module:attribute"`` string that is imported on first use, so a
backend with heavy or optional dependencies costs nothing until it is chosen. The CLI builds
its choices from :meth:`Registry.names`; adding a backend is one module and one line.
"""

from __future__ import annotations

import importlib
from typing import Generic, Iterator, TypeVar

from coralmeter.errors import CoralmeterError

T = TypeVar("T")


class Registry(Generic[T]):
    """Backends of one kind by name.

    Args:
        kind: what the entries are, for error messages ("extractor", "preset", ...).
        entries: name → the entry, or a ``"module:attribute"`` path imported on first use.
    """

    def __init__(self, kind: str, entries: dict[str, T | str]):
        self.kind = kind
        self._entries: dict[str, T | str] = dict(entries)

    def names(self) -> tuple[str, ...]:
        """The registered names, in registration order."""
        return tuple(self._entries)

    def check(self, name: str) -> str:
        """``name`` if it is registered, else a user error listing the choices."""
        if name not in self._entries:
            raise CoralmeterError(f"unknown {self.kind} {name!r}: choose one of {', '.join(self._entries)}")
        return name

    def __getitem__(self, name: str) -> T:
        entry = self._entries[self.check(name)]
        if isinstance(entry, str):
            module, _, attribute = entry.partition(":")
            entry = getattr(importlib.import_module(module), attribute)
            self._entries[name] = entry
        return entry

    def __contains__(self, name: object) -> bool:
        return name in self._entries

    def __iter__(self) -> Iterator[str]:
        return iter(self._entries)

    def __len__(self) -> int:
        return len(self._entries)

    def items(self) -> Iterator[tuple[str, T]]:
        """(name, entry) pairs, importing lazy entries."""
        for name in self._entries:
            yield name, self[name]
