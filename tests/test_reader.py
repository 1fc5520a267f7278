"""The stage scene index and the validation filter, on small stages written here with usd-core.

Every stage is built in tmp_path and read back through ``build_scene(path)``, the same entry point
the CLI uses.
"""
from __future__ import annotations

import numpy as np
import pytest

import hairusd  # noqa: F401  (registers the schema before any stage is opened)
from hairusd.errors import Diagnostics, InputError
from hairusd.scene.pipeline import build_scene
from pxr import Gf, Sdf, Usd, UsdGeom, UsdLux, UsdRender, Vt


# -- helpers ------------------------------------------------------------------------------------
def new_stage(tmp_path, name="s.usda"):
    path = tmp_path / name
    stage = Usd.Stage.CreateNew(str(path))
    return stage, path


def add_curves(stage, path, counts=(4, 4), basis="catmullRom", wrap="nonperiodic", curve_type="cubic",
               offset=(0.0, 0.0, 0.0), width=0.05):
    """Curves with a constant width (``width=None``: none authored, which hairusd warns about)."""
    curves = UsdGeom.BasisCurves.Define(stage, path)
    counts = list(counts)
    n = sum(counts)
    pts = np.zeros((n, 3), np.float32)
    pts[:, 0] = np.arange(n) % 7
    pts[:, 1] = np.arange(n) * 0.5
    pts += np.asarray(offset, np.float32)
    curves.CreateCurveVertexCountsAttr(Vt.IntArray(counts))
    curves.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(pts))
    curves.CreateTypeAttr(curve_type)
    curves.CreateBasisAttr(basis)
    curves.CreateWrapAttr(wrap)
    if width is not None:
        curves.CreateWidthsAttr(Vt.FloatArray([width]))
        curves.SetWidthsInterpolation("constant")
    return curves


def read(path, **kwargs):
    diag = kwargs.pop("diagnostics", None) or Diagnostics(echo=False)
    scene = build_scene(str(path), diagnostics=diag, **kwargs)
    return scene, {h.path: h for h in scene.hair_prims()}, diag


def translation(m):
    return np.asarray(m)[3, :3]


# -- traversal: visibility, purpose, instancing, time ---------------------------------------------
def test_invisible_parent_prunes_its_subtree(tmp_path):
    stage, path = new_stage(tmp_path)
    UsdGeom.Xform.Define(stage, "/shown")
    add_curves(stage, "/shown/hair")
    UsdGeom.Xform.Define(stage, "/hidden").MakeInvisible()
    add_curves(stage, "/hidden/hair")
    UsdGeom.Xform.Define(stage, "/hidden/deeper")
    add_curves(stage, "/hidden/deeper/hair")
    hidden_self = add_curves(stage, "/hiddenSelf")
    hidden_self.MakeInvisible()
    stage.GetRootLayer().Save()
    _, hair, diag = read(path)
    assert sorted(hair) == ["/shown/hair"]
    assert not diag.lines


def test_animated_visibility_is_read_at_the_time_code(tmp_path):
    stage, path = new_stage(tmp_path)
    c = add_curves(stage, "/hair")
    vis = c.CreateVisibilityAttr()
    vis.Set(UsdGeom.Tokens.inherited, 1)
    vis.Set(UsdGeom.Tokens.invisible, 10)
    stage.GetRootLayer().Save()
    assert list(read(path, time=1)[1]) == ["/hair"]
    assert list(read(path, time=10)[1]) == []


def test_guide_and_proxy_purposes_are_skipped_render_is_kept(tmp_path):
    stage, path = new_stage(tmp_path)
    for name, purpose in (("default", None), ("render", "render"), ("guide", "guide"), ("proxy", "proxy")):
        c = add_curves(stage, f"/{name}")
        if purpose:
            c.CreatePurposeAttr(purpose)
    guides = UsdGeom.Xform.Define(stage, "/guides")
    guides.CreatePurposeAttr("guide")
    add_curves(stage, "/guides/inherits")  # purpose inherits from the parent
    stage.GetRootLayer().Save()
    scene, hair, _ = read(path)
    assert sorted(hair) == ["/default", "/render"]
    # the purposes are a parameter: a guide preview can ask for them
    _, hair, _ = read(path, purposes=("default", "guide"))
    assert sorted(hair) == ["/default", "/guide", "/guides/inherits"]


def test_native_instances_read_every_instance_proxy(tmp_path):
    stage, path = new_stage(tmp_path)
    proto = UsdGeom.Xform.Define(stage, "/Prototypes/fur")
    add_curves(stage, "/Prototypes/fur/hair", counts=(4, 5, 6))
    stage.GetPrimAtPath("/Prototypes").SetSpecifier(Sdf.SpecifierClass)  # not drawn itself
    for i in range(3):
        inst = UsdGeom.Xform.Define(stage, f"/World/fur{i}")
        inst.AddTranslateOp().Set(Gf.Vec3d(10.0 * (i + 1), 0, 0))
        inst.GetPrim().GetReferences().AddInternalReference(proto.GetPath())
        inst.GetPrim().SetInstanceable(True)
    stage.GetRootLayer().Save()
    scene, hair, diag = read(path)
    assert sorted(hair) == [f"/World/fur{i}/hair" for i in range(3)]
    assert not diag.lines
    xs = sorted(translation(h.to_world)[0] for h in hair.values())
    assert xs == [10.0, 20.0, 30.0]
    keys = {h.prototype_key for h in hair.values()}
    assert len(keys) == 1  # one prototype: validated once, arrays shared
    first = hair["/World/fur0/hair"]
    assert first.curve_count == 3 and first.point_count == 15
    assert all(h.points is first.points for h in hair.values())
    # the stage really is instanced (so this exercised instance proxies)
    assert Usd.Stage.Open(str(path)).GetPrimAtPath("/World/fur1/hair").IsInstanceProxy()


