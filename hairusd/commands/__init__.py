"""One module per CLI command that is more than a few lines: each exposes run(args)."""
from __future__ import annotations

from hairusd.errors import InputError


def frame_list(frames: tuple[float, float] | None, single: float | None = None) -> list[float | None]:
    """The time codes a command works on: every whole frame of --frames A:B, else the one given."""
    if not frames:
        return [single]
    a, b = frames
    if b < a:
        raise InputError(f"--frames {a:g}:{b:g}: the end is before the start")
    return [float(f) for f in range(int(a), int(b) + 1)]
