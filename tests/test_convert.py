"""`hairusd convert`: TressFX .tfx (3.0, 4.0) and cyHair .hair to clean BasisCurves.

Real data: ``tests/data/tressfx/ponytail_{back,tail}_v3.tfx`` from GPUOpen-Effects/TressFX
(``amd_tressfx_viewer/media/ponytail/``, MIT licence): TressFX 3.0, 517 and 474 strands x 16
points. TressFX 4.0 and .hair files are written by the tests (``tfx_v4`` below, ``cyhair.write``),
including truncated and corrupted ones: each must fail with exit 2, one line naming the file and
what is wrong, and leave no output file (an existing one untouched).
"""
from __future__ import annotations

import json
import struct
import time

import numpy as np
import pytest
from pxr import Sdf, Usd, UsdGeom, Vt

import hairusd  # noqa: F401
from hairusd import tokens
from hairusd.convert import cyhair, tressfx
from hairusd.errors import Diagnostics
from hairusd.scene.pipeline import build_scene
from hairusd.validation import validate_stage

from helpers import run_here


TFX_FILES = {"ponytail_back_v3.tfx": 517, "ponytail_tail_v3.tfx": 474}


def error_line(err: str) -> str:
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, err
    assert lines[0].startswith("hairusd: error: "), err
    return lines[0]


def tfx_v4(points, *, strand_uv=None, vertex_uv=None, thickness=None, color=None, version=4.0) -> bytes:
    """A TressFX 4.0 file (TressFXTFXFileHeader: 160 bytes, float4 positions at 160)."""
    points = np.asarray(points, np.float32)
    strands, verts = points.shape[:2]
    body, offsets, at = [], [0] * 5, 160
    pos4 = np.concatenate([points, np.ones((strands, verts, 1), np.float32)], axis=2)
    for slot, arr in enumerate((pos4, strand_uv, vertex_uv, thickness, color)):
        if arr is None:
            continue
        raw = np.ascontiguousarray(arr, "<f4").tobytes()
        offsets[slot] = at
        body.append(raw)
        at += len(raw)
    header = struct.pack("<f7I", version, strands, verts, *offsets) + b"\0" * 128
    assert len(header) == 160
    return header + b"".join(body)


def tfx_v3_points(path) -> np.ndarray:
    raw = path.read_bytes()
    strands, verts = struct.unpack_from("<2I", raw, 4)
    return np.frombuffer(raw, "<f4", count=strands * verts * 3, offset=296).reshape(strands, verts, 3)


