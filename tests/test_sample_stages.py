"""The sample stages: regenerable and up to date, well formed, and the benchmark mode writes N hairs."""
from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest
from pxr import Sdf, Usd, UsdGeom, UsdLux, UsdRender

import hairusd  # noqa: F401  registers the schema before any stage is opened
from hairusd import tokens

from helpers import REPO

SAMPLES = REPO / "sample_stages"
TOOL = REPO / "tools" / "make_sample_stages.py"
BAD = Sdf.Path("/hardcases/Bad")


def _load_tool():
    spec = importlib.util.spec_from_file_location("make_sample_stages", TOOL)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


mss = _load_tool()
NAMES = list(mss.STAGES)


@pytest.fixture(scope="module")
def regenerated(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("sample_stages")
    assert mss.main(["--out", str(out), "-q"]) == 0
    return out


def _files(root: Path) -> list[str]:
    return sorted(str(p.relative_to(root)) for p in root.rglob("*")
                  if p.is_file() and not p.name.startswith(("bench_", "README")))


def _open(path: Path) -> Usd.Stage:
    stage = Usd.Stage.Open(str(path))
    assert stage, path
    return stage


# ------------------------------------------------------------------------------------------------
# (1) regenerable, deterministic, committed files up to date


def test_committed_stages_are_up_to_date(regenerated):
    hint = "sample_stages/ is stale: run python tools/make_sample_stages.py"
    assert _files(regenerated) == _files(SAMPLES), hint
    for name in NAMES:
        new, old = regenerated / f"{name}.usda", SAMPLES / f"{name}.usda"
        assert new.read_text() == old.read_text(), f"{name}.usda differs: {hint}"


def test_committed_geometry_matches(regenerated):
    # usdc bytes are identical on one machine; across machines libm/SIMD trig may differ by an ulp
    for geo in sorted(SAMPLES.glob("*_geo.usdc")):
        new, old = _open(regenerated / geo.name), _open(geo)
        for prim in old.Traverse():
            other = new.GetPrimAtPath(prim.GetPath())
            assert other, f"{geo.name}: {prim.GetPath()} missing in a regenerated stage"
            for attr in prim.GetAttributes():
                a, b = attr.Get(), other.GetAttribute(attr.GetName()).Get()
                if isinstance(a, (str, Sdf.AssetPath)) or a is None or np.asarray(a).dtype.kind in "OUS":
                    assert a == b, (geo.name, attr.GetPath())
                else:
                    np.testing.assert_allclose(np.asarray(b, np.float64), np.asarray(a, np.float64), rtol=0,
                                               atol=1e-4, err_msg=f"{geo.name} {attr.GetPath()}")


def test_regeneration_is_byte_identical(regenerated, tmp_path):
    assert mss.main(["--out", str(tmp_path), "--only", "hardcases", "furball", "-q"]) == 0
    for rel in ("hardcases.usda", "furball.usda", "furball_geo.usdc", "textures/tabby_stripes.exr",
                "textures/tabby_stripes.tx"):
        assert (tmp_path / rel).read_bytes() == (regenerated / rel).read_bytes(), rel


def test_sample_stages_are_small():
    total = sum(p.stat().st_size for p in SAMPLES.rglob("*") if p.is_file() and not p.name.startswith("bench_"))
    assert total < 12 * 2**20


# ------------------------------------------------------------------------------------------------
# (2) every stage is well formed


def _curves(stage):
    for prim in stage.Traverse():
        if prim.IsA(UsdGeom.BasisCurves):
            yield UsdGeom.BasisCurves(prim)


def _size_for(curves: UsdGeom.BasisCurves, interpolation: str) -> int | None:
    return {
        UsdGeom.Tokens.constant: 1,
        UsdGeom.Tokens.uniform: curves.ComputeUniformDataSize(Usd.TimeCode.Default()),
        UsdGeom.Tokens.vertex: curves.ComputeVertexDataSize(Usd.TimeCode.Default()),
    }.get(interpolation)


def _check_curves(curves: UsdGeom.BasisCurves):
    path = curves.GetPath()
    counts = np.asarray(curves.GetCurveVertexCountsAttr().Get())
    points = np.asarray(curves.GetPointsAttr().Get())
    assert len(counts) == curves.GetCurveCount() and (counts >= 1).all(), path
    assert counts.sum() == len(points) == curves.ComputeVertexDataSize(Usd.TimeCode.Default()), path
    assert np.isfinite(points).all(), path
    for attr_name in ("type", "wrap"):
        assert curves.GetPrim().GetAttribute(attr_name).HasAuthoredValue(), (path, attr_name)
    widths = curves.GetWidthsAttr()
    assert widths.HasAuthoredValue(), path
    w = np.asarray(widths.Get())
    assert widths.HasMetadata("interpolation"), path
    assert len(w) == _size_for(curves, curves.GetWidthsInterpolation()), path
    assert np.isfinite(w).all(), path
    for pv in UsdGeom.PrimvarsAPI(curves).GetPrimvarsWithAuthoredValues():
        assert pv.HasAuthoredInterpolation(), pv.GetName()
        expected = _size_for(curves, pv.GetInterpolation())
        assert expected is not None, (path, pv.GetName(), pv.GetInterpolation())
        assert len(pv.Get()) == expected, (path, pv.GetName())
        assert np.isfinite(np.asarray(pv.Get(), np.float64)).all(), (path, pv.GetName())
    extent = curves.GetExtentAttr().Get()
    assert extent is not None, path
    lo, hi = np.asarray(extent)
    assert (points >= lo - 1e-3 * (1 + abs(lo))).all() and (points <= hi + 1e-3 * (1 + abs(hi))).all(), path


def _check_mesh(mesh: UsdGeom.Mesh):
    counts = np.asarray(mesh.GetFaceVertexCountsAttr().Get())
    idx = np.asarray(mesh.GetFaceVertexIndicesAttr().Get())
    points = np.asarray(mesh.GetPointsAttr().Get())
    assert counts.sum() == len(idx) and idx.max() < len(points)
    # closed: every undirected edge is used by exactly two faces, once in each direction
    start = np.repeat(np.concatenate([[0], np.cumsum(counts)[:-1]]), counts)
    nxt = np.arange(len(idx)) + 1
    nxt = np.where(nxt == start + np.repeat(counts, counts), start, nxt)
    edges = np.stack([idx, idx[nxt]], 1)
    directed = {tuple(e) for e in edges.tolist()}
    assert len(directed) == len(edges), f"{mesh.GetPath()}: a directed edge repeats (inconsistent winding)"
    assert all((b, a) in directed for a, b in directed), f"{mesh.GetPath()} is not closed"
    normals = mesh.GetNormalsAttr()
    if normals.HasAuthoredValue():
        assert len(normals.Get()) == {"vertex": len(points), "faceVarying": len(idx)}[mesh.GetNormalsInterpolation()]
    st = UsdGeom.PrimvarsAPI(mesh).GetPrimvar(tokens.ROOT_UV[0])
    if st.HasAuthoredValue():
        assert st.GetInterpolation() == UsdGeom.Tokens.faceVarying and len(st.Get()) == len(idx)


@pytest.mark.parametrize("name", NAMES)
def test_stage_is_well_formed(name):
    stage = _open(SAMPLES / f"{name}.usda")
    assert UsdGeom.GetStageMetersPerUnit(stage) == pytest.approx(0.01)
    assert UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.y
    assert stage.GetDefaultPrim() and stage.GetDefaultPrim().GetName() == name

    settings = UsdRender.Settings.GetStageRenderSettings(stage)
    assert settings and settings.GetPath() == Sdf.Path("/Render/Settings")
    assert tuple(settings.GetResolutionAttr().Get()) == mss.RESOLUTION
    (cam_path,) = settings.GetCameraRel().GetTargets()
    cam = UsdGeom.Camera(stage.GetPrimAtPath(cam_path))
    assert cam and cam.GetProjectionAttr().Get() == UsdGeom.Tokens.perspective
    assert cam.GetFocalLengthAttr().Get() > 0 and cam.GetHorizontalApertureAttr().Get() > 0
    (product_path,) = settings.GetProductsRel().GetTargets()
    product = UsdRender.Product(stage.GetPrimAtPath(product_path))
    assert product and product.GetProductNameAttr().Get() == f"{name}.exr"
    # the render camera looks at the stage's geometry: the bound's centre is in front of it
    frustum = cam.GetCamera(Usd.TimeCode.Default()).frustum
    view = np.asarray(frustum.ComputeViewMatrix())
    lights = [p for p in stage.Traverse() if p.HasAPI(UsdLux.LightAPI)]
    kinds = {p.GetTypeName() for p in lights}
    assert {"DistantLight", "DomeLight"} <= kinds
    if name == "furball":
        assert "SphereLight" in kinds

    curves = list(_curves(stage))
    assert curves
    for c in curves:
        if not c.GetPath().HasPrefix(BAD):
            _check_curves(c)
    for prim in stage.Traverse():
        if prim.IsA(UsdGeom.Mesh):
            _check_mesh(UsdGeom.Mesh(prim))
    # everything the render camera should see is in front of it
    rendered = [c for c in curves if not c.GetPath().HasPrefix(BAD)
                and UsdGeom.Imageable(c).ComputePurpose() in (UsdGeom.Tokens.default_, UsdGeom.Tokens.render)]
    assert rendered
    if name != "hardcases":
        bbox = UsdGeom.BBoxCache(Usd.TimeCode.Default(), [UsdGeom.Tokens.default_]).ComputeWorldBound(stage.GetPseudoRoot())
        centre = np.append(np.asarray(bbox.ComputeCentroid()), 1.0) @ view
        assert centre[2] < 0, "the camera looks away from the stage"


@pytest.mark.parametrize("name", ["hairball", "furball", "longhair"])
def test_hair_prims_carry_hairusd_data(name):
    stage = _open(SAMPLES / f"{name}.usda")
    hair = [c for c in _curves(stage) if tokens.HAIR_API in c.GetPrim().GetAppliedSchemas()]
    assert len(hair) == 1
    prim = hair[0].GetPrim()
    targets = prim.GetRelationship(tokens.HAIR_TYPES_REL).GetTargets()
    assert targets
    for t in targets:
        ht = stage.GetPrimAtPath(t)
        assert ht.GetTypeName() == tokens.HAIR_TYPE
        colors = np.asarray(ht.GetAttribute(tokens.HT_COLOR).Get())
        opacity = np.asarray(ht.GetAttribute(tokens.HT_OPACITY).Get())
        assert len(colors) >= 2 and len(opacity) >= 2
        assert colors[0].sum() < colors[-1].sum(), f"{t}: the root is not darker than the tip"
        maps = ht.GetAttribute(tokens.HT_COLOR_MAPS).Get()
        if maps is not None:
            assert len(maps) == len(colors)
            for m in maps:
                if m.path:
                    assert m.resolvedPath and Path(m.resolvedPath).is_file(), m
    pvs = UsdGeom.PrimvarsAPI(prim)
    hairtype = np.asarray(pvs.GetPrimvar(tokens.HAIRTYPE).Get())
    assert hairtype.min() >= 0 and hairtype.max() < len(targets)
    st = pvs.GetPrimvar(tokens.ROOT_UV[0])
    assert st.GetTypeName() == Sdf.ValueTypeNames.TexCoord2fArray
    uv = np.asarray(st.Get())
    assert (uv >= 0).all() and (uv <= 1).all()
    assert hair[0].GetWrapAttr().Get() == UsdGeom.Tokens.pinned
    w = np.asarray(hair[0].GetWidthsAttr().Get())
    counts = np.asarray(hair[0].GetCurveVertexCountsAttr().Get())
    first = np.concatenate([[0], np.cumsum(counts)[:-1]])
    assert (w[first] > w[first + counts - 1]).all(), "widths do not taper to the tip"
    # the hair roots are on the skin: their uv is the skin's parametrisation at the root
    if name == "furball":
        assert set(np.unique(hairtype)) == {0, 1} and len(targets) == 2
        roots = np.asarray(hair[0].GetPointsAttr().Get())[first] / mss.FUR_RADII
        np.testing.assert_allclose(np.linalg.norm(roots, axis=1), 1.0, atol=1e-5)
        d_uv = np.abs(mss._dir_uv(roots / np.linalg.norm(roots, axis=1)[:, None]) - uv)
        assert np.minimum(d_uv, 1 - d_uv).max() < 1e-3


def test_furball_texture_is_mipmapped():
    import OpenImageIO as oiio

    inp = oiio.ImageInput.open(str(SAMPLES / "textures" / mss.STRIPES_TEX))
    assert inp, oiio.geterror()
    spec = inp.spec()
    levels = 0
    while inp.seek_subimage(0, levels):
        levels += 1
    inp.close()
    assert spec.tile_width > 0 and levels > 1 and (spec.width, spec.height) == (256, 128)


def test_longhair_has_a_guide_prim():
    stage = _open(SAMPLES / "longhair.usda")
    purposes = {c.GetPath().name: UsdGeom.Imageable(c).ComputePurpose() for c in _curves(stage)}
    assert purposes == {"Hair": UsdGeom.Tokens.default_, "Guides": UsdGeom.Tokens.guide}


HARDCASES = [
    "TangentParallelToView", "TangentParallelToLight", "ZeroLengthSegments", "CoincidentPoints", "WidthZero",
    "WidthNegative", "WidthSubPixel", "DepthComplexity", "TinyCluster", "EnclosedBySkin/Hair", "EnclosedBySkin/Skin",
    "FarFromOrigin/Hair", "FarAlongView/Hair", "NearPlaneCrossing", "BehindCamera", "SelfShadowNormalsCancel",
    "Invisible", "ZeroApertureCamera", "Bad/WidthsSizeMismatch", "Bad/CountsSumMismatch",
    "Bad/PrimvarSizeMismatch", "Bad/PointsNaN", "Bad/PointsInf", "Bad/WidthsNaN",
] + [f"ShortCurves/{b}_{w}_{n}pt" for b in ("linear", "bezier", "bspline", "catmullRom")
     for w in ("nonperiodic", "periodic", "pinned") for n in (1, 2, 3)]


def test_hardcases_are_all_there_and_hard():
    stage = _open(SAMPLES / "hardcases.usda")
    for case in HARDCASES:
        assert stage.GetPrimAtPath(f"/hardcases/{case}"), case
    get = lambda p: UsdGeom.BasisCurves(stage.GetPrimAtPath(f"/hardcases/{p}"))  # noqa: E731
    assert UsdGeom.Imageable(get("Invisible")).ComputeVisibility() == UsdGeom.Tokens.invisible
    for case in ("ShortCurves/bspline_pinned_1pt", "ShortCurves/bezier_nonperiodic_3pt"):
        assert len(get(case).GetPointsAttr().Get()) in (1, 3)
    # the bad prims stay bad
    c = get("Bad/WidthsSizeMismatch")
    assert len(c.GetWidthsAttr().Get()) != c.ComputeVertexDataSize(Usd.TimeCode.Default())
    c = get("Bad/CountsSumMismatch")
    assert sum(c.GetCurveVertexCountsAttr().Get()) != len(c.GetPointsAttr().Get())
    assert np.isnan(np.asarray(get("Bad/PointsNaN").GetPointsAttr().Get())).any()
    assert np.isinf(np.asarray(get("Bad/PointsInf").GetPointsAttr().Get())).any()
    assert not np.isfinite(np.asarray(get("Bad/WidthsNaN").GetWidthsAttr().Get())).all()
    st = UsdGeom.PrimvarsAPI(get("Bad/PrimvarSizeMismatch")).GetPrimvar(tokens.ROOT_UV[0])
    assert len(st.Get()) != 1
    # the hair inside the skin box is strictly inside it
    box = np.asarray(UsdGeom.Mesh(stage.GetPrimAtPath("/hardcases/EnclosedBySkin/Skin")).GetExtentAttr().Get())
    pts = np.asarray(get("EnclosedBySkin/Hair").GetPointsAttr().Get())
    assert (pts > box[0]).all() and (pts < box[1]).all()
    # far from the origin: world positions near 1e5 (points) or depths near 1e5 (transform)
    xc = UsdGeom.XformCache()
    assert np.abs(np.asarray(get("FarFromOrigin/Hair").GetPointsAttr().Get())).max() > 9e4
    far = xc.GetLocalToWorldTransform(stage.GetPrimAtPath("/hardcases/FarAlongView/Hair"))
    assert abs(far.ExtractTranslation()[2]) >= 1e5
    depth = get("DepthComplexity")
    assert depth.GetCurveCount() >= 500
    cam = UsdGeom.Camera(stage.GetPrimAtPath("/hardcases/ZeroApertureCamera"))
    assert cam.GetHorizontalApertureAttr().Get() == 0


# ------------------------------------------------------------------------------------------------
# (3) benchmark mode


def test_bench_mode_writes_n_hairs(tmp_path):
    n = 1000
    assert mss.main(["--out", str(tmp_path), "--only", "furball", "hairball", "--hairs", str(n), "-q"]) == 0
    for name in ("furball", "hairball"):
        path = tmp_path / f"bench_{name}_{n}.usdc"
        assert path.is_file()
        stage = _open(path)
        assert UsdRender.Settings.GetStageRenderSettings(stage)
        (hair,) = [c for c in _curves(stage) if tokens.HAIR_API in c.GetPrim().GetAppliedSchemas()]
        counts = np.asarray(hair.GetCurveVertexCountsAttr().Get())
        assert len(counts) == n and (counts == mss.BENCH_POINTS).all()
        _check_curves(hair)
        assert len(stage.GetRootLayer().subLayerPaths) == 0  # a single file
    with pytest.raises(SystemExit) as exc:
        mss.main(["--out", str(tmp_path), "--only", "longhair", "--hairs", "10", "-q"])
    assert exc.value.code == 2


# -- the animated stage (furball in wind) -----------------------------------------------------------
def test_the_wind_stage_is_deterministic_and_moves_as_it_says(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    assert mss.main(["--out", str(a), "--wind", "200", "-q"]) == 0
    assert mss.main(["--out", str(b), "--wind", "200", "-q"]) == 0
    name = "furball_wind_200.usdc"
    assert (a / name).read_bytes() == (b / name).read_bytes()
    stage = Usd.Stage.Open(str(a / name))
    assert (stage.GetStartTimeCode(), stage.GetEndTimeCode(), stage.GetTimeCodesPerSecond()) == (1, 24, 24)
    fur = UsdGeom.BasisCurves(stage.GetPrimAtPath("/furball/Fur"))
    counts = np.asarray(fur.GetCurveVertexCountsAttr().Get())
    roots = np.concatenate([[0], np.cumsum(counts)[:-1]])
    assert fur.GetPointsAttr().GetTimeSamples() == [float(f) for f in range(1, 25)]
    p1, p12 = np.asarray(fur.GetPointsAttr().Get(1)), np.asarray(fur.GetPointsAttr().Get(12))
    assert np.array_equal(p1[roots], p12[roots])  # the roots stay on the skin
    moved = np.linalg.norm(p12 - p1, axis=1)
    tips = roots + counts - 1
    assert moved[tips].mean() > 0.05 and moved[tips].mean() > 5 * moved[roots + 1].mean()
    # the velocities are the points' rate of change per second: against a fine difference of the wind
    # (which reads only the roots of the points it is given, and those do not move)
    v = np.asarray(fur.GetVelocitiesAttr().Get(12))
    fine = (mss.wind_offsets(p12, counts, 12.001) - mss.wind_offsets(p12, counts, 11.999)) / 0.002 * 24.0
    assert np.abs(v - fine).max() < 0.01 * np.abs(fine).max()
    walk = UsdGeom.Xformable(stage.GetPrimAtPath("/furball")).ComputeLocalToWorldTransform(24)
    assert abs(walk.ExtractTranslation()[0] - 23 * mss.WIND_WALK[0]) < 1e-9
