"""The stage scene index: one traversal of a USD stage into prim records.

First stage of the pipeline (docs/design.md §2): stage -> *stage scene index* ->
filters -> delegate. Reads only what a render or bake needs, at one time
code, without flattening: BasisCurves (also through native instances and
PointInstancers), meshes (triangulated), cameras, UsdLux lights, UsdRender
settings. Sizes are checked later by ``scene.validate``; this module reports
only what it cannot read at all.
"""
from __future__ import annotations

import functools
import os
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
from pxr import Gf, Sdf, Tf, Usd, UsdGeom, UsdLux, UsdRender

import hairusd  # noqa: F401  (registers the schema before any stage opens)
from hairusd import defaults, tokens
from hairusd.errors import Diagnostics, InputError
from hairusd.prims import (
    BASES,
    CURVE_TYPES,
    WRAPS,
    CameraPrim,
    HairPrim,
    HairType,
    LightPrim,
    MeshPrim,
    Primvar,
    RenderProductRecord,
    RenderSettingsRecord,
)
from hairusd.lobes import read_artist_controls
from hairusd.stage.layer_guard import guard_text_layers
from hairusd.usd_diagnostics import discard, drain, one_line

RENDERED_PURPOSES = ("default", "render")
# mesh points beyond this overflow float32 once projected to pixels: refused like NaN
MAX_MESH_COORDINATE = 1e18
_LIGHT_KINDS = {
    "DistantLight": "distant",
    "SphereLight": "sphere",
    "RectLight": "rect",
    "DiskLight": "disk",
    "DomeLight": "dome",
    "DomeLight_1": "dome",
    "CylinderLight": "cylinder",
}


class _SkipPrim(Exception):
    """A prim found unusable while it is read (after its one warning line)."""


def open_stage(path: str | os.PathLike) -> Usd.Stage:
    """Open a stage file, or raise InputError with one line saying why not."""
    path = os.fspath(path)
    if not os.path.exists(path):
        raise InputError(f"{path}: no such file")
    if os.path.isdir(path):
        raise InputError(f"{path}: is a directory, not a USD stage")
    if not os.access(path, os.R_OK):
        raise InputError(f"{path}: not readable (permission denied)")
    guard_text_layers(path)
    try:
        stage = Usd.Stage.Open(path)
    except Tf.ErrorException as exc:
        raise InputError(f"{path}: cannot open as a USD stage: {usd_error_text(exc)}") from None
    if stage is None:
        raise InputError(f"{path}: cannot open as a USD stage")
    _check_sublayers(stage.GetRootLayer())
    return stage


def _check_sublayers(layer: Sdf.Layer, seen: set | None = None) -> None:
    """Raise InputError when a sublayer that exists could not be read (usd-core only warns and composes
    the stage without it: an empty image, 'no hair'). A missing sublayer stays usd-core's warning."""
    seen = set() if seen is None else seen
    for sub in layer.subLayerPaths:
        resolved = Sdf.ComputeAssetPathRelativeToLayer(layer, sub)
        if not resolved or resolved in seen:
            continue
        seen.add(resolved)
        found = Sdf.Layer.Find(resolved)
        if found is None:
            if not os.path.exists(resolved):
                continue
            try:
                found = Sdf.Layer.FindOrOpen(resolved)
                why = "unreadable"
            except Tf.ErrorException as exc:
                why = usd_error_text(exc)
            if found is None:
                discard()  # usd-core's "Could not load sublayer" warning: the line below says it
                raise InputError(f"{layer.realPath or layer.identifier}: sublayer {sub} could not be read: {why}")
        _check_sublayers(found, seen)


def usd_error_text(exc: Exception) -> str:
    """The human part of a Tf error, on one line and cut short: drop the 'Error in ... at line N in
    file F :' prefix (a type-mismatched array's message quotes the whole array: MBs)."""
    try:
        text = str(exc)
    except UnicodeDecodeError:  # usd-core's message quotes the file's bytes, which are not UTF-8
        return "the file holds bytes that are not UTF-8 text (a damaged or binary file?)"
    first = next((ln.strip() for ln in text.splitlines() if ln.strip()), "unreadable")
    return one_line(first.split(" : ", 1)[-1].strip() if " : " in first else first)


def _reading(method):
    """A scene-index read that turns a value usd-core cannot decode (a corrupt crate file: a range
    out of bounds, an LZ4 error) into one line naming the stage, and routes usd-core's warnings."""
    @functools.wraps(method)
    def read(self, *args):
        try:
            return method(self, *args)
        except Tf.ErrorException as exc:
            raise InputError(f"{self.stage_path}: cannot read: {usd_error_text(exc)}") from None
        finally:
            drain(self.diagnostics)
    return read


def first_time_sample(stage: Usd.Stage) -> float | None:
    """The earliest time sample of any layer the stage uses, None when no layer holds one."""
    times = [t for layer in stage.GetUsedLayers() for t in layer.ListAllTimeSamples()[:1]]
    return min(times) if times else None


def default_time(stage: Usd.Stage, diagnostics=None) -> Usd.TimeCode:
    """The time a command reads when none is given: the stage's start frame where it has a time range;
    else, where its layers hold time samples (a DCC export that authored samples but no range, as Maya
    writes a single-sample groom), the earliest of them, which gives every time-sampled attribute its
    first sample, as peers read such stages (said in one note); else the default time."""
    if stage.HasAuthoredTimeCodeRange():
        return Usd.TimeCode(stage.GetStartTimeCode())
    first = first_time_sample(stage)
    if first is None:
        return Usd.TimeCode.Default()
    if diagnostics is not None:
        name = stage.GetRootLayer().realPath or stage.GetRootLayer().identifier
        diagnostics.note(f"{name}: time samples but no start time code: read at its first sample, time {first:g} "
                         "(--frame F reads another)")
    return Usd.TimeCode(first)


