"""`hairusd validate`: BasisCurves checks by our own rules, run inside usd-core's UsdValidation.

Our checks are one UsdValidation prim validator, ``hairusdValidators:BasisCurvesChecker``
(registered from Python, schema type UsdGeomBasisCurves), so one ``UsdValidation.ValidationContext``
runs them together with usd-core's built-in validators that fit a hair stage (composition errors,
stage metadata, attribute types, gprim nesting, unresolvable references, ...). Prims inside native
instance prototypes are checked once, by their prototype path.

The size rules are the renderer's (``scene.validate``: ``PrimvarSizes``, ``resolve_interpolation``;
docs/design.md §5), never ``UsdGeom.BasisCurves.ComputeVaryingDataSize`` (wrong for pinned and short
curves). Defect classes, by the error name each finding carries:

errors    UnknownCurveType UnknownBasis UnknownWrap MissingCurveVertexCounts MissingPoints
          NegativeCounts CountsMismatch NonFinitePoints PrimvarSize PrimvarIndices PrimvarElementSize
          NonFiniteWidths NegativeWidths StaleExtent SelfShadowNotVertex
warnings  EmptyBasis ShortCurves MissingInterpolation InterpolationMismatch FaceVarying ZeroWidths
          MissingWidths WidthsWiderThanPrim FloatPrecision
          MissingExtent LooseExtent WidthsShadowed HairtypeOutOfRange MissingHairType
          UniformWidthsBlender NonperiodicCatmullRomBlender
"""
from __future__ import annotations

import json
import threading
from dataclasses import asdict, dataclass, field

import numpy as np
from pxr import Tf, Usd, UsdGeom, UsdValidation, Vt

import hairusd  # noqa: F401  (schema first)
from hairusd import _core, tokens
from hairusd.defaults import HAIR_API_INTERPOLATION
from hairusd.errors import InputError
from hairusd.prims import BASES, CURVE_TYPES, WRAPS, HairPrim, Primvar
from hairusd.scene.validate import (DEFAULT_WIDTH_SEGMENT_FRACTION, PrimvarSizes, object_bounds,
                                    resolve_interpolation)

VALIDATOR_NAME = "hairusdValidators:BasisCurvesChecker"
# usd-core's built-ins that fit a hair stage (loaded where this usd-core has them)
BUILTIN_VALIDATORS = (
    "usdValidation:CompositionErrorTest",
    "usdValidation:StageMetadataChecker",
    "usdValidation:AttributeTypeMismatch",
    "usdGeomValidators:StageMetadataChecker",
    "usdGeomValidators:EncapsulationChecker",
    "usdGeomValidators:SubsetFamilies",
    "usdGeomValidators:SubsetParentIsImageable",
    "usdShadeValidators:MaterialBindingApiAppliedValidator",
    "usdShadeValidators:MaterialBindingRelationships",
    "usdUtilsValidators:MissingReferenceValidator",
)
SEVERITY = {"Error": "error", "Warn": "warning", "Info": "info", "None_": "info"}
_SELF_SHADOW = (tokens.SELF_SHADOW_NORMAL, *tokens.SELF_SHADOW_NORMAL_ALT,
                tokens.SELF_SHADOW_DEPTH, *tokens.SELF_SHADOW_DEPTH_ALT)

# HairAPI primvars and their schema interpolation (as the registered schema gives it)
_SCHEMA_PRIMVARS = HAIR_API_INTERPOLATION

# the time code the BasisCurves checker reads (UsdValidation hands a prim validator no time code of
# ours, and may call it on its worker threads): set by validate_stage, one run at a time
_state = {"time": None}
_lock = threading.RLock()


@dataclass
class Finding:
    severity: str  # error | warning | info
    prim: str  # prim path, "/" for the stage itself
    code: str  # the error's name, e.g. PrimvarSize
    message: str
    validator: str  # hairusdValidators:BasisCurvesChecker or a usd-core validator
    property: str | None = None  # attribute name, where the finding is about one


