"""One module per CLI command that is more than a few lines: each exposes run(args)."""
from __future__ import annotations

import sys

from hairusd.errors import InputError


class _NoBar:
    """What progress_bar gives where nothing is drawn: every call a no-op."""

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False

    def update(self, n: int = 1) -> None:
        pass

    def set_postfix_str(self, text: str = "") -> None:
        pass


def progress_bar(total: int, desc: str, unit: str, stream=None):
    """A tqdm progress bar on stderr where it is a terminal; elsewhere (logs, farm jobs, pipes) a no-op
    bar, and tqdm is not even imported (35 ms of the render command's start-up)."""
    stream = sys.stderr if stream is None else stream
    if not (hasattr(stream, "isatty") and stream.isatty()):
        return _NoBar()
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit=unit, leave=False, file=stream)


def frame_list(frames: tuple[float, float] | None, single: float | None = None) -> list[float | None]:
    """The time codes a command works on: every whole frame of --frames A:B, else the one given."""
    if not frames:
        return [single]
    a, b = frames
    if b < a:
        raise InputError(f"--frames {a:g}:{b:g}: the end is before the start")
    return [float(f) for f in range(int(a), int(b) + 1)]
