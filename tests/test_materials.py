"""Hair materials as users author them (hairusd/scene/materials.py): the record each shader maps onto, the
colour the hair renders with, the binding kinds, and what an unknown shader or a broken network says.

The stages are tests/data/materials/stages/, written by tools/make_material_stages.py (the values they
author are read from that module). They are lit by a white dome alone, under which Kajiya-Kay renders a
hair's shading colour times a constant: the rendered colour's direction is the material's colour's.
Expected colours are computed here from the published formulas, not through hairusd's own functions.
"""
from __future__ import annotations

import importlib.util
import math

import numpy as np
import pytest

import hairusd  # noqa: F401  (registers the schema first)
from hairusd import _core
from hairusd.errors import Diagnostics, InputError
from hairusd.info import collect_info, format_info
from hairusd.render.delegate import RenderOptions
from hairusd.render.frame import render
from hairusd.scene.pipeline import build_scene
from hairusd.scene.materials import HairMaterial, prim_fiber_params

from helpers import REPO, TESTDATA

STAGES = REPO / "tests" / "data" / "materials" / "stages"
RES = (96, 72)
ANGLE_DEG = 1.0  # Kajiya-Kay: 0.001-0.06 deg for one colour, 0.13-0.47 where it varies (pixels weight curves unevenly)
_spec = importlib.util.spec_from_file_location("make_material_stages", REPO / "tools" / "make_material_stages.py")
AUTHORED = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(AUTHORED)

# Cycles' melanin parametrisation (d'Eon et al. 2011 as Cycles' Principled Hair scales it) and
# Chiang et al. 2016 eq. 9's colour <-> absorption polynomial
EUMELANIN, PHEOMELANIN = np.array([0.506, 0.841, 1.653]), np.array([0.343, 0.733, 1.924])


def chiang_f(b: float) -> float:
    return 5.969 - 0.215 * b + 2.532 * b ** 2 - 10.73 * b ** 3 + 5.574 * b ** 4 + 0.245 * b ** 5


def color_of(sigma, b: float) -> np.ndarray:
    return np.exp(-np.sqrt(np.asarray(sigma)) * chiang_f(b))


def angle(a, b) -> float:
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    return math.degrees(math.acos(min(1.0, float(a @ b / (np.linalg.norm(a) * np.linalg.norm(b))))))


def stage(name: str) -> str:
    return str(STAGES / f"{name}.usda")


def hair_of(name: str, diagnostics=None) -> dict:
    scene = build_scene(stage(name), diagnostics=diagnostics or Diagnostics(echo=False))
    return {h.path.rsplit("/", 1)[-1]: h for h in scene.hair_prims()}


def rendered(name: str, diagnostics=None) -> np.ndarray:
    """The stage under Kajiya-Kay, whose diffuse term shows a colour as it is (the fibre model shows the
    absorption the colour stands for, with its white sheen: test_the_fibre_shading_takes_the_materials_record)."""
    result, _, _ = render(stage(name), resolution=RES, diagnostics=diagnostics or Diagnostics(echo=False),
                          options=RenderOptions(shading="kajiya-kay"))
    return result.rgba


@pytest.mark.parametrize("name", ["arnold_standard_hair", "mtlx_chiang_melanin", "mtlx_chiang_color"])
def test_the_fibre_shading_takes_the_materials_record(name):
    """Under the default fibre shading each row's model is built from the bound material's FiberParams, with
    its per-lobe tints as the lobe colours (hairusd.lobes)."""
    from hairusd.lobes import core_controls
    from hairusd.render.delegate import fiber_model, fiber_rows, hairtype_tables, with_controls
    from hairusd.scene.materials import prim_fiber_params

    scene = build_scene(stage(name), diagnostics=Diagnostics(echo=False))
    checked = 0
    for hair in scene.hair_prims():
        if hair.material is None or not hair.material.is_understood:
            continue
        models, _ = fiber_rows(hair, hairtype_tables(hair))  # hairtype_tables applies material_color
        want = prim_fiber_params(hair, len(models))
        for model, params in zip(models, want):
            assert model is fiber_model(with_controls(params, core_controls(None, hair.material.lobes)))
            checked += 1
    assert checked >= 1


