"""Cem Yuksel's ``.hair`` reader (cyHairFile; little-endian binary).

A 128-byte header::

    char signature[4] = "HAIR"; uint32 hair_count, point_count, arrays;
    uint32 d_segments; float d_thickness, d_transparency, d_color[3]; char info[88];

``arrays`` bit flags: 1 segments, 2 points, 4 thickness, 8 transparency, 16 colours. Then, in that
order and only where the flag is set: uint16 segments[hair_count] (points per strand = segments + 1;
every strand has d_segments when absent), float points[3 * point_count], thickness[point_count],
transparency[point_count], colours[3 * point_count]. Absent per-point arrays take the header's
default.

Interpretation (said in the output's doc): thickness is the strand's diameter in scene units (what
cyHair's viewer draws and what renderers fed from .hair files use as the width); the public models
are Z up in centimetre-sized units, so Z up and centimetres are assumed. Colours become vertex
``displayColor``, transparency becomes ``displayOpacity`` = 1 - transparency. The format has no
texture coordinates: ``st`` is the root's planar projection across the up axis.
"""
from __future__ import annotations

import numpy as np

from hairusd.convert import HairData, derived_root_uv, require

SIGNATURE = b"HAIR"
HEADER = 128
SEGMENTS, POINTS, THICKNESS, TRANSPARENCY, COLORS = 1, 2, 4, 8, 16
_KNOWN = SEGMENTS | POINTS | THICKNESS | TRANSPARENCY | COLORS
_HEADER_DTYPE = np.dtype([
    ("signature", "S4"), ("hair_count", "<u4"), ("point_count", "<u4"), ("arrays", "<u4"),
    ("d_segments", "<u4"), ("d_thickness", "<f4"), ("d_transparency", "<f4"), ("d_color", "<f4", (3,)),
    ("info", "S88"),
])
assert _HEADER_DTYPE.itemsize == HEADER