def _xform_chain(prim: Usd.Prim) -> list[UsdGeom.Xformable]:
    """The prim and the ancestors whose transforms compose its to_world (up to a resetXformStack)."""
    chain = []
    while prim and not prim.IsPseudoRoot():
        xf = UsdGeom.Xformable(prim)
        if xf:
            chain.append(xf)
            if xf.GetResetXformStack():
                break
        prim = prim.GetParent()
    return chain


def _may_move(prim: Usd.Prim, curves: UsdGeom.BasisCurves) -> bool:
    """Whether the prim's points or transform may change over time (cheap: metadata, no values)."""
    if curves.GetPointsAttr().ValueMightBeTimeVarying() or curves.GetVelocitiesAttr().HasAuthoredValue():
        return True
    return any(xf.TransformMightBeTimeVarying() for xf in _xform_chain(prim))


def _matching(attr: Usd.Attribute, time, count: int) -> bool:
    """USD's rule for velocities and accelerations: used only where their count matches the points'."""
    if not attr or not attr.HasAuthoredValue():
        return False
    value = attr.Get(time)
    return value is not None and len(value) == count


def curve_motion_keys(stage: Usd.Stage, hair: HairPrim, time: Usd.TimeCode, shutter: tuple[float, float],
                      diagnostics: Diagnostics):
    """(shutter fractions (M,), points (M, N, 3), to_world (M, 4, 4)) of a hair prim over the shutter
    (open, close; time codes relative to ``time``), or None where it does not move within it.

    The keys are the shutter's open and close, and the authored samples inside: the points' time samples
    (UsdGeom's interpolation between them), or with velocities (units per second, through the stage's
    timeCodesPerSecond) the points extrapolated from their sample, three more keys inside where
    accelerations bend the path (both used only where their count matches the points', USD's rule, by
    UsdGeom.PointBased.ComputePointsAtTimes); and the transform's time samples. A prim whose topology
    changes within the shutter gets no motion, with one warning.
    """
    try:
        return _motion_keys(stage, hair, time, shutter, diagnostics)
    except Tf.ErrorException as exc:  # a value usd-core cannot decode (a corrupt crate file, ...)
        raise InputError(f"{hair.source}: {hair.path}: cannot read its motion: {usd_error_text(exc)}") from None
    finally:
        drain(diagnostics)


def _motion_keys(stage: Usd.Stage, hair: HairPrim, time: Usd.TimeCode, shutter, diagnostics: Diagnostics):
    prim = stage.GetPrimAtPath(hair.path)
    curves = UsdGeom.BasisCurves(prim)
    if not curves:
        return None
    frame = time.GetValue()
    lo, hi = frame + shutter[0], frame + shutter[1]
    inside = Gf.Interval(lo, hi, False, False)
    n = hair.point_count
    times = {lo, hi}
    points_attr = curves.GetPointsAttr()
    velocities = _matching(curves.GetVelocitiesAttr(), time, n)
    if velocities and _matching(curves.GetAccelerationsAttr(), time, n):
        times.update(lo + (hi - lo) * k / 4.0 for k in (1, 2, 3))  # a quadratic path, in four pieces
    elif not velocities and points_attr.ValueMightBeTimeVarying():
        times.update(points_attr.GetTimeSamplesInInterval(inside))
    for xf in _xform_chain(prim):
        if xf.TransformMightBeTimeVarying():
            times.update(xf.GetTimeSamplesInInterval(inside))
    ordered = sorted(times)
    fraction = lambda t: np.float32((t - lo) / (hi - lo))  # noqa: E731  (as the core takes them)
    times = [ordered[0]]
    for t in ordered[1:-1]:  # the keys inside, each a distinct shutter fraction
        if fraction(times[-1]) < fraction(t) < np.float32(1.0):
            times.append(t)
    times.append(ordered[-1])
    counts_attr = curves.GetCurveVertexCountsAttr()
    keys = [Usd.TimeCode(t) for t in times]
    at = UsdGeom.PointBased(prim).ComputePointsAtTimes(keys, time)
    topology = counts_attr.ValueMightBeTimeVarying() and any(
        not np.array_equal(np.asarray(counts_attr.Get(k), np.int32), hair.counts) for k in keys)
    if topology or not at or any(p is None or len(p) != n for p in at):
        diagnostics.warn(f"{hair.source}: {hair.path}: its topology (curve or point counts) changes within the "
                         f"shutter {shutter[0]:g}..{shutter[1]:g}: rendered without motion blur")
        return None
    points = np.stack([np.asarray(p, np.float32).reshape(n, 3) for p in at])
    to_world = np.stack([_matrix(UsdGeom.Xformable(prim).ComputeLocalToWorldTransform(k)) for k in keys])
    if all(np.array_equal(points[0], p) for p in points[1:]) and all(
            np.array_equal(to_world[0], m) for m in to_world[1:]):
        return None
    fractions = ((np.asarray(times) - lo) / (hi - lo)).astype(np.float32)
    fractions[0], fractions[-1] = 0.0, 1.0
    return fractions, np.ascontiguousarray(points), to_world


