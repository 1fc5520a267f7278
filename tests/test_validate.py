"""`hairusd validate`: each defect class in a prim made for it, reported by prim path; exit codes.

The test stage is written here: one BasisCurves prim per defect class under /Bad (errors) and
/Odd (warnings), a clean prim, and stages for the stage-level checks usd-core's own validators do.
"""
from __future__ import annotations

import json

import numpy as np
import pytest
from pxr import Sdf, Usd, UsdGeom, Vt

import hairusd  # noqa: F401
from hairusd import tokens
from hairusd.validation import VALIDATOR_NAME, validate_stage

from helpers import REPO, run_here


def _pts(n, x=0.0):
    t = np.arange(n, dtype=np.float32)
    return np.stack([np.full(n, x, np.float32), t, 0.1 * t * t], axis=1)


def _curves(stage, path, counts=(4, 4), *, basis="catmullRom", wrap="pinned", curve_type="cubic",
            widths=None, widths_interp="vertex", extent=True, points=None):
    c = UsdGeom.BasisCurves.Define(stage, path)
    c.CreateTypeAttr(curve_type)
    c.CreateBasisAttr(basis)
    c.CreateWrapAttr(wrap)
    c.CreateCurveVertexCountsAttr(Vt.IntArray(list(counts)))
    n = int(sum(counts))
    pts = _pts(n, x=float(hash(path) % 97)) if points is None else np.asarray(points, np.float32)
    c.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(np.ascontiguousarray(pts)))
    w = np.full(n, 0.1, np.float32) if widths is None else np.asarray(widths, np.float32)
    if widths is not False:
        c.CreateWidthsAttr(Vt.FloatArray.FromNumpy(w))
        if widths_interp:
            c.SetWidthsInterpolation(widths_interp)
    if extent and np.isfinite(pts).all():
        c.CreateExtentAttr(UsdGeom.Curves.ComputeExtent(
            Vt.Vec3fArray.FromNumpy(np.ascontiguousarray(pts)),
            Vt.FloatArray.FromNumpy(w) if widths is not False else Vt.FloatArray()))
    return c


# prim -> the finding codes it must carry (errors under /Bad, warnings under /Odd)
EXPECTED = {
    "/World/Bad/CountsMismatch": {"CountsMismatch"},
    "/World/Bad/NegativeCounts": {"NegativeCounts"},
    "/World/Bad/MissingCurveVertexCounts": {"MissingCurveVertexCounts"},
    "/World/Bad/MissingPoints": {"MissingPoints"},
    "/World/Bad/NaNPoints": {"NonFinitePoints"},
    "/World/Bad/InfPoints": {"NonFinitePoints"},
    "/World/Bad/WidthsSize": {"PrimvarSize"},
    "/World/Bad/PrimvarSize": {"PrimvarSize"},
    "/World/Bad/PrimvarIndices": {"PrimvarIndices"},
    "/World/Bad/NegativeWidths": {"NegativeWidths"},
    "/World/Bad/NaNWidths": {"NonFiniteWidths"},
    "/World/Bad/StaleExtent": {"StaleExtent"},
    "/World/Bad/UnknownBasis": {"UnknownBasis"},
    "/World/Bad/UnknownType": {"UnknownCurveType"},
    "/World/Bad/UnknownWrap": {"UnknownWrap"},
    "/World/Bad/SelfShadowUniform": {"SelfShadowNotVertex"},
    "/World/Odd/MissingExtent": {"MissingExtent"},
    "/World/Odd/LooseExtent": {"LooseExtent"},
    "/World/Odd/ZeroWidths": {"ZeroWidths"},
    "/World/Odd/NoInterpolationPrimvar": {"MissingInterpolation"},
    "/World/Odd/NoInterpolationOneWidth": {"MissingInterpolation"},
    "/World/Odd/NoInterpolationHairtype": {"MissingInterpolation"},
    "/World/Odd/VertexMarkedVarying": {"InterpolationMismatch"},
    "/World/Odd/ShortCurves": {"ShortCurves"},
    "/World/Odd/EmptyBasisLinear": {"EmptyBasis"},
    "/World/Odd/UniformWidths": {"UniformWidthsBlender"},
    "/World/Odd/NonperiodicCatmullRom": {"NonperiodicCatmullRomBlender"},
    "/World/Odd/FaceVarying": {"FaceVarying"},
    "/World/Odd/HairtypeOutOfRange": {"HairtypeOutOfRange"},
    "/World/Odd/MissingHairType": {"MissingHairType"},
    "/World/Odd/WidthsShadowed": {"WidthsShadowed"},
}