def test_point_instancer_of_a_curves_prototype(tmp_path):
    stage, path = new_stage(tmp_path)
    world = UsdGeom.Xform.Define(stage, "/World")
    world.AddTranslateOp().Set(Gf.Vec3d(0, 0, 1000))
    inst = UsdGeom.PointInstancer.Define(stage, "/World/tufts")
    proto = UsdGeom.Xform.Define(stage, "/World/tufts/Prototypes/tuft")
    proto.AddTranslateOp().Set(Gf.Vec3d(0, 100, 0))  # the prototype root's own transform applies once
    add_curves(stage, "/World/tufts/Prototypes/tuft/hair", counts=(4,))
    other = UsdGeom.Xform.Define(stage, "/World/tufts/Prototypes/other")
    add_curves(stage, "/World/tufts/Prototypes/other/hair", counts=(5,))
    inst.CreatePrototypesRel().SetTargets([proto.GetPath(), other.GetPath()])
    positions = [(float(i), 0.0, 0.0) for i in range(6)]
    inst.CreateProtoIndicesAttr(Vt.IntArray([0, 1, 0, 0, 1, 0]))
    inst.CreatePositionsAttr(Vt.Vec3fArray(positions))
    inst.CreateScalesAttr(Vt.Vec3fArray([(2.0, 2.0, 2.0)] * 6))
    stage.GetRootLayer().Save()
    _, hair, diag = read(path)
    assert not diag.lines
    assert len(hair) == 6  # prototypes themselves are not drawn
    assert not any(p.startswith("/World/tufts/Prototypes") for p in hair)
    by_index = {h.instance: h for h in hair.values()}
    assert sorted(by_index) == list(range(6))
    for i, h in by_index.items():
        assert h.curve_count == 1
        assert h.point_count == (5 if i in (1, 4) else 4)  # instances 1 and 4 use the second prototype
        # prototype root translate, then the instance's scale and position, then the instancer's parents
        want = np.array([0.0, 100.0 if i not in (1, 4) else 0.0, 0.0]) * 2.0 + [i, 0, 1000]
        np.testing.assert_allclose(translation(h.to_world), want, atol=1e-9)
        assert abs(h.to_world[0, 0] - 2.0) < 1e-12
    # a hair point goes where the instance puts it
    h = by_index[2]
    p = np.append(h.points[1].astype(float), 1.0) @ h.to_world
    want = (h.points[1].astype(float) + [0, 100, 0]) * 2 + [2, 0, 1000]
    np.testing.assert_allclose(p[:3], want, atol=1e-5)


def test_point_instancer_mask_keeps_the_other_instances_in_place(tmp_path):
    stage, path = new_stage(tmp_path)
    inst = UsdGeom.PointInstancer.Define(stage, "/tufts")
    proto = UsdGeom.Xform.Define(stage, "/tufts/Prototypes/tuft")
    add_curves(stage, "/tufts/Prototypes/tuft/hair", counts=(4,))
    inst.CreatePrototypesRel().SetTargets([proto.GetPath()])
    inst.CreateProtoIndicesAttr(Vt.IntArray([0] * 4))
    inst.CreatePositionsAttr(Vt.Vec3fArray([(10.0 * i, 0.0, 0.0) for i in range(4)]))
    inst.InvisId(1, Usd.TimeCode.Default())
    inst.DeactivateId(2)
    stage.GetRootLayer().Save()
    _, hair, _ = read(path)
    by_index = {h.instance: translation(h.to_world)[0] for h in hair.values()}
    assert by_index == {0: 0.0, 3: 30.0}


def test_world_transform_at_a_time_code(tmp_path):
    stage, path = new_stage(tmp_path)
    stage.SetStartTimeCode(1)
    stage.SetEndTimeCode(10)
    xf = UsdGeom.Xform.Define(stage, "/rig")
    op = xf.AddTranslateOp()
    op.Set(Gf.Vec3d(0, 0, 0), 1)
    op.Set(Gf.Vec3d(9, 0, 0), 10)
    xf2 = UsdGeom.Xform.Define(stage, "/rig/scaled")
    xf2.AddScaleOp().Set(Gf.Vec3f(2, 2, 2))
    c = add_curves(stage, "/rig/scaled/hair")
    c.GetPointsAttr().Set(Vt.Vec3fArray([(0, float(i), 0) for i in range(8)]), 1)
    c.GetPointsAttr().Set(Vt.Vec3fArray([(0, float(i) * 3, 0) for i in range(8)]), 10)
    stage.GetRootLayer().Save()
    scene1, h1, _ = read(path, time=1)
    _, h10, _ = read(path, time=10)
    _, h5, _ = read(path, time=5.5)
    _, hdefault, _ = read(path)  # no time: the stage's start frame
    assert scene1.time.GetValue() == 1.0
    np.testing.assert_allclose(translation(h1["/rig/scaled/hair"].to_world), [0, 0, 0])
    np.testing.assert_allclose(translation(h10["/rig/scaled/hair"].to_world), [9, 0, 0])
    np.testing.assert_allclose(translation(h5["/rig/scaled/hair"].to_world), [4.5, 0, 0])
    np.testing.assert_allclose(translation(hdefault["/rig/scaled/hair"].to_world), [0, 0, 0])
    assert h10["/rig/scaled/hair"].to_world[0, 0] == 2.0
    assert h10["/rig/scaled/hair"].points[7, 1] == 21.0
    assert h5["/rig/scaled/hair"].points[7, 1] == pytest.approx(7 * 2.0)


def test_meters_per_unit_and_up_axis(tmp_path):
    stage, path = new_stage(tmp_path)
    UsdGeom.SetStageMetersPerUnit(stage, 1.0)
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z)
    add_curves(stage, "/hair")
    stage.GetRootLayer().Save()
    scene, _, _ = read(path)
    assert scene.meters_per_unit == 1.0 and scene.up_axis == "Z"
    stage, path = new_stage(tmp_path, "fallback.usda")
    stage.GetRootLayer().Save()
    scene, _, _ = read(path)
    assert scene.meters_per_unit == pytest.approx(0.01) and scene.up_axis == "Y"


