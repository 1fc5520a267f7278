"""Errors and warnings as the user sees them: one line naming the file and prim.

``InputError`` is bad input or usage (exit code 2); ``WriteError``, an output
that could not be written (exit code 1, one line); anything else escaping the
CLI is an internal fault (exit code 1). Warnings about skipped or suspicious
prims go through ``Diagnostics`` so that the CLI, ``info --json`` and
``--json-stats`` report the same lines.
"""
from __future__ import annotations

import sys
from dataclasses import dataclass, field


class InputError(Exception):
    """Bad input or usage: the CLI prints the message on one line and exits 2."""


class WriteError(InputError):
    """A file that could not be written though the request was sound (a full disk, an I/O error):
    one line naming the file, as for bad input, but exit code 1; nothing partial is left."""


@dataclass
class Diagnostics:
    """Collects warning lines; with ``strict`` the first bad prim is an error."""

    strict: bool = False
    echo: bool = True
    lines: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)  # said once each: facts about the input, not faults

    def note(self, message: str) -> None:
        if message in self.notes:
            return
        self.notes.append(message)
        if self.echo:
            print(f"hairusd: note: {message}", file=sys.stderr)

    def warn(self, message: str) -> None:
        line = f"warning: {message}"
        self.lines.append(line)
        if self.echo:
            print(f"hairusd: {line}", file=sys.stderr)

    def bad_prim(self, source: str, prim_path: str, problem: str) -> None:
        """A prim that cannot be used: skipped with a warning, or an error when strict."""
        message = f"{source}: {prim_path}: {problem}; prim skipped"
        if self.strict:
            raise InputError(f"{source}: {prim_path}: {problem} (--strict)")
        self.warn(message)