@dataclass
class Report:
    stage: str
    time: str
    curves_prims: int
    validators: list[str]
    findings: list[Finding] = field(default_factory=list)

    @property
    def errors(self) -> list[Finding]:
        return [f for f in self.findings if f.severity == "error"]

    @property
    def warnings(self) -> list[Finding]:
        return [f for f in self.findings if f.severity == "warning"]

    def to_json(self) -> str:
        return json.dumps({"stage": self.stage, "time": self.time, "curves_prims": self.curves_prims,
                           "errors": len(self.errors), "warnings": len(self.warnings),
                           "validators": self.validators,
                           "findings": [asdict(f) for f in self.findings]}, indent=2)

    def format(self) -> str:
        lines = [f"{self.stage}: {self.curves_prims} BasisCurves prim(s); {len(self.errors)} error(s), "
                 f"{len(self.warnings)} warning(s)"]
        by_prim: dict[str, list[Finding]] = {}
        for f in self.findings:
            by_prim.setdefault(f.prim, []).append(f)
        for prim in sorted(by_prim):
            lines.append(prim)
            for f in by_prim[prim]:
                prop = f".{f.property}" if f.property else ""
                lines.append(f"  {f.severity:7s} {f.code}{prop}: {f.message}  [{f.validator}]")
        return "\n".join(lines)


# ------------------------------------------------------------------------------------------------
# the BasisCurves checker


class _Out:
    """Collects one prim's findings as (severity, code, message, property)."""

    def __init__(self):
        self.items: list[tuple[str, str, str, str | None]] = []

    def error(self, code, message, prop=None):
        self.items.append(("error", code, message, prop))

    def warn(self, code, message, prop=None):
        self.items.append(("warning", code, message, prop))


def _array(value) -> np.ndarray | None:
    if value is None:
        return None
    return np.asarray(value)


def _length(values) -> int | None:
    """Element count of an array value; None for a scalar (non-array) value."""
    if values is None:
        return 0
    arr = np.asarray(values)
    return None if arr.ndim == 0 else int(arr.shape[0])


def _all_finite(a: np.ndarray) -> bool:
    """min/max propagate NaN and inf: two reductions, no temporary mask, in the common all-finite case."""
    return a.size == 0 or bool(np.isfinite(a.min()) and np.isfinite(a.max()))


def _box(b) -> str:
    b = np.asarray(b, np.float64).reshape(2, 3)
    return "(" + ", ".join(f"{v:.6g}" for v in b[0]) + ")..(" + ", ".join(f"{v:.6g}" for v in b[1]) + ")"


def _check_scale(hair: HairPrim, widths: np.ndarray | None, out: _Out) -> None:
    """The renderer's scale checks (scene.validate.check_scale) as findings."""
    bounds = object_bounds(hair)
    if bounds is None:
        return
    size = float(np.linalg.norm(bounds[1] - bounds[0]))
    reach = float(max(np.abs(bounds[0]).max(), np.abs(bounds[1]).max()))
    step = float(np.spacing(np.float32(reach)))
    if size > 0 and step > 1e-4 * size:
        out.warn("FloatPrecision", f"points lie up to {reach:.3g} from the origin, where float32 resolves only "
                 f"{step:.3g} ({step / size:.2g} of the prim's size): author them near the origin and place the "
                 "prim with its transform", "points")
    if widths is not None and widths.size and size > 0 and float(widths.max()) > size:
        out.warn("WidthsWiderThanPrim", f"{int((widths > size).sum())} width(s) up to {float(widths.max()):.3g}, "
                 f"wider than the prim itself ({size:.3g} across): widths are diameters in scene units", "widths")


