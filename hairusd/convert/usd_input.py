"""`hairusd convert STAGE.usd OUT.usda`: a DCC's hair (e.g. a Blender export) as clean BasisCurves.

Reads the stage through hairusd's own scene index and validation filter (so it reads exactly what
render and bake read: DCC root-uv names, Blender's ``selfShadow_normal`` spellings, widths by our
size rules) at its start frame, and writes one BasisCurves prim per rendered hair prim:

- the prim's local-to-world transform as one ``xformOp:transform`` (the hierarchy above it becomes
  plain Xforms), object-space data untouched; type, basis and wrap kept (changing them would change
  the curve);
- widths as vertex data (constant and uniform expanded exactly: Blender 5 misreads uniform widths);
  varying widths stay varying;
- the root uv as ``primvars:st`` (texCoord2f, uniform) whatever its source name;
- hairtype, self-shadow normal/depth (colon names again) and scale; HairAPI where the source had
  it or has hairusd data; HairType prims the hair points at are copied under ``/<root>/HairTypes``
  with texture paths made absolute;
- every other primvar copied with its interpolation (resolved, always authored);
- metersPerUnit and upAxis authored (the source's, or --meters-per-unit/--up-axis).
"""
from __future__ import annotations

import os

import numpy as np
from pxr import Sdf, Usd, UsdGeom

import hairusd  # noqa: F401
from hairusd import tokens
from hairusd.convert.usd_writer import (
    CurvesOut,
    PrimvarOut,
    author_curves,
    identifier,
    new_stage,
    save_atomically,
)
from hairusd.errors import Diagnostics, InputError
from hairusd.prims import Primvar
from hairusd.scene.pipeline import build_scene
from hairusd.scene.primvars import per_point
from hairusd.scene.validate import PrimvarSizes, resolve_interpolation
from hairusd.stage.reader import open_stage

_HANDLED = {tokens.PRIMVARS_WIDTHS, tokens.PRIMVARS_NORMALS, tokens.DISPLAY_COLOR, tokens.DISPLAY_OPACITY,
            tokens.HAIRTYPE, tokens.SELF_SHADOW_NORMAL, tokens.SELF_SHADOW_DEPTH,
            *tokens.SELF_SHADOW_NORMAL_ALT, *tokens.SELF_SHADOW_DEPTH_ALT}


def _copy_hair_type(stage_out: Usd.Stage, src: Usd.Prim, dst_path: Sdf.Path) -> None:
    dst = stage_out.DefinePrim(dst_path, src.GetTypeName() or tokens.HAIR_TYPE)
    if src.GetDocumentation():
        dst.SetDocumentation(src.GetDocumentation())
    for attr in src.GetAuthoredAttributes():
        value = attr.Get()
        if value is None:
            continue
        type_name = attr.GetTypeName()
        if type_name == Sdf.ValueTypeNames.AssetArray:
            value = [Sdf.AssetPath(a.resolvedPath or a.path) for a in value]
        elif type_name == Sdf.ValueTypeNames.Asset:
            value = Sdf.AssetPath(value.resolvedPath or value.path)
        dst.CreateAttribute(attr.GetName(), type_name, attr.IsCustom(), attr.GetVariability()).Set(value)


