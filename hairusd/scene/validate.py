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
from hairusd.prims import HairPrim, Primvar
from hairusd.scene.primvars import per_curve, per_point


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
    # one pass on both cores (numpy's min and max took 35 ms on 16M points, on one)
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
    hair.display_color, hair.display_opacity = resolved["display_color"], resolved["display_opacity"]
    if hair.widths is not None:
        wv = hair.widths.values
        bad_widths = _core.count_bad_widths(np.ascontiguousarray(wv, np.float32))  # zero is a legitimate taper
        if bad_widths:
            diag.warn(f"{hair.source}: {hair.path}: {bad_widths} widths are negative, NaN or inf; "
                      "those parts are not drawn")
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
