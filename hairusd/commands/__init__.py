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


def frame_list(frames: tuple[float, ...] | None, single: float | None = None) -> list[float | None]:
    """The time codes a command works on: the frames of --frames A:B[xSTEP], else the one given."""
    if not frames:
        return [single]
    from hairusd.farm.frames import frames_in_range

    start, end = frames[0], frames[1]
    if end < start:
        raise InputError(f"--frames {start:g}:{end:g}: the end is before the start")
    return frames_in_range(start, end, frames[2] if len(frames) > 2 else 1.0)
