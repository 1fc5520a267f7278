#!/usr/bin/env python3
"""Write the material test stages (tests/data/materials/stages/): hair bound to the materials users author.

``groom.usda`` holds the scene every stage sublayers: a camera looking at two hair prims side by side,
``/World/Groom/Left`` and ``/World/Groom/Right`` (straight, slightly leaning strands growing up +Y, roots
at the bottom of the image, tips at the top), lit by a white dome alone, so that a hair's rendered colour
is its shading colour times a constant; each curve carries ``primvars:shade`` (uniform float, 0 at the
left edge to 1 at the right) and ``primvars:tipColor`` (uniform colour, a blend from blue to orange across
the same span) for the nodes that read primvars. Every other stage adds one material network and its
binding:

- ``arnold_standard_hair.usda``: Arnold standard_hair (melanin, redness, anisotropic roughness, ior, shift,
  a TRT tint),
  bound to ``/World/Groom`` (inherited by both prims);
- ``arnold_ramp.usda``: Arnold standard_surface whose base_color is a ``ramp_rgb``: type v (root -> tip) on
  Left, type custom fed by ``user_data_float`` (shade) on Right;
- ``arnold_user_data.usda``: standard_surface base_color from ``user_data_rgb`` (tipColor);
- ``mtlx_chiang_melanin.usda`` / ``mtlx_chiang_color.usda``: MaterialX ``ND_chiang_hair_bsdf`` (a TT tint)
  under an ``ND_surface``, roughness from ``ND_chiang_hair_roughness``, absorption from
  ``ND_deon_hair_absorption_from_melanin`` / ``ND_chiang_hair_absorption_from_color``;
- ``preview_surface.usda``: UsdPreviewSurface diffuseColor, constant on Left, from a
  ``UsdPrimvarReader_float3`` (tipColor) on Right;
- ``unknown_shader.usda``: a shader hairusd does not read (``arnold:toon``);
- ``inherited.usda``, ``collection.usda``, ``purpose.usda``: one binding kind each (see ``binding_*``);
- ``broken.usda``: a connection to a node that does not exist (Left) and a connection cycle (Right).

    python tools/make_material_stages.py [--out DIR]

Deterministic (seeded numpy, no timestamps): every run writes the same bytes.
"""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from pxr import Gf, Sdf, Usd, UsdGeom, UsdLux, UsdShade, Vt

REPO = Path(__file__).resolve().parents[1]
OUT = REPO / "tests" / "data" / "materials" / "stages"
HAIRS, POINTS = 120, 6  # per prim
COLOR3 = Sdf.ValueTypeNames.Color3f
FLOAT = Sdf.ValueTypeNames.Float
TOKEN = Sdf.ValueTypeNames.Token

# the authored values the tests read back (tests/test_materials.py imports this module)
RAMP_ROOT, RAMP_TIP = (0.08, 0.12, 0.45), (0.85, 0.62, 0.3)  # distinct hues: the test tells root from tip
CUSTOM_LEFT, CUSTOM_RIGHT = (0.7, 0.1, 0.1), (0.1, 0.6, 0.2)  # the custom ramp's keys at shade 0 and 1
TIP_LEFT, TIP_RIGHT = (0.1, 0.2, 0.8), (0.9, 0.5, 0.1)  # tipColor across the groom
PREVIEW = (0.2, 0.45, 0.7)
HAIR = dict(melanin=0.35, melanin_redness=0.7, roughness=0.25, roughness_azimuthal=0.4, ior=1.6, shift=4.0,
            base_color=(1.0, 0.9, 0.8), specular2_tint=(1.0, 0.8, 0.6))  # (the TRT lobe's colour)
CHIANG = dict(longitudinal=0.2, azimuthal=0.35, cuticle_angle=0.52, ior=1.5)
CHIANG_TINT_TT = (0.9, 0.7, 0.5)  # the TT lobe's colour
MELANIN = dict(melanin_concentration=0.3, melanin_redness=0.5)
ABSORB_COLOR = (0.55, 0.25, 0.1)
RED, GREEN, BLUE, YELLOW = (0.8, 0.1, 0.1), (0.1, 0.7, 0.1), (0.1, 0.2, 0.9), (0.9, 0.8, 0.1)


