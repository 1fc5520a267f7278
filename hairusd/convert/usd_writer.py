"""Writing converted hair as clean BasisCurves, atomically (temp file beside the output + rename).

What "clean" means here (what every DCC and hairusd read the same way, reference/usd_curves.md):
cubic catmullRom pinned curves (the strand reaches its root and tip; Blender reads nonperiodic
catmullRom as pinned anyway), vertex widths (diameters; Blender 5 misreads uniform widths),
per-curve ``primvars:st`` (texCoord2f, uniform), ``interpolation`` authored on every primvar (a
reader without the hairusd schema falls back to constant otherwise), ``extent`` authored,
``metersPerUnit`` and ``upAxis`` authored (Blender reads a stage without metersPerUnit as
centimetres), a default prim, and HairAPI applied.
"""
from __future__ import annotations

import os
from dataclasses import dataclass, field

import numpy as np
from pxr import Gf, Kind, Sdf, Tf, Usd, UsdGeom, Vt

import hairusd
from hairusd import tokens
from hairusd.convert import HairData
from hairusd.errors import InputError

USD_SUFFIXES = (".usd", ".usda", ".usdc")

_VT = {
    Sdf.ValueTypeNames.FloatArray: (Vt.FloatArray, 1, np.float32),
    Sdf.ValueTypeNames.IntArray: (Vt.IntArray, 1, np.int32),
    Sdf.ValueTypeNames.TexCoord2fArray: (Vt.Vec2fArray, 2, np.float32),
    Sdf.ValueTypeNames.Float2Array: (Vt.Vec2fArray, 2, np.float32),
    Sdf.ValueTypeNames.Float3Array: (Vt.Vec3fArray, 3, np.float32),
    Sdf.ValueTypeNames.Color3fArray: (Vt.Vec3fArray, 3, np.float32),
    Sdf.ValueTypeNames.Normal3fArray: (Vt.Vec3fArray, 3, np.float32),
    Sdf.ValueTypeNames.Vector3fArray: (Vt.Vec3fArray, 3, np.float32),
    Sdf.ValueTypeNames.Point3fArray: (Vt.Vec3fArray, 3, np.float32),
    Sdf.ValueTypeNames.Float4Array: (Vt.Vec4fArray, 4, np.float32),
    Sdf.ValueTypeNames.Color4fArray: (Vt.Vec4fArray, 4, np.float32),
}


def vt_array(type_name, values: np.ndarray):
    """numpy -> the Vt array for an Sdf array type (float/int/vec2f/vec3f/vec4f families)."""
    cls, comps, dtype = _VT[type_name]
    arr = np.require(values, dtype, "CA")
    arr = arr.reshape(-1, comps) if comps > 1 else arr.reshape(-1)
    return cls.FromNumpy(arr)


@dataclass
class PrimvarOut:
    name: str  # without "primvars:"
    type_name: object  # Sdf.ValueTypeName (an array type)
    interpolation: str
    values: np.ndarray


@dataclass
class CurvesOut:
    """One BasisCurves prim to write, relative to the default prim."""

    name: str
    points: np.ndarray  # (N, 3)
    counts: np.ndarray  # (C,)
    widths: np.ndarray | None  # (N,), (C,) or (1,): diameters
    widths_interpolation: str = "vertex"
    curve_type: str = "cubic"
    basis: str = "catmullRom"
    wrap: str = "pinned"
    primvars: list[PrimvarOut] = field(default_factory=list)
    transform: np.ndarray | None = None  # (4, 4) local-to-parent, USD row-vector convention
    hair_api: bool = True
    hair_types: list[str] = field(default_factory=list)  # paths of HairType prims in the output
    doc: str | None = None
    custom_data: dict = field(default_factory=dict)
    parents: list[str] = field(default_factory=list)  # Xform prims to create between the root and this prim


def check_output_path(out: str | os.PathLike, inputs=()) -> str:
    out = os.fspath(out)
    suffix = os.path.splitext(out)[1].lower()
    if suffix not in USD_SUFFIXES:
        raise InputError(f"{out}: the output must be a .usda, .usdc or .usd file")
    for src in inputs:
        if os.path.exists(out) and os.path.exists(src) and os.path.samefile(out, src):
            raise InputError(f"{out}: the output would overwrite the input")
    directory = os.path.dirname(os.path.abspath(out))
    if not os.path.isdir(directory):
        raise InputError(f"{out}: folder {directory} does not exist")
    if not os.access(directory, os.W_OK):
        raise InputError(f"{out}: folder {directory} is not writable")
    if os.path.isdir(out):
        raise InputError(f"{out}: is a directory")
    return out


def identifier(text: str, fallback: str = "hair") -> str:
    name = Tf.MakeValidIdentifier(text or fallback)
    return name if name and name != "_" else fallback


def _custom(value):
    if isinstance(value, (bool, int, float, str)):
        return value
    return str(value)


