"""Hair file converters: TressFX ``.tfx`` (3.0, 4.0) and Cem Yuksel's ``.hair`` to clean BasisCurves.

Each reader parses a whole file with ``np.frombuffer`` (no per-strand Python loop), checks every
count and offset of its header against the file size before trusting it, and returns a
:class:`HairData`; ``usd_writer.write_hair_stage`` writes it atomically. A malformed file raises
``InputError`` with one line naming the file and what is wrong.
"""
from __future__ import annotations

import os
from dataclasses import dataclass, field

import numpy as np

from hairusd.errors import InputError


@dataclass
class HairData:
    """Strands in one file, as arrays (scene units of the file)."""

    points: np.ndarray  # (N, 3) float32
    counts: np.ndarray  # (C,) int32 points per strand
    widths: np.ndarray  # (N,) float32 diameters, vertex
    root_uv: np.ndarray  # (C, 2) float32, per strand
    source: str  # the input file
    format: str  # "TressFX 3.0" | "TressFX 4.0" | "cyHair"
    up_axis: str = "Y"
    meters_per_unit: float = 0.01
    display_color: np.ndarray | None = None  # (N, 3) float32 vertex colours
    display_opacity: np.ndarray | None = None  # (N,) float32
    root_uv_derived: bool = False  # True when the file has no uv and st is a planar projection of the roots
    notes: list[str] = field(default_factory=list)  # how the data was interpreted (units, widths), for the doc
    warnings: list[str] = field(default_factory=list)  # oddities that did not stop the conversion
    metadata: dict = field(default_factory=dict)  # header fields worth keeping (customData)

    @property
    def curve_count(self) -> int:
        return int(self.counts.shape[0])

    @property
    def point_count(self) -> int:
        return int(self.points.shape[0])


def derived_root_uv(points: np.ndarray, counts: np.ndarray, up_axis: str) -> np.ndarray:
    """Per-strand (u, v) when a file has none: the root's planar projection onto the plane
    across the up axis, normalised to the roots' bounding box (so texture maps at the root
    still vary across the groom)."""
    starts = np.zeros(len(counts), np.int64)
    np.cumsum(counts[:-1], out=starts[1:])
    roots = points[starts].astype(np.float64)
    axes = (0, 1) if up_axis == "Z" else (0, 2)  # across the up axis: x/y for Z up, x/z for Y up
    plane = roots[:, axes]
    lo, hi = plane.min(axis=0), plane.max(axis=0)
    span = np.where(hi > lo, hi - lo, 1.0)
    return np.ascontiguousarray((plane - lo) / span, np.float32)


def require(ok: bool, path: str, problem: str) -> None:
    if not ok:
        raise InputError(f"{path}: {problem}")


def read_bytes(path: str | os.PathLike) -> bytes:
    path = os.fspath(path)
    if not os.path.exists(path):
        raise InputError(f"{path}: no such file")
    if os.path.isdir(path):
        raise InputError(f"{path}: is a directory, not a hair file")
    try:
        with open(path, "rb") as f:
            return f.read()
    except OSError as exc:
        raise InputError(f"{path}: cannot read: {exc.strerror}") from None


HAIR_FILE_SUFFIXES = (".tfx", ".hair")


def read_hair_file(path: str | os.PathLike, **options) -> HairData:
    """Read a .tfx or .hair file by its suffix (or, failing that, its signature)."""
    from hairusd.convert import cyhair, tressfx

    path = os.fspath(path)
    suffix = os.path.splitext(path)[1].lower()
    data = read_bytes(path)
    if suffix == ".hair" or (suffix not in HAIR_FILE_SUFFIXES and data[:4] == cyhair.SIGNATURE):
        return cyhair.parse(data, path, **options)
    if suffix == ".tfx":
        return tressfx.parse(data, path, **options)
    raise InputError(f"{path}: unknown hair file type '{suffix}' (expected .tfx, .hair or a USD stage)")