def strands(n=30, verts=8, seed=0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    roots = rng.uniform(-5, 5, (n, 3)).astype(np.float32)
    t = np.linspace(0, 1, verts, dtype=np.float32)
    return roots[:, None, :] + t[None, :, None] * np.array([0.5, -8.0, 1.0], np.float32) \
        + rng.normal(0, 0.05, (n, verts, 3)).astype(np.float32)


def read_curves(path) -> tuple[Usd.Stage, UsdGeom.BasisCurves]:
    stage = Usd.Stage.Open(str(path))
    prims = [p for p in stage.Traverse() if p.IsA(UsdGeom.BasisCurves)]
    assert len(prims) == 1
    return stage, UsdGeom.BasisCurves(prims[0])


def assert_clean(path, curves_expected: int, points_expected: int, up_axis: str, mpu: float):
    """Everything 'clean BasisCurves' promises, and hairusd's own readers agree."""
    stage, curves = read_curves(path)
    layer = stage.GetRootLayer()
    assert layer.pseudoRoot.HasInfo("metersPerUnit") and layer.pseudoRoot.HasInfo("upAxis")
    assert UsdGeom.GetStageMetersPerUnit(stage) == pytest.approx(mpu)
    assert UsdGeom.GetStageUpAxis(stage) == up_axis
    assert stage.GetDefaultPrim() and curves.GetPrim().GetPath().HasPrefix(stage.GetDefaultPrim().GetPath())
    assert (curves.GetTypeAttr().Get(), curves.GetBasisAttr().Get(), curves.GetWrapAttr().Get()) == \
        ("cubic", "catmullRom", "pinned")
    for attr in (curves.GetTypeAttr(), curves.GetBasisAttr(), curves.GetWrapAttr()):
        assert attr.HasAuthoredValue()
    counts = np.asarray(curves.GetCurveVertexCountsAttr().Get())
    points = np.asarray(curves.GetPointsAttr().Get())
    widths = np.asarray(curves.GetWidthsAttr().Get())
    assert counts.size == curves_expected and points.shape == (points_expected, 3)
    assert curves.GetWidthsAttr().HasMetadata("interpolation") and curves.GetWidthsInterpolation() == "vertex"
    assert widths.shape == (points_expected,) and (widths > 0).all()
    st = UsdGeom.PrimvarsAPI(curves).GetPrimvar("st")
    assert st.GetTypeName() == Sdf.ValueTypeNames.TexCoord2fArray
    assert st.HasAuthoredInterpolation() and st.GetInterpolation() == "uniform"
    assert len(st.Get()) == curves_expected
    for pv in UsdGeom.PrimvarsAPI(curves).GetAuthoredPrimvars():
        assert pv.HasAuthoredInterpolation(), pv.GetName()
    extent = np.asarray(curves.GetExtentAttr().Get())
    expected = np.asarray(UsdGeom.Curves.ComputeExtent(curves.GetPointsAttr().Get(), curves.GetWidthsAttr().Get()))
    np.testing.assert_allclose(extent, expected, rtol=1e-6)
    assert curves.GetPrim().HasAPI(tokens.HAIR_API)
    # usd-core's segment counts as a peer oracle: pinned catmullRom has n - 1 segments
    segs = np.asarray(curves.ComputeSegmentCounts(Usd.TimeCode.Default()))
    np.testing.assert_array_equal(segs, counts - 1)
    report = validate_stage(stage)
    assert not report.findings, report.format()
    diag = Diagnostics(echo=False)
    hair = build_scene(stage, diagnostics=diag).hair_prims()
    assert not diag.lines and len(hair) == 1 and hair[0].root_uv.shape == (curves_expected, 2)
    return stage, curves


# ------------------------------------------------------------------------------------------------
# TressFX


@pytest.mark.parametrize("name", sorted(TFX_FILES))
def test_tressfx_v3_testdata(testdata, tmp_path, capsys, name):
    src = testdata / "tressfx" / name
    out = tmp_path / (src.stem + ".usda")
    rc, _, err = run_here(["convert", src, out, "--json-stats", tmp_path / "s.json"], capsys)
    assert rc == 0, err
    n = TFX_FILES[name]
    stage, curves = assert_clean(out, n, n * 16, "Y", 0.01)
    raw = tfx_v3_points(src)
    np.testing.assert_array_equal(np.asarray(curves.GetPointsAttr().Get()), raw.reshape(-1, 3))
    np.testing.assert_array_equal(np.asarray(curves.GetCurveVertexCountsAttr().Get()), np.full(n, 16))
    widths = np.asarray(curves.GetWidthsAttr().Get()).reshape(n, 16)
    np.testing.assert_allclose(widths[:, 0], tressfx.DEFAULT_ROOT_WIDTH, rtol=1e-6)
    np.testing.assert_allclose(widths[:, -1], tressfx.DEFAULT_ROOT_WIDTH * tressfx.FIBER_RATIO, rtol=1e-5)
    stats = json.loads((tmp_path / "s.json").read_text())
    assert stats["format"] == "TressFX 3.0" and stats["curves"] == n and stats["points"] == n * 16
    assert "centimetres" in stage.GetRootLayer().documentation  # the unit assumption is said
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".hairusd-")] == []


