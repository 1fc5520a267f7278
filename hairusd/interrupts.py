"""SIGINT and SIGTERM in the console script: one line, exit 130 or 143, and never inside a commit.

The console script blocks both signals before it imports anything (``hairusd_launch``), so every
thread the process starts (usd-core's TBB workers, the core's threads, thread pools) inherits the
mask and none of them can take a signal sent to the process. ``install()`` starts one thread that
waits for them (sigwait). Outside a commit it removes this process's temporaries
(``hairusd.io.atomic``), prints one line and exits at once, whatever the main thread is doing: a
long core call, or usd-core loading plugins, where a KeyboardInterrupt would be printed and swallowed
by usd-core's Python callbacks. Inside ``deferred()`` (the renames of a commit) it holds the signal
until the commit is done, then exits.

Without install() (the Python API, tests calling ``cli.main``), ``deferred()`` blocks the signals in
the calling thread for its block, as far as a library can.
"""
from __future__ import annotations

import contextlib
import os
import signal
import sys
import threading

SIGNALS = frozenset({signal.SIGINT, signal.SIGTERM})
_lock = threading.Lock()
_state = {"installed": False, "depth": 0, "pending": None}


def block() -> None:
    """Block SIGINT and SIGTERM in the calling thread (and in every thread it starts from now on)."""
    signal.pthread_sigmask(signal.SIG_BLOCK, SIGNALS)


def install() -> None:
    """Take SIGINT and SIGTERM in a thread of their own for the rest of the process (the console script)."""
    if _state["installed"]:
        return
    block()
    threading.Thread(target=_wait, name="hairusd-signals", daemon=True).start()
    _state["installed"] = True


def installed() -> bool:
    return bool(_state["installed"])


def _wait() -> None:
    while True:
        sig = signal.sigwait(SIGNALS)
        with _lock:
            if _state["depth"]:
                _state["pending"] = _state["pending"] or sig
                continue
            _exit(sig, committed=False)


def _exit(sig: int, committed: bool) -> None:
    """With _lock held (no commit can start meanwhile): temporaries removed, one line, exit 128 + N."""
    atomic = sys.modules.get("hairusd.io.atomic")
    if atomic is not None:
        atomic.discard_all_live()
    word = "interrupted" if sig == signal.SIGINT else "terminated"
    more = "; the files it was writing were completed first" if committed else ""
    try:  # the real stderr: while usd_diagnostics routes fd 2 into a file, sys.stderr is a copy of it
        fd = sys.stderr.fileno()
    except (AttributeError, OSError, ValueError):
        fd = 2
    with contextlib.suppress(OSError):
        os.write(fd, f"hairusd: {word}{more}\n".encode())
    os._exit(128 + int(sig))


@contextlib.contextmanager
def deferred():
    """SIGINT and SIGTERM wait until the block is done (in every thread where install() ran)."""
    if not _state["installed"]:
        main = threading.current_thread() is threading.main_thread()
        old = signal.pthread_sigmask(signal.SIG_BLOCK, SIGNALS) if main else None
        try:
            yield
        finally:
            if old is not None:
                signal.pthread_sigmask(signal.SIG_SETMASK, old)
        return
    with _lock:
        _state["depth"] += 1
    done = False
    try:
        yield
        done = True
    finally:
        with _lock:
            _state["depth"] -= 1
            if not _state["depth"] and _state["pending"]:
                _exit(_state["pending"], committed=done)
