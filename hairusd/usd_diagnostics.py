"""usd-core's own diagnostics, routed through hairusd's warnings: one line each, repeats counted.

Beside every stage read. Left alone, usd-core prints its warnings and status messages to stderr
itself, around hairusd's one line: seven lines for a composition cycle, "Invalid prim name" once
per prim. Hosts such as usdview install a TfDiagnosticMgr delegate instead; usd-core's Python
exposes one, ``UsdUtils.CoalescingDiagnosticDelegate``. While any delegate is installed,
TfDiagnosticMgr hands it every warning, status message and error not caught by an error mark
(posted on any thread), and prints none of them (``TfDiagnosticMgr::PostWarning`` and
``_ReportError`` print only when no delegate took the diagnostic). Errors inside a Python-wrapped call
still reach the caller as ``Tf.ErrorException``, which the reader turns into one line. We take the
delegate's queue where the reader has a Diagnostics to hand (``drain``) and when the command ends
(``routed``), and re-issue each source location's diagnostics as one hairusd warning with a count.

The other way, capturing file descriptor 2 around the stage open, would also catch hairusd's own
lines and Python's, and split usd-core's messages by nothing better than newlines; the delegate
hands over whole diagnostics with their source location. Text that C++ code writes to stderr by
itself, outside TfDiagnosticMgr, is not routed.
"""
from __future__ import annotations

import contextlib
import re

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

    def take(self) -> list[tuple[str, int]]:
        """(first message, count) per source location, in order of first appearance."""
        groups: dict[tuple, list] = {}
        for d in self._delegate.TakeUncoalescedDiagnostics():
            key = (d.sourceFileName, d.sourceLineNumber, d.sourceFunction, d.diagnosticCodeString)
            if key in groups:
                groups[key][1] += 1
            else:
                groups[key] = [d.commentary, 1]
        return [(text, n) for text, n in groups.values()]

    def close(self) -> None:
        self._delegate = None  # its destructor removes it from TfDiagnosticMgr


def _emit(items: list[tuple[str, int]], diagnostics: Diagnostics) -> None:
    for text, n in items[:MAX_LINES]:
        diagnostics.warn(f"usd-core: {one_line(_NOISE.sub('', text))}" + (f" ({n} times)" if n > 1 else ""))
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
            _emit(router.take(), Diagnostics())
        finally:
            router.close()