def test_tressfx_v4_arrays(tmp_path, capsys):
    pts = strands(30, 8)
    uv = np.random.default_rng(1).uniform(0, 1, (30, 2)).astype(np.float32)
    thick = np.linspace(0.5, 1.5, 30, dtype=np.float32)
    color = np.random.default_rng(2).uniform(0, 1, (30 * 8, 4)).astype(np.float32)
    src = tmp_path / "v4.tfx"
    src.write_bytes(tfx_v4(pts, strand_uv=uv, thickness=thick, color=color))
    out = tmp_path / "v4.usdc"
    rc, _, err = run_here(["convert", src, out, "--width", "0.1", "--tip-ratio", "0.5"], capsys)
    assert rc == 0, err
    stage, curves = assert_clean(out, 30, 240, "Y", 0.01)
    np.testing.assert_array_equal(np.asarray(curves.GetPointsAttr().Get()), pts.reshape(-1, 3))
    api = UsdGeom.PrimvarsAPI(curves)
    np.testing.assert_array_equal(np.asarray(api.GetPrimvar("st").Get()), uv)
    taper = 1.0 - 0.5 * np.linspace(0, 1, 8)
    np.testing.assert_allclose(np.asarray(curves.GetWidthsAttr().Get()).reshape(30, 8),
                               0.1 * thick[:, None] * taper[None, :], rtol=1e-6)
    dc = api.GetPrimvar("displayColor")
    assert dc.GetInterpolation() == "vertex"
    np.testing.assert_array_equal(np.asarray(dc.Get()), color[:, :3])
    np.testing.assert_allclose(np.asarray(api.GetPrimvar("displayOpacity").Get()), color[:, 3])


def test_tressfx_v4_vertex_uv_and_units(tmp_path, capsys):
    pts = strands(10, 4)
    vuv = np.random.default_rng(4).uniform(0, 1, (40, 2)).astype(np.float32)
    src = tmp_path / "vuv.tfx"
    src.write_bytes(tfx_v4(pts, vertex_uv=vuv))
    out = tmp_path / "vuv.usda"
    rc, _, err = run_here(["convert", src, out, "--meters-per-unit", "1", "--up-axis", "z"], capsys)
    assert rc == 0, err
    stage, curves = assert_clean(out, 10, 40, "Z", 1.0)
    np.testing.assert_array_equal(np.asarray(UsdGeom.PrimvarsAPI(curves).GetPrimvar("st").Get()), vuv[::4])


def test_tressfx_v3_as_v4_same_geometry(testdata, tmp_path, capsys):
    src = testdata / "tressfx" / "ponytail_tail_v3.tfx"
    pts = tfx_v3_points(src)
    v4 = tmp_path / "tail_v4.tfx"
    v4.write_bytes(tfx_v4(pts))
    for f in (src, v4):
        assert run_here(["convert", f, tmp_path / (f.stem + ".usda")], capsys)[0] == 0
    stage_a, a = read_curves(tmp_path / "ponytail_tail_v3.usda")
    stage_b, b = read_curves(tmp_path / "tail_v4.usda")  # (the stages keep the prims valid)
    np.testing.assert_array_equal(np.asarray(a.GetPointsAttr().Get()), np.asarray(b.GetPointsAttr().Get()))
    np.testing.assert_array_equal(np.asarray(a.GetWidthsAttr().Get()), np.asarray(b.GetWidthsAttr().Get()))
    assert stage_a and stage_b


def _corrupt_v3(raw: bytes, word: int, value, fmt="<I") -> bytes:
    b = bytearray(raw)
    struct.pack_into(fmt, b, word * 4, value)
    return bytes(b)


def _v3_bad_cases(raw: bytes):
    n = len(raw)
    nan_points = bytearray(raw)
    struct.pack_into("<f", nan_points, 296 + 12 * 40, float("nan"))
    return {
        "empty": (b"", "not a TressFX file"),
        "header_cut": (raw[:100], "truncated"),
        "header_only": (raw[:296], "truncated"),
        "vertices_cut": (raw[:296 + 12 * 1000 + 5], "truncated"),
        "last_byte_missing": (raw[:n - 1], "truncated"),
        "version_nan": (_corrupt_v3(raw, 0, float("nan"), "<f"), "version"),
        "version_2": (_corrupt_v3(raw, 0, 2.0, "<f"), "version"),
        "zero_strands": (_corrupt_v3(raw, 1, 0), "no strands"),
        "huge_strands": (_corrupt_v3(raw, 1, 0xFFFFFFFF), "truncated"),
        "more_strands": (_corrupt_v3(raw, 1, 600), "truncated"),
        "verts_17": (_corrupt_v3(raw, 2, 17), "power of two"),
        "verts_0": (_corrupt_v3(raw, 2, 0), "power of two"),
        "vertex_offset_0": (_corrupt_v3(raw, 36, 0), "no vertex offset"),
        "vertex_offset_in_header": (_corrupt_v3(raw, 36, 100), "into the"),
        "vertex_offset_past_end": (_corrupt_v3(raw, 36, n - 8), "truncated"),
        "thickness_overlaps_vertices": (_corrupt_v3(raw, 37, 296), "overlap"),
        "texcoord_past_end": (_corrupt_v3(raw, 38, n + 4096), "truncated"),
        "nan_point": (bytes(nan_points), "NaN"),
    }