def author_curves(stage: Usd.Stage, root: Sdf.Path, c: CurvesOut) -> Usd.Prim:
    parent = root
    for p in c.parents:
        parent = parent.AppendChild(p)
        if not stage.GetPrimAtPath(parent):
            UsdGeom.Xform.Define(stage, parent)
    curves = UsdGeom.BasisCurves.Define(stage, parent.AppendChild(c.name))
    prim = curves.GetPrim()
    curves.CreateTypeAttr(c.curve_type)
    curves.CreateBasisAttr(c.basis)
    curves.CreateWrapAttr(c.wrap)
    counts = Vt.IntArray.FromNumpy(np.require(c.counts, np.int32, "CA"))
    points = Vt.Vec3fArray.FromNumpy(np.require(c.points, np.float32, "CA").reshape(-1, 3))
    curves.CreateCurveVertexCountsAttr(counts)
    curves.CreatePointsAttr(points)
    widths = None
    if c.widths is not None:
        widths = Vt.FloatArray.FromNumpy(np.require(c.widths, np.float32, "CA").reshape(-1))
        curves.CreateWidthsAttr(widths)
        curves.SetWidthsInterpolation(c.widths_interpolation)
    curves.CreateExtentAttr(UsdGeom.Curves.ComputeExtent(points, widths if widths is not None else Vt.FloatArray()))
    api = UsdGeom.PrimvarsAPI(prim)
    for pv in c.primvars:
        primvar = api.CreatePrimvar(pv.name, pv.type_name, pv.interpolation)
        primvar.SetInterpolation(pv.interpolation)  # authored explicitly, even where it is the fallback
        primvar.Set(vt_array(pv.type_name, pv.values))
    if c.transform is not None and not np.allclose(c.transform, np.eye(4)):
        UsdGeom.Xformable(prim).AddTransformOp().Set(Gf.Matrix4d(np.asarray(c.transform, np.float64).tolist()))
    if c.hair_api:
        if hairusd.schema.schema_registered():
            prim.ApplyAPI(tokens.HAIR_API)
        else:
            prim.AddAppliedSchema(tokens.HAIR_API)
        if c.hair_types:
            prim.CreateRelationship(tokens.HAIR_TYPES_REL).SetTargets([Sdf.Path(p) for p in c.hair_types])
    if c.doc:
        prim.SetDocumentation(c.doc)
    for key, value in c.custom_data.items():
        prim.SetCustomDataByKey(f"hairusd:{key}", _custom(value))
    return prim


def new_stage(out: str, root_name: str, meters_per_unit: float, up_axis: str, doc: str,
              layer_data: dict) -> tuple[Usd.Stage, Sdf.Path]:
    layer = Sdf.Layer.CreateAnonymous(os.path.splitext(out)[1] or ".usda")
    stage = Usd.Stage.Open(layer)
    UsdGeom.SetStageMetersPerUnit(stage, float(meters_per_unit))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z if str(up_axis).upper() == "Z" else UsdGeom.Tokens.y)
    root = UsdGeom.Xform.Define(stage, Sdf.Path.absoluteRootPath.AppendChild(root_name)).GetPrim()
    Usd.ModelAPI(root).SetKind(Kind.Tokens.component)
    stage.SetDefaultPrim(root)
    layer.documentation = doc
    layer.customLayerData = {"generator": f"hairusd {hairusd.__version__} convert", **layer_data}
    return stage, root.GetPath()


def save_atomically(stage: Usd.Stage, out: str) -> None:
    """Export the stage's root layer to `out` through a temporary file beside it: a failure (a full
    disk) is one line naming `out` and leaves nothing behind."""
    from hairusd.io import atomic

    tmp = atomic.temp_beside(out, create=False)  # Sdf creates the file itself
    try:
        try:
            ok = stage.GetRootLayer().Export(tmp)
        except Tf.ErrorException:  # usd-core's message: several lines of its own source locations
            ok = False
        if not ok:
            raise atomic.library_write_error(out, tmp)
        atomic.commit([(tmp, out)])
    finally:
        atomic.discard(tmp)


def hair_curves(hair: HairData, name: str = "Hair") -> CurvesOut:
    primvars = [PrimvarOut("st", Sdf.ValueTypeNames.TexCoord2fArray, UsdGeom.Tokens.uniform, hair.root_uv)]
    for pv_name, type_name, values in (("displayColor", Sdf.ValueTypeNames.Color3fArray, hair.display_color),
                                       ("displayOpacity", Sdf.ValueTypeNames.FloatArray, hair.display_opacity)):
        if values is None:
            continue
        n = values.shape[0]
        interp = UsdGeom.Tokens.constant if n == 1 else \
            UsdGeom.Tokens.uniform if n == hair.curve_count and n != hair.point_count else UsdGeom.Tokens.vertex
        primvars.append(PrimvarOut(pv_name, type_name, interp, values))
    custom = {"source": os.path.basename(hair.source), "format": hair.format, **hair.metadata}
    if hair.root_uv_derived:
        custom["stDerived"] = True
    return CurvesOut(name=name, points=hair.points, counts=hair.counts, widths=hair.widths,
                     primvars=primvars, doc=f"{hair.format} hair from {os.path.basename(hair.source)}",
                     custom_data=custom)


def write_hair_stage(hair: HairData, out: str | os.PathLike, root_name: str | None = None) -> str:
    """Write `hair` as one BasisCurves prim /<root>/Hair in a new stage at `out` (atomically)."""
    out = check_output_path(out, [hair.source])
    root_name = identifier(root_name or os.path.splitext(os.path.basename(hair.source))[0])
    doc = (f"Converted by hairusd {hairusd.__version__} from {os.path.basename(hair.source)} ({hair.format}). "
           + " ".join(f"{n.rstrip('.')}." for n in hair.notes))
    stage, root = new_stage(out, root_name, hair.meters_per_unit, hair.up_axis, doc,
                            {"source": os.path.basename(hair.source), "sourceFormat": hair.format})
    author_curves(stage, root, hair_curves(hair))
    save_atomically(stage, out)
    return out