# -- widths ---------------------------------------------------------------------------------------
def test_primvars_widths_override_widths(tmp_path):
    stage, path = new_stage(tmp_path)
    c = add_curves(stage, "/hair")
    c.CreateWidthsAttr(Vt.FloatArray([9.0]))
    c.SetWidthsInterpolation("constant")
    UsdGeom.PrimvarsAPI(c).CreatePrimvar("widths", Sdf.ValueTypeNames.FloatArray,
                                         UsdGeom.Tokens.vertex).Set(Vt.FloatArray(np.linspace(1, 2, 8)))
    stage.GetRootLayer().Save()
    _, hair, diag = read(path)
    w = hair["/hair"].widths
    assert w.name == "primvars:widths" and w.interpolation == "vertex"
    np.testing.assert_allclose(w.values, np.linspace(1, 2, 8), rtol=1e-6)
    assert not diag.lines


@pytest.mark.parametrize("interp,size", [("constant", 1), ("uniform", 3), ("varying", 9), ("vertex", 15)])
@pytest.mark.parametrize("as_primvar", (False, True))
def test_widths_of_every_interpolation(tmp_path, interp, size, as_primvar):
    stage, path = new_stage(tmp_path)
    c = add_curves(stage, "/hair", counts=(4, 5, 6), basis="bspline")  # varying 1+2+3 + 3
    vals = Vt.FloatArray.FromNumpy(np.arange(1, size + 1, dtype=np.float32) * np.float32(0.01))
    if as_primvar:
        UsdGeom.PrimvarsAPI(c).CreatePrimvar("widths", Sdf.ValueTypeNames.FloatArray, interp).Set(vals)
    else:
        c.CreateWidthsAttr(vals)
        c.SetWidthsInterpolation(interp)
    stage.GetRootLayer().Save()
    _, hair, diag = read(path)
    w = hair["/hair"].widths
    assert w.interpolation == interp and w.interpolation_authored
    assert w.values.dtype == np.float32 and w.values.shape == (size,)
    assert not diag.lines


@pytest.mark.parametrize("size,expect", [(1, "constant"), (15, "vertex"), (9, "varying"), (3, "uniform")])
@pytest.mark.parametrize("as_primvar", (False, True))
def test_widths_interpolation_inferred_from_size_when_metadata_is_missing(tmp_path, size, expect, as_primvar):
    stage, path = new_stage(tmp_path)
    c = add_curves(stage, "/hair", counts=(4, 5, 6), basis="bspline", width=None)
    vals = Vt.FloatArray.FromNumpy(np.full(size, 0.1, np.float32))
    if as_primvar:
        UsdGeom.PrimvarsAPI(c).CreatePrimvar("widths", Sdf.ValueTypeNames.FloatArray).Set(vals)
    else:
        c.CreateWidthsAttr(vals)
    prim = c.GetPrim()
    name = "primvars:widths" if as_primvar else "widths"
    assert not prim.GetAttribute(name).HasAuthoredMetadata("interpolation")
    stage.GetRootLayer().Save()
    _, hair, diag = read(path)
    w = hair["/hair"].widths
    assert (w.interpolation, w.interpolation_authored) == (expect, False)
    assert not diag.lines


def test_varying_marked_vertex_sized_primvar_is_read_as_vertex_with_a_warning(tmp_path):
    stage, path = new_stage(tmp_path)
    c = add_curves(stage, "/hair", counts=(6, 6), basis="catmullRom")  # varying 2 x 4, vertex 12
    c.CreateWidthsAttr(Vt.FloatArray(np.linspace(0.1, 0.2, 12)))
    c.SetWidthsInterpolation("varying")
    stage.GetRootLayer().Save()
    _, hair, diag = read(path)
    assert hair["/hair"].widths.interpolation == "vertex"
    assert len(diag.lines) == 1
    line = diag.lines[0]
    assert str(path) in line and "/hair" in line and "varying" in line and "vertex" in line


@pytest.mark.parametrize("basis", ("catmullRom", "bspline"))
def test_pinned_varying_widths_accept_both_readings(tmp_path, basis):
    stage, path = new_stage(tmp_path)
    for name, size in (("usdRule", 12), ("usdCoreSize", 8)):  # n per curve, or n - 2 per curve
        c = add_curves(stage, f"/{name}", counts=(6, 6), basis=basis, wrap="pinned")
        c.CreateWidthsAttr(Vt.FloatArray(np.linspace(0.1, 0.2, size)))
        c.SetWidthsInterpolation("varying")
        assert name != "usdCoreSize" or c.ComputeVaryingDataSize(Usd.TimeCode.Default()) == size
    stage.GetRootLayer().Save()
    _, hair, diag = read(path)
    assert hair["/usdRule"].widths.interpolation == "varying"
    assert hair["/usdCoreSize"].widths.interpolation == "varying"
    assert not diag.lines


def test_negative_and_nan_widths_are_reported_not_fatal(tmp_path):
    stage, path = new_stage(tmp_path)
    c = add_curves(stage, "/hair", counts=(4, 4))
    c.CreateWidthsAttr(Vt.FloatArray([0.1, -1, float("nan"), 0.0, 0.1, 0.1, 0.1, 0.1]))
    c.SetWidthsInterpolation("vertex")
    stage.GetRootLayer().Save()
    _, hair, diag = read(path)
    assert "/hair" in hair
    assert len(diag.lines) == 1 and "2 widths" in diag.lines[0] and "/hair" in diag.lines[0]