def _np(value, dtype) -> np.ndarray | None:
    if value is None:
        return None
    arr = np.asarray(value)
    if arr.dtype != dtype:
        arr = arr.astype(dtype)
    return arr


def _matrix(m) -> np.ndarray:
    return np.array(m, dtype=np.float64).reshape(4, 4)


def _source_of(prim: Usd.Prim) -> str:
    """The file the prim's strongest opinion lives in (for messages)."""
    stack = prim.GetPrimStack()
    for spec in stack:
        ident = spec.layer.realPath or spec.layer.identifier
        if ident:
            return ident
    return prim.GetStage().GetRootLayer().identifier


@dataclass
class StageSceneIndex:
    """Pull interface over a stage at one time code (Hydra's stage scene index)."""

    stage: Usd.Stage
    time: Usd.TimeCode = field(default_factory=Usd.TimeCode.Default)
    diagnostics: Diagnostics = field(default_factory=Diagnostics)
    purposes: tuple[str, ...] = RENDERED_PURPOSES

    def __post_init__(self):
        drain(self.diagnostics)  # what usd-core said while the stage opened

    @property
    def stage_path(self) -> str:
        return self.stage.GetRootLayer().realPath or self.stage.GetRootLayer().identifier

    @property
    def meters_per_unit(self) -> float:
        return float(UsdGeom.GetStageMetersPerUnit(self.stage))

    @property
    def up_axis(self) -> str:
        return str(UsdGeom.GetStageUpAxis(self.stage))

    # -- traversal -----------------------------------------------------------------
    @cached_property
    def _xform_cache(self) -> UsdGeom.XformCache:
        return UsdGeom.XformCache(self.time)

    @cached_property
    @_reading
    def _prims(self) -> dict[str, list[Usd.Prim]]:
        found: dict[str, list[Usd.Prim]] = {
            "curves": [], "mesh": [], "camera": [], "light": [], "settings": [], "instancer": []}
        it = iter(Usd.PrimRange.Stage(self.stage, Usd.TraverseInstanceProxies(Usd.PrimDefaultPredicate)))
        for prim in it:
            img = UsdGeom.Imageable(prim)
            if img:
                vis = img.GetVisibilityAttr().Get(self.time)
                if vis == UsdGeom.Tokens.invisible:
                    it.PruneChildren()
                    continue
            if prim.IsA(UsdGeom.PointInstancer):
                found["instancer"].append(prim)
                it.PruneChildren()  # prototypes are drawn only through the instancer
                continue
            if prim.IsA(UsdGeom.BasisCurves):
                found["curves"].append(prim)
            elif prim.IsA(UsdGeom.Mesh):
                found["mesh"].append(prim)
            elif prim.IsA(UsdGeom.Camera):
                found["camera"].append(prim)
            elif prim.IsA(UsdRender.Settings):
                found["settings"].append(prim)
            elif prim.HasAPI(UsdLux.LightAPI):
                found["light"].append(prim)
        return found

    def _rendered_purpose(self, prim: Usd.Prim) -> bool:
        return UsdGeom.Imageable(prim).ComputePurpose() in self.purposes

    # -- rprims --------------------------------------------------------------------
    def hair_prims(self) -> list[HairPrim]:
        return self._hair

    def unrendered_curves(self) -> list[tuple[str, str, int]]:
        """(path, purpose, curves) of every BasisCurves prim left out for its purpose (guide or proxy
        curves, as a DCC exports them beside the render hair): what `info` says it skips."""
        out = []
        for prim in self._prims["curves"]:
            if not self._rendered_purpose(prim):
                counts = UsdGeom.BasisCurves(prim).GetCurveVertexCountsAttr().Get(self.time)
                out.append((str(prim.GetPath()), str(UsdGeom.Imageable(prim).ComputePurpose()),
                            len(counts) if counts is not None else 0))
        return out

    @cached_property
    @_reading
    def _hair(self) -> list[HairPrim]:
        out: list[HairPrim] = []
        for prim in self._prims["curves"]:
            if not self._rendered_purpose(prim):
                continue
            hair = self._read_curves(prim, self._xform_cache.GetLocalToWorldTransform(prim))
            if hair is not None:
                out.append(hair)
        for instancer in self._prims["instancer"]:
            out.extend(self._instanced_curves(instancer))
        return out

    @cached_property
    def _hair_type_cache(self) -> dict[str, HairType | None]:
        return {}

    def _read_curves(self, prim: Usd.Prim, to_world, prototype_key: str | None = None) -> HairPrim | None:
        try:
            return self._read_curves_data(prim, to_world, prototype_key)
        except _SkipPrim:  # (its one warning line is out)
            return None
        except Tf.ErrorException as exc:  # a value usd-core cannot decode (a corrupt crate file, ...)
            raise InputError(f"{_source_of(prim)}: {prim.GetPath()}: cannot read: {usd_error_text(exc)}") from None

    def _read_curves_data(self, prim: Usd.Prim, to_world, prototype_key: str | None) -> HairPrim | None:
        curves = UsdGeom.BasisCurves(prim)
        path = str(prim.GetPath())
        source = _source_of(prim)
        t = self.time
        points = self._typed(curves.GetPointsAttr().Get(t), np.float32, source, path, "points", 3)
        counts = self._typed(curves.GetCurveVertexCountsAttr().Get(t), np.int32, source, path,
                             "curveVertexCounts", 1)
        if counts is None or counts.size == 0:
            if points is not None and len(points):
                self.diagnostics.bad_prim(source, path, "points but no curveVertexCounts")
            elif t.IsDefault() and (curves.GetCurveVertexCountsAttr().GetNumTimeSamples()
                                    or curves.GetPointsAttr().GetNumTimeSamples()):
                # only time samples, and a stage without a time range: say so rather than drop it silently
                self.diagnostics.bad_prim(source, path, "curveVertexCounts/points have only time samples and "
                                          "the stage has no start time code; read it at a frame (--frame)")
            return None
        if points is None or points.size == 0:
            self.diagnostics.bad_prim(source, path, f"{counts.size} curves but no points")
            return None
        points = points.reshape(-1, 3)
        curve_type = str(curves.GetTypeAttr().Get(t) or "cubic")
        basis = str(curves.GetBasisAttr().Get(t) or "bezier")  # Houdini writes "" on linear curves
        wrap = str(curves.GetWrapAttr().Get(t) or "nonperiodic")
        if curve_type not in CURVE_TYPES or basis not in BASES or wrap not in WRAPS:
            self.diagnostics.bad_prim(source, path, f"unknown curve type/basis/wrap {curve_type}/{basis}/{wrap}")
            return None
        pv_api = UsdGeom.PrimvarsAPI(prim)
        hair = HairPrim(
            path=path, source=source, points=points, counts=counts, curve_type=curve_type,
            basis=basis, wrap=wrap, to_world=_matrix(to_world),
            prototype_key=prototype_key or (str(prim.GetPrimInPrototype().GetPath())
                                            if prim.IsInstanceProxy() else path),
        )
        hair.animated = _may_move(prim, curves)
        hair.primvar_names = sorted(str(p.GetPrimvarName()) for p in pv_api.GetAuthoredPrimvars())
        hair.widths = self._primvar_or_attr(pv_api, prim, tokens.PRIMVARS_WIDTHS, tokens.WIDTHS, np.float32)
        hair.normals = self._primvar_or_attr(pv_api, prim, tokens.PRIMVARS_NORMALS, tokens.NORMALS, np.float32)
        hair.display_color = self._primvar(pv_api, tokens.DISPLAY_COLOR, np.float32)
        hair.display_opacity = self._primvar(pv_api, tokens.DISPLAY_OPACITY, np.float32)
        for name in tokens.ROOT_UV:
            uv = self._primvar(pv_api, name, np.float32)
            if uv is not None:
                hair.root_uv_name = name
                width = int(np.prod(uv.values.shape[1:])) if uv.values.ndim > 1 else 1
                vals = uv.values.reshape(len(uv.values), width)  # (not -1: an empty array has no inferable width)
                uv.values = np.ascontiguousarray(vals[:, :2]) if vals.shape[1] >= 2 else None
                if uv.values is not None:
                    hair.authored.root_uv = uv  # resolved to one uv per curve by scene.validate
                break
        hair.authored.hairtype = self._primvar(pv_api, tokens.HAIRTYPE, np.int32)
        hair.has_hair_api = prim.HasAPI(tokens.HAIR_API) or "HairAPI" in prim.GetAppliedSchemas()
        rel = prim.GetRelationship(tokens.HAIR_TYPES_REL)
        if rel:
            for target in rel.GetForwardedTargets():
                hair.hair_types.append(self._hair_type(target, source, path))
        n = self._first_primvar(pv_api, (tokens.SELF_SHADOW_NORMAL, *tokens.SELF_SHADOW_NORMAL_ALT), np.float32)
        d = self._first_primvar(pv_api, (tokens.SELF_SHADOW_DEPTH, *tokens.SELF_SHADOW_DEPTH_ALT), np.float32)
        if n is not None and d is not None:
            hair.authored.self_shadow_normal = n
            hair.authored.self_shadow_depth = d
            scale = prim.GetAttribute(tokens.SELF_SHADOW_SCALE)
            # a bake of a frame range samples the scale per frame, beside the arrays it normalises
            hair.self_shadow_scale = float(scale.Get(self.time)) if scale and scale.HasAuthoredValue() \
                else defaults.SELF_SHADOW_SCALE
        return hair

    def _instanced_curves(self, instancer_prim: Usd.Prim) -> list[HairPrim]:
        instancer = UsdGeom.PointInstancer(instancer_prim)
        t = self.time
        protos = instancer.GetPrototypesRel().GetForwardedTargets()
        indices = _np(instancer.GetProtoIndicesAttr().Get(t), np.int64)
        if indices is None or not protos:
            return []
        # proto_local below adds the prototype root's own transform, and the mask is applied per
        # instance below: ask for neither here (the defaults include both, which applied the prototype
        # transform twice and shifted every instance after a masked one onto the next one's transform)
        xforms = instancer.ComputeInstanceTransformsAtTime(
            t, t, UsdGeom.PointInstancer.ExcludeProtoXform, UsdGeom.PointInstancer.IgnoreMask)
        mask = instancer.ComputeMaskAtTime(t)
        world = _matrix(self._xform_cache.GetLocalToWorldTransform(instancer_prim))
        inst_m = np.array([_matrix(m) for m in xforms]) if len(xforms) else np.zeros((0, 4, 4))
        out: list[HairPrim] = []
        for proto_index, proto_path in enumerate(protos):
            proto = self.stage.GetPrimAtPath(proto_path)
            if not proto:
                self.diagnostics.warn(f"{self.stage_path}: {instancer_prim.GetPath()}: prototype {proto_path} not found")
                continue
            proto_local = _matrix(UsdGeom.Xformable(proto).GetLocalTransformation(t)) \
                if UsdGeom.Xformable(proto) else np.eye(4)
            it = iter(Usd.PrimRange(proto, Usd.TraverseInstanceProxies(Usd.PrimDefaultPredicate)))
            for prim in it:
                if UsdGeom.Imageable(prim) and \
                        UsdGeom.Imageable(prim).GetVisibilityAttr().Get(t) == UsdGeom.Tokens.invisible:
                    it.PruneChildren()  # visibility inside a prototype holds for every instance
                    continue
                if not prim.IsA(UsdGeom.BasisCurves) or not self._rendered_purpose(prim):
                    continue
                rel, _ = self._xform_cache.ComputeRelativeTransform(prim, proto)
                hair = self._read_curves(prim, rel, prototype_key=str(prim.GetPath()))
                if hair is None:
                    continue
                local = hair.to_world @ proto_local
                for i in np.nonzero(indices == proto_index)[0]:
                    if mask and not mask[i]:
                        continue
                    if i >= len(inst_m):
                        break
                    copy = HairPrim(**{**hair.__dict__})
                    copy.path = f"{instancer_prim.GetPath()}[{i}]{prim.GetPath()}"
                    copy.to_world = local @ inst_m[i] @ world
                    copy.instance = int(i)
                    out.append(copy)
        return out

    def _typed(self, value, dtype, source: str, path: str, label: str, width: int) -> np.ndarray | None:
        """An attribute's value as a numeric array of rows of ``width``; the prim is skipped (one
        warning) when the value is not numeric or not made of such rows (a type-mismatched attribute)."""
        try:
            arr = _np(value, dtype)
        except (TypeError, ValueError):
            arr = None
            ok = False
        else:
            ok = arr is None or (arr.dtype.kind in "fiu" and (arr.ndim == 0 and width == 1
                                                              or arr.size % width == 0))
        if not ok:
            self.diagnostics.bad_prim(source, path, f"{label} holds {type(value).__name__} values, not "
                                      f"{'numbers' if width == 1 else f'{width}-vectors'}")
            raise _SkipPrim
        return arr

    def _primvar(self, api: UsdGeom.PrimvarsAPI, name: str, dtype) -> Primvar | None:
        pv = api.GetPrimvar(name[len("primvars:"):] if name.startswith("primvars:") else name)
        if not pv or not pv.HasAuthoredValue():
            return None
        prim = api.GetPrim()
        if pv.IsIndexed():  # usd-core's ComputeFlattened only warns (two lines) on indices out of range
            indices = np.asarray(pv.GetIndices(self.time))
            raw = pv.Get(self.time)
            n = 0 if raw is None else len(raw) if hasattr(raw, "__len__") else 1
            if indices.size and (int(indices.min()) < 0 or int(indices.max()) >= n):
                self.diagnostics.bad_prim(_source_of(prim), str(prim.GetPath()),
                                          f"{name} indices reach {int(indices.min())}..{int(indices.max())} but "
                                          f"there are {n} values")
                raise _SkipPrim
        values = pv.ComputeFlattened(self.time)
        if values is None:
            return None
        try:
            arr = _np(values, dtype)
        except (TypeError, ValueError):
            self.diagnostics.bad_prim(_source_of(prim), str(prim.GetPath()),
                                      f"{name} holds {type(values).__name__} values, not numbers")
            raise _SkipPrim from None
        if arr.ndim == 0:
            arr = arr.reshape(1)
        return Primvar(name, arr, str(pv.GetInterpolation()), bool(pv.HasAuthoredInterpolation()))

    def _first_primvar(self, api, names, dtype) -> Primvar | None:
        for name in names:
            pv = self._primvar(api, name, dtype)
            if pv is not None:
                return pv
        return None

    def _primvar_or_attr(self, api, prim, primvar_name, attr_name, dtype) -> Primvar | None:
        pv = self._primvar(api, primvar_name, dtype)
        if pv is not None:
            return pv
        attr = prim.GetAttribute(attr_name)
        if not attr or not attr.HasAuthoredValue():
            return None
        arr = _np(attr.Get(self.time), dtype)
        if arr is None:
            return None
        authored = attr.HasMetadata("interpolation")
        interp = str(attr.GetMetadata("interpolation")) if authored else "vertex"
        return Primvar(attr_name, arr, interp, authored)  # (scene.validate rejects an unknown interpolation)

    def _hair_type(self, path: Sdf.Path, source: str, hair_path: str) -> HairType | None:
        key = str(path)
        if key in self._hair_type_cache:
            return self._hair_type_cache[key]
        prim = self.stage.GetPrimAtPath(path)
        record = None
        if not prim:
            self.diagnostics.warn(f"{source}: {hair_path}: hairusd:hairTypes target {path} not found; "
                                  "its hairs use displayColor")
        else:
            record = read_hair_type(prim, self.time, self.diagnostics)
        self._hair_type_cache[key] = record
        return record

    def meshes(self) -> list[MeshPrim]:
        return self._meshes

    @cached_property
    @_reading
    def _meshes(self) -> list[MeshPrim]:
        out = []
        for prim in self._prims["mesh"]:
            if not self._rendered_purpose(prim):
                continue
            mesh = read_mesh(prim, self.time, self._xform_cache.GetLocalToWorldTransform(prim), self.diagnostics)
            if mesh is not None:
                out.append(mesh)
        return out

    # -- sprims --------------------------------------------------------------------
    @_reading
    def cameras(self) -> list[CameraPrim]:
        return [read_camera(p, self.time) for p in self._prims["camera"]]

    @_reading
    def lights(self) -> list[LightPrim]:
        out = [read_light(p, self.time, self._xform_cache.GetLocalToWorldTransform(p), self.diagnostics)
               for p in self._prims["light"]]
        return [li for li in out if li is not None]

    @_reading
    def render_settings(self) -> list[RenderSettingsRecord]:
        default = UsdRender.Settings.GetStageRenderSettings(self.stage)
        default_path = str(default.GetPath()) if default else None
        records = [read_render_settings(p, self.time, str(p.GetPath()) == default_path)
                   for p in self._prims["settings"]]
        return sorted(records, key=lambda r: not r.is_stage_default)