def _check_kind(curves: UsdGeom.BasisCurves, time: Usd.TimeCode, out: _Out) -> tuple[str, str, str, bool]:
    """(type, basis, wrap, known): each read with USD's fallback, each unknown one an error."""
    curve_type = curves.GetTypeAttr().Get(time)
    basis = curves.GetBasisAttr().Get(time)
    wrap = curves.GetWrapAttr().Get(time)
    curve_type = "cubic" if curve_type is None else str(curve_type)
    basis = "bezier" if basis is None else str(basis)
    wrap = "nonperiodic" if wrap is None else str(wrap)
    known = True
    if curve_type not in CURVE_TYPES:
        out.error("UnknownCurveType", f"type '{curve_type}' is not linear or cubic", "type")
        known = False
    if basis == "":
        if curve_type == "linear":
            out.warn("EmptyBasis", "basis is \"\" (Houdini writes it on linear curves); read as the fallback "
                     "bezier, which linear curves ignore", "basis")
            basis = "bezier"
        else:
            out.error("UnknownBasis", "basis is \"\" on cubic curves (bezier, bspline or catmullRom)", "basis")
            known = False
    elif basis not in BASES:
        out.error("UnknownBasis", f"basis '{basis}' is not bezier, bspline or catmullRom", "basis")
        known = False
    if wrap not in WRAPS:
        out.error("UnknownWrap", f"wrap '{wrap}' is not nonperiodic, periodic or pinned", "wrap")
        known = False
    if known and curve_type == "cubic" and basis == "catmullRom" and wrap == "nonperiodic":
        out.warn("NonperiodicCatmullRomBlender", "nonperiodic catmullRom: Blender reads it as pinned (the strand "
                 "then reaches its first and last points); author pinned for interchange", "wrap")
    return curve_type, basis, wrap, known


def _check_topology(curves: UsdGeom.BasisCurves, time: Usd.TimeCode, out: _Out):
    """(points (N, 3) float32, counts int64, all points finite), or None where the counts and points
    cannot be used (missing, negative, or not summing to the points)."""
    points = _array(curves.GetPointsAttr().Get(time))
    counts = _array(curves.GetCurveVertexCountsAttr().Get(time))
    npts = 0 if points is None else int(points.shape[0]) if points.ndim else 0
    if counts is None or counts.size == 0:
        if npts:
            out.error("MissingCurveVertexCounts", f"{npts} points but no curveVertexCounts", "curveVertexCounts")
        return None
    if npts == 0:
        out.error("MissingPoints", f"{counts.size} curves but no points", "points")
        return None
    points = points.reshape(-1, 3).astype(np.float32, copy=False)
    counts = counts.astype(np.int64)
    all_finite = _all_finite(points)
    if not all_finite:
        bad = np.flatnonzero(~np.isfinite(points).all(axis=1))
        out.error("NonFinitePoints", f"{bad.size} of {npts} points are NaN or inf (first: point {bad[0]})", "points")
    if counts.min() < 0:
        out.error("NegativeCounts", f"{int((counts < 0).sum())} negative curveVertexCounts", "curveVertexCounts")
        return None
    total = int(counts.sum())
    if total != npts:
        out.error("CountsMismatch", f"curveVertexCounts sum to {total} but there are {npts} points",
                  "curveVertexCounts")
        return None
    return points, counts, all_finite


def _sizes_text(sizes: PrimvarSizes) -> str:
    return (f"constant 1, uniform {sizes.uniform}, varying {sizes.varying}"
            + (f" (or {sizes.varying_pinned_alt})" if sizes.varying_pinned_alt is not None else "")
            + f", vertex {sizes.vertex}")


def _check_sizes(out: _Out, sizes: PrimvarSizes, label: str, values, interpolation: str, authored: bool,
                 fallback: str, element_size: int = 1) -> str | None:
    """Size and interpolation checks of one primvar-like value; its resolved interpolation."""
    n = _length(values)
    if n is None:  # a scalar value: constant by nature
        if interpolation not in ("constant",) and authored:
            out.error("PrimvarSize", f"a single (non-array) value marked {interpolation}", label)
        return "constant"
    if element_size > 1:
        if n % element_size:
            out.error("PrimvarElementSize", f"{n} values are not a multiple of elementSize {element_size}", label)
            return None
        n //= element_size
    interp_in = interpolation
    if interpolation == "faceVarying":
        out.warn("FaceVarying", "faceVarying is undefined for curves; read as vertex", label)
        interp_in = "vertex"
    if interp_in not in ("constant", "uniform", "varying", "vertex"):
        out.error("PrimvarSize", f"unknown interpolation '{interpolation}'", label)
        return None
    pv = Primvar(label, np.zeros(n, np.float32), interp_in, authored)
    resolved, reinterpreted = resolve_interpolation(pv, sizes)
    if resolved is None:
        marked = f"marked {interpolation}" if authored else "no interpolation metadata"
        out.error("PrimvarSize", f"{n} values fit no interpolation ({marked}; expected {_sizes_text(sizes)})", label)
        return None
    if not authored and (resolved != fallback or label in _SCHEMA_PRIMVARS):
        # where the reading depends on the reader: data that does not fit the fallback, and the
        # HairAPI primvars, whose schema fallbacks vanish in a process without the hairusd plugin
        why = (f"USD's fallback is {fallback}, which does not fit; hairusd reads it as {resolved} from its "
               f"{n} value(s)" if resolved != fallback else
               f"without the hairusd schema plugin a reader falls back to constant, not {fallback}")
        out.warn("MissingInterpolation", f"no interpolation metadata: {why}; author it", label)
    elif reinterpreted:
        out.warn("InterpolationMismatch", f"marked {interpolation} but its {n} values fit {resolved}; "
                 f"read as {resolved}", label)
    return resolved