# -- other primvars -------------------------------------------------------------------------------
def test_indexed_display_color_is_flattened(tmp_path):
    stage, path = new_stage(tmp_path)
    c = add_curves(stage, "/hair", counts=(4, 4, 4, 4))
    pv = UsdGeom.PrimvarsAPI(c).CreatePrimvar("displayColor", Sdf.ValueTypeNames.Color3fArray, "uniform")
    pv.Set(Vt.Vec3fArray([(1, 0, 0), (0, 1, 0)]))
    pv.SetIndices(Vt.IntArray([0, 1, 1, 0]))
    op = UsdGeom.PrimvarsAPI(c).CreatePrimvar("displayOpacity", Sdf.ValueTypeNames.FloatArray, "constant")
    op.Set(Vt.FloatArray([0.5]))
    stage.GetRootLayer().Save()
    _, hair, diag = read(path)
    h = hair["/hair"]
    assert h.display_color.interpolation == "uniform"
    np.testing.assert_array_equal(h.display_color.values, [[1, 0, 0], [0, 1, 0], [0, 1, 0], [1, 0, 0]])
    assert h.display_opacity.interpolation == "constant" and h.display_opacity.values.tolist() == [0.5]
    assert not diag.lines


UV_SPELLINGS = [
    ("st", Sdf.ValueTypeNames.TexCoord2fArray, 2),
    ("surface_uv_coordinate", Sdf.ValueTypeNames.Float2Array, 2),  # Blender
    ("uv", Sdf.ValueTypeNames.TexCoord3fArray, 3),  # Maya through Arnold
    ("skinprimuv", Sdf.ValueTypeNames.Float3Array, 3),  # Houdini
]


@pytest.mark.parametrize("name,vtype,k", UV_SPELLINGS, ids=[u[0] for u in UV_SPELLINGS])
@pytest.mark.parametrize("interp", ("uniform", "vertex"))
def test_root_uv_from_every_dcc_spelling_one_per_curve(tmp_path, name, vtype, k, interp):
    stage, path = new_stage(tmp_path)
    counts = (4, 5, 6)
    c = add_curves(stage, "/hair", counts=counts)
    roots = np.array([[0.1, 0.2], [0.3, 0.4], [0.5, 0.6]], np.float32)
    if interp == "uniform":
        vals = roots
    else:  # per point: the root's value counts
        vals = np.concatenate([np.repeat(r[None], n, axis=0) + np.arange(n)[:, None] * 0.01
                               for r, n in zip(roots, counts)]).astype(np.float32)
    if k == 3:
        vals = np.concatenate([vals, np.full((len(vals), 1), 7.0, np.float32)], axis=1)
    pv = UsdGeom.PrimvarsAPI(c).CreatePrimvar(name, vtype, interp)
    pv.Set(vals.tolist() if k == 2 else [tuple(v) for v in vals.tolist()])
    stage.GetRootLayer().Save()
    _, hair, diag = read(path)
    h = hair["/hair"]
    assert h.root_uv_name == f"primvars:{name}"
    assert h.root_uv.shape == (3, 2) and h.root_uv.dtype == np.float32
    np.testing.assert_allclose(h.root_uv, roots, atol=1e-6)
    assert not diag.lines


def test_st_wins_over_other_uv_spellings(tmp_path):
    stage, path = new_stage(tmp_path)
    c = add_curves(stage, "/hair", counts=(4, 4))
    api = UsdGeom.PrimvarsAPI(c)
    api.CreatePrimvar("surface_uv_coordinate", Sdf.ValueTypeNames.Float2Array, "uniform").Set([(9, 9), (9, 9)])
    api.CreatePrimvar("st", Sdf.ValueTypeNames.TexCoord2fArray, "uniform").Set([(0.25, 0.5), (0.75, 1.0)])
    stage.GetRootLayer().Save()
    _, hair, _ = read(path)
    assert hair["/hair"].root_uv_name == "primvars:st"
    np.testing.assert_allclose(hair["/hair"].root_uv, [[0.25, 0.5], [0.75, 1.0]])


def _hair_type(stage, path, color):
    prim = stage.DefinePrim(path, "HairType")
    prim.CreateAttribute("hairusd:color", Sdf.ValueTypeNames.Color3fArray).Set(Vt.Vec3fArray([color, color]))
    return prim


def test_hairtype_with_the_hair_types_relationship(tmp_path):
    stage, path = new_stage(tmp_path)
    c = add_curves(stage, "/hair", counts=(4, 4, 4, 4))
    prim = c.GetPrim()
    prim.ApplyAPI("HairAPI")
    blond = _hair_type(stage, "/types/blond", (0.9, 0.8, 0.5))
    _hair_type(stage, "/types/dark", (0.1, 0.05, 0.02))
    blond.CreateAttribute("hairusd:specularExponent", Sdf.ValueTypeNames.Float).Set(120.0)
    prim.CreateRelationship("hairusd:hairTypes").SetTargets([Sdf.Path("/types/blond"), Sdf.Path("/types/dark")])
    prim.GetAttribute("primvars:hairtype").Set(Vt.IntArray([0, 1, 7, -1]))
    stage.GetRootLayer().Save()
    _, hair, diag = read(path)
    h = hair["/hair"]
    assert h.has_hair_api
    assert [t.path for t in h.hair_types] == ["/types/blond", "/types/dark"]
    np.testing.assert_allclose(h.hair_types[0].color, [[0.9, 0.8, 0.5]] * 2, rtol=1e-6)
    assert h.hair_types[0].specular_exponent == 120.0
    assert h.hair_types[1].specular_exponent == 60.0  # the schema fallback
    assert h.hairtype.dtype == np.int32 and h.hairtype.tolist() == [0, 1, -1, -1]
    assert len(diag.lines) == 1
    assert "/hair" in diag.lines[0] and "2 hairtype ids" in diag.lines[0]


