"""Curve evaluation in the core (`_core.evaluate`, `_core.segment_counts`) against an independent
numpy implementation written from the basis matrices, and against usd-core's own segment counts.

The segment-count oracle is usd-core's `UsdGeom.BasisCurves.ComputeSegmentCounts`, run on the
test data (OpenUSD and arnold-usd test files; see tests/data/README.md for their origins).
"""
from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pxr import Usd, UsdGeom, Vt

from hairusd import _core

from helpers import TESTDATA_STAGES

TYPES = ("linear", "cubic")
BASES = ("bezier", "bspline", "catmullRom")
WRAPS = ("nonperiodic", "periodic", "pinned")
CONSTANT, UNIFORM, VARYING, VERTEX = range(4)
ALL_TOPOLOGIES = list(itertools.product(TYPES, BASES, WRAPS))
CUBIC_TOPOLOGIES = [("cubic", b, w) for b in BASES for w in WRAPS]


def codes(t, b, w):
    return TYPES.index(t), BASES.index(b), WRAPS.index(w)


# -- the independent reference ------------------------------------------------------------------
# P(t) = [t^3 t^2 t 1] M G, G = the segment's four control points (RenderMan / USD convention)
M_BEZIER = np.array([[-1, 3, -3, 1], [3, -6, 3, 0], [-3, 3, 0, 0], [1, 0, 0, 0]], float)
M_BSPLINE = np.array([[-1, 3, -3, 1], [3, -6, 3, 0], [-3, 0, 3, 0], [1, 4, 1, 0]], float) / 6.0
M_CATMULL = np.array([[-1, 3, -3, 1], [2, -5, 4, -1], [-1, 0, 1, 0], [0, 2, 0, 0]], float) / 2.0
MATRIX = {"bezier": M_BEZIER, "bspline": M_BSPLINE, "catmullRom": M_CATMULL}


def ref_segments(t, b, w, n):
    """Segments of a curve of n points by the USD rules; 0 where the curve is too short."""
    if t == "linear":
        if w == "periodic":
            return n if n >= 2 else 0
        return max(n - 1, 0)
    if w == "pinned" and b != "bezier":
        return max(n - 1, 0)
    step = 3 if b == "bezier" else 1
    if w == "periodic":
        return n // step if n >= 3 else 0
    return (n - 4) // step + 1 if n >= 4 else 0


def ref_eval(P, t, b, w, u):
    """(point, d/du) of one curve at parameter u in [0, segments], float64."""
    P = np.asarray(P, float)
    n = len(P)
    nseg = ref_segments(t, b, w, n)
    if nseg == 0:
        return P[0].copy(), np.zeros_like(P[0])
    u = min(max(u, 0.0), float(nseg))
    seg = min(int(np.floor(u)), nseg - 1)
    s = u - seg
    if t == "linear":
        a, z = P[seg], P[(seg + 1) % n]
        return a + s * (z - a), z - a
    if w == "pinned" and b != "bezier":
        ext = np.concatenate([[2 * P[0] - P[1]], P, [2 * P[-1] - P[-2]]])
        G = ext[seg:seg + 4]
    else:
        step = 3 if b == "bezier" else 1
        idx = np.arange(seg * step, seg * step + 4)
        G = P[idx % n] if w == "periodic" else P[idx]
    M = MATRIX[b]
    T = np.array([s ** 3, s ** 2, s, 1.0])
    dT = np.array([3 * s ** 2, 2 * s, 1.0, 0.0])
    return T @ M @ G, dT @ M @ G


def core_eval(values, interp, counts, topo, curve_ids, us, deriv=True):
    counts = np.ascontiguousarray(counts, np.int32)
    out, d = _core.evaluate(np.ascontiguousarray(values, np.float32), interp, counts, *codes(*topo),
                            np.ascontiguousarray(curve_ids, np.int32), np.ascontiguousarray(us, np.float32),
                            deriv)
    return out, d