def convert_stage(src: str, out: str, *, root_name: str | None = None, meters_per_unit: float | None = None,
                  up_axis: str | None = None, root_width: float | None = None, tip_ratio: float | None = None):
    if root_width is not None or tip_ratio is not None:
        raise InputError(f"{src}: --width and --tip-ratio apply to .tfx and .hair files, not to USD stages")
    stage = open_stage(src)
    diag = Diagnostics()
    scene = build_scene(stage, diagnostics=diag)
    hairs = scene.hair_prims()
    if not hairs:
        raise InputError(f"{src}: no renderable BasisCurves prims to convert")
    notes = []
    if meters_per_unit is None:
        meters_per_unit = float(UsdGeom.GetStageMetersPerUnit(stage))
        if not stage.HasAuthoredMetadata(UsdGeom.Tokens.metersPerUnit):
            notes.append(f"the input has no metersPerUnit: USD's fallback {meters_per_unit:g} authored")
    if up_axis is None:
        up_axis = str(UsdGeom.GetStageUpAxis(stage))
        if not stage.HasAuthoredMetadata(UsdGeom.Tokens.upAxis):
            notes.append(f"the input has no upAxis: USD's fallback {up_axis} authored")
    default = stage.GetDefaultPrim()
    root_name = identifier(root_name or (default.GetName() if default else
                                         os.path.splitext(os.path.basename(src))[0]))
    doc = (f"Converted by hairusd {hairusd.__version__} from {os.path.basename(src)} (USD, "
           f"{len(hairs)} hair prim(s) at {'the default time' if scene.time.IsDefault() else f'time {scene.time.GetValue():g}'})."
           + "".join(f" {n[0].upper()}{n[1:]}." for n in notes))
    stage_out, root = new_stage(out, root_name, meters_per_unit, up_axis, doc,
                                {"source": os.path.basename(src), "sourceFormat": "USD"})
    used: set[str] = set()
    written: dict = {}
    hair_type_paths: dict[str, str] = {}
    total_curves = total_points = 0
    for hair in hairs:
        prim = stage.GetPrimAtPath(hair.path) if Sdf.Path.IsValidPathString(hair.path) else Usd.Prim()
        if not prim:
            prim = stage.GetPrimAtPath(hair.prototype_key)
        parts = [identifier(p) for p in hair.path.strip("/").replace("[", "_").replace("]", "").split("/")]
        if default and parts and parts[0] == default.GetName():
            parts = parts[1:] or ["Hair"]
        name = parts[-1]
        key = "/".join(parts)
        k = 1
        while key in used:
            name = f"{parts[-1]}_{k}"
            key = "/".join(parts[:-1] + [name])
            k += 1
        used.add(key)
        primvars: list[PrimvarOut] = []
        widths = widths_interp = None
        if hair.widths is not None:  # constant and uniform expanded to vertex data, varying kept
            widths_interp = hair.widths.interpolation
            widths = hair.widths.values
            if widths_interp in ("constant", "uniform"):
                widths, widths_interp = per_point(hair.widths, hair), "vertex"
        if hair.root_uv is not None:
            primvars.append(PrimvarOut("st", Sdf.ValueTypeNames.TexCoord2fArray, "uniform", hair.root_uv))
        if hair.hairtype is not None:
            primvars.append(PrimvarOut("hairtype", Sdf.ValueTypeNames.IntArray, "uniform", hair.hairtype))
        for pv, pv_name, type_name in ((hair.normals, "normals", Sdf.ValueTypeNames.Normal3fArray),
                                       (hair.display_color, "displayColor", Sdf.ValueTypeNames.Color3fArray),
                                       (hair.display_opacity, "displayOpacity", Sdf.ValueTypeNames.FloatArray)):
            if pv is not None:
                primvars.append(PrimvarOut(pv_name, type_name, pv.interpolation, pv.values))
        if hair.baked:
            primvars.append(PrimvarOut("selfShadow:normal", Sdf.ValueTypeNames.Normal3fArray, "vertex",
                                       hair.self_shadow_normal))
            primvars.append(PrimvarOut("selfShadow:depth", Sdf.ValueTypeNames.FloatArray, "vertex",
                                       hair.self_shadow_depth))
        skipped_uv = hair.root_uv_name if hair.root_uv is not None else None
        sizes = PrimvarSizes.of(hair)
        for pv in UsdGeom.PrimvarsAPI(prim).GetAuthoredPrimvars() if prim else []:
            name_full = str(pv.GetName())
            if name_full in _HANDLED or name_full == skipped_uv or not pv.HasAuthoredValue():
                continue
            values = pv.ComputeFlattened(scene.time)
            if values is None or pv.GetElementSize() > 1 or pv.GetTypeName() not in _COPYABLE:
                diag.warn(f"{src}: {hair.path}: primvar {name_full} ({pv.GetTypeName()}) not copied")
                continue
            arr = np.asarray(values)
            if arr.ndim == 0:
                continue
            interp, _ = resolve_interpolation(
                Primvar(name_full, arr, pv.GetInterpolation(), pv.HasAuthoredInterpolation()), sizes)
            if interp is None:
                diag.warn(f"{src}: {hair.path}: primvar {name_full} has {len(arr)} values, which fit no "
                          "interpolation; not copied")
                continue
            primvars.append(PrimvarOut(str(pv.GetPrimvarName()), pv.GetTypeName(), interp, arr))
        hair_types = []
        if prim:
            rel = prim.GetRelationship(tokens.HAIR_TYPES_REL)
            for target in (rel.GetForwardedTargets() if rel else []):
                tprim = stage.GetPrimAtPath(target)
                if not tprim:
                    continue
                if str(target) not in hair_type_paths:
                    dst = root.AppendChild("HairTypes").AppendChild(identifier(tprim.GetName()))
                    while stage_out.GetPrimAtPath(dst):
                        dst = dst.GetParentPath().AppendChild(dst.name + "_")
                    if not stage_out.GetPrimAtPath(dst.GetParentPath()):
                        UsdGeom.Scope.Define(stage_out, dst.GetParentPath())
                    _copy_hair_type(stage_out, tprim, dst)
                    hair_type_paths[str(target)] = str(dst)
                hair_types.append(hair_type_paths[str(target)])
        c = CurvesOut(name=name, parents=parts[:-1], points=hair.points, counts=hair.counts, widths=widths,
                      widths_interpolation=widths_interp or "vertex", curve_type=hair.curve_type,
                      basis=hair.basis, wrap=hair.wrap, primvars=primvars, transform=hair.to_world,
                      hair_api=hair.has_hair_api or hair.baked or hair.hairtype is not None,
                      hair_types=hair_types, custom_data={"source": f"{os.path.basename(src)}:{hair.path}"})
        out_prim = author_curves(stage_out, root, c)
        written[str(out_prim.GetPath())] = hair
        if hair.baked and hair.self_shadow_scale is not None:
            out_prim.CreateAttribute(tokens.SELF_SHADOW_SCALE, Sdf.ValueTypeNames.Float, False,
                                     Sdf.VariabilityUniform).Set(float(hair.self_shadow_scale))
        total_curves += hair.curve_count
        total_points += hair.point_count
    # the output is clean by hairusd validate's rules: a prim it would call an error is left out
    from hairusd.validation import validate_stage

    errors: dict[str, str] = {}
    for f in validate_stage(stage_out, builtins=False).errors:
        errors.setdefault(f.prim, f"{f.code}: {f.message}")
    for path, problem in errors.items():
        hair = written.get(path)
        if hair is None:
            continue
        diag.warn(f"{src}: {hair.path}: not converted ({problem})")
        stage_out.RemovePrim(path)
        total_curves -= hair.curve_count
        total_points -= hair.point_count
    if len(errors) >= len(written):
        raise InputError(f"{src}: none of its {len(written)} hair prim(s) could be converted cleanly")
    save_atomically(stage_out, out)
    return {"input": src, "format": "USD", "prims": len(written) - len(errors), "curves": total_curves, "points": total_points,
            "meters_per_unit": meters_per_unit, "up_axis": up_axis, "notes": notes, "warnings": diag.lines}


_COPYABLE = {
    Sdf.ValueTypeNames.FloatArray, Sdf.ValueTypeNames.IntArray, Sdf.ValueTypeNames.TexCoord2fArray,
    Sdf.ValueTypeNames.Float2Array, Sdf.ValueTypeNames.Float3Array, Sdf.ValueTypeNames.Color3fArray,
    Sdf.ValueTypeNames.Normal3fArray, Sdf.ValueTypeNames.Vector3fArray, Sdf.ValueTypeNames.Point3fArray,
    Sdf.ValueTypeNames.Float4Array, Sdf.ValueTypeNames.Color4fArray,
}
