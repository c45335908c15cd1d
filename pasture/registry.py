"""Method families by name, pysteps style: each family module holds one `Registry` and a
`get_<family>(name)` over it. The params schema's allowed names and the CLI's choices are read
from the registries, so a method is named in one place."""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from typing import Generic, TypeVar

T = TypeVar("T")


class UnknownMethodError(LookupError):
    """A name no method of the family is registered under; the message lists the known ones."""


class Registry(Generic[T]):
    """Read-only name -> method table of one family (e.g. "deployment policy")."""

    def __init__(self, family: str, methods: Mapping[str, T]) -> None:
        self.family = family
        self._methods = dict(methods)

    def get(self, name: str) -> T:
        try:
            return self._methods[name]
        except KeyError:
            raise UnknownMethodError(f"unknown {self.family} {name!r}; known: "
                                     f"{', '.join(self._methods)}") from None

    def names(self) -> tuple[str, ...]:
        return tuple(self._methods)

    def __contains__(self, name: object) -> bool:
        return name in self._methods

    def __iter__(self) -> Iterator[str]:
        return iter(self._methods)

    def __len__(self) -> int:
        return len(self._methods)