def valid_sizes(t, b, w, lo=1, hi=14):
    """Point counts that usd-core itself treats as valid for this topology."""
    out = []
    for n in range(lo, hi):
        if t == "linear":
            ok = n >= 2
        elif w == "periodic":
            ok = n >= 3 and (n % 3 == 0 if b == "bezier" else True)
        elif w == "pinned" and b != "bezier":
            ok = n >= 2
        else:
            ok = n >= 4 and (((n - 4) % 3 == 0) if b == "bezier" else True)
        if ok:
            out.append(n)
    return out


def random_curves(rng, topo, ncurves=5):
    counts = rng.choice(valid_sizes(*topo), size=ncurves).astype(np.int32)
    points = rng.normal(size=(int(counts.sum()), 3)).astype(np.float32)
    return counts, points


def samples_for(counts, topo, per_segment=7):
    """(curve ids, u) covering every segment of every curve, ends included."""
    cid, us = [], []
    for c, n in enumerate(counts):
        nseg = ref_segments(*topo, int(n))
        u = np.linspace(0.0, nseg, nseg * per_segment + 1)
        cid.append(np.full(len(u), c))
        us.append(u)
    return np.concatenate(cid), np.concatenate(us)


# -- evaluate vs the reference -----------------------------------------------------------------
@pytest.mark.parametrize("topo", ALL_TOPOLOGIES, ids="-".join)
def test_vertex_evaluation_matches_reference(topo):
    rng = np.random.default_rng(abs(hash(topo)) % 2**32)
    counts, points = random_curves(rng, topo, ncurves=6)
    cid, us = samples_for(counts, topo)
    out, d = core_eval(points, VERTEX, counts, topo, cid, us)
    assert out.shape == (len(us), 3) and d.shape == (len(us), 3)
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    for i, (c, u) in enumerate(zip(cid, us)):
        P = points[starts[c]:starts[c] + counts[c]]
        p, dp = ref_eval(P, *topo, float(np.float32(u)))
        np.testing.assert_allclose(out[i], p, atol=2e-5, rtol=1e-5, err_msg=f"{topo} curve {c} u={u}")
        np.testing.assert_allclose(d[i], dp, atol=5e-5, rtol=1e-5, err_msg=f"{topo} curve {c} u={u}")


@pytest.mark.parametrize("topo", ALL_TOPOLOGIES, ids="-".join)
def test_tangent_is_the_central_finite_difference(topo):
    rng = np.random.default_rng(7)
    counts, points = random_curves(rng, topo, ncurves=4)
    h = 1e-2
    cid, us = [], []
    for c, n in enumerate(counts):  # interior of each segment: the derivative is smooth there
        nseg = ref_segments(*topo, int(n))
        for s in range(nseg):
            for f in (0.2, 0.5, 0.8):
                cid.append(c)
                us.append(s + f)
    cid, us = np.array(cid), np.array(us)
    _, d = core_eval(points, VERTEX, counts, topo, cid, us)
    plus, _ = core_eval(points, VERTEX, counts, topo, cid, us + h, deriv=False)
    minus, _ = core_eval(points, VERTEX, counts, topo, cid, us - h, deriv=False)
    fd = (plus.astype(float) - minus) / (2 * h)
    np.testing.assert_allclose(d, fd, atol=2e-3 * max(1.0, np.abs(d).max()))


@pytest.mark.parametrize("topo", [("cubic", b, "pinned") for b in ("bspline", "catmullRom")]
                         + [("linear", "bezier", w) for w in ("nonperiodic", "pinned")], ids="-".join)
def test_pinned_and_linear_curves_reach_their_end_points(topo):
    rng = np.random.default_rng(3)
    for n in valid_sizes(*topo, lo=2, hi=10):
        P = rng.normal(size=(n, 3)).astype(np.float32)
        nseg = ref_segments(*topo, n)
        out, _ = core_eval(P, VERTEX, [n], topo, [0, 0], [0.0, nseg])
        np.testing.assert_allclose(out[0], P[0], atol=1e-5)
        np.testing.assert_allclose(out[1], P[-1], atol=1e-5)
        # and the pinned curve passes through every interior point too (catmullRom, linear)
        if topo[1] == "catmullRom" or topo[0] == "linear":
            out, _ = core_eval(P, VERTEX, [n], topo, np.zeros(n), np.arange(n, dtype=float))
            np.testing.assert_allclose(out, P, atol=1e-5)


