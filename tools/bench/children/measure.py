"""What every measured child program reports: its peak RSS and its timed work, as one JSON line.

ru_maxrss includes the interpreter and the imported libraries (``import_rss_mb`` is that baseline); on
Linux it also starts from the spawning process's RSS, which is why the benchmark's parent stays small.
"""
from __future__ import annotations

import json
import resource


def rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # KiB on Linux


def hwm_mb() -> float | None:
    """The same from /proc (this address space only), as a cross-check."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return None


def emit(wall: float, import_rss: float, extra: dict) -> None:
    """The child's record, the last line of its stdout (the harness reads that line)."""
    print(json.dumps({"wall_s": wall, "peak_rss_mb": rss_mb(), "vm_hwm_mb": hwm_mb(), "import_rss_mb": import_rss,
                      **extra}))
