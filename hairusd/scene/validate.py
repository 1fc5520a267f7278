"""The validation filter: our own size rules for BasisCurves data (docs/design.md §5).

First filter of the chain (scene.pipeline). Resolves every primvar's
interpolation (inferred from its size when the metadata is missing: OpenUSD's
own test files author one width without it), checks sizes against the
topology with the core's segment counts (never usd-core's
ComputeVaryingDataSize, which is wrong for pinned and short curves), reduces
the root uv and hairtype to one value per curve, and skips a prim whose data
cannot be trusted with one warning line naming it (an error with --strict).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hairusd import _core
from hairusd.errors import Diagnostics
from hairusd.defaults import MAX_DISPLAY_COLOR
from hairusd.prims import INTERPOLATIONS, HairPrim, Primvar
from hairusd.scene.primvars import per_curve, per_point

# hair without widths is drawn (and baked) this fraction of its median segment length wide
DEFAULT_WIDTH_SEGMENT_FRACTION = 0.1
DEFAULT_WIDTH_NAME = "(default width)"  # the Primvar name of such a width, for info and messages


@dataclass(frozen=True)
class PrimvarSizes:
    """Expected value counts per interpolation for one prim's topology."""

    constant: int
    uniform: int
    varying: int
    varying_pinned_alt: int | None  # the other reading of pinned varying data (n - 2 per curve)
    vertex: int

    @classmethod
    def of(cls, hair: HairPrim) -> "PrimvarSizes":
        t, b, w = hair.codes
        counts = np.ascontiguousarray(hair.counts, np.int32)
        varying = int(_core.varying_counts(counts, t, b, w).sum())
        pinned = hair.wrap == "pinned" and hair.curve_type == "cubic" and hair.basis != "bezier"
        # max(n - 2, 0) = max(n, 2) - 2; sums in int64 without int64 copies of the counts
        alt = int(np.maximum(counts, 2).sum(dtype=np.int64)) - 2 * int(counts.size) if pinned else None
        return cls(1, int(counts.size), varying, alt, int(counts.sum(dtype=np.int64)))

    def matches(self, interpolation: str, size: int) -> bool:
        if interpolation == "varying" and self.varying_pinned_alt is not None and size == self.varying_pinned_alt:
            return True
        return size == getattr(self, interpolation)


def resolve_interpolation(pv: Primvar, sizes: PrimvarSizes) -> tuple[str | None, bool]:
    """(interpolation the data has, whether that contradicts the authored one).

    None when the size fits no interpolation. Authored metadata wins when the
    size fits it; a one-value primvar is constant (Storm's reading); otherwise
    a size that fits another interpolation is read as that one (DCC exports
    write vertex-sized data marked varying), flagged so the caller warns.
    """
    n = int(pv.values.shape[0]) if pv.values.ndim else 1
    interp = "vertex" if pv.interpolation == "faceVarying" else pv.interpolation
    if pv.interpolation_authored:
        if sizes.matches(interp, n):
            return interp, False
        if n == 1:
            return "constant", False
    for candidate in ("constant", "vertex", "varying", "uniform"):
        if sizes.matches(candidate, n):
            return candidate, pv.interpolation_authored
    return None, False


def _clamped(pv: Primvar | None, lo: float, hi: float, nan: float, diag: Diagnostics,
             hair: HairPrim) -> Primvar | None:
    """A display primvar with its NaN/inf and out-of-range values replaced (one warning), so that no
    NaN or inf pixel reaches the image; unchanged (the same object) when every value is in range."""
    if pv is None or pv.values.size == 0:
        return pv
    v = pv.values
    vmin, vmax = float(v.min()), float(v.max())  # NaN propagates: two reductions in the common case
    if vmin >= lo and vmax <= hi:
        return pv
    bad = int((~((v >= lo) & (v <= hi))).sum())
    fixed = np.clip(np.nan_to_num(v, nan=nan, posinf=hi, neginf=lo), lo, hi).astype(np.float32)
    diag.warn(f"{hair.source}: {hair.path}: {bad} {pv.name} value(s) are NaN, inf or outside {lo:g}..{hi:g}; "
              "clamped")
    return Primvar(pv.name, np.ascontiguousarray(fixed), pv.interpolation, pv.interpolation_authored)


