"""TressFX ``.tfx`` reader, versions 3.0 and 4.0 (AMD GPUOpen TressFX; little-endian binary).

3.0 (``TressFXFileFormat.h``), a 296-byte header::

    float version; uint numGuideHairStrands, numVerticesPerStrand, numFollowHairsPerGuideHair,
    bothEndsImmovable; uint reserved1[31];
    uint verticesOffset (float3 per vertex), perStrandThicknessOffset (float per strand),
         perStrandTexCoordOffset (float2 per strand), perVertexColorOffset (float4 per vertex),
         guideHairStrandOffset (uint per strand), perVertexTexCoordOffset (float2 per vertex);
    uint reserved2[32];

4.0 (``TressFXAsset.h``, ``TressFXTFXFileHeader``), a 160-byte header::

    float version; uint numHairStrands, numVerticesPerStrand;
    uint offsetVertexPosition (float4 per vertex), offsetStrandUV (float2 per strand),
         offsetVertexUV (float2 per vertex), offsetStrandThickness (float per strand),
         offsetVertexColor (float4 per vertex);
    uint reserved[32];

Offsets are bytes from the start of the file; 0 means "absent" (positions are required). Every
strand has the same power-of-two vertex count. Only the guide strands in the file are converted:
TressFX generates follow hairs procedurally at load time.

Interpretation (said in the output's doc): TressFX assets are authored in Maya's default units,
centimetres, Y up. A .tfx holds no absolute thickness: TressFX draws a strand with its global fiber
radius (TressFX 4.x default 0.0021 scene units) times the strand's thickness coefficient when the
file has one, thinning linearly to ``fiber ratio`` (default 0.463) at the tip with "thin tip" on.
So width (a diameter) = ``root_width`` (default 2 x 0.0021) x thickness x lerp(1, tip_ratio, t).
"""
from __future__ import annotations

import numpy as np

from hairusd.convert import HairData, derived_root_uv, require

FIBER_RADIUS = 0.0021  # TressFX 4.x TressFXRenderingSettings::m_FiberRadius
FIBER_RATIO = 0.463  # TressFX 4.x m_FiberRatio: tip width / root width with thin tip on
DEFAULT_ROOT_WIDTH = 2.0 * FIBER_RADIUS

_V3_HEADER = 296
_V4_HEADER = 160


def _array(data: bytes, path: str, what: str, offset: int, count: int, item: int, components: int,
           dtype: str, header: int, ranges: list, count_text: str = "") -> np.ndarray | None:
    """The array at `offset` (None when the offset is 0), after checking it lies inside the file."""
    if offset == 0:
        return None
    size = count * item
    require(offset >= header, path, f"corrupt header: the {what} offset {offset} points into the "
            f"{header}-byte header")
    end = offset + size
    require(end <= len(data), path, f"truncated: the {what} ({count_text or count} x {item} bytes at offset "
            f"{offset}) end at byte {end}, but the file has {len(data)} bytes")
    for other, lo, hi in ranges:
        require(end <= lo or offset >= hi, path, f"corrupt header: the {what} (bytes {offset}..{end}) "
                f"overlap the {other} (bytes {lo}..{hi})")
    ranges.append((what, offset, end))
    arr = np.frombuffer(data, dtype, count=count * components, offset=offset)
    return arr.reshape(count, components) if components > 1 else arr