@pytest.mark.parametrize("basis", ("bspline", "catmullRom"))
def test_nonpinned_catmullrom_and_bspline_do_not_reach_the_ends(basis):
    P = np.array([[0, 0, 0], [1, 2, 0], [3, 1, 0], [4, 4, 1], [6, 0, 2]], np.float32)
    topo = ("cubic", basis, "nonperiodic")
    out, _ = core_eval(P, VERTEX, [5], topo, [0, 0], [0.0, 2.0])
    assert not np.allclose(out[0], P[0]) and not np.allclose(out[1], P[-1])
    if basis == "catmullRom":  # starts at P1, ends at P[n-2]
        np.testing.assert_allclose(out[0], P[1], atol=1e-5)
        np.testing.assert_allclose(out[1], P[-2], atol=1e-5)


@pytest.mark.parametrize("wrap", WRAPS)
def test_bezier_interpolates_points_0_3_6(wrap):
    rng = np.random.default_rng(11)
    P = rng.normal(size=(7, 3)).astype(np.float32)
    topo = ("cubic", "bezier", wrap)
    if wrap == "periodic":
        P = P[:6]  # 3k points; the curve closes back onto point 0
        out, _ = core_eval(P, VERTEX, [6], topo, [0, 0, 0], [0.0, 1.0, 2.0])
        np.testing.assert_allclose(out, P[[0, 3, 0]], atol=1e-5)
    else:  # pinned bezier is nonperiodic bezier
        out, _ = core_eval(P, VERTEX, [7], topo, [0, 0, 0], [0.0, 1.0, 2.0])
        np.testing.assert_allclose(out, P[[0, 3, 6]], atol=1e-5)


def test_periodic_curves_close():
    rng = np.random.default_rng(5)
    for b in BASES:
        for t in TYPES:
            topo = (t, b, "periodic")
            n = 6
            P = rng.normal(size=(n, 3)).astype(np.float32)
            nseg = ref_segments(*topo, n)
            out, d = core_eval(P, VERTEX, [n], topo, [0, 0], [0.0, float(nseg)])
            np.testing.assert_allclose(out[0], out[1], atol=1e-5, err_msg=str(topo))
            if t == "cubic" and b != "bezier":  # C1 across the seam (bezier is C0 at its knots)
                np.testing.assert_allclose(d[0], d[1], atol=1e-4, err_msg=str(topo))


def test_parameter_outside_the_range_is_clamped_and_nan_maps_to_the_start():
    P = np.array([[0, 0, 0], [1, 0, 0], [2, 1, 0], [3, 0, 0]], np.float32)
    topo = ("cubic", "catmullRom", "pinned")
    out, _ = core_eval(P, VERTEX, [4], topo, [0, 0, 0, 0, 0], [-5.0, 0.0, np.nan, 3.0, 99.0])
    np.testing.assert_allclose(out[0], P[0], atol=1e-6)
    np.testing.assert_allclose(out[2], P[0], atol=1e-6)
    np.testing.assert_allclose(out[4], P[3], atol=1e-6)
    np.testing.assert_allclose(out[3], out[4], atol=1e-6)


def test_bad_curve_index_gives_nan_not_a_crash():
    P = np.zeros((4, 3), np.float32)
    out, d = core_eval(P, VERTEX, [4], ("cubic", "bspline", "nonperiodic"), [-1, 1, 0], [0.0, 0.0, 0.0])
    assert np.isnan(out[:2]).all() and np.isfinite(out[2]).all()


def test_scalar_primvar_keeps_one_dimension():
    w = np.array([1.0, 2.0, 3.0, 4.0], np.float32)
    out, d = core_eval(w, VERTEX, [4], ("linear", "bezier", "nonperiodic"), [0, 0], [0.5, 2.5])
    assert out.shape == (2,) and d.shape == (2,)
    np.testing.assert_allclose(out, [1.5, 3.5])
    np.testing.assert_allclose(d, [1.0, 1.0])


