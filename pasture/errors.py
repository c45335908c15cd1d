"""Errors that name where bad input is and what was expected."""

from __future__ import annotations


class InputError(ValueError):
    """Bad input data: says which source, which line or field, and what is wrong."""

    def __init__(self, source: str, problem: str, line: int | None = None) -> None:
        self.source = source
        self.problem = problem
        self.line = line
        where = f"{source}:{line}" if line is not None else source
        super().__init__(f"{where}: {problem}")