def defect_stage(path) -> str:
    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageMetersPerUnit(stage, 0.01)
    UsdGeom.SetStageUpAxis(stage, "Y")
    world = UsdGeom.Xform.Define(stage, "/World")
    stage.SetDefaultPrim(world.GetPrim())
    _curves(stage, "/World/Clean")

    _curves(stage, "/World/Bad/CountsMismatch", points=_pts(7))
    _curves(stage, "/World/Bad/NegativeCounts", counts=(-1, 9), points=_pts(8))
    c = _curves(stage, "/World/Bad/MissingCurveVertexCounts")
    c.GetCurveVertexCountsAttr().Clear()
    c = _curves(stage, "/World/Bad/MissingPoints", extent=False)
    c.GetPointsAttr().Clear()
    p = _pts(8)
    p[5] = np.nan
    _curves(stage, "/World/Bad/NaNPoints", points=p)
    p = _pts(8)
    p[0, 1] = np.inf
    _curves(stage, "/World/Bad/InfPoints", points=p)
    _curves(stage, "/World/Bad/WidthsSize", widths=np.full(5, 0.1))
    c = _curves(stage, "/World/Bad/PrimvarSize")
    UsdGeom.PrimvarsAPI(c).CreatePrimvar("clump", Sdf.ValueTypeNames.IntArray, "uniform").Set([1, 2, 3])
    c = _curves(stage, "/World/Bad/PrimvarIndices")
    pv = UsdGeom.PrimvarsAPI(c).CreatePrimvar("tint", Sdf.ValueTypeNames.Color3fArray, "uniform")
    pv.Set([(1, 0, 0), (0, 1, 0)])
    pv.SetIndices(Vt.IntArray([0, 5]))
    w = np.full(8, 0.1)
    w[3] = -0.2
    _curves(stage, "/World/Bad/NegativeWidths", widths=w)
    w = np.full(8, 0.1)
    w[2] = np.nan
    _curves(stage, "/World/Bad/NaNWidths", widths=w, extent=False)
    c = _curves(stage, "/World/Bad/StaleExtent")
    c.GetExtentAttr().Set(Vt.Vec3fArray([(0, 0, 0), (0.5, 0.5, 0.5)]))
    _curves(stage, "/World/Bad/UnknownBasis", basis="hermite")
    _curves(stage, "/World/Bad/UnknownType", curve_type="quadratic")
    _curves(stage, "/World/Bad/UnknownWrap", wrap="clamped")
    c = _curves(stage, "/World/Bad/SelfShadowUniform")
    UsdGeom.PrimvarsAPI(c).CreatePrimvar("selfShadow:depth", Sdf.ValueTypeNames.FloatArray, "uniform").Set([0.1, 0.2])

    _curves(stage, "/World/Odd/MissingExtent", extent=False)
    c = _curves(stage, "/World/Odd/LooseExtent")
    c.GetExtentAttr().Set(Vt.Vec3fArray([(-100, -100, -100), (100, 100, 100)]))
    w = np.full(8, 0.1)
    w[[3, 7]] = 0.0
    _curves(stage, "/World/Odd/ZeroWidths", widths=w)
    c = _curves(stage, "/World/Odd/NoInterpolationPrimvar")
    c.GetPrim().CreateAttribute("primvars:clump", Sdf.ValueTypeNames.IntArray).Set([1, 2])
    _curves(stage, "/World/Odd/NoInterpolationOneWidth", widths=[0.1], widths_interp=None)
    c = _curves(stage, "/World/Odd/NoInterpolationHairtype")
    c.GetPrim().CreateAttribute(tokens.HAIRTYPE, Sdf.ValueTypeNames.IntArray).Set([0, 0])
    c = _curves(stage, "/World/Odd/VertexMarkedVarying", basis="bspline", wrap="nonperiodic")  # varying: 2 per curve
    UsdGeom.PrimvarsAPI(c).CreatePrimvar("tint", Sdf.ValueTypeNames.FloatArray, "varying").Set([0.5] * 8)
    _curves(stage, "/World/Odd/ShortCurves", counts=(1, 4))
    _curves(stage, "/World/Odd/EmptyBasisLinear", curve_type="linear", basis="")
    _curves(stage, "/World/Odd/UniformWidths", widths=[0.1, 0.2], widths_interp="uniform")
    _curves(stage, "/World/Odd/NonperiodicCatmullRom", wrap="nonperiodic")
    c = _curves(stage, "/World/Odd/FaceVarying")
    UsdGeom.PrimvarsAPI(c).CreatePrimvar("tint", Sdf.ValueTypeNames.FloatArray, "faceVarying").Set([0.5] * 8)
    ht = stage.DefinePrim("/World/HairTypes/A", tokens.HAIR_TYPE)
    c = _curves(stage, "/World/Odd/HairtypeOutOfRange")
    c.GetPrim().ApplyAPI(tokens.HAIR_API)
    c.GetPrim().CreateRelationship(tokens.HAIR_TYPES_REL).SetTargets([ht.GetPath()])
    UsdGeom.PrimvarsAPI(c).CreatePrimvar("hairtype", Sdf.ValueTypeNames.IntArray, "uniform").Set([0, 3])
    c = _curves(stage, "/World/Odd/MissingHairType")
    c.GetPrim().ApplyAPI(tokens.HAIR_API)
    c.GetPrim().CreateRelationship(tokens.HAIR_TYPES_REL).SetTargets([Sdf.Path("/World/HairTypes/Nope")])
    c = _curves(stage, "/World/Odd/WidthsShadowed")
    UsdGeom.PrimvarsAPI(c).CreatePrimvar("widths", Sdf.ValueTypeNames.FloatArray, "constant").Set([0.1])
    stage.Save()
    return str(path)


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    path = defect_stage(tmp_path_factory.mktemp("validate") / "defects.usda")
    return path, validate_stage(Usd.Stage.Open(path))