def test_validated_fields_have_one_type_and_the_authored_primvars_stay_apart(tmp_path):
    # the reader leaves hairtype, root uv and bake in hair.authored; validation fills the array fields
    stage, path = new_stage(tmp_path)
    c = add_curves(stage, "/hair", counts=(4, 4))
    prim = c.GetPrim()
    prim.ApplyAPI("HairAPI")
    _hair_type(stage, "/types/a", (1, 0, 0))
    prim.CreateRelationship("hairusd:hairTypes").SetTargets([Sdf.Path("/types/a")])
    prim.GetAttribute("primvars:hairtype").Set(Vt.IntArray([0, 0]))
    api = UsdGeom.PrimvarsAPI(c)
    api.CreatePrimvar("st", Sdf.ValueTypeNames.TexCoord2fArray, "vertex").Set(
        Vt.Vec2fArray.FromNumpy(np.arange(16, dtype=np.float32).reshape(8, 2)))
    api.CreatePrimvar("selfShadow:normal", Sdf.ValueTypeNames.Normal3fArray, "constant").Set(
        Vt.Vec3fArray([(0, 1, 0)]))
    api.CreatePrimvar("selfShadow:depth", Sdf.ValueTypeNames.FloatArray, "vertex").Set(
        Vt.FloatArray.FromNumpy(np.linspace(0, 1, 8).astype(np.float32)))
    stage.GetRootLayer().Save()
    _, hair, diag = read(path)
    h = hair["/hair"]
    for name in ("hairtype", "root_uv", "self_shadow_normal", "self_shadow_depth"):
        assert isinstance(getattr(h, name), np.ndarray), name
        assert getattr(h.authored, name).__class__.__name__ == "Primvar", name
    assert h.hairtype.tolist() == [0, 0] and h.root_uv.tolist() == [[0, 1], [8, 9]]
    assert h.self_shadow_normal.shape == (8, 3) and (h.self_shadow_normal == [0, 1, 0]).all()
    plain = read(_plain_stage(tmp_path))[1]["/plain"]
    assert plain.hairtype is None and plain.root_uv is None and not plain.baked
    assert plain.authored.hairtype is None and plain.authored.root_uv is None


def _plain_stage(tmp_path):
    stage, path = new_stage(tmp_path, "plain.usda")
    add_curves(stage, "/plain")
    stage.GetRootLayer().Save()
    return path


def test_hair_type_without_authored_attributes_gets_the_schema_fallbacks(tmp_path):
    from hairusd import defaults

    stage, path = new_stage(tmp_path)
    prim = add_curves(stage, "/hair", counts=(4,)).GetPrim()
    prim.ApplyAPI("HairAPI")
    stage.DefinePrim("/types/bare", "HairType")
    prim.CreateRelationship("hairusd:hairTypes").SetTargets([Sdf.Path("/types/bare")])
    prim.GetAttribute("primvars:hairtype").Set(Vt.IntArray([0]))
    stage.GetRootLayer().Save()
    ht = read(path)[1]["/hair"].hair_types[0]
    fb = defaults.HAIR_TYPE
    np.testing.assert_array_equal(ht.color, np.array(fb.color, np.float32))
    np.testing.assert_array_equal(ht.opacity, np.array(fb.opacity, np.float32))
    assert (ht.diffuse, ht.specular, ht.specular_exponent, ht.specular_color, ht.shadow_density, ht.width_scale,
            ht.cull_fade_angle, ht.cull_angle) == (fb.diffuse, fb.specular, fb.specular_exponent, fb.specular_color,
                                                   fb.shadow_density, fb.width_scale, fb.cull_fade_angle,
                                                   fb.cull_angle)


def test_hairtype_relationship_to_a_missing_prim_warns(tmp_path):
    stage, path = new_stage(tmp_path)
    c = add_curves(stage, "/hair", counts=(4, 4))
    prim = c.GetPrim()
    prim.ApplyAPI("HairAPI")
    _hair_type(stage, "/types/a", (1, 0, 0))
    prim.CreateRelationship("hairusd:hairTypes").SetTargets([Sdf.Path("/types/a"), Sdf.Path("/types/gone")])
    prim.GetAttribute("primvars:hairtype").Set(Vt.IntArray([0, 1]))
    stage.GetRootLayer().Save()
    _, hair, diag = read(path)
    h = hair["/hair"]
    assert h.hair_types[0] is not None and h.hair_types[1] is None
    assert len(diag.lines) == 1 and "/types/gone" in diag.lines[0]


@pytest.mark.parametrize("sep", (":", "_"))
def test_self_shadow_normal_and_depth_under_both_spellings(tmp_path, sep):
    stage, path = new_stage(tmp_path)
    c = add_curves(stage, "/hair", counts=(4, 4))
    api = UsdGeom.PrimvarsAPI(c)
    normals = np.tile([0, 1, 0], (8, 1)).astype(np.float32)
    depth = np.linspace(0, 1, 8).astype(np.float32)
    api.CreatePrimvar(f"selfShadow{sep}normal", Sdf.ValueTypeNames.Normal3fArray, "vertex").Set(
        Vt.Vec3fArray.FromNumpy(normals))
    api.CreatePrimvar(f"selfShadow{sep}depth", Sdf.ValueTypeNames.FloatArray, "vertex").Set(
        Vt.FloatArray.FromNumpy(depth))
    c.GetPrim().CreateAttribute("hairusd:selfShadow:scale", Sdf.ValueTypeNames.Float).Set(4.0)
    stage.GetRootLayer().Save()
    _, hair, diag = read(path)
    h = hair["/hair"]
    assert h.baked
    assert h.self_shadow_normal.shape == (8, 3) and h.self_shadow_depth.shape == (8,)
    np.testing.assert_array_equal(h.self_shadow_normal, normals)
    np.testing.assert_allclose(h.self_shadow_depth, depth)
    assert h.self_shadow_scale == 4.0
    assert not diag.lines


