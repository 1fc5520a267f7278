"""usd-core's own diagnostics, routed through hairusd's warnings: one line each, repeats counted.

Beside every stage read. Left alone, usd-core prints its warnings and status messages to stderr
itself, around hairusd's one line: seven lines for a composition cycle, "Invalid prim name" once
per prim. Hosts such as usdview install a TfDiagnosticMgr delegate instead; usd-core's Python
exposes one, ``UsdUtils.CoalescingDiagnosticDelegate``. While any delegate is installed,
TfDiagnosticMgr hands it every warning, status message and error not caught by an error mark
(posted on any thread), and prints none of them (``TfDiagnosticMgr::PostWarning`` and
``_ReportError`` print only when no delegate took the diagnostic). Errors inside a Python-wrapped call
still reach the caller as ``Tf.ErrorException``, which the reader turns into one line. The delegate
hands over whole diagnostics with their source location: repeats are counted by location.

Some of usd-core writes to file descriptor 2 itself, outside TfDiagnosticMgr (Arch's
"failed call to posix_madvise" on a damaged crate file). For those, and only while routed, fd 2 is
a temporary file; Python's own ``sys.stderr`` is moved to a duplicate of the real stderr first, so
hairusd's lines (and progress bars) still go out as they are written. What C++ wrote there is
re-issued line by line, repeats (differing only in numbers) counted.

We take both where the reader has a Diagnostics to hand (``drain``: the lines then count in
``info --json`` and ``--json-stats``) and when the command ends (``routed``).
"""
from __future__ import annotations

import contextlib
import io
import os
import re
import sys
import tempfile

from hairusd.errors import Diagnostics

MAX_CHARS = 300  # one diagnostic's text is cut to this (a type-mismatched array's message can be MBs)
MAX_LINES = 3  # distinct usd-core diagnostics shown per drain; the rest are counted in one line

_routers: list["_Router"] = []
# usd-core's suffix on stage-open warnings: the stage's address in memory, nothing for a reader
_NOISE = re.compile(r"\s*\(instantiating stage on stage @[^@]*@ <0x[0-9a-fA-F]+>\)")


def one_line(text: str, limit: int = MAX_CHARS) -> str:
    """``text`` on one line, cut to ``limit`` characters."""
    flat = " ".join(str(text).split())
    return flat if len(flat) <= limit else flat[:limit - 3].rstrip() + "..."


class _Router:
    def __init__(self):
        from pxr import UsdUtils

        self._delegate = UsdUtils.CoalescingDiagnosticDelegate()
        try:
            self._fd = _Fd2Capture()
        except OSError:  # no usable fd 2 (stderr closed): nothing to capture
            self._fd = None

    def take(self) -> list[tuple[str, int]]:
        """(first message, count) per source location, in order of first appearance, labelled
        "usd-core: "; then the lines native code wrote to fd 2, labelled "native stderr: "."""
        groups: dict[tuple, list] = {}
        for d in self._delegate.TakeUncoalescedDiagnostics():
            key = (d.sourceFileName, d.sourceLineNumber, d.sourceFunction, d.diagnosticCodeString)
            if key in groups:
                groups[key][1] += 1
            else:
                groups[key] = [d.commentary, 1]
        return [(f"usd-core: {text}", n) for text, n in groups.values()] + (self._fd.take() if self._fd else [])

    def close(self) -> None:
        if self._fd is not None:
            self._fd.close()
        self._delegate = None  # its destructor removes it from TfDiagnosticMgr


_DIGITS = re.compile(r"\d+")
_READ_LIMIT = 1 << 20  # bytes of captured native stderr read per drain; the rest is skipped


class _Fd2Capture:
    """File descriptor 2 into a temporary file (sys.stderr kept on the real stderr)."""

    def __init__(self):
        sys.stderr.flush()
        self._saved = os.dup(2)
        self._file = tempfile.TemporaryFile()
        self._pos = 0
        os.dup2(self._file.fileno(), 2)
        self._stderr = None
        try:
            on_fd2 = sys.stderr.fileno() == 2
        except (AttributeError, OSError, ValueError):  # a captured or replaced stream: not on fd 2
            on_fd2 = False
        if on_fd2:
            self._stderr = sys.stderr
            sys.stderr = io.TextIOWrapper(os.fdopen(os.dup(self._saved), "wb", buffering=0),
                                          encoding=getattr(sys.stderr, "encoding", None) or "utf-8",
                                          errors="backslashreplace", line_buffering=True)

    def take(self) -> list[tuple[str, int]]:
        size = os.fstat(self._file.fileno()).st_size
        if size <= self._pos:
            return []
        data = os.pread(self._file.fileno(), min(size - self._pos, _READ_LIMIT), self._pos)
        self._pos = size
        groups: dict[str, list] = {}
        for line in data.decode("utf-8", "backslashreplace").splitlines():
            if not line.strip():
                continue
            key = _DIGITS.sub("#", line)
            if key in groups:
                groups[key][1] += 1
            else:
                groups[key] = [line, 1]
        return [(f"native stderr: {text}", n) for text, n in groups.values()]

    def close(self) -> None:
        if self._stderr is not None:
            sys.stderr.flush()
            sys.stderr = self._stderr
        os.dup2(self._saved, 2)
        os.close(self._saved)
        self._file.close()


def _emit(items: list[tuple[str, int]], diagnostics: Diagnostics) -> None:
    for text, n in items[:MAX_LINES]:
        diagnostics.warn(one_line(_NOISE.sub('', text)) + (f" ({n} times)" if n > 1 else ""))
    rest = sum(n for _, n in items[MAX_LINES:])
    if rest:
        diagnostics.warn(f"usd-core: {rest} more diagnostic(s) from {len(items) - MAX_LINES} other place(s) "
                         "(--debug prints them all)")


def drain(diagnostics: Diagnostics) -> None:
    """Move the diagnostics usd-core has posted so far into ``diagnostics`` (nothing when not routed)."""
    if _routers:
        _emit(_routers[-1].take(), diagnostics)


def discard() -> None:
    """Drop what usd-core has posted so far (when hairusd's own error line says it better)."""
    if _routers:
        _routers[-1].take()


@contextlib.contextmanager
def routed(enabled: bool = True):
    """Route usd-core's diagnostics for the block's duration (``enabled`` False: usd-core prints them
    itself, as with --debug). What no reader drained is printed as warnings when the block ends."""
    if not enabled or _routers:  # (a second delegate would get a copy of every diagnostic)
        yield
        return
    router = _Router()
    _routers.append(router)
    try:
        yield
    finally:
        _routers.remove(router)
        try:
            left = router.take()
        finally:
            router.close()
        _emit(left, Diagnostics())