def read_hair_type(prim: Usd.Prim, time, diagnostics: Diagnostics) -> HairType:
    def get(name, fallback):
        attr = prim.GetAttribute(name)
        value = attr.Get(time) if attr else None
        return fallback if value is None else value

    def maps(name, count):
        attr = prim.GetAttribute(name)
        paths = list(attr.Get(time) or []) if attr else []
        resolved = []
        for asset in paths[:count]:
            if not asset.path:
                resolved.append("")
            elif asset.resolvedPath:
                resolved.append(asset.resolvedPath)
            else:
                diagnostics.warn(f"{_source_of(prim)}: {prim.GetPath()}: texture '{asset.path}' not found; "
                                 "the constant sample is used")
                resolved.append("")
        return resolved + [""] * (count - len(resolved))

    fallback = defaults.HAIR_TYPE
    values = {field: get(name, getattr(fallback, field)) for field, name in defaults.HAIR_TYPE_ATTRIBUTES.items()}
    for field in ("color", "opacity"):  # an empty array of samples: the fallback's
        if np.size(values[field]) == 0:
            values[field] = getattr(fallback, field)
    values["color"] = _in_range(np.asarray(values["color"], np.float32).reshape(-1, 3), defaults.MAX_DISPLAY_COLOR, 0.0,
                                "color", prim, diagnostics)
    values["opacity"] = _in_range(np.asarray(values["opacity"], np.float32).reshape(-1), 1.0, 1.0, "opacity",
                                  prim, diagnostics)
    record = HairType.from_values(str(prim.GetPath()), values, lambda n: maps(tokens.HT_COLOR_MAPS, n),
                                  lambda n: maps(tokens.HT_OPACITY_MAPS, n))
    record.controls = read_artist_controls(prim, time, diagnostics)  # HairLobesAPI (hairusd.lobes)
    for field, name in defaults.FIBER_ATTRIBUTES.items():  # only what is authored: no schema fallback
        value = get(name, None)
        if value is not None:
            record.fiber[field] = str(value) if field == "absorption" else value
    return record