@pytest.mark.parametrize("prim", sorted(EXPECTED))
def test_each_defect_class_is_flagged(report, prim):
    _, rep = report
    found = [f for f in rep.findings if f.prim == prim]
    codes = {f.code for f in found}
    assert EXPECTED[prim] <= codes, (prim, [(f.code, f.message) for f in found])
    severity = "error" if "/Bad/" in prim else "warning"
    for f in found:
        if f.code in EXPECTED[prim]:
            assert f.severity == severity and f.validator == VALIDATOR_NAME, f
    if severity == "warning":  # a warning-only prim carries no error
        assert not [f for f in found if f.severity == "error"], found


def test_clean_prim_and_stage_have_no_findings(report):
    _, rep = report
    assert not [f for f in rep.findings if f.prim.startswith("/World/Clean")]
    assert not [f for f in rep.findings if not f.prim.startswith("/World/")], rep.format()
    assert rep.curves_prims == len(EXPECTED) + 1


def test_cli_text_json_and_exit_codes(report, tmp_path, capsys):
    path, _ = report
    rc, out, err = run_here(["validate", path], capsys)
    assert rc == 1, err
    assert "/World/Bad/CountsMismatch" in out and "CountsMismatch" in out
    rc, out, _ = run_here(["validate", path, "--json"], capsys)
    assert rc == 1
    data = json.loads(out)
    assert data["errors"] == sum(1 for f in data["findings"] if f["severity"] == "error") > 0
    assert {"severity", "prim", "code", "message", "validator", "property"} <= set(data["findings"][0])
    assert VALIDATOR_NAME in data["validators"]
    assert "usdGeomValidators:StageMetadataChecker" in data["validators"]
    # warnings only: exit 0
    stage = Usd.Stage.CreateNew(str(tmp_path / "warn.usda"))
    UsdGeom.SetStageMetersPerUnit(stage, 1.0)
    UsdGeom.SetStageUpAxis(stage, "Z")
    stage.SetDefaultPrim(UsdGeom.Xform.Define(stage, "/W").GetPrim())
    _curves(stage, "/W/c", extent=False)
    stage.Save()
    rc, out, _ = run_here(["validate", tmp_path / "warn.usda"], capsys)
    assert rc == 0 and "MissingExtent" in out and "0 error(s), 1 warning(s)" in out
    rc, _, err = run_here(["validate", tmp_path / "missing.usda"], capsys)
    assert rc == 2 and "no such file" in err