def test_self_shadow_data_of_uniform_size_is_rejected(tmp_path):
    stage, path = new_stage(tmp_path)
    c = add_curves(stage, "/hair", counts=(4, 4))
    api = UsdGeom.PrimvarsAPI(c)
    api.CreatePrimvar("selfShadow:normal", Sdf.ValueTypeNames.Normal3fArray, "uniform").Set([(0, 1, 0)] * 2)
    api.CreatePrimvar("selfShadow:depth", Sdf.ValueTypeNames.FloatArray, "uniform").Set([0.5, 0.5])
    stage.GetRootLayer().Save()
    _, hair, diag = read(path)
    assert "/hair" not in hair
    assert len(diag.lines) == 1 and "selfShadow" in diag.lines[0]


# -- meshes, cameras, lights, render settings -----------------------------------------------------
CUBE_POINTS = [(x, y, z) for x in (0, 1) for y in (0, 1) for z in (0, 1)]
CUBE_FACES = [[0, 1, 3, 2], [4, 6, 7, 5], [0, 4, 5, 1], [2, 3, 7, 6], [0, 2, 6, 4], [1, 5, 7, 3]]


def test_meshes_are_triangulated_and_closed_surfaces_detected(tmp_path):
    stage, path = new_stage(tmp_path)
    quad = UsdGeom.Mesh.Define(stage, "/quad")
    quad.CreatePointsAttr([(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0)])
    quad.CreateFaceVertexCountsAttr([4])
    quad.CreateFaceVertexIndicesAttr([0, 1, 2, 3])
    cube = UsdGeom.Mesh.Define(stage, "/cube")
    cube.CreatePointsAttr(CUBE_POINTS)
    cube.CreateFaceVertexCountsAttr([4] * 6)
    cube.CreateFaceVertexIndicesAttr(sum(CUBE_FACES, []))
    UsdGeom.PrimvarsAPI(cube).CreatePrimvar("displayColor", Sdf.ValueTypeNames.Color3fArray,
                                            "constant").Set([(0.2, 0.4, 0.6)])
    mixed = UsdGeom.Mesh.Define(stage, "/mixed")  # a triangle, a pentagon and a degenerate 2-gon
    mixed.CreatePointsAttr([(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0), (-1, 0.5, 0)])
    mixed.CreateFaceVertexCountsAttr([3, 5, 2])
    mixed.CreateFaceVertexIndicesAttr([0, 1, 2, 0, 1, 2, 3, 4, 0, 1])
    bad = UsdGeom.Mesh.Define(stage, "/bad")
    bad.CreatePointsAttr([(0, 0, 0), (1, 0, 0), (1, 1, 0)])
    bad.CreateFaceVertexCountsAttr([3])
    bad.CreateFaceVertexIndicesAttr([0, 1, 5])
    stage.GetRootLayer().Save()
    scene, _, diag = read(path)
    meshes = {m.path: m for m in scene.meshes()}
    assert sorted(meshes) == ["/cube", "/mixed", "/quad"]
    q = meshes["/quad"]
    assert q.triangles.dtype == np.int32 and q.triangles.shape == (2, 3) and not q.closed
    assert set(q.triangles.ravel()) == {0, 1, 2, 3}
    c = meshes["/cube"]
    assert c.triangles.shape == (12, 3) and c.closed
    assert c.display_color == pytest.approx((0.2, 0.4, 0.6))
    # the triangles cover the same area as the quads: 6 unit faces
    p = c.points[c.triangles].astype(float)
    area = 0.5 * np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1).sum()
    assert area == pytest.approx(6.0)
    assert meshes["/mixed"].triangles.shape == (1 + 3, 3)
    assert len(diag.lines) == 1 and "/bad" in diag.lines[0]


def test_cameras_perspective_and_orthographic(tmp_path):
    stage, path = new_stage(tmp_path)
    persp = UsdGeom.Camera.Define(stage, "/cams/persp")
    persp.AddTranslateOp().Set(Gf.Vec3d(0, 1, 10))
    persp.CreateFocalLengthAttr(35.0)
    persp.CreateHorizontalApertureAttr(36.0)
    persp.CreateVerticalApertureAttr(24.0)
    persp.CreateHorizontalApertureOffsetAttr(1.5)
    persp.CreateVerticalApertureOffsetAttr(-0.5)
    persp.CreateClippingRangeAttr(Gf.Vec2f(0.1, 500))
    ortho = UsdGeom.Camera.Define(stage, "/cams/ortho")
    ortho.CreateProjectionAttr("orthographic")
    ortho.CreateHorizontalApertureAttr(100.0)
    ortho.CreateVerticalApertureAttr(50.0)
    UsdGeom.Camera.Define(stage, "/cams/fallback")
    stage.GetRootLayer().Save()
    scene, _, _ = read(path)
    cams = {c.path: c for c in scene.cameras()}
    p = cams["/cams/persp"]
    assert p.projection == "perspective"
    assert (p.focal_length, p.horizontal_aperture, p.vertical_aperture) == pytest.approx((35, 36, 24))
    assert (p.horizontal_aperture_offset, p.vertical_aperture_offset) == pytest.approx((1.5, -0.5))
    assert p.clipping_range == pytest.approx((0.1, 500))
    np.testing.assert_allclose(translation(p.to_world), [0, 1, 10])
    o = cams["/cams/ortho"]
    assert o.projection == "orthographic"
    assert (o.horizontal_aperture, o.vertical_aperture) == pytest.approx((100, 50))
    f = cams["/cams/fallback"]
    assert (f.focal_length, f.horizontal_aperture, f.vertical_aperture) == pytest.approx((50, 20.955, 15.2908))
    assert f.clipping_range == pytest.approx((1, 1e6))