@pytest.mark.parametrize("case", sorted(_v3_bad_cases(b"\0" * 99560)))
def test_tressfx_malformed(testdata, tmp_path, capsys, case):
    raw = (testdata / "tressfx" / "ponytail_back_v3.tfx").read_bytes()
    data, fragment = _v3_bad_cases(raw)[case]
    src = tmp_path / f"{case}.tfx"
    src.write_bytes(data)
    out = tmp_path / "out.usda"
    rc, _, err = run_here(["convert", src, out], capsys)
    assert rc == 2, err
    line = error_line(err)
    assert str(src) in line and fragment in line, line
    assert not out.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == [src.name]  # no temporary left behind


def test_tressfx_v4_malformed(tmp_path, capsys):
    good = tfx_v4(strands(20, 8), strand_uv=np.zeros((20, 2)), thickness=np.full(20, -1.0))
    cases = {
        "neg_thickness": (good, "negative"),
        "v4_truncated": (good[:160 + 16 * 20 * 8 - 3], "truncated"),
        "v4_header_cut": (good[:150], "truncated"),
    }
    for name, (data, fragment) in cases.items():
        src = tmp_path / f"{name}.tfx"
        src.write_bytes(data)
        rc, _, err = run_here(["convert", src, tmp_path / "o.usda"], capsys)
        assert rc == 2 and fragment in error_line(err) and str(src) in err, (name, err)
        assert not (tmp_path / "o.usda").exists()


def test_failed_convert_leaves_existing_output_untouched(testdata, tmp_path, capsys):
    out = tmp_path / "keep.usda"
    out.write_text("#usda 1.0\n")
    src = tmp_path / "cut.tfx"
    src.write_bytes((testdata / "tressfx" / "ponytail_back_v3.tfx").read_bytes()[:5000])
    rc, _, err = run_here(["convert", src, out], capsys)
    assert rc == 2 and out.read_text() == "#usda 1.0\n"


def test_convert_usage_errors(tmp_path, capsys):
    src = tmp_path / "a.tfx"
    src.write_bytes(tfx_v4(strands(2, 4)))
    for args, fragment in (([src, tmp_path / "a.abc"], ".usda, .usdc or .usd"),
                           ([tmp_path / "missing.tfx", tmp_path / "o.usda"], "no such file"),
                           ([tmp_path / "x.obj", tmp_path / "o.usda"], "no such file"),
                           ([src, tmp_path / "nodir" / "o.usda"], "does not exist")):
        rc, _, err = run_here(["convert", *args], capsys)
        assert rc == 2 and fragment in error_line(err), err
    other = tmp_path / "x.obj"
    other.write_bytes(b"v 0 0 0\n")
    rc, _, err = run_here(["convert", other, tmp_path / "o.usda"], capsys)
    assert rc == 2 and "unknown hair file type" in error_line(err)


def test_tressfx_parse_is_vectorised(tmp_path):
    """200k strands x 16 points (3.2M points) parse and convert in seconds: no per-strand loop."""
    rng = np.random.default_rng(0)
    n = 200_000
    pts = (rng.standard_normal((n, 1, 3)) + np.linspace(0, 1, 16)[None, :, None]).astype(np.float32)
    src = tmp_path / "big.tfx"
    src.write_bytes(tfx_v4(pts, thickness=np.ones(n, np.float32)))
    t0 = time.perf_counter()
    hair = tressfx.parse(src.read_bytes(), str(src))
    parse_s = time.perf_counter() - t0
    assert hair.curve_count == n and hair.point_count == 16 * n
    assert parse_s < 2.0, parse_s
    from hairusd.convert.usd_writer import write_hair_stage
    t0 = time.perf_counter()
    write_hair_stage(hair, tmp_path / "big.usdc")
    assert time.perf_counter() - t0 < 20.0