def test_constant_and_uniform_primvars():
    counts = np.array([4, 5, 6], np.int32)
    topo = ("cubic", "catmullRom", "nonperiodic")
    cid, us = np.array([0, 1, 2, 2]), np.array([0.0, 1.5, 0.0, 2.9])
    out, d = core_eval(np.array([[0.1, 0.2, 0.3]]), CONSTANT, counts, topo, cid, us)
    np.testing.assert_allclose(out, np.tile([0.1, 0.2, 0.3], (4, 1)), rtol=1e-6)
    assert not d.any()  # derivative of non-vertex data is zero
    uni = np.array([[1, 1], [2, 2], [3, 3]], np.float32)
    out, d = core_eval(uni, UNIFORM, counts, topo, cid, us)
    np.testing.assert_array_equal(out, uni[cid])
    assert not d.any()


# -- varying primvars ---------------------------------------------------------------------------
@pytest.mark.parametrize("topo", ALL_TOPOLOGIES, ids="-".join)
def test_varying_is_linear_between_segment_boundaries(topo):
    rng = np.random.default_rng(17)
    counts, _ = random_curves(rng, topo, ncurves=4)
    nseg = np.array([ref_segments(*topo, int(n)) for n in counts])
    per_curve = nseg if topo[2] == "periodic" else nseg + 1
    np.testing.assert_array_equal(_core.varying_counts(counts, *codes(*topo)), per_curve)
    vals = rng.normal(size=(int(per_curve.sum()), 2)).astype(np.float32)
    starts = np.concatenate([[0], np.cumsum(per_curve)[:-1]])
    cid, us = samples_for(counts, topo, per_segment=5)
    out, d = core_eval(vals, VARYING, counts, topo, cid, us)
    assert not d.any()
    for i, (c, u) in enumerate(zip(cid, us)):
        m = per_curve[c]
        V = vals[starts[c]:starts[c] + m].astype(float)
        seg = min(int(np.floor(u)), nseg[c] - 1)
        f = u - seg
        want = V[seg] + f * (V[(seg + 1) % m] - V[seg])
        np.testing.assert_allclose(out[i], want, atol=1e-5, err_msg=f"{topo} curve {c} u={u}")


@pytest.mark.parametrize("basis", ("bspline", "catmullRom"))
def test_pinned_varying_accepts_both_readings(basis):
    topo = ("cubic", basis, "pinned")
    counts = np.array([5, 8], np.int32)
    nseg = counts - 1
    # the USD rule: one value per segment boundary (n per curve)
    std_vals = np.arange(counts.sum(), dtype=np.float32)
    out, _ = core_eval(std_vals, VARYING, counts, topo, [0, 0, 1, 1], [0.0, 2.5, 0.0, 7.0])
    np.testing.assert_allclose(out, [0.0, 2.5, 5.0, 12.0], atol=1e-5)
    # usd-core's ComputeVaryingDataSize reading: n - 2 values, spread evenly over the curve
    alt = counts - 2
    alt_vals = np.concatenate([np.linspace(0, 1, m) for m in alt]).astype(np.float32)
    cid = np.array([0, 0, 0, 1, 1, 1])
    us = np.array([0.0, nseg[0] / 2, nseg[0], 0.0, nseg[1] * 0.25, nseg[1]], float)
    out, _ = core_eval(alt_vals, VARYING, counts, topo, cid, us)
    np.testing.assert_allclose(out, [0.0, 0.5, 1.0, 0.0, 0.25, 1.0], atol=1e-5)