def _in_range(values: np.ndarray, hi: float, nan: float, label: str, prim: Usd.Prim, diagnostics) -> np.ndarray:
    """A HairType's colour or opacity samples within 0..hi (NaN -> nan), with one warning where not."""
    if values.size == 0 or (float(values.min()) >= 0.0 and float(values.max()) <= hi):
        return values
    diagnostics.warn(f"{_source_of(prim)}: {prim.GetPath()}: {label} samples are NaN, inf or outside 0..{hi:g}; "
                     "clamped")
    return np.clip(np.nan_to_num(values, nan=nan, posinf=hi, neginf=0.0), 0.0, hi).astype(np.float32)


def triangulate(face_counts: np.ndarray, face_indices: np.ndarray) -> np.ndarray:
    """Fan-triangulate polygons (vectorised); faces of fewer than 3 vertices are dropped."""
    face_counts = face_counts.astype(np.int64)
    starts = np.concatenate([[0], np.cumsum(face_counts)[:-1]])
    tris_per_face = np.maximum(face_counts - 2, 0)
    total = int(tris_per_face.sum())
    face_of_tri = np.repeat(np.arange(len(face_counts)), tris_per_face)
    first_tri = np.concatenate([[0], np.cumsum(tris_per_face)[:-1]])
    k = np.arange(total) - first_tri[face_of_tri] + 1
    base = starts[face_of_tri]
    tri = np.stack([face_indices[base], face_indices[base + k], face_indices[base + k + 1]], axis=1)
    return tri.astype(np.int32)