# ------------------------------------------------------------------------------------------------
# cyHair .hair


def hair_file(path, n=25, seed=3, **kw):
    rng = np.random.default_rng(seed)
    counts = rng.integers(2, 12, n)
    total = int(counts.sum())
    starts = np.repeat(np.cumsum(counts) - counts, counts)
    t = (np.arange(total) - starts) / np.repeat(counts - 1, counts)
    roots = np.repeat(rng.uniform(-3, 3, (n, 3)), counts, axis=0)
    pts = (roots + t[:, None] * np.array([0.0, 0.0, 5.0])).astype(np.float32)
    arrays = dict(thickness=(0.2 * (1 - 0.5 * t)).astype(np.float32),
                  transparency=(0.3 * t).astype(np.float32),
                  colors=rng.uniform(0, 1, (total, 3)).astype(np.float32))
    arrays.update(kw)
    cyhair.write(str(path), pts, counts, **arrays)
    return pts, counts, arrays


def test_cyhair_all_arrays(tmp_path, capsys):
    src = tmp_path / "curly.hair"
    pts, counts, arrays = hair_file(src)
    out = tmp_path / "curly.usda"
    rc, _, err = run_here(["convert", src, out], capsys)
    assert rc == 0, err
    stage, curves = assert_clean(out, len(counts), len(pts), "Z", 0.01)
    np.testing.assert_array_equal(np.asarray(curves.GetPointsAttr().Get()), pts)
    np.testing.assert_array_equal(np.asarray(curves.GetCurveVertexCountsAttr().Get()), counts)
    np.testing.assert_array_equal(np.asarray(curves.GetWidthsAttr().Get()), arrays["thickness"])
    api = UsdGeom.PrimvarsAPI(curves)
    np.testing.assert_allclose(np.asarray(api.GetPrimvar("displayOpacity").Get()), 1 - arrays["transparency"],
                               rtol=1e-6)
    np.testing.assert_array_equal(np.asarray(api.GetPrimvar("displayColor").Get()), arrays["colors"])
    st = np.asarray(api.GetPrimvar("st").Get())
    assert st.min() >= 0 and st.max() <= 1  # derived: the root's planar projection
    assert "diameter" in stage.GetRootLayer().documentation


def test_cyhair_defaults_from_header(tmp_path, capsys):
    """No segments, thickness or colour arrays: the header's d_segments, d_thickness, d_color apply."""
    n, seg = 12, 5
    pts = strands(n, seg + 1).reshape(-1, 3)
    src = tmp_path / "plain.hair"
    cyhair.write(str(src), pts, np.full(n, seg + 1), segments=False, d_segments=seg, d_thickness=0.05,
                 d_color=(0.4, 0.3, 0.2))
    out = tmp_path / "plain.usda"
    rc, _, err = run_here(["convert", src, out], capsys)
    assert rc == 0, err
    stage, curves = assert_clean(out, n, n * (seg + 1), "Z", 0.01)
    np.testing.assert_array_equal(np.asarray(curves.GetWidthsAttr().Get()), np.full(n * (seg + 1), 0.05, np.float32))
    dc = UsdGeom.PrimvarsAPI(curves).GetPrimvar("displayColor")
    assert dc.GetInterpolation() == "constant"
    np.testing.assert_allclose(np.asarray(dc.Get()), [[0.4, 0.3, 0.2]], rtol=1e-6)


def test_cyhair_one_point_hairs_dropped_with_a_warning(tmp_path, capsys):
    pts = np.arange(3 * 9, dtype=np.float32).reshape(9, 3)
    src = tmp_path / "short.hair"
    cyhair.write(str(src), pts, [4, 1, 4], thickness=np.full(9, 0.1))
    rc, _, err = run_here(["convert", src, tmp_path / "short.usda"], capsys)
    assert rc == 0 and "1 hair(s) with a single point" in err
    stage, curves = read_curves(tmp_path / "short.usda")
    np.testing.assert_array_equal(np.asarray(curves.GetCurveVertexCountsAttr().Get()), [4, 4])
    np.testing.assert_array_equal(np.asarray(curves.GetPointsAttr().Get()), np.delete(pts, 4, axis=0))


