"""Frame ranges and per-frame output names, as users type them on a farm.

Where it sits: the CLI parses ``--frames`` here, and the frame scheduler (hairusd.farm.schedule) names
each frame's outputs here.

- A range is ``A:B`` (every whole frame from A to B) or ``A:BxS`` (every S-th; S may be fractional,
  as in ``1:2x0.25`` for sub-frames).
- An output name carries its frame number by one of the conventions of the tools users come from:
  ``out.####.exr`` (one ``#`` per digit, as Nuke, Maya and RenderMan write it), ``out.%04d.exr``
  (printf, as ffmpeg and Nuke), ``out.$F4.exr`` / ``out.$F.exr`` (Houdini). A name with none of them
  gets ``.####`` before its extension when several frames are rendered.
- A fractional frame keeps three decimals after the padded integer part: ``out.0001.250.exr``.
"""
from __future__ import annotations

import math
import os
import re

from hairusd.errors import InputError

_RANGE = re.compile(r"^\s*(-?\d+(?:\.\d*)?)\s*:\s*(-?\d+(?:\.\d*)?)\s*(?:[xX]\s*(\d+(?:\.\d*)?))?\s*$")
_HASHES = re.compile(r"#+")
_PRINTF = re.compile(r"%(0?)(\d*)d")
_HOUDINI = re.compile(r"\$F(\d?)")
DEFAULT_PADDING = 4
MAX_FRAMES = 1_000_000  # a range longer than this is a typo, not a shot


def parse_frame_range(text: str) -> tuple[float, float, float]:
    """``A:B`` or ``A:BxS`` -> (start, end, step); InputError with one line when it is neither."""
    match = _RANGE.match(str(text))
    if not match:
        raise InputError(f"--frames {text}: expected A:B or A:BxSTEP (e.g. 1:24 or 1:24x2)")
    start, end = float(match.group(1)), float(match.group(2))
    step = float(match.group(3)) if match.group(3) else 1.0
    if not step > 0:
        raise InputError(f"--frames {text}: the step must be positive")
    if end < start:
        raise InputError(f"--frames {text}: the end is before the start")
    if (end - start) / step + 1 > MAX_FRAMES:
        raise InputError(f"--frames {text}: more than {MAX_FRAMES:,} frames")
    return start, end, step


def frames_in_range(start: float, end: float, step: float = 1.0) -> list[float]:
    """Every frame start + k * step up to end (inclusive, to a millionth of a step)."""
    count = int(math.floor((end - start) / step + 1e-6)) + 1
    return [round(start + k * step, 9) for k in range(max(count, 0))]


def has_frame_token(name: str) -> bool:
    base = os.path.basename(name)
    return bool(_HASHES.search(base) or _PRINTF.search(base) or _HOUDINI.search(base))


def frame_number(frame: float, padding: int) -> str:
    """The frame as its name shows it: zero-padded integer, three decimals for a fractional frame."""
    whole = math.floor(frame)
    digits = f"{int(abs(whole)):0{padding}d}"
    text = f"-{digits}" if whole < 0 else digits
    if frame != whole:
        text += f".{int(round((frame - whole) * 1000)):03d}"
    return text


def frame_output(name: str, frame: float, many: bool) -> str:
    """The output path of one frame: the name's frame token replaced by the frame, or (for several
    frames and a name without a token) ``.####`` inserted before the extension."""
    directory, base = os.path.split(name)
    if _HASHES.search(base):
        base = _HASHES.sub(lambda m: frame_number(frame, len(m.group(0))), base, count=1)
    elif _PRINTF.search(base):
        base = _PRINTF.sub(lambda m: frame_number(frame, int(m.group(2) or 0) if m.group(1) or m.group(2)
                                                  else 0), base, count=1)
    elif _HOUDINI.search(base):
        base = _HOUDINI.sub(lambda m: frame_number(frame, int(m.group(1) or 0)), base, count=1)
    elif many:
        stem, ext = os.path.splitext(base)
        base = f"{stem}.{frame_number(frame, DEFAULT_PADDING)}{ext}"
    return os.path.join(directory, base)