def test_lights_of_every_kind(tmp_path):
    stage, path = new_stage(tmp_path)
    kinds = {"distant": UsdLux.DistantLight, "sphere": UsdLux.SphereLight, "rect": UsdLux.RectLight,
             "disk": UsdLux.DiskLight, "dome": UsdLux.DomeLight}
    for i, (name, cls) in enumerate(kinds.items()):
        light = cls.Define(stage, f"/lights/{name}")
        light.CreateIntensityAttr(10.0 * (i + 1))
        light.CreateExposureAttr(float(i) - 1)
        light.CreateColorAttr(Gf.Vec3f(1, 0.5, 0.25 * i))
    UsdLux.SphereLight(stage.GetPrimAtPath("/lights/sphere")).CreateRadiusAttr(2.5)
    UsdLux.RectLight(stage.GetPrimAtPath("/lights/rect")).CreateWidthAttr(3.0)
    UsdLux.DistantLight(stage.GetPrimAtPath("/lights/distant")).CreateAngleAttr(1.0)
    UsdGeom.Xformable(stage.GetPrimAtPath("/lights/rect")).AddTranslateOp().Set(Gf.Vec3d(0, 5, 0))
    plain = UsdLux.DistantLight.Define(stage, "/lights/plain")
    stage.GetRootLayer().Save()
    scene, _, _ = read(path)
    lights = {li.path: li for li in scene.lights()}
    assert sorted(lights) == sorted([f"/lights/{n}" for n in kinds] + ["/lights/plain"])
    for i, name in enumerate(kinds):
        li = lights[f"/lights/{name}"]
        assert li.kind == name
        assert li.intensity == pytest.approx(10.0 * (i + 1)) and li.exposure == pytest.approx(i - 1)
        assert li.color == pytest.approx((1, 0.5, 0.25 * i))
        np.testing.assert_allclose(li.radiance, np.array([1, 0.5, 0.25 * i]) * 10 * (i + 1) * 2.0 ** (i - 1),
                                   rtol=1e-6)
    assert lights["/lights/sphere"].radius == 2.5
    assert lights["/lights/rect"].width == 3.0
    np.testing.assert_allclose(translation(lights["/lights/rect"].to_world), [0, 5, 0])
    assert lights["/lights/distant"].angle == 1.0
    p = lights["/lights/plain"]
    assert p.intensity == pytest.approx(plain.GetIntensityAttr().Get())  # the schema fallback
    assert p.angle == pytest.approx(0.53) and p.shadow


def test_light_colour_temperature(tmp_path):
    stage, path = new_stage(tmp_path)
    light = UsdLux.SphereLight.Define(stage, "/warm")
    light.CreateEnableColorTemperatureAttr(True)
    light.CreateColorTemperatureAttr(3000.0)
    stage.GetRootLayer().Save()
    scene, _, _ = read(path)
    r, g, b = scene.lights()[0].color
    assert r > g > b > 0


def test_render_settings_and_products_stage_default_first(tmp_path):
    stage, path = new_stage(tmp_path)
    cam = UsdGeom.Camera.Define(stage, "/cam")
    other = UsdRender.Settings.Define(stage, "/Render/aaa_other")
    main = UsdRender.Settings.Define(stage, "/Render/main")
    main.CreateResolutionAttr(Gf.Vec2i(640, 360))
    main.CreatePixelAspectRatioAttr(2.0)
    main.CreateAspectRatioConformPolicyAttr("cropAperture")
    main.CreateDataWindowNDCAttr(Gf.Vec4f(0.1, 0.2, 0.9, 0.8))
    main.CreateIncludedPurposesAttr(["default"])
    main.GetCameraRel().SetTargets([cam.GetPath()])
    product = UsdRender.Product.Define(stage, "/Render/main/beauty")
    product.CreateProductNameAttr("beauty.exr")
    product.CreateResolutionAttr(Gf.Vec2i(320, 180))
    plain = UsdRender.Product.Define(stage, "/Render/main/plain")
    main.GetProductsRel().SetTargets([product.GetPath(), plain.GetPath()])
    stage.SetMetadata("renderSettingsPrimPath", "/Render/main")
    stage.GetRootLayer().Save()
    scene, _, _ = read(path)
    records = scene.render_settings()
    assert [r.path for r in records] == ["/Render/main", "/Render/aaa_other"]
    r = records[0]
    assert r.is_stage_default and not records[1].is_stage_default
    assert r.camera == "/cam" and r.resolution == (640, 360) and r.pixel_aspect_ratio == 2.0
    assert r.aspect_ratio_conform_policy == "cropAperture"
    assert r.data_window_ndc == pytest.approx((0.1, 0.2, 0.9, 0.8))
    assert r.included_purposes == ["default"]
    beauty, plain_rec = r.products
    assert (beauty.product_name, beauty.resolution) == ("beauty.exr", (320, 180))
    assert beauty.camera is None and beauty.pixel_aspect_ratio is None  # only what the product authors
    assert plain_rec.resolution is None and plain_rec.data_window_ndc is None
    o = records[1]  # the fallbacks
    assert (o.resolution, o.pixel_aspect_ratio, o.aspect_ratio_conform_policy) == ((2048, 1080), 1.0,
                                                                                  "expandAperture")
    assert o.data_window_ndc == (0.0, 0.0, 1.0, 1.0) and o.included_purposes == ["default", "render"]


# -- bad input ------------------------------------------------------------------------------------
def _bad_stage(tmp_path, problem):
    stage, path = new_stage(tmp_path)
    add_curves(stage, "/good")
    c = add_curves(stage, "/bad", counts=(4, 4))
    if problem == "counts_sum":
        c.GetCurveVertexCountsAttr().Set(Vt.IntArray([4, 5]))
    elif problem == "widths_size":
        c.CreateWidthsAttr(Vt.FloatArray([0.1] * 5))
        c.SetWidthsInterpolation("vertex")
    elif problem == "negative_counts":
        c.GetCurveVertexCountsAttr().Set(Vt.IntArray([12, -4]))
    elif problem == "normals_size":
        c.CreateNormalsAttr(Vt.Vec3fArray([(0, 0, 1)] * 3))
    elif problem == "uv_size":
        UsdGeom.PrimvarsAPI(c).CreatePrimvar("st", Sdf.ValueTypeNames.TexCoord2fArray, "uniform").Set([(0, 0)] * 3)
    elif problem == "uv_empty":  # an empty array once crashed the reader
        UsdGeom.PrimvarsAPI(c).CreatePrimvar("st", Sdf.ValueTypeNames.TexCoord2fArray,
                                             "uniform").Set(Vt.Vec2fArray())
    stage.GetRootLayer().Save()
    return path