def _hair(stage: Usd.Stage, path: str, x0: float, x1: float, rng) -> None:
    """HAIRS straight strands of POINTS points, roots spread over x in [x0, x1] and z in [-0.3, 0.3]."""
    x = np.linspace(x0, x1, HAIRS)
    z = rng.uniform(-0.3, 0.3, HAIRS)
    lean = rng.uniform(-0.08, 0.08, HAIRS)
    t = np.linspace(0.0, 1.0, POINTS)
    pts = np.stack([x[:, None] + lean[:, None] * t, np.broadcast_to(t, (HAIRS, POINTS)),
                    np.broadcast_to(z[:, None], (HAIRS, POINTS))], axis=-1).reshape(-1, 3)
    curves = UsdGeom.BasisCurves.Define(stage, path)
    curves.CreateTypeAttr(UsdGeom.Tokens.linear)
    curves.CreateCurveVertexCountsAttr(Vt.IntArray([POINTS] * HAIRS))
    curves.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(pts.astype(np.float32)))
    curves.CreateWidthsAttr(Vt.FloatArray([0.012])).SetMetadata("interpolation", "constant")
    curves.SetWidthsInterpolation(UsdGeom.Tokens.constant)
    shade = (x + 1.0) / 2.0
    pv = UsdGeom.PrimvarsAPI(curves)
    pv.CreatePrimvar("shade", FLOAT.arrayType, UsdGeom.Tokens.uniform).Set(Vt.FloatArray(shade.tolist()))
    tip = (1 - shade)[:, None] * np.array(TIP_LEFT) + shade[:, None] * np.array(TIP_RIGHT)
    pv.CreatePrimvar("tipColor", COLOR3.arrayType, UsdGeom.Tokens.uniform).Set(
        Vt.Vec3fArray.FromNumpy(tip.astype(np.float32)))
    curves.CreateExtentAttr(Vt.Vec3fArray([Gf.Vec3f(*pts.min(axis=0)), Gf.Vec3f(*pts.max(axis=0))]))


def groom(out: Path) -> None:
    stage = Usd.Stage.CreateNew(str(out / "groom.usda"))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    UsdGeom.SetStageMetersPerUnit(stage, 0.01)
    world = UsdGeom.Xform.Define(stage, "/World")
    stage.SetDefaultPrim(world.GetPrim())
    UsdGeom.Xform.Define(stage, "/World/Groom")
    rng = np.random.default_rng(16)
    _hair(stage, "/World/Groom/Left", -1.0, -0.05, rng)
    _hair(stage, "/World/Groom/Right", 0.05, 1.0, rng)
    cam = UsdGeom.Camera.Define(stage, "/World/Camera")
    cam.CreateFocalLengthAttr(35.0)
    cam.CreateHorizontalApertureAttr(36.0)
    cam.CreateVerticalApertureAttr(27.0)
    cam.CreateClippingRangeAttr(Gf.Vec2f(0.1, 100.0))
    cam.AddTranslateOp().Set(Gf.Vec3d(0.0, 0.5, 2.6))
    dome = UsdLux.DomeLight.Define(stage, "/World/Dome")
    dome.CreateIntensityAttr(1.0)
    stage.GetRootLayer().Save()


def _stage(out: Path, name: str) -> Usd.Stage:
    stage = Usd.Stage.CreateNew(str(out / name))
    stage.GetRootLayer().subLayerPaths.append("groom.usda")
    stage.SetDefaultPrim(stage.GetPrimAtPath("/World"))
    return stage


def _shader(stage, path: str, shader_id: str, **inputs) -> UsdShade.Shader:
    shader = UsdShade.Shader.Define(stage, path)
    shader.CreateIdAttr(shader_id)
    for name, value in inputs.items():
        if isinstance(value, tuple):
            shader.CreateInput(name, COLOR3).Set(Gf.Vec3f(*value))
        elif isinstance(value, str):
            shader.CreateInput(name, Sdf.ValueTypeNames.String).Set(value)
        elif isinstance(value, bool):
            shader.CreateInput(name, Sdf.ValueTypeNames.Bool).Set(value)
        else:
            shader.CreateInput(name, FLOAT).Set(float(value))
    return shader


def _material(stage, path: str, surface: UsdShade.Shader, context: str = "", output: str = "out"):
    material = UsdShade.Material.Define(stage, path)
    material.CreateSurfaceOutput(context).ConnectToSource(surface.ConnectableAPI(), output)
    return material


def _bind(stage, prim_path: str, material, purpose=UsdShade.Tokens.allPurpose) -> None:
    prim = stage.GetPrimAtPath(prim_path) or stage.OverridePrim(prim_path)
    UsdShade.MaterialBindingAPI.Apply(prim).Bind(material, materialPurpose=purpose)


def _connect(shader: UsdShade.Shader, name: str, type_name, source: UsdShade.Shader, output: str) -> None:
    shader.CreateInput(name, type_name).ConnectToSource(source.ConnectableAPI(), output)