# -- short curves ---------------------------------------------------------------------------------
@pytest.mark.parametrize("topo", ALL_TOPOLOGIES, ids="-".join)
@pytest.mark.parametrize("n", (1, 2, 3))
def test_curves_of_1_2_3_points_are_finite_or_the_point_itself(topo, n):
    rng = np.random.default_rng(n)
    P = rng.normal(size=(n, 3)).astype(np.float32)
    nseg = int(_core.segment_counts(np.array([n], np.int32), *codes(*topo))[0])
    assert nseg == ref_segments(*topo, n)
    us = np.linspace(-0.5, max(nseg, 1) + 0.5, 13)
    for interp, vals in ((VERTEX, P), (VARYING, rng.normal(size=(int(_core.varying_counts(
            np.array([n], np.int32), *codes(*topo))[0]), 3)).astype(np.float32))):
        out, d = core_eval(vals, interp, [n], topo, np.zeros(len(us)), us)
        assert np.isfinite(out).all() and np.isfinite(d).all(), (topo, n, interp)
        if nseg == 0:  # no segment: the first value itself
            np.testing.assert_array_equal(out, np.tile(vals[0], (len(us), 1)))
    # a short curve between two normal ones does not disturb their offsets
    big = valid_sizes(*topo)[0]
    counts = np.array([big, n, big], np.int32)
    Q = rng.normal(size=(int(counts.sum()), 3)).astype(np.float32)
    out, _ = core_eval(Q, VERTEX, counts, topo, [2], [0.0])
    want, _ = ref_eval(Q[big + n:], *topo, 0.0)
    np.testing.assert_allclose(out[0], want, atol=1e-5)


def test_zero_length_and_coincident_points_stay_finite():
    P = np.zeros((6, 3), np.float32)
    for topo in ALL_TOPOLOGIES:
        out, d = core_eval(P, VERTEX, [6], topo, np.zeros(9), np.linspace(0, 3, 9))
        assert np.isfinite(out).all() and np.isfinite(d).all()
        assert not out.any() and not d.any()


def test_far_from_origin_float32():
    """docs/design.md §7: coordinates around 1e5 in float32 keep about 1e-2 absolute accuracy."""
    rng = np.random.default_rng(2)
    P = (1e5 + rng.normal(size=(8, 3))).astype(np.float32)
    for b in BASES[1:]:
        topo = ("cubic", b, "pinned")
        us = np.linspace(0, 7, 29)
        out, _ = core_eval(P, VERTEX, [8], topo, np.zeros(len(us)), us)
        want = np.array([ref_eval(P, *topo, float(np.float32(u)))[0] for u in us])
        np.testing.assert_allclose(out, want, atol=0.05, rtol=0)


# -- segment counts vs usd-core -------------------------------------------------------------------
def _usd_segment_counts(counts, t, b, w):
    stage = Usd.Stage.CreateInMemory()
    c = UsdGeom.BasisCurves.Define(stage, "/c")
    c.CreateTypeAttr(t)
    c.CreateBasisAttr(b)
    c.CreateWrapAttr(w)
    c.CreateCurveVertexCountsAttr(Vt.IntArray([int(x) for x in counts]))
    return np.array(c.ComputeSegmentCounts(Usd.TimeCode.Default()), np.int64)


def _testdata_curves():
    """(file name, stage, prim) for every BasisCurves prim of the test data (stages kept alive)."""
    out = []
    for path in TESTDATA_STAGES:
        if path.suffix not in (".usd", ".usda", ".usdc", ".usdz"):
            continue
        stage = Usd.Stage.Open(str(path))
        for prim in stage.Traverse(Usd.TraverseInstanceProxies(Usd.PrimAllPrimsPredicate)):
            if prim.IsA(UsdGeom.BasisCurves):
                out.append((path.name, stage, prim))
    return out