def is_closed(triangles: np.ndarray) -> bool:
    """Every undirected edge shared by exactly two triangles (a watertight surface)."""
    if len(triangles) == 0:
        return False
    e = np.concatenate([triangles[:, [0, 1]], triangles[:, [1, 2]], triangles[:, [2, 0]]])
    e.sort(axis=1)
    _, counts = np.unique(e, axis=0, return_counts=True)
    return bool(np.all(counts == 2))


def read_mesh(prim: Usd.Prim, time, to_world, diagnostics: Diagnostics) -> MeshPrim | None:
    try:
        return _read_mesh(prim, time, to_world, diagnostics)
    except (TypeError, ValueError):  # a type-mismatched attribute: strings, or values that are not 3-vectors
        diagnostics.bad_prim(_source_of(prim), str(prim.GetPath()), "points/faceVertexCounts/faceVertexIndices/"
                             "displayColor do not hold numeric arrays of the right shape")
        return None


def _read_mesh(prim: Usd.Prim, time, to_world, diagnostics: Diagnostics) -> MeshPrim | None:
    mesh = UsdGeom.Mesh(prim)
    path, source = str(prim.GetPath()), _source_of(prim)
    points = _np(mesh.GetPointsAttr().Get(time), np.float32)
    counts = _np(mesh.GetFaceVertexCountsAttr().Get(time), np.int64)
    indices = _np(mesh.GetFaceVertexIndicesAttr().Get(time), np.int64)
    if points is None or counts is None or indices is None or len(points) == 0:
        return None
    points = points.reshape(-1, 3)
    if (len(counts) and counts.min() < 0) or counts.sum() != len(indices) or \
            (len(indices) and (indices.min() < 0 or indices.max() >= len(points))):
        diagnostics.bad_prim(source, path, "faceVertexCounts/faceVertexIndices do not match the points")
        return None
    if not (np.all(np.isfinite(points)) and float(np.abs(points).max()) <= MAX_MESH_COORDINATE):
        bad = int((~(np.abs(points) <= MAX_MESH_COORDINATE)).any(axis=1).sum())
        diagnostics.bad_prim(source, path, f"{bad} NaN, inf or absurdly distant (beyond "
                             f"{MAX_MESH_COORDINATE:g}) points")
        return None
    tris = triangulate(counts, indices)
    color = (0.5, 0.5, 0.5)
    dc = UsdGeom.PrimvarsAPI(prim).GetPrimvar("displayColor")
    if dc and dc.HasAuthoredValue():
        vals = np.asarray(dc.ComputeFlattened(time), np.float32).reshape(-1, 3)
        if len(vals):
            color = tuple(float(c) for c in vals.mean(axis=0))
    return MeshPrim(path=path, points=points, triangles=tris, to_world=_matrix(to_world),
                    display_color=color, closed=is_closed(tris))