def test_usd_core_validators_run_too(tmp_path):
    """A stage without metersPerUnit/upAxis/defaultPrim: usd-core's own validators say so."""
    stage = Usd.Stage.CreateNew(str(tmp_path / "bare.usda"))
    _curves(stage, "/c")
    stage.Save()
    rep = validate_stage(Usd.Stage.Open(str(tmp_path / "bare.usda")))
    codes = {(f.validator, f.code) for f in rep.findings}
    assert ("usdGeomValidators:StageMetadataChecker", "MissingMetersPerUnitMetadata") in codes
    assert ("usdGeomValidators:StageMetadataChecker", "MissingUpAxisMetadata") in codes
    assert ("usdValidation:StageMetadataChecker", "MissingDefaultPrim") in codes
    assert not [f for f in rep.findings if f.validator == VALIDATOR_NAME]
    rep = validate_stage(Usd.Stage.Open(str(tmp_path / "bare.usda")), builtins=False)
    assert rep.findings == [] and rep.validators == [VALIDATOR_NAME]


def test_instance_prototypes_are_checked_once(tmp_path):
    proto = Usd.Stage.CreateNew(str(tmp_path / "asset.usda"))
    root = UsdGeom.Xform.Define(proto, "/Asset")
    proto.SetDefaultPrim(root.GetPrim())
    _curves(proto, "/Asset/Hair", points=_pts(7))  # counts sum to 8
    proto.Save()
    stage = Usd.Stage.CreateNew(str(tmp_path / "shot.usda"))
    for i in range(3):
        prim = stage.DefinePrim(f"/Shot/inst{i}")
        prim.GetReferences().AddReference("./asset.usda")
        prim.SetInstanceable(True)
    stage.Save()
    rep = validate_stage(Usd.Stage.Open(str(tmp_path / "shot.usda")))
    hits = [f for f in rep.findings if f.code == "CountsMismatch"]
    assert len(hits) == 1 and hits[0].prim.startswith("/__Prototype_"), rep.format()
    assert "3 instances" in hits[0].message and "/Shot/inst" in hits[0].message


def test_frame_option_checks_that_time(tmp_path, capsys):
    stage = Usd.Stage.CreateNew(str(tmp_path / "anim.usda"))
    UsdGeom.SetStageMetersPerUnit(stage, 1.0)
    UsdGeom.SetStageUpAxis(stage, "Y")
    stage.SetDefaultPrim(UsdGeom.Xform.Define(stage, "/W").GetPrim())
    c = _curves(stage, "/W/c", extent=False)
    good = _pts(8)
    bad = good.copy()
    bad[2] = np.nan
    c.GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(good), 1.0)
    c.GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(bad), 2.0)
    stage.Save()
    rc1, out1, _ = run_here(["validate", tmp_path / "anim.usda", "--frame", "1"], capsys)
    rc2, out2, _ = run_here(["validate", tmp_path / "anim.usda", "--frame", "2"], capsys)
    assert rc1 == 0 and "NonFinitePoints" not in out1
    assert rc2 == 1 and "NonFinitePoints" in out2


def test_sample_stages(capsys):
    """The sample stages are clean; hardcases' deliberately bad prims are the ones with errors."""
    for name in ("hairball", "furball", "longhair"):
        rc, out, _ = run_here(["validate", REPO / "sample_stages" / f"{name}.usda"], capsys)
        assert rc == 0 and "0 error(s), 0 warning(s)" in out, out
    rep = validate_stage(Usd.Stage.Open(str(REPO / "sample_stages" / "hardcases.usda")))
    with_errors = {f.prim for f in rep.errors}
    assert {p for p in with_errors if not p.startswith("/hardcases/Bad/")} == {"/hardcases/WidthNegative"}, rep.format()
    assert len([p for p in with_errors if p.startswith("/hardcases/Bad/")]) >= 5