def test_segment_counts_match_usd_core_on_the_test_data(testdata):
    checked = 0
    for name, _stage, prim in _testdata_curves():
        curves = UsdGeom.BasisCurves(prim)
        times = [Usd.TimeCode.Default()] + [Usd.TimeCode(t) for t in
                                            curves.GetCurveVertexCountsAttr().GetTimeSamples()]
        for time in times:
            counts = curves.GetCurveVertexCountsAttr().Get(time)
            if not counts:
                continue
            t = curves.GetTypeAttr().Get(time) or "cubic"
            b = curves.GetBasisAttr().Get(time) or "bezier"
            w = curves.GetWrapAttr().Get(time) or "nonperiodic"
            usd = np.array(curves.ComputeSegmentCounts(time), np.int64)
            ours = _core.segment_counts(np.array(counts, np.int32), *codes(t, b, w))
            assert ours.dtype == np.int32
            ok = np.array([n in valid_sizes(t, b, w, hi=max(int(n) + 1, 14)) for n in counts])
            where = f"{name}: {prim.GetPath()} ({t} {b} {w}, counts {list(counts)})"
            np.testing.assert_array_equal(ours[ok], usd[ok], err_msg=where)
            assert (ours[usd < 0] == 0).all(), where
            assert (ours >= 0).all(), where
            checked += 1
    assert checked >= 40  # the files hold every basis x wrap, some time-sampled


@pytest.mark.parametrize("topo", ALL_TOPOLOGIES, ids="-".join)
def test_segment_counts_match_usd_core_on_random_valid_counts(topo):
    rng = np.random.default_rng(abs(hash(topo)) % 2**32)
    sizes = valid_sizes(*topo, hi=200)
    counts = rng.choice(sizes, size=300)
    counts[:len(sizes)] = sizes  # every size at least once
    usd = _usd_segment_counts(counts, *topo)
    ours = _core.segment_counts(counts.astype(np.int32), *codes(*topo))
    np.testing.assert_array_equal(ours, usd)
    np.testing.assert_array_equal(ours, [ref_segments(*topo, int(n)) for n in counts])


@pytest.mark.parametrize("topo", ALL_TOPOLOGIES, ids="-".join)
def test_segment_counts_are_zero_where_usd_core_goes_negative(topo):
    sizes = np.arange(0, 8)
    usd = _usd_segment_counts(sizes, *topo)
    ours = _core.segment_counts(sizes.astype(np.int32), *codes(*topo))
    assert (ours >= 0).all()
    assert (ours[usd < 0] == 0).all()
    # negative counts (usd-core will not even store them) have no segments either
    assert not _core.segment_counts(np.array([-1, -4, -100], np.int32), *codes(*topo)).any()
    if topo[2] != "periodic" and (topo[0], topo[1]) != ("cubic", "bezier"):
        assert (usd < 0).any()  # the case this test is about does arise


# -- property tests -------------------------------------------------------------------------------
finite_coord = st.floats(min_value=-1e3, max_value=1e3, allow_nan=False, width=32)


@st.composite
def curve_points(draw, min_size=1, max_size=12):
    n = draw(st.integers(min_size, max_size))
    return np.array(draw(st.lists(st.tuples(finite_coord, finite_coord, finite_coord),
                                  min_size=n, max_size=n)), np.float32)


@settings(max_examples=60, deadline=None)
@given(P=curve_points(), topo=st.sampled_from(ALL_TOPOLOGIES),
       us=st.lists(st.floats(-2, 20, allow_nan=False, width=32), min_size=1, max_size=8))
def test_evaluate_is_finite_for_any_finite_points(P, topo, us):
    out, d = core_eval(P, VERTEX, [len(P)], topo, np.zeros(len(us)), us)
    assert np.isfinite(out).all() and np.isfinite(d).all()
    lo, hi = P.min(axis=0), P.max(axis=0)
    span = np.maximum(hi - lo, 1.0)
    if topo[1] == "bspline" or topo[0] == "linear" or topo[1] == "bezier":
        # convex-hull property (pinned bspline uses reflected phantoms: allow their reach)
        reach = 2.0 if topo[2] == "pinned" else 0.01
        assert (out >= lo - reach * span).all() and (out <= hi + reach * span).all()


@settings(max_examples=60, deadline=None)
@given(P=curve_points(min_size=2), topo=st.sampled_from(
    [(t, b, w) for t, b, w in ALL_TOPOLOGIES
     if w != "periodic" and (t == "linear" or b in ("catmullRom", "bspline"))]),
       f=st.lists(st.floats(0, 1, width=32), min_size=1, max_size=6))