BAD = ["counts_sum", "widths_size", "negative_counts", "normals_size", "uv_size", "uv_empty"]


@pytest.mark.parametrize("problem", BAD)
def test_bad_prim_is_skipped_with_one_warning_naming_file_and_prim(tmp_path, problem):
    path = _bad_stage(tmp_path, problem)
    _, hair, diag = read(path)
    assert sorted(hair) == ["/good"]
    assert len(diag.lines) == 1, diag.lines
    line = diag.lines[0]
    assert "\n" not in line
    assert str(path) in line and "/bad" in line and "skipped" in line


@pytest.mark.parametrize("problem", BAD)
def test_bad_prim_under_strict_is_an_input_error(tmp_path, problem):
    path = _bad_stage(tmp_path, problem)
    with pytest.raises(InputError) as info:
        read(path, diagnostics=Diagnostics(strict=True, echo=False))[0].hair_prims()
    msg = str(info.value)
    assert str(path) in msg and "/bad" in msg and "\n" not in msg


def test_warning_is_echoed_to_stderr_once(tmp_path, capsys):
    path = _bad_stage(tmp_path, "counts_sum")
    scene = build_scene(str(path))  # default diagnostics echo
    scene.hair_prims()
    scene.hair_prims()  # cached: no second warning
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("hairusd: warning: ") and "/bad" in err[0]


def test_nan_points_are_reported(tmp_path):
    stage, path = new_stage(tmp_path)
    c = add_curves(stage, "/hair", counts=(4, 4))
    pts = np.array(c.GetPointsAttr().Get(), np.float32)
    pts[2, 1] = np.nan
    pts[5, 0] = np.inf
    c.GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(pts))
    stage.GetRootLayer().Save()
    _, hair, diag = read(path)
    assert hair["/hair"].nonfinite_points == 2
    assert len(diag.lines) == 1 and "2 NaN/inf points" in diag.lines[0] and "/hair" in diag.lines[0]


def test_curves_without_points_or_counts(tmp_path):
    stage, path = new_stage(tmp_path)
    c = UsdGeom.BasisCurves.Define(stage, "/noPoints")
    c.CreateCurveVertexCountsAttr([4])
    c = UsdGeom.BasisCurves.Define(stage, "/noCounts")
    c.CreatePointsAttr([(0, 0, 0)] * 4)
    UsdGeom.BasisCurves.Define(stage, "/empty")  # nothing authored: nothing to draw, nothing to say
    stage.GetRootLayer().Save()
    _, hair, diag = read(path)
    assert not hair
    assert len(diag.lines) == 2
    assert any("/noPoints" in x for x in diag.lines) and any("/noCounts" in x for x in diag.lines)


def test_too_short_curves_are_kept_with_a_warning(tmp_path):
    stage, path = new_stage(tmp_path)
    add_curves(stage, "/hair", counts=(4, 2, 5), basis="bspline")
    stage.GetRootLayer().Save()
    _, hair, diag = read(path)
    assert hair["/hair"].curve_count == 3
    assert len(diag.lines) == 1 and "1 curve(s) too short" in diag.lines[0]


def test_missing_and_unreadable_files_are_input_errors(tmp_path):
    with pytest.raises(InputError, match="no such file"):
        build_scene(str(tmp_path / "nope.usda"))
    garbage = tmp_path / "garbage.usda"
    garbage.write_bytes(b"\x00\x01 this is not usd \xff" * 50)
    with pytest.raises(InputError, match="garbage.usda"):
        build_scene(str(garbage))
    with pytest.raises(InputError, match="directory"):
        build_scene(str(tmp_path))


def test_time_sampled_only_curves_on_a_stage_without_a_time_range_are_read_at_the_first_sample(tmp_path):
    # USD value resolution reads no time samples at the default time: where the stage authored samples
    # but no time range (a Maya groom's single samples), the reader reads the earliest sample, as
    # peers do, and says so once in a note
    stage, path = new_stage(tmp_path)
    c = UsdGeom.BasisCurves.Define(stage, "/hair")
    c.CreateTypeAttr("linear")
    c.CreateCurveVertexCountsAttr().Set(Vt.IntArray([2]), 5)
    c.CreatePointsAttr().Set(Vt.Vec3fArray([(0, 0, 0), (0, 1, 0)]), 5)
    c.CreateWidthsAttr(Vt.FloatArray([0.1]))
    stage.GetRootLayer().Save()
    scene, hair, diag = read(path)
    assert scene.time == Usd.TimeCode(5) and list(hair) == ["/hair"] and not diag.lines
    assert len(diag.notes) == 1 and "first sample, time 5" in diag.notes[0]
    _, hair, diag = read(path, time=5)
    assert list(hair) == ["/hair"] and not diag.lines and not diag.notes
    _, hair, diag = read(path, time=Usd.TimeCode.Default())  # asked for the default time: nothing there
    assert not hair and len(diag.lines) == 1 and "/hair" in diag.lines[0] and "time samples" in diag.lines[0]


def test_mesh_with_negative_face_counts_is_skipped_not_a_crash(tmp_path):
    stage, path = new_stage(tmp_path)
    m = UsdGeom.Mesh.Define(stage, "/skin")
    m.CreatePointsAttr([(0, 0, 0), (1, 0, 0), (1, 1, 0)])
    m.CreateFaceVertexCountsAttr([5, -2])  # sums to the 3 indices: only the sign tells
    m.CreateFaceVertexIndicesAttr([0, 1, 2])
    stage.GetRootLayer().Save()
    scene, _, diag = read(path)
    assert scene.meshes() == []
    assert len(diag.lines) == 1 and "/skin" in diag.lines[0]