def mean_color(rgba: np.ndarray, cols=slice(None), rows=slice(None)) -> np.ndarray:
    """The mean un-premultiplied colour of the pixels the hair mostly covers."""
    part = rgba[rows, cols]
    alpha = part[..., 3]
    hit = alpha > 0.3
    assert hit.sum() > 100, "the region shows too little hair to measure"
    return (part[..., :3][hit] / alpha[hit][:, None]).mean(axis=0)


LEFT, RIGHT = slice(0, RES[0] // 2), slice(RES[0] // 2, None)


@pytest.fixture(scope="module")
def plain():
    """The groom without a material: the hairtype-less default colour."""
    return rendered("groom")


def test_stages_are_what_the_tool_writes(tmp_path):
    """The committed stages are reproducible: the tool writes the same bytes."""
    for write in AUTHORED.WRITERS:
        write(tmp_path)
    names = sorted(p.name for p in STAGES.glob("*.usda"))
    assert names == sorted(p.name for p in tmp_path.glob("*.usda"))
    for name in names:
        assert (tmp_path / name).read_bytes() == (STAGES / name).read_bytes(), name


def test_record_defaults_are_the_core_fiber_params():
    rec, core = HairMaterial(), _core.FiberParams()
    for name in ("absorption", "melanin", "melanin_redness", "roughness", "radial_roughness", "alpha", "eta"):
        assert getattr(rec, name) == getattr(core, name), name
    for name in ("tint", "color", "sigma_a"):
        assert list(getattr(rec, name)) == list(getattr(core, name)), name


def test_arnold_standard_hair(plain):
    """melanin and redness as Cycles reads them, the base colour as a dye (absorptions add), anisotropic
    roughness, ior and shift: the record; the hair renders the colour of that absorption."""
    hair = hair_of("arnold_standard_hair")
    v = AUTHORED.HAIR
    for name in ("Left", "Right"):  # bound to their parent: inherited by both
        m = hair[name].material
        assert m.shader_id == "arnold:standard_hair" and m.material == "/Looks/Hair"
        assert m.absorption == _core.FiberAbsorption.MELANIN
        assert m.melanin == pytest.approx(v["melanin"]) and m.melanin_redness == pytest.approx(v["melanin_redness"])
        assert m.tint == pytest.approx(v["base_color"])
        assert (m.roughness, m.radial_roughness, m.alpha, m.eta) == pytest.approx(
            (v["roughness"], v["roughness_azimuthal"], v["shift"], v["ior"]))
    b = v["roughness_azimuthal"]
    conc = -math.log(1 - v["melanin"])
    sigma = conc * (1 - v["melanin_redness"]) * EUMELANIN + conc * v["melanin_redness"] * PHEOMELANIN
    sigma = sigma + (np.log(v["base_color"]) / chiang_f(b)) ** 2
    expected = color_of(sigma, b)
    np.testing.assert_allclose(hair["Left"].material.curve_color.reshape(3), expected, rtol=1e-4)
    rgba = rendered("arnold_standard_hair")
    assert angle(mean_color(rgba), expected) < ANGLE_DEG
    assert angle(mean_color(plain), expected) > 10 * ANGLE_DEG  # (what it rendered before: the default)


def test_arnold_standard_surface_ramp_root_to_tip_and_by_user_data():
    """ramp_rgb type v colours each strand root -> tip (Left); type custom, fed by user_data_float reading a
    per-curve primvar, colours each curve by its value (Right)."""
    hair = hair_of("arnold_ramp")
    left = hair["Left"].material.curve_color
    assert left.shape == (1, 16, 3)
    np.testing.assert_allclose(left[0, 0], AUTHORED.RAMP_ROOT, atol=1e-6)
    np.testing.assert_allclose(left[0, -1], AUTHORED.RAMP_TIP, atol=1e-6)
    np.testing.assert_allclose(left[0, 8], np.array(AUTHORED.RAMP_ROOT) + 8 / 15 * (
        np.array(AUTHORED.RAMP_TIP) - AUTHORED.RAMP_ROOT), atol=1e-6)
    right = hair["Right"]
    shade = np.linspace(0.05, 1.0, AUTHORED.HAIRS)[:, None] / 2 + 0.5
    by_shade = (1 - shade) * np.array(AUTHORED.CUSTOM_LEFT) + shade * np.array(AUTHORED.CUSTOM_RIGHT)
    np.testing.assert_allclose(right.material.curve_color[:, 0], by_shade, atol=1e-5)
    rgba = rendered("arnold_ramp")
    H = RES[1]
    tips, roots = mean_color(rgba, LEFT, slice(0, H // 3)), mean_color(rgba, LEFT, slice(2 * H // 3, None))
    assert angle(tips, AUTHORED.RAMP_TIP) < angle(tips, AUTHORED.RAMP_ROOT)
    assert angle(roots, AUTHORED.RAMP_ROOT) < angle(roots, AUTHORED.RAMP_TIP)
    assert angle(mean_color(rgba, LEFT), left[0].mean(axis=0)) < ANGLE_DEG
    assert angle(mean_color(rgba, RIGHT), by_shade.mean(axis=0)) < ANGLE_DEG


def test_arnold_user_data_rgb():
    hair = hair_of("arnold_user_data")
    rgba = rendered("arnold_user_data")
    for name, cols in (("Left", LEFT), ("Right", RIGHT)):
        m = hair[name].material
        assert m.curve_color.shape == (AUTHORED.HAIRS, 1, 3)
        assert angle(mean_color(rgba, cols), m.curve_color[:, 0].mean(axis=0)) < ANGLE_DEG
    assert angle(mean_color(rgba, LEFT), AUTHORED.TIP_LEFT) < angle(mean_color(rgba, LEFT), AUTHORED.TIP_RIGHT)


def test_materialx_chiang_absorption_from_melanin(plain):
    """ND_deon_hair_absorption_from_melanin as MaterialX defines it (its own eumelanin and pheomelanin
    colours) gives the record's sigma_a; ND_chiang_hair_roughness its roughness; cuticle_angle 0.52 is
    3.6 degrees."""
    m = hair_of("mtlx_chiang_melanin")["Left"].material
    c = AUTHORED.CHIANG
    assert m.shader_id == "ND_chiang_hair_bsdf" and m.absorption == _core.FiberAbsorption.SIGMA_A
    assert (m.roughness, m.radial_roughness, m.eta) == pytest.approx((c["longitudinal"], c["azimuthal"], c["ior"]))
    assert m.alpha == pytest.approx((c["cuticle_angle"] - 0.5) * 180.0, abs=1e-4)
    conc, red = AUTHORED.MELANIN["melanin_concentration"], AUTHORED.MELANIN["melanin_redness"]
    eu, pheo = -np.log([0.657704, 0.498077, 0.254107]), -np.log([0.829444, 0.670320, 0.349938])
    amount = -math.log(1 - conc)
    sigma = amount * (1 - red) * eu + amount * red * pheo
    assert m.sigma_a == pytest.approx(tuple(sigma), rel=1e-5)
    assert (m.melanin, m.melanin_redness) == pytest.approx((conc, red))
    expected = color_of(sigma, c["azimuthal"])
    assert angle(mean_color(rendered("mtlx_chiang_melanin")), expected) < ANGLE_DEG
    assert angle(mean_color(plain), expected) > 10 * ANGLE_DEG


def test_materialx_chiang_absorption_from_color():
    """ND_chiang_hair_absorption_from_color at the bsdf's own radial roughness is the record's colour
    absorption: the hair renders that colour."""
    m = hair_of("mtlx_chiang_color")["Right"].material
    assert m.absorption == _core.FiberAbsorption.COLOR
    assert m.color == pytest.approx(AUTHORED.ABSORB_COLOR)
    assert m.fiber_params().resolved_sigma_a() == pytest.approx(
        tuple((np.log(AUTHORED.ABSORB_COLOR) / chiang_f(AUTHORED.CHIANG["azimuthal"])) ** 2), rel=1e-4)
    assert angle(mean_color(rendered("mtlx_chiang_color")), AUTHORED.ABSORB_COLOR) < ANGLE_DEG


def test_usd_preview_surface_constant_and_primvar_reader():
    hair = hair_of("preview_surface")
    rgba = rendered("preview_surface")
    assert hair["Left"].material.color == pytest.approx(AUTHORED.PREVIEW)
    assert angle(mean_color(rgba, LEFT), AUTHORED.PREVIEW) < ANGLE_DEG
    right = hair["Right"].material.curve_color[:, 0]
    shade = np.linspace(0.05, 1.0, AUTHORED.HAIRS)[:, None] / 2 + 0.5
    tip = (1 - shade) * np.array(AUTHORED.TIP_LEFT) + shade * np.array(AUTHORED.TIP_RIGHT)
    np.testing.assert_allclose(right, tip, atol=1e-6)
    assert angle(mean_color(rgba, RIGHT), tip.mean(axis=0)) < ANGLE_DEG


def test_unknown_shader_is_one_note_and_keeps_the_hairtype_shading(plain):
    diag = Diagnostics(echo=False)
    hair = hair_of("unknown_shader", diag)
    assert not hair["Left"].material.is_understood and hair["Left"].material.shader_id == "arnold:toon"
    notes = [n for n in diag.notes if "not understood" in n]
    assert len(notes) == 1, diag.notes  # one material, two prims: said once
    assert "/Looks/Toon/Surface (arnold:toon)" in notes[0] and "unknown_shader.usda" in notes[0]
    assert not diag.lines
    np.testing.assert_array_equal(rendered("unknown_shader"), plain)
    assert prim_fiber_params(hair["Left"], 3) == [None, None, None]


def test_an_unknown_pattern_node_in_real_arnold_usd_data_is_named():
    """arnold-usd's own test stage: a standard_surface whose base_color is a checkerboard."""
    diag = Diagnostics(echo=False)
    build_scene(str(TESTDATA / "dcc" / "linear_vertex_st.usda"), diagnostics=diag).hair_prims()
    notes = [n for n in diag.notes if "not understood" in n]
    assert len(notes) == 1 and "arnold:checkerboard" in notes[0] and "arnold:standard_surface" in notes[0]


def test_broken_networks_are_one_warning_each_naming_file_and_prim(plain):
    diag = Diagnostics(echo=False)
    hair = hair_of("broken", diag)
    assert len(diag.lines) == 2, diag.lines
    missing, cycle = sorted(diag.lines, key=lambda line: "cycle" in line)
    assert "broken.usda" in missing and "/Looks/Missing/Surface.inputs:base_color" in missing
    assert "/Looks/Missing/Gone" in missing
    assert "broken.usda" in cycle and "cycle through /Looks/Cycle/" in cycle
    assert not any(h.material.is_understood for h in hair.values())
    np.testing.assert_array_equal(rendered("broken"), plain)
    with pytest.raises(InputError, match="broken shading network"):
        hair_of("broken", Diagnostics(echo=False, strict=True))


@pytest.mark.parametrize("name, left, right", [
    ("inherited", "RED", "RED"),  # a binding on the parent
    ("collection", "RED", "GREEN"),  # the parent's collection binding is stronger than its direct one
    ("purpose", "BLUE", None),  # the render purpose's binding over all-purpose and preview ones
])
def test_binding_kinds(name, left, right, plain):
    hair = hair_of(name)
    rgba = rendered(name)
    for prim, cols, colour in (("Left", LEFT, left), ("Right", RIGHT, right)):
        if colour is None:
            assert hair[prim].material is None
            np.testing.assert_array_equal(rgba[:, cols], plain[:, cols])
            continue
        want = getattr(AUTHORED, colour)
        assert hair[prim].material.material == f"/Looks/{colour.title()}"
        assert hair[prim].material.color == pytest.approx(want)
        assert angle(mean_color(rgba, cols), want) < ANGLE_DEG


def test_material_colour_replaces_hairtype_colour(tmp_path):
    """On a prim with hairtypes (the sample furball's fur) the material's colour wins over every
    hairtype row and map; the prim keeps its hairtypes' other attributes."""
    from pxr import Gf, Sdf, Usd, UsdShade

    from hairusd.render.delegate import hairtype_tables

    sample = REPO / "sample_stages" / "furball.usda"
    unbound = {h.path: h for h in build_scene(str(sample), diagnostics=Diagnostics(echo=False)).hair_prims()
               if h.hair_types}
    assert unbound, "the sample's fur has hairtypes"
    path = tmp_path / "furball_bound.usda"
    stage = Usd.Stage.CreateNew(str(path))
    stage.GetRootLayer().subLayerPaths.append(str(sample))
    surf = UsdShade.Shader.Define(stage, "/Looks/Blue/Surface")
    surf.CreateIdAttr("UsdPreviewSurface")
    surf.CreateInput("diffuseColor", Sdf.ValueTypeNames.Color3f).Set(Gf.Vec3f(*AUTHORED.BLUE))
    mat = UsdShade.Material.Define(stage, "/Looks/Blue")
    mat.CreateSurfaceOutput().ConnectToSource(surf.ConnectableAPI(), "surface")
    for prim_path in unbound:
        UsdShade.MaterialBindingAPI.Apply(stage.OverridePrim(prim_path)).Bind(mat)
    stage.GetRootLayer().Save()
    for bound in build_scene(str(path), diagnostics=Diagnostics(echo=False)).hair_prims():
        if bound.path not in unbound:
            continue
        colors, opacity, shading = hairtype_tables(bound).per_curve()
        np.testing.assert_allclose(colors.reshape(-1, 3), np.broadcast_to(AUTHORED.BLUE, (colors.size // 3, 3)),
                                   atol=1e-6)
        _, opacity0, shading0 = hairtype_tables(unbound[bound.path]).per_curve()
        np.testing.assert_array_equal(opacity, opacity0)
        np.testing.assert_array_equal(shading, shading0)


def test_prim_fiber_params_hand_the_record_to_every_row():
    hair = hair_of("arnold_standard_hair")["Left"]
    rows = prim_fiber_params(hair, 2)
    assert len(rows) == 2 and rows[0] is rows[1]
    p = rows[0]
    assert p.absorption == _core.FiberAbsorption.MELANIN
    assert (p.melanin, p.roughness, p.radial_roughness, p.alpha, p.eta) == pytest.approx((0.35, 0.25, 0.4, 4.0, 1.6))
    assert p.tint == pytest.approx(AUTHORED.HAIR["base_color"])
    assert prim_fiber_params(hair_of("groom")["Left"], 1) == [None]


def test_info_says_which_material_and_what_was_understood():
    info = collect_info(stage("arnold_ramp"), diagnostics=Diagnostics(echo=False))
    left, right = info["hair"]
    assert left["material"]["path"] == "/Looks/RootToTip" and left["material"]["understood"]
    assert left["material"]["fiber"]["absorption"] == "color"
    assert left["material"]["color_varies"] == {"per_curve": False, "along_strand": True}
    assert right["material"]["color_varies"] == {"per_curve": True, "along_strand": False}
    text = format_info(info)
    assert "material /Looks/RootToTip: /Looks/RootToTip/Surface (arnold:standard_surface)" in text
    assert "ramp_rgb v" in text and "ramp_rgb custom" in text and "primvar shade (uniform)" in text
    text = format_info(collect_info(stage("unknown_shader"), diagnostics=Diagnostics(echo=False)))
    assert "material /Looks/Toon: /Looks/Toon/Surface (arnold:toon) not understood" in text
    assert collect_info(stage("groom"), diagnostics=Diagnostics(echo=False))["hair"][0]["material"] is None


def test_instances_get_their_prototypes_material(tmp_path):
    """A PointInstancer's prototype bound to a material, and a native instance bound on its instance root:
    every instance reads the material (once per prototype and material)."""
    from pxr import Gf, Sdf, Usd, UsdGeom, UsdShade

    path = tmp_path / "instances.usda"
    st = Usd.Stage.CreateNew(str(path))
    st.GetRootLayer().subLayerPaths.append(stage("groom"))
    mat = UsdShade.Material.Define(st, "/Looks/Blue")
    surf = UsdShade.Shader.Define(st, "/Looks/Blue/Surface")
    surf.CreateIdAttr("UsdPreviewSurface")
    surf.CreateInput("diffuseColor", Sdf.ValueTypeNames.Color3f).Set(Gf.Vec3f(*AUTHORED.BLUE))
    mat.CreateSurfaceOutput().ConnectToSource(surf.ConnectableAPI(), "surface")
    inst = UsdGeom.PointInstancer.Define(st, "/World/Instancer")
    proto = st.DefinePrim("/World/Instancer/Protos/Tuft")
    proto.GetReferences().AddInternalReference("/World/Groom/Left")
    inst.CreatePrototypesRel().SetTargets([proto.GetPath()])
    inst.CreateProtoIndicesAttr([0, 0])
    inst.CreatePositionsAttr([Gf.Vec3f(0, 0, -3), Gf.Vec3f(1, 0, -3)])
    UsdShade.MaterialBindingAPI.Apply(proto).Bind(mat)
    native = st.DefinePrim("/World/Native")
    native.GetReferences().AddInternalReference("/World/Groom")
    native.SetInstanceable(True)
    UsdShade.MaterialBindingAPI.Apply(native).Bind(mat)
    st.GetRootLayer().Save()
    hair = build_scene(str(path), diagnostics=Diagnostics(echo=False)).hair_prims()
    bound = {h.path: h.material for h in hair if h.material is not None}
    assert sorted(bound) == ["/World/Instancer[0]/World/Instancer/Protos/Tuft",
                             "/World/Instancer[1]/World/Instancer/Protos/Tuft",
                             "/World/Native/Left", "/World/Native/Right"]
    assert all(m.color == pytest.approx(AUTHORED.BLUE) for m in bound.values())
    assert bound["/World/Instancer[0]/World/Instancer/Protos/Tuft"] is \
        bound["/World/Instancer[1]/World/Instancer/Protos/Tuft"]
    assert {h.path for h in hair if h.material is None} == {"/World/Groom/Left", "/World/Groom/Right"}


def test_node_graphs_and_interface_inputs_are_followed(tmp_path):
    """A MaterialX network as a NodeGraph (its output feeding the ND_surface's bsdf) whose melanin comes
    from the Material's interface input: read through both."""
    from pxr import Sdf, Usd, UsdShade

    path = tmp_path / "graph.usda"
    st = Usd.Stage.CreateNew(str(path))
    st.GetRootLayer().subLayerPaths.append(stage("groom"))
    mat = UsdShade.Material.Define(st, "/Looks/Graph")
    melanin = mat.CreateInput("melanin", Sdf.ValueTypeNames.Float)
    melanin.Set(0.6)
    graph = UsdShade.NodeGraph.Define(st, "/Looks/Graph/Hair")
    inner = graph.CreateInput("melanin", Sdf.ValueTypeNames.Float)
    inner.ConnectToSource(melanin)
    absorb = UsdShade.Shader.Define(st, "/Looks/Graph/Hair/Melanin")
    absorb.CreateIdAttr("ND_deon_hair_absorption_from_melanin")
    absorb.CreateInput("melanin_concentration", Sdf.ValueTypeNames.Float).ConnectToSource(inner)
    bsdf = UsdShade.Shader.Define(st, "/Looks/Graph/Hair/Bsdf")
    bsdf.CreateIdAttr("ND_chiang_hair_bsdf")
    bsdf.CreateInput("absorption_coefficient", Sdf.ValueTypeNames.Vector3f).ConnectToSource(
        absorb.ConnectableAPI(), "absorption")
    graph.CreateOutput("bsdf", Sdf.ValueTypeNames.Token).ConnectToSource(bsdf.ConnectableAPI(), "out")
    surface = UsdShade.Shader.Define(st, "/Looks/Graph/Surface")
    surface.CreateIdAttr("ND_surface")
    surface.CreateInput("bsdf", Sdf.ValueTypeNames.Token).ConnectToSource(graph.GetOutput("bsdf"))
    mat.CreateSurfaceOutput("mtlx").ConnectToSource(surface.ConnectableAPI(), "out")
    UsdShade.MaterialBindingAPI.Apply(st.OverridePrim("/World/Groom")).Bind(mat)
    st.GetRootLayer().Save()
    m = next(h.material for h in build_scene(str(path), diagnostics=Diagnostics(echo=False)).hair_prims())
    assert m.is_understood and m.shader == "/Looks/Graph/Hair/Bsdf"
    assert m.melanin == pytest.approx(0.6) and m.melanin_redness == pytest.approx(0.5)  # the helper's default


def test_a_primvar_reader_of_vertex_colour_draws_it_along_the_strand(tmp_path):
    """UsdPreviewSurface reading a vertex primvar (here displayColor itself) colours each strand root -> tip
    as the display colour alone does: the same image, to float rounding."""
    from pxr import Sdf, Usd, UsdGeom, UsdShade, Vt

    def write(path, bind):
        st = Usd.Stage.CreateNew(str(path))
        st.GetRootLayer().subLayerPaths.append(stage("groom"))
        for name in ("Left", "Right"):
            prim = st.OverridePrim(f"/World/Groom/{name}")
            t = np.tile(np.linspace(0.0, 1.0, AUTHORED.POINTS), AUTHORED.HAIRS)[:, None]
            col = (1 - t) * np.array(AUTHORED.BLUE) + t * np.array(AUTHORED.YELLOW)
            UsdGeom.PrimvarsAPI(prim).CreatePrimvar("displayColor", Sdf.ValueTypeNames.Color3fArray,
                                                    UsdGeom.Tokens.vertex).Set(
                Vt.Vec3fArray.FromNumpy(col.astype(np.float32)))
        if bind:
            surf = UsdShade.Shader.Define(st, "/Looks/Shown/Surface")
            surf.CreateIdAttr("UsdPreviewSurface")
            reader = UsdShade.Shader.Define(st, "/Looks/Shown/Reader")
            reader.CreateIdAttr("UsdPrimvarReader_float3")
            reader.CreateInput("varname", Sdf.ValueTypeNames.Token).Set("displayColor")
            surf.CreateInput("diffuseColor", Sdf.ValueTypeNames.Color3f).ConnectToSource(
                reader.ConnectableAPI(), "result")
            mat = UsdShade.Material.Define(st, "/Looks/Shown")
            mat.CreateSurfaceOutput().ConnectToSource(surf.ConnectableAPI(), "surface")
            UsdShade.MaterialBindingAPI.Apply(st.OverridePrim("/World/Groom")).Bind(mat)
        st.GetRootLayer().Save()
        return str(path)

    shown = write(tmp_path / "shown.usda", True)
    m = build_scene(shown, diagnostics=Diagnostics(echo=False)).hair_prims()[0].material
    assert m.curve_color.shape == (AUTHORED.HAIRS, 16, 3)
    np.testing.assert_allclose(m.curve_color[:, 0], np.broadcast_to(AUTHORED.BLUE, (AUTHORED.HAIRS, 3)), atol=1e-6)
    np.testing.assert_allclose(m.curve_color[:, -1], np.broadcast_to(AUTHORED.YELLOW, (AUTHORED.HAIRS, 3)), atol=1e-6)
    a = render(shown, resolution=RES, diagnostics=Diagnostics(echo=False))[0].rgba
    b = render(write(tmp_path / "plain.usda", False), resolution=RES, diagnostics=Diagnostics(echo=False))[0].rgba
    # linear curves: the 16 samples are linear between the points too (measured 1.8e-7, float rounding)
    assert np.abs(a - b).max() < 1e-5


def test_ramp_interpolations():
    """Arnold ramp interpolation per key: 0 constant (the key's colour up to the next key), 1 linear,
    others Catmull-Rom through the neighbouring keys (through the keys themselves)."""
    from hairusd.scene.shader_networks import _ramp_curve

    pos, cols = [0.0, 0.5, 1.0], [(0.0, 0.0, 0.0), (1.0, 0.5, 0.25), (0.0, 1.0, 0.0)]
    t = np.array([0.0, 0.25, 0.5, 0.75, 1.0]).reshape(-1, 1)
    step = _ramp_curve(pos, cols, [0, 0, 0], t)
    np.testing.assert_array_equal(step[:, 0], [0.0, 0.0, 1.0, 1.0, 0.0])
    lin = _ramp_curve(pos, cols, [1, 1, 1], t)
    np.testing.assert_allclose(lin[1], [0.5, 0.25, 0.125])
    smooth = _ramp_curve(pos, cols, [2, 2, 2], t)
    np.testing.assert_allclose(smooth[[0, 2, 4]], np.array(cols), atol=1e-12)
    # uniform Catmull-Rom with clamped ends at the first interval's middle: 0.5 (2 P1 + (P2 - P0) / 2 + ...)
    p0, p1, p2, p3 = (np.array(c) for c in (cols[0], cols[0], cols[1], cols[2]))
    f = 0.5
    want = 0.5 * (2 * p1 + (-p0 + p2) * f + (2 * p0 - 5 * p1 + 4 * p2 - p3) * f ** 2 + (-p0 + 3 * p1 - 3 * p2 + p3) * f ** 3)
    np.testing.assert_allclose(smooth[1], want, atol=1e-12)
    # unsorted keys are sorted with their colours
    np.testing.assert_allclose(_ramp_curve(pos[::-1], cols[::-1], [1, 1, 1], t), lin)


def test_a_ramp_key_fed_by_a_node_is_not_understood(tmp_path):
    from pxr import Sdf, Usd, UsdShade

    path = tmp_path / "keyed.usda"
    st = Usd.Stage.CreateNew(str(path))
    st.GetRootLayer().subLayerPaths.append(stage("groom"))
    surf = AUTHORED._shader(st, "/Looks/Keyed/Surface", "arnold:standard_surface")
    ramp = AUTHORED._ramp(st, "/Looks/Keyed/Ramp", "v", [(0.0, AUTHORED.RED), (1.0, AUTHORED.GREEN)])
    data = AUTHORED._shader(st, "/Looks/Keyed/Data", "arnold:user_data_rgb", attribute="tipColor")
    ramp.GetPrim().CreateAttribute("inputs:color:i0", Sdf.ValueTypeNames.Color3f).AddConnection(
        data.GetPath().AppendProperty("outputs:out"))
    AUTHORED._connect(surf, "base_color", Sdf.ValueTypeNames.Color3f, ramp, "out")
    UsdShade.MaterialBindingAPI.Apply(st.OverridePrim("/World/Groom")).Bind(
        AUTHORED._material(st, "/Looks/Keyed", surf, "arnold"))
    st.GetRootLayer().Save()
    diag = Diagnostics(echo=False)
    hair = build_scene(str(path), diagnostics=diag).hair_prims()
    assert not hair[0].material.is_understood
    assert len(diag.notes) == 1 and "inputs:color:i0: a ramp key fed by a node" in diag.notes[0]


def test_a_bound_prim_without_hairtypes_keeps_its_display_opacity_along_the_strand(tmp_path):
    """The material replaces the colour only: vertex displayOpacity still fades each strand root -> tip
    (the image equals the unbound prim's with the material's colour as its displayColor)."""
    from pxr import Gf, Sdf, Usd, UsdGeom, UsdShade, Vt

    def write(path, bind):
        st = Usd.Stage.CreateNew(str(path))
        st.GetRootLayer().subLayerPaths.append(stage("groom"))
        t = np.tile(np.linspace(0.0, 1.0, AUTHORED.POINTS), AUTHORED.HAIRS)
        for name in ("Left", "Right"):
            pv = UsdGeom.PrimvarsAPI(st.OverridePrim(f"/World/Groom/{name}"))
            pv.CreatePrimvar("displayOpacity", Sdf.ValueTypeNames.FloatArray, UsdGeom.Tokens.vertex).Set(
                Vt.FloatArray((1.0 - 0.8 * t).tolist()))
            if not bind:
                pv.CreatePrimvar("displayColor", Sdf.ValueTypeNames.Color3fArray, UsdGeom.Tokens.constant).Set(
                    Vt.Vec3fArray([Gf.Vec3f(*AUTHORED.GREEN)]))
        if bind:
            UsdShade.MaterialBindingAPI.Apply(st.OverridePrim("/World/Groom")).Bind(
                AUTHORED._flat(st, "/Looks/Green", AUTHORED.GREEN))
        st.GetRootLayer().Save()
        return str(path)

    a = render(write(tmp_path / "bound.usda", True), resolution=RES, diagnostics=Diagnostics(echo=False))[0].rgba
    b = render(write(tmp_path / "plain.usda", False), resolution=RES, diagnostics=Diagnostics(echo=False))[0].rgba
    H = RES[1]
    assert a[: H // 3, ..., 3].mean() < 0.6 * a[2 * H // 3:, ..., 3].mean()  # the tips fade
    assert np.abs(a - b).max() < 1e-5
