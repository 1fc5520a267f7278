"""Atomic file output for every command: temporaries beside the target, renamed into place.

Every file hairusd writes (bake layers, the root layer's new sublayer line, converted stages, images,
JSON stats) is written to a temporary ``.hairusd-<pid>@<host>-<random><ext>`` in the target's folder
and renamed onto the target only once complete, so a failure or a kill never leaves a partial file
under the target's name. The owner in the name lets a later run remove temporaries that a killed
process left behind (``sweep_stale``: only where the owning process is gone, on this machine). The
temporaries this process holds are registered, so that ``hairusd.interrupts`` can remove them when a
signal ends the process. A replaced file keeps its mode (and, where permitted, its owner).
"""
from __future__ import annotations

import contextlib
import errno
import os
import re
import socket
import stat
import tempfile
import threading
import zlib

from hairusd.errors import InputError, WriteError

PREFIX = ".hairusd-"

# the process's umask, read once at import (os.umask can only be read by setting it): new files get
# the permissions any new file would, not mkstemp's owner-only 0600
_UMASK = os.umask(0o022)
os.umask(_UMASK)

_live: set[str] = set()  # temporaries this process has created and not yet renamed or removed
_live_lock = threading.Lock()
_swept: set[str] = set()  # folders already swept by this process


def _machine_tag() -> str:
    """Where a pid means one process: this host and, on Linux, this pid namespace (containers)."""
    where = socket.gethostname()
    with contextlib.suppress(OSError):
        where += os.readlink("/proc/self/ns/pid")
    return f"{zlib.crc32(where.encode()):08x}"


_TAG = _machine_tag()
_NAME = re.compile(r"^\.hairusd-(?P<pid>\d+)@(?P<tag>[0-9a-f]{8})-[a-z0-9_]+(\.[^.]*)?$")


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's process
        return True
    return True


def sweep_stale(directory: str) -> list[str]:
    """Remove the temporaries in `directory` left by hairusd processes of this machine that are gone.

    A temporary whose owner is alive (a bake running beside this one), or that another machine or
    container wrote (its pid means nothing here), is left alone. Returns the paths removed."""
    removed = []
    try:
        names = os.listdir(directory)
    except OSError:
        return removed
    for name in names:
        m = _NAME.match(name)
        if not m or m["tag"] != _TAG or int(m["pid"]) == os.getpid() or _alive(int(m["pid"])):
            continue
        path = os.path.join(directory, name)
        with contextlib.suppress(OSError):
            if stat.S_ISREG(os.lstat(path).st_mode):
                os.unlink(path)
                removed.append(path)
    return removed


def temp_beside(target: str, create: bool = True) -> str:
    """A new registered temporary in `target`'s folder, with `target`'s extension (Sdf and OIIO pick the
    format by it). With create=False the name is reserved and the file removed: Sdf creates it itself.
    The folder's stale temporaries are swept the first time this process writes there."""
    directory = os.path.dirname(os.path.abspath(target))
    if directory not in _swept:
        _swept.add(directory)
        sweep_stale(directory)
    ext = os.path.splitext(target)[1]
    try:
        fd, tmp = tempfile.mkstemp(prefix=f"{PREFIX}{os.getpid()}@{_TAG}-", suffix=ext, dir=directory)
    except OSError as exc:
        raise WriteError(f"{target}: cannot write: {exc.strerror}") from None
    os.close(fd)
    with _live_lock:
        _live.add(tmp)
    if not create:
        os.unlink(tmp)
    return tmp


def discard(tmp: str) -> None:
    """Remove a temporary (if it is still there) and forget it."""
    with contextlib.suppress(FileNotFoundError):
        os.unlink(tmp)
    with _live_lock:
        _live.discard(tmp)


def discard_all_live() -> None:
    """Remove every temporary this process still holds (a signal is ending the process)."""
    with _live_lock:
        paths = list(_live)
        _live.clear()
    for path in paths:
        with contextlib.suppress(OSError):
            os.unlink(path)


def write_error(target: str, exc: BaseException) -> WriteError:
    """One line naming the file for a failed write: the OS's reason where there is one."""
    reason = getattr(exc, "strerror", None)
    if not reason:
        lines = str(exc).strip().splitlines()
        reason = lines[-1] if lines else "write failed"
    return WriteError(f"{target}: cannot write: {reason}")


def out_of_space(directory: str, needed: int = 0) -> bool:
    """True when the folder's file system has no room left (for a reason-less library failure)."""
    try:
        st = os.statvfs(directory)
    except OSError:
        return False
    return st.f_bavail * st.f_frsize <= max(needed, 0)


def library_write_error(target: str, tmp: str) -> WriteError:
    """One line for a library (Sdf, OpenEXR) that failed to write `tmp` without an errno: disk full
    where the file system is full, else the library failed."""
    directory = os.path.dirname(os.path.abspath(target))
    if out_of_space(directory, os.path.getsize(tmp) if os.path.exists(tmp) else 0):
        return WriteError(f"{target}: cannot write: {os.strerror(errno.ENOSPC)}")
    return WriteError(f"{target}: cannot write the file")


def is_read_only(path: str) -> bool:
    """The file's mode bits grant no write permission (what `chmod 444` does). Checked on the bits,
    not with os.access: root may write any file, and a read-only file is still meant to stay so."""
    try:
        return not (os.stat(path).st_mode & 0o222)
    except FileNotFoundError:
        return False


def _keep_mode(tmp: str, target: str) -> None:
    """Give the temporary the target's mode and owner (where the target exists), else a new file's mode."""
    try:
        st = os.stat(target)
    except FileNotFoundError:
        os.chmod(tmp, 0o666 & ~_UMASK)
        return
    os.chmod(tmp, stat.S_IMODE(st.st_mode))
    if (st.st_uid, st.st_gid) != (os.geteuid(), os.getegid()):
        with contextlib.suppress(OSError):  # only root may give a file away
            os.chown(tmp, st.st_uid, st.st_gid)


def commit(pairs: list[tuple[str, str]]) -> None:
    """Rename each (temporary, target) into place, keeping each target's mode, with SIGINT and SIGTERM
    held until every rename is done: a stop between two renames would leave a set half replaced."""
    from hairusd import interrupts

    with interrupts.deferred():
        for tmp, target in pairs:
            if _special(target):  # a folder, a device, a fifo
                raise InputError(f"{target}: is not a regular file; not replaced")
            try:
                _keep_mode(tmp, target)
                os.replace(tmp, target)
            except OSError as exc:  # e.g. a folder of the target's name
                raise InputError(f"{target}: cannot write: {exc.strerror}") from None
            with _live_lock:
                _live.discard(tmp)


def _special(path: str) -> bool:
    """An existing target that is not a regular file (/dev/stdout, a fifo): written to, never replaced."""
    try:
        return not stat.S_ISREG(os.stat(path).st_mode)
    except OSError:
        return False


def write_text(path: str, text: str) -> None:
    """A small text file (JSON stats), written atomically: all of it or, on failure, nothing (to a
    device or a fifo such as /dev/stdout, written straight)."""
    if _special(path):
        try:
            with open(path, "w") as f:
                f.write(text)
        except OSError as exc:
            raise write_error(path, exc) from None
        return
    tmp = temp_beside(path)
    try:
        try:
            with open(tmp, "w") as f:
                f.write(text)
        except OSError as exc:
            raise write_error(path, exc) from None
        commit([(tmp, path)])
    finally:
        discard(tmp)