def _attr_or_primvar(prim: Usd.Prim, time: Usd.TimeCode, out: _Out, handled: set, primvar_name: str,
                     attr_name: str):
    """(label, values, interpolation, authored) of the one in effect: primvars:X wins over X."""
    pv = UsdGeom.PrimvarsAPI(prim).GetPrimvar(primvar_name[len("primvars:"):])
    attr = prim.GetAttribute(attr_name)
    handled.add(primvar_name)
    pv_has = bool(pv) and pv.HasAuthoredValue()
    attr_has = bool(attr) and attr.HasAuthoredValue()
    if pv_has and attr_has:
        out.warn("WidthsShadowed" if attr_name == tokens.WIDTHS else "NormalsShadowed",
                 f"both {primvar_name} and {attr_name} are authored; {primvar_name} wins", attr_name)
    if pv_has:
        return primvar_name, pv.ComputeFlattened(time), pv.GetInterpolation(), pv.HasAuthoredInterpolation()
    if attr_has:
        authored = attr.HasMetadata("interpolation")
        interp = str(attr.GetMetadata("interpolation")) if authored else "vertex"
        return attr_name, attr.Get(time), interp, authored
    return None


def _check_widths(found, sizes: PrimvarSizes, out: _Out):
    """(widths (N,) float32, their interpolation) where usable, else (None, None); the widths' checks."""
    if not found:
        out.warn("MissingWidths", f"no widths: hairusd draws and bakes it {DEFAULT_WIDTH_SEGMENT_FRACTION:g} x its "
                 "median segment length wide; other renderers use their own default", "widths")
        return None, None
    label, values, interp, authored = found
    resolved = _check_sizes(out, sizes, label, values, interp, authored, "vertex")
    wv = np.asarray(values, np.float32).reshape(-1) if values is not None else np.zeros(0, np.float32)
    widths_finite = _all_finite(wv)
    if not widths_finite:
        out.error("NonFiniteWidths", f"{int((~np.isfinite(wv)).sum())} widths are NaN or inf", label)
    if wv.size and (not widths_finite or wv.min() <= 0):  # one reduction in the common case
        neg = int((wv < 0).sum())
        if neg:
            out.error("NegativeWidths", f"{neg} negative widths (first: {wv[wv < 0][0]:g})", label)
        zero = int((wv == 0).sum())
        if zero:
            out.warn("ZeroWidths", f"{zero} zero widths: invisible there (fine for a tapered tip)", label)
    if resolved == "uniform":
        out.warn("UniformWidthsBlender", "uniform widths: Blender 5 reads them wrongly (one per point from "
                 "the per-curve array); author vertex widths for interchange", label)
    if resolved is not None and widths_finite:
        return wv, resolved
    return None, None


def _check_normals(found, sizes: PrimvarSizes, out: _Out) -> None:
    if not found:
        return
    label, values, interp, authored = found
    _check_sizes(out, sizes, label, values, interp, authored, "vertex")
    nv = np.asarray(values, np.float32).reshape(-1, 3) if values is not None else np.zeros((0, 3), np.float32)
    if not _all_finite(nv):
        out.error("NonFiniteNormals", f"{int((~np.isfinite(nv).all(axis=1)).sum())} normals are NaN or inf", label)