def sample_rows(values: np.ndarray, limit: int = 65536) -> np.ndarray:
    """At most about ``limit`` evenly strided rows (a view): enough for bounds-level estimates."""
    return values[::max(1, len(values) // limit)]


def object_bounds(hair: HairPrim) -> tuple[np.ndarray, np.ndarray] | None:
    """(lo, hi) of the prim's finite points in object space, estimated from a strided sample; None when none."""
    p = sample_rows(hair.points).astype(np.float64)
    p = p[np.isfinite(p).all(axis=1)]
    return (p.min(axis=0), p.max(axis=0)) if len(p) else None


def default_widths(hair: HairPrim) -> Primvar:
    """The constant width hair without authored widths is drawn and baked with: a fraction of the
    prim's median segment length (DEFAULT_WIDTH_SEGMENT_FRACTION)."""
    shares = _core.point_length_shares(np.ascontiguousarray(hair.points, np.float32),
                                       np.ascontiguousarray(hair.counts, np.int32))
    shares = shares[np.isfinite(shares) & (shares > 0)]  # interior points: about one segment length each
    width = DEFAULT_WIDTH_SEGMENT_FRACTION * float(np.median(shares)) if len(shares) else 1e-3
    return Primvar(DEFAULT_WIDTH_NAME, np.array([width], np.float32), "constant", False)


def transform_width_scale(hair: HairPrim) -> np.float32:
    """How the prim's transform scales its widths: the cube root of its 3x3 part's determinant (the
    mean scale; 1 for rotations). The renderer and the bake both apply it."""
    return np.float32(abs(np.linalg.det(hair.to_world[:3, :3])) ** (1.0 / 3.0))


def widths_limit(hair: HairPrim) -> float | None:
    """The widest a hair of this prim can plausibly be: the prim's own size (its bounds' diagonal)."""
    bounds = object_bounds(hair)
    if bounds is None:
        return None
    size = float(np.linalg.norm(bounds[1] - bounds[0]))
    return size if size > 0 else None


def check_scale(hair: HairPrim, diag: Diagnostics) -> None:
    """Warn where the prim's numbers cannot mean what they say: hair wider than the whole prim (a
    black image, or one hair that swamps the bake's depth scale), or points so far from the origin
    that float32 no longer resolves the hair."""
    bounds = object_bounds(hair)
    if bounds is None:
        return
    lo, hi = bounds
    size = float(np.linalg.norm(hi - lo))
    where = f"{hair.source}: {hair.path}"
    reach = float(max(np.abs(lo).max(), np.abs(hi).max()))
    step = float(np.spacing(np.float32(reach)))
    if size > 0 and step > 1e-4 * size:
        diag.warn(f"{where}: points lie up to {reach:.3g} from the origin, where float32 resolves only "
                  f"{step:.3g} ({step / size:.2g} of the prim's size {size:.3g}): positions are quantised; "
                  "author them near the origin and place the prim with its transform")
    if hair.widths is None or hair.widths.values.size == 0 or size <= 0:
        return
    wmax = float(hair.widths.values.max())
    if not np.isfinite(wmax):
        finite = hair.widths.values[np.isfinite(hair.widths.values)]
        wmax = float(finite.max()) if finite.size else 0.0
    if wmax > size:
        wide = int((hair.widths.values > size).sum())
        diag.warn(f"{where}: {wide} width(s) up to {wmax:.3g}, wider than the prim itself ({size:.3g} across): "
                  "such hair covers everything behind it (widths are diameters in scene units); the bake "
                  "counts them as the prim's median width")


class ValidationFilter:
    """Scene filter: keeps the hair prims whose data is consistent, resolved."""

    def __init__(self, source, diagnostics: Diagnostics):
        self._source = source
        self.diagnostics = diagnostics
        self._hair: list[HairPrim] | None = None

    def __getattr__(self, name):  # everything but hair passes through unchanged
        return getattr(self._source, name)

    def hair_prims(self) -> list[HairPrim]:
        if self._hair is None:
            self._hair = []
            checked: dict[str, HairPrim | None] = {}
            for hair in self._source.hair_prims():
                # instances of one prototype share their arrays: check those once
                key = hair.prototype_key
                if key not in checked:
                    checked[key] = validate_hair(hair, self.diagnostics)
                ok = checked[key]
                if ok is not None:
                    self._hair.append(ok if ok is hair else _share_resolved(ok, hair))
        return self._hair


def _share_resolved(resolved: HairPrim, instance: HairPrim) -> HairPrim:
    out = HairPrim(**{**resolved.__dict__})
    out.path, out.to_world, out.instance = instance.path, instance.to_world, instance.instance
    return out


def validate_hair(hair: HairPrim, diag: Diagnostics) -> HairPrim | None:
    """Check and resolve one hair prim in place; None (after one warning) when it is unusable."""
    where = (hair.source, hair.path)
    counts = hair.counts
    if counts.min() < 0:
        diag.bad_prim(*where, "negative curveVertexCounts")
        return None
    total = int(counts.sum(dtype=np.int64))
    if total != hair.point_count:
        diag.bad_prim(*where, f"curveVertexCounts sum to {total} but there are {hair.point_count} points")
        return None
    # one pass in the core on every core (numpy's reductions run on one)
    hair.nonfinite_points = _core.count_nonfinite_rows(np.ascontiguousarray(hair.points, np.float32).reshape(-1, 3))
    if hair.nonfinite_points:
        diag.warn(f"{hair.source}: {hair.path}: {hair.nonfinite_points} NaN/inf points; "
                  "the segments that use them are not drawn")
    t, b, w = hair.codes
    segs = _core.segment_counts(np.ascontiguousarray(counts, np.int32), t, b, w)
    short = int(((segs == 0) & (counts > 0)).sum())
    if short:
        diag.warn(f"{hair.source}: {hair.path}: {short} curve(s) too short for {hair.curve_type} "
                  f"{hair.basis} {hair.wrap} (no segment); not drawn")
    sizes = PrimvarSizes.of(hair)

    def resolve(pv: Primvar | None, label: str, components: int) -> Primvar | None | bool:
        if pv is None:
            return None
        if pv.interpolation not in INTERPOLATIONS and pv.interpolation != "faceVarying":
            diag.bad_prim(*where, f"{label} has unknown interpolation '{pv.interpolation}' "
                          "(constant, uniform, varying or vertex)")
            return False
        interp, reinterpreted = resolve_interpolation(pv, sizes)
        n = int(pv.values.shape[0])
        if interp is None:
            authored = f"authored {pv.interpolation}; " if pv.interpolation_authored else ""
            diag.bad_prim(*where, f"{label} has {n} values, which fits no interpolation "
                          f"({authored}constant 1, uniform {sizes.uniform}, varying {sizes.varying}, "
                          f"vertex {sizes.vertex})")
            return False
        if reinterpreted:
            diag.warn(f"{hair.source}: {hair.path}: {label} is marked {pv.interpolation} but its {n} values "
                      f"fit {interp}; read as {interp}")
        values = pv.values.reshape(n, components) if components > 1 else pv.values.reshape(n)
        return Primvar(pv.name, np.ascontiguousarray(values), interp, pv.interpolation_authored)

    resolved = {}
    authored = hair.authored
    for source, attr, label, k in ((hair, "widths", "widths", 1), (hair, "normals", "normals", 3),
                                   (hair, "display_color", "displayColor", 3),
                                   (hair, "display_opacity", "displayOpacity", 1),
                                   (authored, "root_uv", hair.root_uv_name or "st", 2),
                                   (authored, "hairtype", "primvars:hairtype", 1),
                                   (authored, "self_shadow_normal", "selfShadow:normal", 3),
                                   (authored, "self_shadow_depth", "selfShadow:depth", 1)):
        pv = resolve(getattr(source, attr), label, k)
        if pv is False:
            return None
        resolved[attr] = pv
    for attr in ("self_shadow_normal", "self_shadow_depth"):
        pv = resolved[attr]
        if pv is not None and pv.interpolation not in ("vertex", "constant"):
            diag.bad_prim(*where, f"{pv.name} must be vertex data ({sizes.vertex} values)")
            return None
    hair.widths, hair.normals = resolved["widths"], resolved["normals"]
    hair.display_color = _clamped(resolved["display_color"], 0.0, MAX_DISPLAY_COLOR, 0.0, diag, hair)
    hair.display_opacity = _clamped(resolved["display_opacity"], 0.0, 1.0, 1.0, diag, hair)
    if hair.widths is None:
        hair.widths = default_widths(hair)
        diag.warn(f"{hair.source}: {hair.path}: no widths authored; drawn {float(hair.widths.values[0]):.3g} wide "
                  f"({DEFAULT_WIDTH_SEGMENT_FRACTION:g} x the median segment length)")
    else:
        wv = hair.widths.values
        bad_widths = _core.count_bad_widths(np.ascontiguousarray(wv, np.float32))  # zero is a legitimate taper
        if bad_widths:
            diag.warn(f"{hair.source}: {hair.path}: {bad_widths} widths are negative, NaN or inf; "
                      "those parts are not drawn")
    check_scale(hair, diag)
    if resolved["root_uv"] is not None:
        hair.root_uv = np.ascontiguousarray(per_curve(resolved["root_uv"], hair), np.float32)
    if resolved["hairtype"] is not None:
        ht = per_curve(resolved["hairtype"], hair).astype(np.int32)
        out_of_range = (ht < 0) | (ht >= len(hair.hair_types))
        if out_of_range.any() and hair.hair_types:
            diag.warn(f"{hair.source}: {hair.path}: {int(out_of_range.sum())} hairtype ids outside "
                      f"0..{len(hair.hair_types) - 1}; those hairs use displayColor")
        hair.hairtype = np.where(out_of_range, -1, ht).astype(np.int32)
    for attr in ("self_shadow_normal", "self_shadow_depth"):
        if resolved[attr] is not None:
            setattr(hair, attr, np.ascontiguousarray(per_point(resolved[attr], hair), np.float32))
    return hair