def parse(data: bytes, path: str, *, root_width: float | None = None, tip_ratio: float | None = None,
          meters_per_unit: float | None = None, up_axis: str | None = None) -> HairData:
    require(len(data) >= HEADER, path, f"truncated: a .hair header is {HEADER} bytes, the file has {len(data)}")
    h = np.frombuffer(data, _HEADER_DTYPE, count=1)[0]
    require(bytes(h["signature"]) == SIGNATURE, path,
            f"not a cyHair .hair file: the signature is {bytes(data[:4])!r}, not b'HAIR'")
    hairs, npts, flags = int(h["hair_count"]), int(h["point_count"]), int(h["arrays"])
    require(flags & ~_KNOWN == 0, path, f"corrupt header: unknown array flags 0x{flags & ~_KNOWN:x} (arrays = 0x{flags:x})")
    require(flags & POINTS, path, f"the file has no point array (arrays = 0x{flags:x})")
    require(hairs > 0, path, "the header says the file has no hairs")
    require(npts > 0, path, "the header says the file has no points")

    layout = []  # (name, flag, count, item bytes, components, dtype)
    for name, flag, count, item, comp, dtype in (
            ("segment counts", SEGMENTS, hairs, 2, 1, "<u2"), ("points", POINTS, npts, 12, 3, "<f4"),
            ("thicknesses", THICKNESS, npts, 4, 1, "<f4"), ("transparencies", TRANSPARENCY, npts, 4, 1, "<f4"),
            ("colours", COLORS, npts, 12, 3, "<f4")):
        if flags & flag:
            layout.append((name, count, item, comp, dtype))
    expected = HEADER + sum(count * item for _, count, item, _, _ in layout)
    arrays, offset = {}, HEADER
    for name, count, item, comp, dtype in layout:
        end = offset + count * item
        require(end <= len(data), path,
                f"truncated: the header says {hairs} hairs and {npts} points ({expected} bytes in all), "
                f"but the file has {len(data)} bytes and ends inside the {name} (bytes {offset}..{end})")
        a = np.frombuffer(data, dtype, count=count * comp, offset=offset)
        arrays[name] = a.reshape(count, comp) if comp > 1 else a
        offset = end
    warnings = []
    if len(data) > expected:
        warnings.append(f"{path}: {len(data) - expected} bytes after the last array that the header does "
                        "not account for; ignored")

    if "segment counts" in arrays:
        counts = arrays["segment counts"].astype(np.int64) + 1
        total = int(counts.sum())
        require(total == npts, path, f"corrupt data: the segment counts add up to {total} points, "
                f"but the header says {npts}")
    else:
        seg = int(h["d_segments"])
        require(hairs * (seg + 1) == npts, path, f"corrupt header: {hairs} hairs x ({seg} default segments + 1) "
                f"= {hairs * (seg + 1)} points, but the header says {npts}")
        counts = np.full(hairs, seg + 1, np.int64)
    points = np.require(arrays["points"], np.float32, "CA")
    bad = ~np.isfinite(points).all(axis=1)
    require(not bad.any(), path, f"corrupt data: {int(bad.sum())} of {npts} points are NaN or inf")

    if "thicknesses" in arrays:
        widths = np.array(arrays["thicknesses"], np.float32)
    else:
        widths = np.full(npts, float(h["d_thickness"]), np.float32)
    require(np.isfinite(widths).all() and (widths >= 0).all(), path,
            "corrupt data: thicknesses that are negative, NaN or inf")
    if root_width is not None:
        widths = np.full(npts, float(root_width), np.float32)
    if tip_ratio is not None:
        starts = np.repeat(np.cumsum(counts) - counts, counts)
        t = (np.arange(npts) - starts) / np.repeat(np.maximum(counts - 1, 1), counts)
        widths = (widths * (1.0 + (float(tip_ratio) - 1.0) * t)).astype(np.float32)

    d_color = np.asarray(h["d_color"], np.float32).reshape(1, 3)
    color = np.array(arrays["colours"], np.float32) if "colours" in arrays else d_color
    transparency = arrays["transparencies"] if "transparencies" in arrays else \
        np.array([h["d_transparency"]], np.float32)
    require(np.isfinite(color).all() and np.isfinite(transparency).all(), path,
            "corrupt data: colours or transparencies that are NaN or inf")
    opacity = np.ascontiguousarray(np.clip(1.0 - transparency.astype(np.float32), 0.0, 1.0), np.float32)
    if opacity.size > 1 and np.all(opacity == 1.0):
        opacity = opacity[:1]

    short = counts < 2
    if short.any():  # a one-point strand is no curve: drop it, keep the rest
        keep = np.repeat(~short, counts)
        warnings.append(f"{path}: {int(short.sum())} hair(s) with a single point (0 segments) dropped")
        points, widths = points[keep], widths[keep]
        if color.shape[0] > 1:
            color = color[keep]
        if opacity.shape[0] > 1:
            opacity = opacity[keep]
        counts = counts[~short]
        require(counts.size > 0, path, "every hair has a single point: nothing to convert")
    counts = counts.astype(np.int32)
    up = (up_axis or "Z").upper()
    info = bytes(h["info"]).split(b"\0", 1)[0].decode("latin-1").strip()
    notes = [
        f"cyHair .hair: {hairs} hairs, {npts} points"
        + (f" ({info})" if info else ""),
        "widths: " + (f"{root_width:g} (given)" if root_width is not None else
                      "the file's thickness, read as the strand diameter in scene units")
        + (f", tapering linearly to {tip_ratio:g} x at the tip" if tip_ratio is not None else ""),
        "units: " + (f"metersPerUnit {meters_per_unit:g} (given)" if meters_per_unit is not None else
                     "centimetres assumed") + f", upAxis {up}" + (" (given)" if up_axis else " assumed"),
        "st: .hair has no texture coordinates; st is the root's planar projection across the up axis, "
        "normalised to the roots' bounds",
    ]
    return HairData(points=points, counts=counts, widths=widths,
                    root_uv=derived_root_uv(points, counts, up), source=path, format="cyHair",
                    up_axis=up, meters_per_unit=0.01 if meters_per_unit is None else float(meters_per_unit),
                    display_color=np.require(color, np.float32, "CA"), display_opacity=opacity,
                    root_uv_derived=True, notes=notes, warnings=warnings,
                    metadata={"hairCount": hairs, "pointCount": npts, "arrays": flags,
                              **({"info": info} if info else {})})


def write(path: str, points: np.ndarray, counts: np.ndarray, *, thickness=None, transparency=None, colors=None,
          d_segments: int = 0, d_thickness: float = 1.0, d_transparency: float = 0.0,
          d_color=(1.0, 1.0, 1.0), info: str = "", segments: bool = True) -> None:
    """Write a .hair file (for tests and tools; same layout as cyHairFile::SaveToFile)."""
    points = np.ascontiguousarray(points, "<f4").reshape(-1, 3)
    counts = np.asarray(counts, np.int64)
    flags = POINTS | (SEGMENTS if segments else 0)
    parts = []
    if segments:
        parts.append(np.asarray(counts - 1, "<u2").tobytes())
    parts.append(points.tobytes())
    for flag, arr in ((THICKNESS, thickness), (TRANSPARENCY, transparency), (COLORS, colors)):
        if arr is not None:
            flags |= flag
            parts.append(np.ascontiguousarray(arr, "<f4").tobytes())
    h = np.zeros(1, _HEADER_DTYPE)
    h["signature"], h["hair_count"], h["point_count"], h["arrays"] = SIGNATURE, len(counts), len(points), flags
    h["d_segments"], h["d_thickness"], h["d_transparency"] = d_segments, d_thickness, d_transparency
    h["d_color"], h["info"] = d_color, info.encode("latin-1")[:88]
    with open(path, "wb") as f:
        f.write(h.tobytes())
        for part in parts:
            f.write(part)