def read_camera(prim: Usd.Prim, time) -> CameraPrim:
    cam = UsdGeom.Camera(prim).GetCamera(time)
    clip = cam.clippingRange
    return CameraPrim(
        path=str(prim.GetPath()), to_world=_matrix(cam.transform),
        projection="orthographic" if cam.projection == cam.Orthographic else "perspective",
        focal_length=float(cam.focalLength), horizontal_aperture=float(cam.horizontalAperture),
        vertical_aperture=float(cam.verticalAperture),
        horizontal_aperture_offset=float(cam.horizontalApertureOffset),
        vertical_aperture_offset=float(cam.verticalApertureOffset),
        clipping_range=(float(clip.min), float(clip.max)),
        shutter_open=float(UsdGeom.Camera(prim).GetShutterOpenAttr().Get(time) or 0.0),
        shutter_close=float(UsdGeom.Camera(prim).GetShutterCloseAttr().Get(time) or 0.0),
    )


_LIGHT_SIZES = {"sphere": ("inputs:radius",), "disk": ("inputs:radius",), "cylinder": ("inputs:radius", "inputs:length"),
                "rect": ("inputs:width", "inputs:height"), "distant": ("inputs:angle",)}
_DOME_FORMATS = ("automatic", "latlong")  # what render/lights.py samples; "automatic" reads as latlong


def _light_texture(prim: Usd.Prim, time, diagnostics) -> tuple[str, str]:
    """A dome's (texture path, format), or ("", format) with one warning when it cannot be used: the
    light then falls back to a constant dome of its colour x intensity."""
    attr = prim.GetAttribute("inputs:texture:file")
    asset = attr.Get(time) if attr else None
    fmt_attr = prim.GetAttribute("inputs:texture:format")
    fmt = str((fmt_attr.Get(time) if fmt_attr else None) or "automatic")
    if not asset or not asset.path:
        return "", fmt
    where = f"{_source_of(prim)}: {prim.GetPath()}"
    path = asset.resolvedPath or ""
    if not path or not os.path.isfile(path):
        diagnostics.warn(f"{where}: dome texture '{asset.path}' not found; using a constant dome")
        return "", fmt
    if fmt not in _DOME_FORMATS:
        diagnostics.warn(f"{where}: dome texture format '{fmt}' is not supported (latlong only); using a constant dome")
        return "", fmt
    import OpenImageIO as oiio

    image = oiio.ImageInput.open(path)
    if image is None:
        oiio.geterror()  # taken: the warning below says it
        diagnostics.warn(f"{where}: dome texture '{asset.path}' cannot be read as an image; using a constant dome")
        return "", fmt
    image.close()
    return path, fmt


def _read_shaping(prim: Usd.Prim, time, record: LightPrim, where: str, diagnostics) -> None:
    """ShapingAPI's cone (where its angle is authored) and focus into the record; what is not drawn is
    noted once (cylinder shaping, sphere focus, a focus tint)."""
    angle = prim.GetAttribute("inputs:shaping:cone:angle")
    softness, focus = prim.GetAttribute("inputs:shaping:cone:softness"), prim.GetAttribute("inputs:shaping:focus")
    tint = prim.GetAttribute("inputs:shaping:focusTint")
    cone = float(angle.Get(time)) if angle and angle.HasAuthoredValue() and angle.Get(time) is not None else None
    soft = float(softness.Get(time) or 0.0) if softness else 0.0
    f = float(focus.Get(time) or 0.0) if focus else 0.0
    if record.kind not in ("sphere", "rect", "disk", "cylinder"):
        return
    undrawn = []
    if record.kind == "cylinder" and (cone is not None or f > 0.0):
        undrawn.append("a cylinder's shaping")
    if record.kind == "sphere" and f > 0.0:
        undrawn.append("a sphere's shaping:focus")
    if f > 0.0 and tint and tint.HasAuthoredValue() and any(tint.Get(time) or ()):
        undrawn.append("shaping:focusTint")
    if undrawn:
        diagnostics.note(f"{where}: {', '.join(undrawn)} not drawn")
    if record.kind != "cylinder" and cone is not None and np.isfinite(cone) and np.isfinite(soft):
        record.cone_angle, record.cone_softness = min(max(cone, 0.0), 180.0), min(max(soft, 0.0), 1.0)
    if record.kind in ("rect", "disk") and np.isfinite(f):
        record.focus = max(f, 0.0)


