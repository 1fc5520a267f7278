"""Number formatting for the benchmark's tables."""
from __future__ import annotations


def fmt(v, spec=".2f", none="–"):
    return none if v is None else format(v, spec)


def si(v: float) -> str:
    """3 significant digits with a k/M/G suffix."""
    for unit, scale in (("G", 1e9), ("M", 1e6), ("k", 1e3)):
        if abs(v) >= scale:
            return f"{v / scale:.3g}{unit}"
    return f"{v:.3g}"


def hairs_label(n: int) -> str:
    return f"{n // 1_000_000}M" if n % 1_000_000 == 0 else f"{n // 1000}k" if n % 1000 == 0 else str(n)


def err(e: dict | None, key: str, spec: str) -> str:
    """One value of an error record (bench.metrics.image_errors), or a dash."""
    return "–" if not e or e.get(key) is None else format(e[key], spec)