def _ramp(stage, path: str, kind: str, keys) -> UsdShade.Shader:
    ramp = _shader(stage, path, "arnold:ramp_rgb")
    ramp.CreateInput("type", Sdf.ValueTypeNames.String).Set(kind)
    ramp.CreateInput("position", FLOAT.arrayType).Set(Vt.FloatArray([p for p, _ in keys]))
    ramp.CreateInput("color", COLOR3.arrayType).Set(Vt.Vec3fArray([Gf.Vec3f(*c) for _, c in keys]))
    ramp.CreateInput("interpolation", Sdf.ValueTypeNames.IntArray).Set(Vt.IntArray([1] * len(keys)))
    return ramp


def _flat(stage, path: str, color, context="") -> UsdShade.Material:
    """A material of one plain colour (UsdPreviewSurface), for the binding stages."""
    return _material(stage, path, _shader(stage, f"{path}/Surface", "UsdPreviewSurface", diffuseColor=color),
                     context, "surface")


def arnold_standard_hair(out: Path) -> None:
    stage = _stage(out, "arnold_standard_hair.usda")
    values = dict(HAIR, roughness_anisotropic=True)
    hair = _shader(stage, "/Looks/Hair/StandardHair", "arnold:standard_hair", **values)
    _bind(stage, "/World/Groom", _material(stage, "/Looks/Hair", hair, "arnold", "out"))
    stage.GetRootLayer().Save()


def arnold_ramp(out: Path) -> None:
    stage = _stage(out, "arnold_ramp.usda")
    surf = _shader(stage, "/Looks/RootToTip/Surface", "arnold:standard_surface", base=1.0)
    _connect(surf, "base_color", COLOR3, _ramp(stage, "/Looks/RootToTip/Ramp", "v",
                                               [(0.0, RAMP_ROOT), (1.0, RAMP_TIP)]), "out")
    _bind(stage, "/World/Groom/Left", _material(stage, "/Looks/RootToTip", surf, "arnold"))
    surf = _shader(stage, "/Looks/ByShade/Surface", "arnold:standard_surface", base=1.0)
    ramp = _ramp(stage, "/Looks/ByShade/Ramp", "custom", [(0.0, CUSTOM_LEFT), (1.0, CUSTOM_RIGHT)])
    _connect(ramp, "input", FLOAT, _shader(stage, "/Looks/ByShade/Shade", "arnold:user_data_float",
                                           attribute="shade", default=0.0), "out")
    _connect(surf, "base_color", COLOR3, ramp, "out")
    _bind(stage, "/World/Groom/Right", _material(stage, "/Looks/ByShade", surf, "arnold"))
    stage.GetRootLayer().Save()


def arnold_user_data(out: Path) -> None:
    stage = _stage(out, "arnold_user_data.usda")
    surf = _shader(stage, "/Looks/Tips/Surface", "arnold:standard_surface", base=1.0)
    _connect(surf, "base_color", COLOR3, _shader(stage, "/Looks/Tips/TipColor", "arnold:user_data_rgb",
                                                 attribute="tipColor", default=(1.0, 0.0, 1.0)), "out")
    _bind(stage, "/World/Groom", _material(stage, "/Looks/Tips", surf, "arnold"))
    stage.GetRootLayer().Save()


def _chiang(stage, root: str, absorption: UsdShade.Shader) -> UsdShade.Material:
    rough = _shader(stage, f"{root}/Roughness", "ND_chiang_hair_roughness", longitudinal=CHIANG["longitudinal"],
                    azimuthal=CHIANG["azimuthal"])
    bsdf = _shader(stage, f"{root}/Bsdf", "ND_chiang_hair_bsdf", cuticle_angle=CHIANG["cuticle_angle"],
                   ior=CHIANG["ior"], tint_TT=CHIANG_TINT_TT)
    for lobe in ("R", "TT", "TRT"):
        _connect(bsdf, f"roughness_{lobe}", Sdf.ValueTypeNames.Float2, rough, f"roughness_{lobe}")
    _connect(bsdf, "absorption_coefficient", Sdf.ValueTypeNames.Vector3f, absorption, "absorption")
    surface = _shader(stage, f"{root}/Surface", "ND_surface")
    _connect(surface, "bsdf", TOKEN, bsdf, "out")
    return _material(stage, root, surface, "mtlx")