def _check_other_primvars(prim: Usd.Prim, time: Usd.TimeCode, sizes: PrimvarSizes, handled: set, out: _Out):
    """Every other authored primvar: indices, sizes, self-shadow layout, NaN/inf; the hairtype ids."""
    hairtype = None
    for pv in UsdGeom.PrimvarsAPI(prim).GetAuthoredPrimvars():
        name = str(pv.GetName())
        if name in handled or not pv.HasAuthoredValue():
            continue
        indices = pv.GetIndices(time) if pv.IsIndexed() else None
        raw = pv.Get(time)
        if indices is not None and len(indices):
            idx = np.asarray(indices, np.int64)
            nvals = _length(raw) or 0
            if idx.min() < 0 or idx.max() >= nvals:
                out.error("PrimvarIndices", f"indices reach {int(idx.min())}..{int(idx.max())} but there are "
                          f"{nvals} values", name)
                continue
            values = pv.ComputeFlattened(time)
        else:
            values = raw
        fallback = _SCHEMA_PRIMVARS.get(name, "constant")
        resolved = _check_sizes(out, sizes, name, values, str(pv.GetInterpolation()) if pv.HasAuthoredInterpolation()
                                else fallback, pv.HasAuthoredInterpolation(), fallback,
                                max(1, int(pv.GetElementSize())))
        if name in _SELF_SHADOW and resolved not in (None, "vertex", "constant"):
            out.error("SelfShadowNotVertex", f"self-shadow data must be vertex ({sizes.vertex} values), "
                      f"not {resolved}", name)
        if name == tokens.HAIRTYPE and resolved is not None:
            hairtype = np.asarray(values).reshape(-1)
        if resolved is not None and values is not None and np.asarray(values).dtype.kind == "f":
            arr = np.asarray(values)
            if not _all_finite(arr):
                out.warn("NonFinitePrimvar", f"{int((~np.isfinite(arr)).sum())} NaN/inf values", name)
    return hairtype


def _check_hairtypes(prim: Usd.Prim, hairtype, out: _Out) -> None:
    """The hairTypes targets exist and are HairTypes; the hairtype ids index them."""
    rel = prim.GetRelationship(tokens.HAIR_TYPES_REL)
    targets = list(rel.GetForwardedTargets()) if rel else []
    for target in targets:
        tprim = prim.GetStage().GetPrimAtPath(target)
        if not tprim:
            out.warn("MissingHairType", f"hairTypes target {target} does not exist; its hairs use displayColor",
                     tokens.HAIR_TYPES_REL)
        elif tprim.GetTypeName() != tokens.HAIR_TYPE:
            out.warn("MissingHairType", f"hairTypes target {target} is a {tprim.GetTypeName() or 'typeless prim'}, "
                     "not a HairType", tokens.HAIR_TYPES_REL)
    if hairtype is not None and hairtype.size and targets:
        bad = (hairtype < 0) | (hairtype >= len(targets))
        if bad.any():
            out.warn("HairtypeOutOfRange", f"{int(bad.sum())} hairtype ids outside 0..{len(targets) - 1}; those "
                     "hairs use displayColor", tokens.HAIRTYPE)