def parse(data: bytes, path: str, *, root_width: float | None = None, tip_ratio: float | None = None,
          meters_per_unit: float | None = None, up_axis: str | None = None) -> HairData:
    require(len(data) >= 12, path, f"not a TressFX file: only {len(data)} bytes")
    version = float(np.frombuffer(data, "<f4", count=1)[0])
    require(np.isfinite(version) and 3.0 <= version < 5.0, path,
            f"not a TressFX 3.0/4.0 file: the version field reads {version:g}")
    v4 = version >= 4.0
    header = _V4_HEADER if v4 else _V3_HEADER
    fmt = f"TressFX {'4' if v4 else '3'}.{int(round((version % 1) * 10))}"
    require(len(data) >= header, path, f"truncated: a {fmt} header is {header} bytes, the file has {len(data)}")
    h = np.frombuffer(data, "<u4", count=header // 4).astype(np.int64)
    strands, verts = int(h[1]), int(h[2])
    require(strands > 0, path, f"{fmt} header says the file has no strands")
    require(2 <= verts <= 64 and verts & (verts - 1) == 0, path,
            f"corrupt header: {verts} vertices per strand (TressFX needs a power of two from 2 to 64)")
    n = strands * verts
    ranges: list = []
    meta = {"tressfxVersion": version, "strands": strands, "verticesPerStrand": verts}

    def arr(what, offset, count, item, components, dtype="<f4"):
        text = f"{strands} strands x {verts} vertices" if count == n else f"{strands} strands"
        return _array(data, path, what, int(offset), count, item, components, dtype, header, ranges, text)

    if v4:
        require(h[3] != 0, path, "corrupt header: no vertex position offset")
        pos = arr("vertex positions", h[3], n, 16, 4)
        strand_uv = arr("strand uvs", h[4], strands, 8, 2)
        vertex_uv = arr("vertex uvs", h[5], n, 8, 2)
        thickness = arr("strand thicknesses", h[6], strands, 4, 1)
        color = arr("vertex colours", h[7], n, 16, 4)
        pos = pos[:, :3]
    else:
        follow, both_fixed = int(h[3]), int(h[4])
        meta.update(numFollowHairsPerGuideHair=follow, bothEndsImmovable=bool(both_fixed))
        require(h[36] != 0, path, "corrupt header: no vertex offset")
        pos = arr("vertices", h[36], n, 12, 3)
        thickness = arr("strand thicknesses", h[37], strands, 4, 1)
        strand_uv = arr("strand texcoords", h[38], strands, 8, 2)
        color = arr("vertex colours", h[39], n, 16, 4)
        arr("guide strand table", h[40], strands, 4, 1, "<u4")
        vertex_uv = arr("vertex texcoords", h[41], n, 8, 2)

    points = np.require(pos, np.float32, "CA")
    bad = ~np.isfinite(points).all(axis=1)
    require(not bad.any(), path, f"corrupt data: {int(bad.sum())} of {n} vertex positions are NaN or inf")
    counts = np.full(strands, verts, np.int32)
    up = (up_axis or "Y").upper()

    width = DEFAULT_ROOT_WIDTH if root_width is None else float(root_width)
    ratio = FIBER_RATIO if tip_ratio is None else float(tip_ratio)
    per_strand = np.full(strands, width, np.float32)
    if thickness is not None:
        require(np.isfinite(thickness).all() and (thickness >= 0).all(), path,
                "corrupt data: strand thicknesses that are negative, NaN or inf")
        per_strand = per_strand * thickness.astype(np.float32)
    taper = 1.0 + (ratio - 1.0) * np.linspace(0.0, 1.0, verts, dtype=np.float32)
    widths = np.require(np.outer(per_strand, taper).reshape(n), np.float32, "CA")

    derived = False
    if strand_uv is not None:
        uv = strand_uv
    elif vertex_uv is not None:
        uv = vertex_uv[::verts]  # the root vertex's uv
    else:
        uv = None
    if uv is not None:
        require(np.isfinite(uv).all(), path, "corrupt data: texture coordinates that are NaN or inf")
        root_uv = np.require(uv, np.float32, "CA")
    else:
        root_uv, derived = derived_root_uv(points, counts, up), True

    display_color = display_opacity = None
    if color is not None:
        require(np.isfinite(color).all(), path, "corrupt data: vertex colours that are NaN or inf")
        display_color = np.require(color[:, :3], np.float32, "CA")
        if not np.all(color[:, 3] == 1.0):
            display_opacity = np.require(np.clip(color[:, 3], 0.0, 1.0), np.float32, "CA")

    notes = [
        f"{fmt}: {strands} guide strands x {verts} vertices (follow hairs are generated by TressFX "
        "at load time and are not in the file)",
        f"widths: root width {width:g} (2 x TressFX fiber radius) x strand thickness"
        f"{' (in the file)' if thickness is not None else ' (none in the file: 1)'}, tapering linearly to "
        f"{ratio:g} x at the tip",
        "units: " + (f"metersPerUnit {meters_per_unit:g} (given)" if meters_per_unit is not None else
                     "centimetres assumed (TressFX assets are authored in Maya's default units)")
        + f", upAxis {up}" + (" (given)" if up_axis else " assumed (TressFX is Y up)"),
    ]
    if derived:
        notes.append("st: the file has no texture coordinates; st is the root's planar projection "
                     "across the up axis, normalised to the roots' bounds")
    return HairData(points=points, counts=counts, widths=widths, root_uv=root_uv, source=path, format=fmt,
                    up_axis=up, meters_per_unit=0.01 if meters_per_unit is None else float(meters_per_unit),
                    display_color=display_color, display_opacity=display_opacity, root_uv_derived=derived,
                    notes=notes, metadata=meta)