def test_cyhair_trailing_bytes_warn(tmp_path, capsys):
    src = tmp_path / "pad.hair"
    hair_file(src)
    src.write_bytes(src.read_bytes() + b"\0" * 7)
    rc, _, err = run_here(["convert", src, tmp_path / "pad.usda"], capsys)
    assert rc == 0 and "7 bytes after the last array" in err


def _hair_bad_cases(raw: bytes, n_hairs: int, n_points: int):
    def put(offset, fmt, value):
        b = bytearray(raw)
        struct.pack_into(fmt, b, offset, value)
        return bytes(b)
    seg_end = 128 + 2 * n_hairs
    pts_end = seg_end + 12 * n_points
    return {
        "empty": (b"", "truncated"),
        "header_cut": (raw[:64], "truncated"),
        "header_only": (raw[:128], "truncated"),
        "segments_cut": (raw[:128 + n_hairs], "segment counts"),
        "points_cut": (raw[:seg_end + 100], "points"),
        "thickness_cut": (raw[:pts_end + 10], "thicknesses"),
        "colours_cut": (raw[:-1], "colours"),
        "signature": (b"HIAR" + raw[4:], "signature"),
        "unknown_flags": (put(12, "<I", 0x3F | 0x40), "unknown array flags"),
        "no_points_flag": (put(12, "<I", 0x1D), "no point array"),
        "zero_hairs": (put(4, "<I", 0), "no hairs"),
        "more_points": (put(8, "<I", n_points + 1), "truncated"),
        "fewer_points": (put(8, "<I", n_points - 1), "segment counts add up"),
        "huge_hairs": (put(4, "<I", 0xFFFFFFFF), "truncated"),
        "segment_changed": (put(128, "<H", 60000), "segment counts add up"),
        "nan_point": (put(seg_end + 12 * 3, "<f", float("nan")), "NaN"),
        "negative_thickness": (put(pts_end, "<f", -1.0), "negative"),
        "no_segments_mismatch": (put(12, "<I", 0x1E), None),  # segments flag off: the array shifts; d_segments 0
    }


def test_cyhair_malformed(tmp_path, capsys):
    good = tmp_path / "good.hair"
    pts, counts, _ = hair_file(good)
    raw = good.read_bytes()
    for case, (data, fragment) in _hair_bad_cases(raw, len(counts), len(pts)).items():
        src = tmp_path / f"{case}.hair"
        src.write_bytes(data)
        out = tmp_path / f"{case}.usda"
        rc, _, err = run_here(["convert", src, out], capsys)
        assert rc == 2, (case, err)
        line = error_line(err)
        assert str(src) in line, (case, line)
        if fragment:
            assert fragment in line, (case, line)
        assert not out.exists(), case
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".hairusd-")]


def test_cyhair_every_truncation_fails_cleanly(tmp_path):
    """Every prefix of a small .hair file is rejected with an InputError naming the file."""
    from hairusd.convert import read_hair_file
    from hairusd.errors import InputError
    src = tmp_path / "tiny.hair"
    hair_file(src, n=3)
    raw = src.read_bytes()
    cut = tmp_path / "cut.hair"
    for n in range(len(raw)):
        cut.write_bytes(raw[:n])
        with pytest.raises(InputError, match="cut.hair"):
            read_hair_file(cut)


# ------------------------------------------------------------------------------------------------
# a DCC's USD as input