def _check_extent(curves: UsdGeom.BasisCurves, time: Usd.TimeCode, points, counts, widths, all_finite: bool,
                  out: _Out) -> None:
    """The authored extent holds every point padded by its half width, and is not much larger than
    UsdGeom.Curves.ComputeExtent's (where every point is finite). widths: (values, interpolation), or
    (None, None)."""
    widths_values, widths_resolved = widths
    extent_attr = curves.GetExtentAttr()
    extent = extent_attr.Get(time) if extent_attr and extent_attr.HasAuthoredValue() else None
    if extent is None or len(extent) != 2:
        out.warn("MissingExtent", "no extent authored: readers must compute the bounds from every point "
                 "(and bounding-box culling may skip the prim)", "extent")
        return
    if not all_finite:
        return
    authored = np.asarray(extent, np.float64)
    # the tightest correct bound: every point padded by its own half width (what Blender writes);
    # UsdGeom.Curves.ComputeExtent pads every point by the largest half width (what a loose-extent
    # warning measures against)
    half = np.float32(0.0)
    if widths_values is not None and widths_values.size:
        if widths_resolved == "vertex":
            half = (0.5 * np.abs(widths_values))[:, None]
        elif widths_resolved == "uniform":
            half = (0.5 * np.repeat(np.abs(widths_values), counts))[:, None]
        else:
            half = np.float32(0.5 * float(np.abs(widths_values).max()))
    tight = np.stack([(points - half).min(axis=0), (points + half).max(axis=0)]).astype(np.float64)
    usd = np.asarray(UsdGeom.Curves.ComputeExtent(
        Vt.Vec3fArray.FromNumpy(np.ascontiguousarray(points)),
        Vt.FloatArray.FromNumpy(np.ascontiguousarray(widths_values, np.float32))
        if widths_values is not None else Vt.FloatArray()), np.float64)
    size = float(np.linalg.norm(tight[1] - tight[0]))
    tol = 1e-5 * size + 1e-6 * max(1.0, float(np.abs(tight).max()))
    if not np.isfinite(authored).all() or (authored[0] > tight[0] + tol).any() or \
            (authored[1] < tight[1] - tol).any():
        out.error("StaleExtent", f"authored extent {_box(authored)} does not contain the points and widths "
                  f"{_box(tight)}: recompute it (UsdGeom.Curves.ComputeExtent)", "extent")
    elif ((usd[0] - authored[0]) > 0.01 * size + tol).any() or \
            ((authored[1] - usd[1]) > 0.01 * size + tol).any():
        out.warn("LooseExtent", f"authored extent {_box(authored)} is over 1% larger than the points and "
                 f"widths {_box(usd)}", "extent")


def check_curves(prim: Usd.Prim, time: Usd.TimeCode, out: _Out) -> None:
    """Every check of one BasisCurves prim, stage by stage: kind, topology, short curves, widths,
    normals, the other primvars, hairtypes, extent."""
    curves = UsdGeom.BasisCurves(prim)
    curve_type, basis, wrap, known = _check_kind(curves, time, out)
    topology = _check_topology(curves, time, out)
    if topology is None or not known:
        return
    points, counts, all_finite = topology
    hair = HairPrim(path=str(prim.GetPath()), source="", points=points, counts=counts.astype(np.int32),
                    curve_type=curve_type, basis=basis, wrap=wrap, to_world=np.eye(4))
    t, b, w = hair.codes
    segs = _core.segment_counts(np.ascontiguousarray(hair.counts), t, b, w)
    short = (segs == 0) & (counts > 0)
    if short.any():
        out.warn("ShortCurves", f"{int(short.sum())} curve(s) too short for {curve_type} {basis} {wrap} "
                 f"(no segment; first: curve {int(np.flatnonzero(short)[0])})", "curveVertexCounts")
    sizes = PrimvarSizes.of(hair)
    handled: set = set()
    widths = _check_widths(_attr_or_primvar(prim, time, out, handled, tokens.PRIMVARS_WIDTHS, tokens.WIDTHS),
                           sizes, out)
    _check_scale(hair, widths[0], out)
    _check_normals(_attr_or_primvar(prim, time, out, handled, tokens.PRIMVARS_NORMALS, tokens.NORMALS), sizes, out)
    hairtype = _check_other_primvars(prim, time, sizes, handled, out)
    _check_hairtypes(prim, hairtype, out)
    _check_extent(curves, time, points, counts, widths, all_finite, out)


def _task(prim: Usd.Prim, time_range=None):
    if prim.IsInstanceProxy():  # checked once, in its prototype (validate_stage)
        return []
    time = _state["time"]
    if time is None:
        time = Usd.TimeCode.Default()
    out = _Out()
    try:
        check_curves(prim, time, out)
    except Exception as exc:  # never let a checker fault pass for a clean prim
        out.error("CheckerFault", f"the BasisCurves checker failed: {type(exc).__name__}: {exc}")
    errors = []
    stage = prim.GetStage()
    for severity, code, message, prop in out.items:
        path = prim.GetPath().AppendProperty(prop) if prop else prim.GetPath()
        site = UsdValidation.ValidationErrorSite(stage, path)
        kind = UsdValidation.ValidationErrorType.Error if severity == "error" else UsdValidation.ValidationErrorType.Warn
        errors.append(UsdValidation.ValidationError(code, kind, [site], message))
    return errors