def mtlx_chiang(out: Path) -> None:
    stage = _stage(out, "mtlx_chiang_melanin.usda")
    absorb = _shader(stage, "/Looks/Chiang/Melanin", "ND_deon_hair_absorption_from_melanin", **MELANIN)
    _bind(stage, "/World/Groom", _chiang(stage, "/Looks/Chiang", absorb))
    stage.GetRootLayer().Save()
    stage = _stage(out, "mtlx_chiang_color.usda")
    absorb = _shader(stage, "/Looks/Chiang/FromColor", "ND_chiang_hair_absorption_from_color", color=ABSORB_COLOR,
                     azimuthal_roughness=CHIANG["azimuthal"])
    _bind(stage, "/World/Groom", _chiang(stage, "/Looks/Chiang", absorb))
    stage.GetRootLayer().Save()


def preview_surface(out: Path) -> None:
    stage = _stage(out, "preview_surface.usda")
    _bind(stage, "/World/Groom/Left", _flat(stage, "/Looks/Plain", PREVIEW))
    surf = _shader(stage, "/Looks/Tips/Surface", "UsdPreviewSurface")
    reader = _shader(stage, "/Looks/Tips/Reader", "UsdPrimvarReader_float3", fallback=(1.0, 0.0, 1.0))
    reader.CreateInput("varname", TOKEN).Set("tipColor")
    _connect(surf, "diffuseColor", COLOR3, reader, "result")
    _bind(stage, "/World/Groom/Right", _material(stage, "/Looks/Tips", surf, "", "surface"))
    stage.GetRootLayer().Save()


def unknown_shader(out: Path) -> None:
    stage = _stage(out, "unknown_shader.usda")
    toon = _shader(stage, "/Looks/Toon/Surface", "arnold:toon", base_color=(0.2, 0.9, 0.2))
    _bind(stage, "/World/Groom", _material(stage, "/Looks/Toon", toon, "arnold"))
    stage.GetRootLayer().Save()


def binding_stages(out: Path) -> None:
    """inherited: a binding on /World/Groom colours both prims; collection: /World/Groom binds Green to
    the members of its collection ``right`` (Right) and Red directly (Left: a collection binding is
    stronger than a direct one on the same prim); purpose: Left binds Blue for the render purpose
    (``full``), Yellow for ``preview`` and Red for all purposes: Blue wins, Right inherits nothing."""
    stage = _stage(out, "inherited.usda")
    _bind(stage, "/World/Groom", _flat(stage, "/Looks/Red", RED))
    stage.GetRootLayer().Save()
    stage = _stage(out, "collection.usda")
    groom = stage.OverridePrim("/World/Groom")
    coll = Usd.CollectionAPI.Apply(groom, "right")
    coll.CreateIncludesRel().AddTarget("/World/Groom/Right")
    api = UsdShade.MaterialBindingAPI.Apply(groom)
    api.Bind(coll, _flat(stage, "/Looks/Green", GREEN), "right")
    api.Bind(_flat(stage, "/Looks/Red", RED))
    stage.GetRootLayer().Save()
    stage = _stage(out, "purpose.usda")
    _bind(stage, "/World/Groom/Left", _flat(stage, "/Looks/Blue", BLUE), UsdShade.Tokens.full)
    _bind(stage, "/World/Groom/Left", _flat(stage, "/Looks/Yellow", YELLOW), UsdShade.Tokens.preview)
    _bind(stage, "/World/Groom/Left", _flat(stage, "/Looks/Red", RED))
    stage.GetRootLayer().Save()


def broken(out: Path) -> None:
    stage = _stage(out, "broken.usda")
    surf = _shader(stage, "/Looks/Missing/Surface", "arnold:standard_surface")
    surf.CreateInput("base_color", COLOR3).GetAttr().AddConnection("/Looks/Missing/Gone.outputs:out")
    _bind(stage, "/World/Groom/Left", _material(stage, "/Looks/Missing", surf, "arnold"))
    surf = _shader(stage, "/Looks/Cycle/Surface", "arnold:standard_surface")
    a = _ramp(stage, "/Looks/Cycle/A", "custom", [(0.0, RED), (1.0, GREEN)])
    b = _shader(stage, "/Looks/Cycle/B", "arnold:user_data_float", attribute="shade")
    _connect(a, "input", FLOAT, b, "out")
    _connect(b, "default", FLOAT, a, "out")
    _connect(surf, "base_color", COLOR3, a, "out")
    _bind(stage, "/World/Groom/Right", _material(stage, "/Looks/Cycle", surf, "arnold"))
    stage.GetRootLayer().Save()


WRITERS = (groom, arnold_standard_hair, arnold_ramp, arnold_user_data, mtlx_chiang, preview_surface,
           unknown_shader, binding_stages, broken)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", type=Path, default=OUT)
    args = ap.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    for old in args.out.glob("*.usda"):
        old.unlink()
    for write in WRITERS:
        write(args.out)
    print(f"wrote {len(list(args.out.glob('*.usda')))} stages to {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