def read_light(prim: Usd.Prim, time, to_world, diagnostics) -> LightPrim | None:
    """One UsdLux light, or None (after one line naming file and prim) when its attributes cannot be drawn."""
    light = UsdLux.LightAPI(prim)
    kind = _LIGHT_KINDS.get(prim.GetTypeName(), "other")

    def get(name, fallback):
        attr = prim.GetAttribute(name)
        value = attr.Get(time) if attr else None
        return fallback if value is None else value

    color = np.array(light.GetColorAttr().Get(time) or (1.0, 1.0, 1.0), np.float64)
    if light.GetEnableColorTemperatureAttr().Get(time):
        color = color * np.array(UsdLux.BlackbodyTemperatureAsRgb(light.GetColorTemperatureAttr().Get(time)))
    record = LightPrim(
        path=str(prim.GetPath()), kind=kind, to_world=_matrix(to_world), color=tuple(float(c) for c in color),
        intensity=float(light.GetIntensityAttr().Get(time) or 0.0),
        exposure=float(light.GetExposureAttr().Get(time) or 0.0),
        radius=float(get("inputs:radius", 0.5)), width=float(get("inputs:width", 1.0)),
        height=float(get("inputs:height", 1.0)), length=float(get("inputs:length", 1.0)),
        angle=float(get("inputs:angle", 0.53)), normalize=bool(light.GetNormalizeAttr().Get(time) or False),
        treat_as_point=bool(get("treatAsPoint", False)), shadow=bool(get("inputs:shadow:enable", True)),
    )
    where = f"{_source_of(prim)}: {prim.GetPath()}"
    sizes = {name: float(get(name, 0.0)) for name in _LIGHT_SIZES.get(kind, ())}
    bad = [f"{name} {v:g}" for name, v in sizes.items() if not (np.isfinite(v) and v >= 0.0)]
    if not (np.isfinite(record.radiance).all() and np.isfinite(record.to_world).all()):
        bad.append("colour, intensity, exposure or transform not finite")
    if bad:
        diagnostics.bad_prim(_source_of(prim), str(prim.GetPath()), f"{kind} light with {', '.join(bad)}")
        return None
    _read_shaping(prim, time, record, where, diagnostics)
    if kind == "dome":
        record.texture, record.texture_format = _light_texture(prim, time, diagnostics)
    return record


def _vec(value, n, fallback):
    return tuple(float(v) for v in value) if value is not None and len(value) == n else fallback


def read_render_settings(prim: Usd.Prim, time, is_default: bool) -> RenderSettingsRecord:
    settings = UsdRender.Settings(prim)

    def target(rel):
        targets = rel.GetForwardedTargets() if rel else []
        return str(targets[0]) if targets else None

    products = []
    for ppath in settings.GetProductsRel().GetForwardedTargets():
        pprim = prim.GetStage().GetPrimAtPath(ppath)
        if not pprim:
            continue
        product = UsdRender.Product(pprim)

        def authored(attr):
            return attr.Get(time) if attr and attr.HasAuthoredValue() else None

        res = authored(product.GetResolutionAttr())
        dw = authored(product.GetDataWindowNDCAttr())
        par = authored(product.GetPixelAspectRatioAttr())
        policy = authored(product.GetAspectRatioConformPolicyAttr())
        products.append(RenderProductRecord(
            path=str(ppath), product_name=str(product.GetProductNameAttr().Get(time) or ""),
            camera=target(product.GetCameraRel()),
            resolution=(int(res[0]), int(res[1])) if res is not None else None,
            pixel_aspect_ratio=float(par) if par is not None else None,
            aspect_ratio_conform_policy=str(policy) if policy is not None else None,
            data_window_ndc=_vec(dw, 4, None) if dw is not None else None,
        ))
    res = settings.GetResolutionAttr().Get(time) or (2048, 1080)
    return RenderSettingsRecord(
        path=str(prim.GetPath()), camera=target(settings.GetCameraRel()),
        resolution=(int(res[0]), int(res[1])),
        pixel_aspect_ratio=float(settings.GetPixelAspectRatioAttr().Get(time) or 1.0),
        aspect_ratio_conform_policy=str(settings.GetAspectRatioConformPolicyAttr().Get(time) or "expandAperture"),
        data_window_ndc=_vec(settings.GetDataWindowNDCAttr().Get(time), 4, (0.0, 0.0, 1.0, 1.0)),
        included_purposes=[str(p) for p in (settings.GetIncludedPurposesAttr().Get(time) or ["default", "render"])],
        products=products, is_stage_default=is_default,
        disable_motion_blur=_disable_motion_blur(prim, time),
    )


def _disable_motion_blur(prim: Usd.Prim, time) -> bool:
    """The render settings' disableMotionBlur (UsdRender.SettingsBase), where authored."""
    attr = prim.GetAttribute("disableMotionBlur")
    return bool(attr.Get(time)) if attr and attr.HasAuthoredValue() else False