def register_validator() -> UsdValidation.Validator:
    """Register the BasisCurves checker with UsdValidation (once per process)."""
    reg = UsdValidation.ValidationRegistry()
    with _lock:
        if not reg.HasValidator(VALIDATOR_NAME):
            md = UsdValidation.ValidatorMetadata(
                name=VALIDATOR_NAME, keywords=["HairusdValidators"],
                doc="BasisCurves counts, primvar sizes (hairusd's own rules), NaN/inf, widths, extent, basis, "
                    "interpolation metadata, self-shadow and hairtype data.",
                schemaTypes=["UsdGeomBasisCurves"], isTimeDependent=False, isSuite=False)
            reg.RegisterPrimValidator(md, _task)
    return reg.GetOrLoadValidatorByName(VALIDATOR_NAME)


def _finding(err) -> Finding:
    validator = err.GetValidator()
    vname = validator.GetMetadata().name if validator else "usdValidation"
    prim, prop = "/", None
    for site in err.GetSites():
        if site.IsProperty():
            p = site.GetProperty()
            prim, prop = str(p.GetPrimPath()), str(p.GetName())
            break
        if site.IsPrim():
            prim = str(site.GetPrim().GetPath())
            break
        if site.GetPrimSpec():
            prim = str(site.GetPrimSpec().path)
            break
    return Finding(SEVERITY.get(err.GetType().name, "warning"), prim, str(err.GetName()), err.GetMessage().strip(),
                   vname, prop)


def validate_stage(stage: Usd.Stage, time: Usd.TimeCode | None = None, builtins: bool = True) -> Report:
    """Run the BasisCurves checker (and usd-core's fitting built-ins) over a stage."""
    from hairusd.stage.reader import usd_error_text, default_time

    ours = register_validator()
    reg = UsdValidation.ValidationRegistry()
    names = [n for n in BUILTIN_VALIDATORS if reg.HasValidator(n)] if builtins else []
    validators = [ours] + list(reg.GetOrLoadValidatorsByName(names))
    time = default_time(stage) if time is None else time
    _lock.acquire()
    _state["time"] = time
    try:
        errors = list(UsdValidation.ValidationContext(validators).Validate(stage))
        # prims inside native-instance prototypes: the stage traversal does not enter them
        proto_curves = [p for proto in stage.GetPrototypes() for p in Usd.PrimRange(proto)
                        if p.IsA(UsdGeom.BasisCurves)]
        if proto_curves:
            errors += list(UsdValidation.ValidationContext([ours]).Validate(proto_curves))
        n_curves = sum(1 for p in stage.Traverse() if p.IsA(UsdGeom.BasisCurves)) + len(proto_curves)
    except Tf.ErrorException as exc:  # a stage usd-core cannot even traverse (a corrupt crate file)
        root = stage.GetRootLayer()
        raise InputError(f"{root.realPath or root.identifier}: cannot read: {usd_error_text(exc)}") from None
    finally:
        _state["time"] = None
        _lock.release()
    findings = [_finding(e) for e in errors if not e.HasNoError()]
    for proto in stage.GetPrototypes():
        instances = [str(p.GetPath()) for p in proto.GetInstances()]
        if not instances:
            continue
        where = f" (prototype of {len(instances)} instances, e.g. {sorted(instances)[0]})"
        prefix = str(proto.GetPath())
        for f in findings:
            if f.prim == prefix or f.prim.startswith(prefix + "/"):
                f.message += where
    order = {"error": 0, "warning": 1, "info": 2}
    findings.sort(key=lambda f: (f.prim, order.get(f.severity, 3), f.code, f.property or ""))
    root = stage.GetRootLayer()
    label = "default" if time.IsDefault() else f"{time.GetValue():g}"
    return Report(stage=root.realPath or root.identifier, time=label, curves_prims=n_curves,
                  validators=[ours.GetMetadata().name] + names, findings=findings)