def test_reversed_curve_is_the_same_curve_backwards(P, topo, f):
    n = len(P)
    nseg = ref_segments(*topo, n)
    if nseg == 0:
        return
    u = np.asarray(f, float) * nseg
    fwd, dfwd = core_eval(P, VERTEX, [n], topo, np.zeros(len(u)), u)
    rev, drev = core_eval(P[::-1].copy(), VERTEX, [n], topo, np.zeros(len(u)), nseg - u)
    scale = max(1.0, float(np.abs(P).max()))
    np.testing.assert_allclose(rev, fwd, atol=2e-5 * scale * max(nseg, 1))
    # the tangent negates; at a segment boundary of a linear curve the two sides differ: skip those
    interior = np.abs(u - np.round(u)) > 1e-3 if topo[0] == "linear" else np.ones(len(u), bool)
    np.testing.assert_allclose(drev[interior], -dfwd[interior], atol=1e-4 * scale * max(nseg, 1))


@pytest.mark.parametrize("interp,rows", [(VERTEX, 9), (UNIFORM, 2), (VARYING, 3)])
def test_too_few_values_is_an_error_not_an_out_of_bounds_read(interp, rows):
    counts = np.array([4, 100_000_000, 6], np.int32)
    vals = np.zeros((rows, 3), np.float32)
    with pytest.raises(ValueError, match="rows"):
        core_eval(vals, interp, counts, ("cubic", "catmullRom", "pinned"), [1, 1], [0.0, 5e7])
    # empty data is allowed: every sample is NaN
    out, _ = core_eval(np.zeros((0, 3), np.float32), interp, counts, ("cubic", "catmullRom", "pinned"),
                       [1], [0.0])
    assert np.isnan(out).all()


@pytest.mark.parametrize("seed", range(4))
def test_data_checks_count_what_numpy_counts(seed):
    # the validation filter's counts of non-finite points and bad widths, against numpy, on arrays large
    # enough to be split over the workers, with the bad values in rows of their own and in shared ones
    rng = np.random.default_rng(seed)
    pts = rng.normal(0, 100, (300_001, 3)).astype(np.float32)
    rows = rng.choice(len(pts), 40, replace=False)
    cols = rng.integers(0, 3, 40)
    pts[rows, cols] = rng.choice([np.nan, np.inf, -np.inf], 40)
    pts[rows[:5], (cols[:5] + 1) % 3] = np.nan  # two bad values in one row count once
    assert _core.count_nonfinite_rows(pts) == int((~np.isfinite(pts).all(axis=1)).sum())
    assert _core.count_nonfinite_rows(np.abs(pts[np.isfinite(pts).all(axis=1)])) == 0
    w = rng.uniform(0, 1, 500_003).astype(np.float32)
    w[rng.choice(len(w), 60, replace=False)] = rng.choice([np.nan, np.inf, -np.inf, -1e-30, -2.0, 0.0, 3e38], 60)
    assert _core.count_bad_widths(w) == int((~np.isfinite(w) | (w < 0)).sum())
    assert _core.count_nonfinite_rows(np.zeros((0, 3), np.float32)) == 0


def test_vertex_offsets_of_many_curves_split_over_the_workers():
    # the per-curve vertex offsets (a threaded prefix sum) as seen through evaluation: linear curves whose
    # vertex values are their indices give, at u = 0, each curve's first vertex
    rng = np.random.default_rng(9)
    counts = rng.integers(2, 9, 300_001).astype(np.int32)
    values = np.arange(int(counts.sum()), dtype=np.float32) % 4096  # exact in float32
    curve = np.arange(counts.size, dtype=np.int32)
    got, _ = _core.evaluate(values, 3, counts, 0, 0, 0, curve, np.zeros(counts.size, np.float32))
    first = np.concatenate([[0], np.cumsum(counts[:-1], dtype=np.int64)])
    assert np.array_equal(got, (first % 4096).astype(np.float32))
