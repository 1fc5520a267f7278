"""A memory guard for the untrusted text layers of a stage, run before usd-core opens it.

Sits in front of stage.reader.open_stage. usd-core's text (.usda) parser can cost far more than the
file: on a type-mismatched array (``int[] points`` holding float3 tuples) its error message grows
with the square of the array's length (8,000 tuples in a 187 KB file: 34 s and 9 GB). Nothing inside
the process can bound that safely: usd-core allocates in C++, and an address-space limit set on
this process would turn any large allocation anywhere into an abort.

The mechanism: every text layer in the root layer's sublayer tree (found from the layers' headers,
which usd-core reads without parsing the body) that is at least ``GUARD_MIN_BYTES`` long is first
parsed by ``Sdf.Layer.OpenAsAnonymous`` in a child Python process under ``RLIMIT_AS`` (its address
space after importing pxr plus ``budget(size)``) and a wall-clock limit. The operating system
enforces both; a child that runs out of either is killed or fails, and the stage is refused with one
line, before this process spends anything on it. A separate process, not ``fork``: usd-core's
thread pools do not survive a fork. Smaller text layers are not guarded: at the quadratic rate above
one under 64 KB costs at most a few hundred MB and a second or two. Not guarded: text layers reached
only through references or payloads (found only by parsing their referrer), and crate (.usdc)
layers, whose reader is lazy and checks sizes against the file.
"""
from __future__ import annotations

import os
import subprocess
import sys

from hairusd.errors import InputError

GUARD_MIN_BYTES = 64 * 1024
GUARD_SECONDS = 120.0
_MIN_BUDGET = 1 << 30  # bytes of address space a guarded parse may add, at least


def budget(size: int) -> int:
    """Address space a text layer of ``size`` bytes may take to parse: 1 GiB, or 32 x its size."""
    return max(_MIN_BUDGET, 32 * int(size))


# the child: import pxr, then cap the address space at what it has plus the budget, then parse
_CHILD = r"""
import resource, sys
from pxr import Sdf
with open("/proc/self/statm") as f:
    used = int(f.read().split()[0]) * resource.getpagesize()
limit = used + int(sys.argv[2])
resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
try:
    layer = Sdf.Layer.OpenAsAnonymous(sys.argv[1])
except MemoryError:
    sys.exit(3)
except Exception:
    sys.exit(0)  # a parse error: the parent's own open reports it, in one line
sys.exit(0)
"""


# one usd-core worker thread and two malloc arenas in the child: threads' stacks and per-thread arenas
# (64 MB of address space each) would otherwise make the limit depend on the machine's core count
_CHILD_ENV = {**os.environ, "PXR_WORK_THREAD_LIMIT": "1", "MALLOC_ARENA_MAX": "2"}


def _text_layers(root: str) -> list[str]:
    """The text layers of the root's sublayer tree (the root first), from their headers only."""
    from pxr import Sdf

    seen, todo, text = set(), [root], []
    while todo:
        path = todo.pop()
        if path in seen or not os.path.isfile(path):
            continue
        seen.add(path)
        try:
            head = Sdf.Layer.OpenAsAnonymous(path, True)  # metadataOnly: the header, not the body
        except Exception:
            continue  # unreadable: the stage open reports it
        if head is None:
            continue
        if head.GetFileFormat().formatId == "usda":
            text.append(path)
        for sub in head.subLayerPaths:  # (relative to this file: the anonymous layer has no location)
            todo.append(sub if os.path.isabs(sub) else os.path.normpath(os.path.join(os.path.dirname(path), sub)))
    return text


def guard_text_layers(root: str) -> None:
    """Raise InputError (one line) if a large text layer of the stage cannot be parsed within its budget."""
    for path in _text_layers(os.path.abspath(root)):
        size = os.path.getsize(path)
        if size < GUARD_MIN_BYTES:
            continue
        limit = budget(size)
        try:
            done = subprocess.run([sys.executable, "-c", _CHILD, path, str(limit)], stdin=subprocess.DEVNULL,
                                  stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, timeout=GUARD_SECONDS,
                                  env=_CHILD_ENV)
        except subprocess.TimeoutExpired:
            raise InputError(f"{path}: parsing this text layer took over {GUARD_SECONDS:g} s; "
                             "refused (a malformed or type-mismatched array?)") from None
        if done.returncode != 0:
            raise InputError(f"{path}: parsing this {size / 1024:.0f} KB text layer needs over "
                             f"{limit / (1 << 30):.1f} GB; refused (a malformed or type-mismatched array?)")
