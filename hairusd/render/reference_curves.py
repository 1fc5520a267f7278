"""Curves cut into exact pieces for the reference render (render/reference.py).

The reference draws every segment as ``pieces`` uniform pieces, shaded per vertex. To give each of
those vertices its own exact light fraction through the core's per-control-point self-shadow input,
each prim is rewritten as the same curves with every segment cut at those vertices: cubic curves of
any basis and wrap become Bezier curves (nonperiodic; a periodic curve's closing segment is its last),
each piece's four Bezier points solved from four samples of the core's evaluator (exact: a piece of a
cubic is a cubic), linear curves become linear curves with the cut points. Vertex primvars (widths,
normals, display colour and opacity) are cut the same way, varying ones evaluated at the cuts, uniform
and constant ones kept. Drawn with one piece per segment, the rewritten prim has the original's
vertices (up to float rounding), and its piece ends are control points that the curve passes through.
"""
from __future__ import annotations

import dataclasses

import numpy as np

from hairusd import _core
from hairusd.prims import HairPrim, Primvar

_T4 = np.array([0.0, 1.0 / 3.0, 2.0 / 3.0, 1.0])
_BERNSTEIN_AT_T4 = np.stack([(1 - _T4) ** 3, 3 * _T4 * (1 - _T4) ** 2, 3 * _T4 ** 2 * (1 - _T4), _T4 ** 3], axis=1)
_SAMPLES_TO_BEZIER = np.linalg.inv(_BERNSTEIN_AT_T4)


@dataclasses.dataclass
class CutCurves:
    """A prim rewritten with its segments cut into pieces, and where its pieces' ends are."""

    hair: HairPrim  # the rewritten prim
    end_curve: np.ndarray  # (E,) int32: each piece end's curve
    end_u: np.ndarray  # (E,) float32: its parameter on the original curve
    end_point: np.ndarray  # (E,) int64: its control point in the rewritten prim
    piece_of_point: np.ndarray  # (N',) int64: each rewritten control point's piece end at or before it
    weight_of_point: np.ndarray  # (N',) float: its share towards the next piece end (0 at an end)


def _ends(hair: HairPrim, pieces: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(E,) curve and parameter of every piece end, and (C,) the pieces per curve."""
    t, b, w = hair.codes
    nseg = _core.segment_counts(hair.counts, t, b, w).astype(np.int64)
    cuts = nseg * pieces
    per = cuts + 1  # a curve without a segment keeps one point
    curve = np.repeat(np.arange(hair.curve_count, dtype=np.int32), per)
    k = np.arange(int(per.sum())) - np.repeat(np.cumsum(per) - per, per)
    return curve, (k / pieces).astype(np.float32), cuts


def _evaluate(values: np.ndarray, interp: int, hair: HairPrim, curve: np.ndarray, u: np.ndarray) -> np.ndarray:
    t, b, w = hair.codes
    flat = np.ascontiguousarray(values, np.float32)
    out, _ = _core.evaluate(flat, interp, hair.counts, t, b, w, np.ascontiguousarray(curve, np.int32),
                            np.ascontiguousarray(u, np.float32))
    return np.asarray(out, np.float64).reshape(len(u), -1)


def _cut_vertex(values: np.ndarray, interp: int, hair: HairPrim, curve, u, cuts, pieces: int) -> np.ndarray:
    """Vertex data of the rewritten prim: per curve, the first end, then each piece's three further
    Bezier points (cubic), or each further end (linear)."""
    ends = _evaluate(values, interp, hair, curve, u)
    if hair.curve_type == "linear":
        return ends
    is_first = np.zeros(len(u), bool)
    is_first[np.cumsum(cuts + 1) - (cuts + 1)] = True
    piece_curve, piece_u = curve[~is_first], u[~is_first]  # each piece by its far end
    width = ends.shape[1]
    start = piece_u.astype(np.float64) - 1.0 / pieces
    samples = np.stack([_evaluate(values, interp, hair, piece_curve, start + _T4[k] * (piece_u - start)) for k in range(4)],
                       axis=1)  # (P, 4, width)
    bez = np.einsum("kj,pjc->pkc", _SAMPLES_TO_BEZIER, samples)
    per_curve = 3 * cuts + 1
    out = np.empty((int(per_curve.sum()), width))
    first = np.zeros(len(out), bool)
    first[np.cumsum(per_curve) - per_curve] = True
    out[first] = ends[is_first]
    out[~first] = bez[:, 1:].reshape(-1, width)
    return out


def _cut_primvar(pv: Primvar | None, hair: HairPrim, curve, u, cuts, pieces: int) -> Primvar | None:
    if pv is None or pv.interpolation in ("constant", "uniform"):
        return pv
    values = np.asarray(pv.values, np.float32)
    shape = values.shape[1:]
    if pv.interpolation == "varying":
        out = _evaluate(values.reshape(len(values), -1), pv.interp_code, hair, curve, u)
    else:
        out = _cut_vertex(values.reshape(len(values), -1), pv.interp_code, hair, curve, u, cuts, pieces)
    return dataclasses.replace(pv, values=np.ascontiguousarray(out.reshape((len(out),) + shape), np.float32))


def cut_curves(hair: HairPrim, pieces: int) -> CutCurves:
    """The prim with every segment cut into ``pieces`` pieces (module docstring)."""
    curve, u, cuts = _ends(hair, pieces)
    pts = _cut_vertex(hair.points, 3, hair, curve, u, cuts, pieces)
    cubic = hair.curve_type == "cubic"
    per_curve = (3 * cuts + 1) if cubic else (cuts + 1)
    new = dataclasses.replace(
        hair, points=np.ascontiguousarray(pts, np.float32), counts=per_curve.astype(np.int32),
        basis="bezier" if cubic else hair.basis, wrap="nonperiodic",
        widths=_cut_primvar(hair.widths, hair, curve, u, cuts, pieces),
        normals=_cut_primvar(hair.normals, hair, curve, u, cuts, pieces),
        display_color=_cut_primvar(hair.display_color, hair, curve, u, cuts, pieces),
        display_opacity=_cut_primvar(hair.display_opacity, hair, curve, u, cuts, pieces),
        self_shadow_normal=None, self_shadow_depth=None, self_shadow_scale=None)
    step = 3 if cubic else 1
    starts = np.repeat(np.cumsum(per_curve) - per_curve, cuts + 1)
    end_base = np.repeat(np.cumsum(cuts + 1) - (cuts + 1), cuts + 1)
    end_point = starts + step * (np.arange(len(u)) - end_base)
    point = np.arange(int(per_curve.sum()))
    local = point - np.repeat(np.cumsum(per_curve) - per_curve, per_curve)
    piece = np.repeat(np.cumsum(cuts + 1) - (cuts + 1), per_curve) + local // step
    weight = (local % step) / step
    return CutCurves(new, curve, u, end_point, piece, weight)


def at_points(cut: CutCurves, at_ends: np.ndarray) -> np.ndarray:
    """Values given at the piece ends, on every control point of the rewritten prim: the ends' own,
    and in between (Bezier handles) linear between the piece's two ends."""
    nxt = np.minimum(cut.piece_of_point + 1, len(at_ends) - 1)
    return (1.0 - cut.weight_of_point) * at_ends[cut.piece_of_point] + cut.weight_of_point * at_ends[nxt]