def test_usd_input_cleans_dcc_quirks(tmp_path, capsys):
    """Uniform widths, Blender's a_b spellings and root-uv name, a transform: clean vertex data out."""
    src = tmp_path / "dcc.usda"
    stage = Usd.Stage.CreateNew(str(src))
    UsdGeom.SetStageMetersPerUnit(stage, 1.0)
    UsdGeom.SetStageUpAxis(stage, "Z")
    root = UsdGeom.Xform.Define(stage, "/root")
    stage.SetDefaultPrim(root.GetPrim())
    xf = UsdGeom.Xform.Define(stage, "/root/Groom")
    xf.AddTranslateOp().Set((1.0, 2.0, 3.0))
    c = UsdGeom.BasisCurves.Define(stage, "/root/Groom/Fur")
    c.CreateTypeAttr("cubic"), c.CreateBasisAttr("catmullRom"), c.CreateWrapAttr("pinned")
    counts = np.array([4, 6, 5])
    pts = strands(3, 6).reshape(-1, 3)[:15]
    c.CreateCurveVertexCountsAttr(Vt.IntArray.FromNumpy(counts.astype(np.int32)))
    c.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(pts))
    c.CreateWidthsAttr([0.1, 0.2, 0.3])
    c.SetWidthsInterpolation("uniform")
    api = UsdGeom.PrimvarsAPI(c)
    api.CreatePrimvar("surface_uv_coordinate", Sdf.ValueTypeNames.TexCoord2fArray, "uniform").Set(
        [(0.1, 0.2), (0.3, 0.4), (0.5, 0.6)])
    api.CreatePrimvar("selfShadow_depth", Sdf.ValueTypeNames.FloatArray, "vertex").Set(np.linspace(0, 1, 15).tolist())
    api.CreatePrimvar("selfShadow_normal", Sdf.ValueTypeNames.Float3Array, "vertex").Set([(0, 0, 1)] * 15)
    api.CreatePrimvar("clump_id", Sdf.ValueTypeNames.IntArray, "uniform").Set([0, 1, 2])
    stage.Save()
    out = tmp_path / "clean.usda"
    rc, _, err = run_here(["convert", src, out], capsys)
    assert rc == 0, err
    stage2 = Usd.Stage.Open(str(out))
    assert not validate_stage(stage2).findings
    c2 = UsdGeom.BasisCurves(stage2.GetPrimAtPath("/root/Groom/Fur"))
    assert c2.GetWidthsInterpolation() == "vertex"
    np.testing.assert_allclose(np.asarray(c2.GetWidthsAttr().Get()), np.repeat([0.1, 0.2, 0.3], counts), rtol=1e-6)
    api2 = UsdGeom.PrimvarsAPI(c2)
    np.testing.assert_allclose(np.asarray(api2.GetPrimvar("st").Get()), [(0.1, 0.2), (0.3, 0.4), (0.5, 0.6)])
    assert api2.GetPrimvar("selfShadow:depth") and api2.GetPrimvar("selfShadow:normal")
    assert api2.GetPrimvar("clump_id").GetInterpolation() == "uniform"
    assert c2.GetPrim().HasAPI(tokens.HAIR_API)
    a = build_scene(str(src), diagnostics=Diagnostics(echo=False)).hair_prims()[0]
    b = build_scene(stage2, diagnostics=Diagnostics(echo=False)).hair_prims()[0]
    world = lambda h: h.points @ h.to_world[:3, :3] + h.to_world[3, :3]  # noqa: E731
    np.testing.assert_allclose(world(a), world(b), atol=1e-6)
    assert b.baked and np.allclose(a.self_shadow_depth, b.self_shadow_depth)


def test_usd_input_leaves_out_prims_validate_calls_errors(tmp_path, capsys):
    """The hard cases: prims with NaN/inf points or bad widths are left out, by name; the rest is clean."""
    from helpers import REPO, run_here
    out = tmp_path / "hard.usda"
    rc, _, err = run_here(["convert", REPO / "sample_stages" / "hardcases.usda", out], capsys)
    assert rc == 0, err
    for prim in ("/hardcases/Bad/PointsNaN", "/hardcases/Bad/PointsInf", "/hardcases/Bad/WidthsNaN"):
        assert f"{prim}: not converted" in err
    rep = validate_stage(Usd.Stage.Open(str(out)))
    assert not rep.errors, rep.format()
    assert rep.curves_prims > 40


def test_truncated_file_as_the_user_sees_it(testdata, tmp_path):
    """The console script in a subprocess: exit 2, one line on stderr naming the file, no output."""
    import subprocess
    src = tmp_path / "cut.tfx"
    src.write_bytes((testdata / "tressfx" / "ponytail_tail_v3.tfx").read_bytes()[:40000])
    r = subprocess.run(["hairusd", "convert", src, tmp_path / "o.usdc"], capture_output=True, text=True)
    assert r.returncode == 2 and r.stdout == ""
    line = error_line(r.stderr)
    assert line == (f"hairusd: error: {src}: truncated: the vertices (474 strands x 16 vertices x 12 bytes at offset 296) "
                    f"end at byte 91304, but the file has 40000 bytes")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cut.tfx"]
