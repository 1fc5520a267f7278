"""The render-time scene filters (clip, hair culling, LOD), hairtype texture maps, and their switches.

Unit tests of each filter on fixed inputs (a camera at the origin looking down -Z, curves placed in
camera space), then the filters in the pipeline, the command line, and animations that must not pop:
a camera orbit (culling) and a dolly-out (LOD) of the baked furball at 96x72, a dozen frames each.

Popping bounds (stated here, measured when they were set; see the issue note):
- orbit of 22 degrees in 12 frames, hairtype angles (fade 60 -> 90): the largest frame-to-frame change
  of any pixel (any channel) is at most the same animation's without culling + ORBIT_BOUND; a hard cut
  at the fade angle breaks that bound (it pops).
- dolly-out 1x -> 2x in 12 frames: largest change at most the full-density animation's + DOLLY_BOUND,
  and the total image alpha of every frame within 3% of the full-density frame's.
- LOD alone, camera still, keep fraction falling 4x over 12 frames: every hair's change is spread over
  the fade band, so no pixel changes by more than STILL_BOUND in a frame; a hard cut does.
"""
from __future__ import annotations

import dataclasses
import json
import subprocess

import numpy as np
import pytest

from hairusd import _core
from hairusd.errors import Diagnostics
from hairusd.render import maps
from hairusd.render.delegate import RenderOptions, hairtype_tables
from hairusd.render.frame import render_scene
from hairusd.render.view import resolve_view
from hairusd.scene.filters import FilterSettings, apply_filters, filter_stats
from hairusd.scene.pipeline import build_scene

from helpers import REPO, core_view, tessellate

SAMPLES = REPO / "sample_stages"
ORBIT_BOUND = 0.10
DOLLY_BOUND = 0.15
STILL_BOUND = 0.20
RES = (96, 72)
FURBALL_TARGET = np.array([0.0, -0.5, 0.0])  # where the furball's camera looks (tools/make_sample_stages.py)

# camera at the origin looking down -Z: pixel x = 50 + 10 X at depth 10, y = 40 - 10 Y
VIEW = dict(width=100, height=80, sx=100.0, sy=100.0, cx=50.0, cy=40.0, ortho=False, near=0.1, far=1000.0)
EYE = np.eye(4)
LINEAR, CUBIC = 0, 1
BEZIER, BSPLINE, CATMULL = 0, 1, 2
NONPERIODIC, PERIODIC, PINNED = 0, 1, 2


def _f32(a):
    return np.ascontiguousarray(a, np.float32)


def _batch(pts, counts, type_, basis, wrap, to_camera=EYE, widths=None, widths_interp=0):
    """The curves as the filters take them (a core HairBatch), with their widths."""
    batch = _core.HairBatch(_f32(pts), np.ascontiguousarray(counts, np.int32), type_, basis, wrap,
                            np.ascontiguousarray(to_camera, np.float64))
    batch.set_widths(widths, widths_interp)
    return batch


def _clip_curves(pts, counts, type_, basis, wrap, to_camera, view, widths=None, widths_interp=0, margin_px=2.0,
                 **kw):
    return _core.clip_curves(_batch(pts, counts, type_, basis, wrap, to_camera, widths, widths_interp),
                             core_view(view), margin_px, **kw)


def _clip(curves, basis=BSPLINE, type_=CUBIC, wrap=NONPERIODIC, widths=None, view=VIEW, to_camera=EYE,
          margin=2.0):
    pts = _f32(np.concatenate([np.asarray(c, np.float64) for c in curves]))
    counts = np.array([len(c) for c in curves], np.int32)
    w, interp = (None, 0) if widths is None else (_f32(widths), 1 if len(widths) == len(curves) else 0)
    weight, st = _clip_curves(pts, counts, type_, basis, wrap, to_camera, view, widths=w, widths_interp=interp,
                              margin_px=margin)
    return weight, st


def _line(x0, y0, z0, x1, y1, z1, n=2):
    t = np.linspace(0.0, 1.0, n)[:, None]
    return np.array([x0, y0, z0]) * (1 - t) + np.array([x1, y1, z1]) * t


# -- clipping ------------------------------------------------------------------------------------

def test_clip_keeps_what_is_in_view_and_drops_what_is_not():
    curves = [
        _line(0, 0, -10, 1, 0, -10),        # inside
        _line(-8, 0, -10, -7, 0, -10),      # left, 20 px out
        _line(8, 0, -10, 9, 0, -10),        # right
        _line(0, 6, -10, 0, 7, -10),        # above
        _line(0, -7, -10, 0, -6, -10),      # below
        _line(0, 0, 5, 0, 1, 5),            # behind the camera
        _line(0, 0, -2000, 0, 1, -2000),    # beyond the far plane
        _line(0, 0, 1, 0, 0, -10),          # crosses the near plane
        _line(-5.3, 0, -10, -5.3, 1, -10),  # 3 px left of the image: outside the 2 px margin
        _line(-5.15, 0, -10, -5.15, 1, -10),  # 1.5 px left: inside the margin
        _line(-20, 0, -10, 20, 0, -10),     # spans the view, every point outside
    ]
    weight, st = _clip(curves, type_=LINEAR)
    assert weight.tolist() == [1, 0, 0, 0, 0, 0, 0, 1, 0, 1, 1]
    assert st.dropped == 7 and st.judged == 11


def test_clip_widens_by_the_hair_width_and_respects_existing_weights():
    curves = [_line(-5.3, 0, -10, -5.3, 1, -10)] * 3
    weight, _ = _clip(curves, type_=LINEAR, widths=[0.01, 1.0, 0.1])  # radius 0.05, 5 and 0.5 px
    assert weight.tolist() == [0, 1, 0]
    pts = _f32(np.concatenate(curves))
    w, st = _clip_curves(pts, np.full(3, 2, np.int32), LINEAR, BSPLINE, NONPERIODIC, EYE, VIEW,
                         widths=_f32([1.0, 1.0, 1.0]), widths_interp=1, width_scale=_f32([1.0, 0.01, 1.0]),
                         weight=_f32([1.0, 1.0, 0.0]))
    assert w.tolist() == [1, 0, 0] and st.judged == 2  # width scale applies; weight 0 stays, not judged


def test_clip_reads_every_width_interpolation():
    # two pinned bspline curves of 4 points 3 px left of the image; the second is wide at its tip only
    curves = [_line(-5.3, 0, -10, -5.3, 1, -10, 4)] * 2
    pts = _f32(np.concatenate(curves))
    counts = np.full(2, 4, np.int32)
    cases = {"vertex": (3, [0.01] * 4 + [0.01, 0.01, 0.01, 1.0]),
             "varying": (2, [0.01] * 4 + [0.01, 0.01, 0.01, 1.0]),  # pinned: one per segment boundary
             "varying n-2": (2, [0.01, 0.01, 0.01, 1.0]),  # the other reading of pinned varying data
             "uniform": (1, [0.01, 1.0])}
    for label, (interp, widths) in cases.items():
        weight, _ = _clip_curves(pts, counts, CUBIC, BSPLINE, PINNED, EYE, VIEW, widths=_f32(widths),
                                 widths_interp=interp)
        assert weight.tolist() == [0, 1], label
    weight, _ = _clip_curves(pts, counts, CUBIC, BSPLINE, PINNED, EYE, VIEW, widths=_f32([1.0]), widths_interp=0)
    assert weight.tolist() == [1, 1]


def test_clip_is_conservative_for_catmull_rom_overshoot():
    # every control point lies 2+ px right of the image, but the segment bulges back into view
    cr = [[20, 0, -10], [5.2, 0, -10], [5.2, 1, -10], [20, 1, -10]]
    weight, _ = _clip([cr], basis=CATMULL)
    assert weight[0] == 1
    ribbons = _core.Ribbons()
    tessellate(ribbons, _f32(cr), np.array([4], np.int32), CUBIC, CATMULL, NONPERIODIC, EYE, VIEW, [],
               widths=_f32([0.05]), widths_interp=0)
    assert (ribbons.arrays()["x"] < 100).any(), "the curve does reach into the image"
    weight, _ = _clip([[[20, 0, -10], [8, 0, -10], [8, 1, -10], [20, 1, -10]]], basis=CATMULL)
    assert weight[0] == 0


def test_clip_never_drops_a_hair_that_draws_into_the_image():
    rng = np.random.default_rng(5)
    for basis, wrap in ((BSPLINE, PINNED), (CATMULL, PINNED), (CATMULL, NONPERIODIC), (BEZIER, NONPERIODIC),
                        (BSPLINE, PERIODIC)):
        n_curves, n = 400, 7 if basis == BEZIER else 6
        centre = rng.uniform([-9, -8, -14], [9, 8, -6], (n_curves, 1, 3))
        pts = _f32((centre + rng.normal(0, 1.2, (n_curves, n, 3))).reshape(-1, 3))
        counts = np.full(n_curves, n, np.int32)
        widths = _f32(rng.uniform(0.0, 0.3, n_curves))
        weight, st = _clip_curves(pts, counts, CUBIC, basis, wrap, EYE, VIEW, widths=widths, widths_interp=1,
                                  margin_px=0.0)
        ribbons = _core.Ribbons()
        tessellate(ribbons, pts, counts, CUBIC, basis, wrap, EYE, VIEW, [], widths=widths, widths_interp=1,
                   tolerance_px=0.1)
        a = ribbons.arrays()
        touches = (a["x"] + a["r"] > 0) & (a["x"] - a["r"] < 100) & (a["y"] + a["r"] > 0) & (a["y"] - a["r"] < 80)
        drawn = np.unique(a["id"][touches])
        assert (weight[drawn] == 1).all(), f"basis {basis} wrap {wrap}: a clipped hair draws into the image"
        assert 0.2 * n_curves < st.dropped, "and many that do not are dropped"


def test_clip_far_from_the_origin_and_orthographic():
    # hair 1e5 units from the origin, camera beside it: double precision keeps the 2-pixel margin exact
    far = np.array([1e5, 1e5, 0.0])
    to_camera = np.eye(4)
    to_camera[3, :3] = -far
    curves = [far + _line(-5.15, 0, -10, -5.15, 1, -10), far + _line(-5.3, 0, -10, -5.3, 1, -10)]
    weight, _ = _clip(curves, type_=LINEAR, to_camera=to_camera)
    assert weight.tolist() == [1, 0]
    ortho = dict(VIEW, ortho=True, sx=10.0, sy=10.0)  # X in [-5, 5] at any depth
    curves = [_line(0, 0, 5, 1, 0, 5), _line(-5.3, 0, -50, -5.3, 1, -50), _line(-5.15, 0, -50, -5.15, 1, -50)]
    weight, _ = _clip(curves, type_=LINEAR, view=ortho)
    assert weight.tolist() == [1, 0, 1]  # ortho is not clipped at the near plane (as the tessellator)


def test_clip_keeps_nan_hair_for_the_tessellator_to_judge():
    weight, _ = _clip([[[np.nan, 0, -10], [-8, 0, -10]], _line(-8, 0, -10, -7, 0, -10)], type_=LINEAR)
    assert weight.tolist() == [1, 0]


# -- hair culling ----------------------------------------------------------------------------------

def _cull(normals, *, n_points=2, to_camera=EYE, fade=60.0, cull=90.0, mean_normal=True, **kw):
    """One hair per normal row (the normal repeated at its points), at (0, 0, -10) in front of the eye;
    fading from 60 to 90 degrees unless told."""
    normals = np.asarray(normals, np.float64).reshape(len(normals), -1, 3)
    C = len(normals)
    pts = np.tile(_line(0, -0.25, -10, 0, 0.25, -10, n_points), (C, 1))  # centred on the view axis
    nrm = np.repeat(normals, n_points // normals.shape[1], axis=1).reshape(-1, 3) if normals.shape[1] < n_points \
        else normals.reshape(-1, 3)
    return _core.cull_curves(_batch(pts, np.full(C, n_points, np.int32), LINEAR, BSPLINE, NONPERIODIC, to_camera),
                             core_view(VIEW), _f32(nrm), fade, cull, mean_normal, **kw)


def _dir(deg):
    a = np.radians(deg)
    return [np.sin(a), 0.0, np.cos(a)]  # deg from +Z, the direction to the eye


def test_cull_factor_fades_linearly_between_the_two_angles():
    f = lambda a, lo=60.0, hi=90.0: _core.cull_factor(a, lo, hi)
    assert f(0) == 1 and f(60) == 1 and f(90) == 0 and f(120) == 0
    assert f(75) == pytest.approx(0.5) and f(67.5) == pytest.approx(0.75)
    assert f(89.9, 90, 90) == 1 and f(90.1, 90, 90) == 0  # equal angles: a hard cut
    assert f(180, 170, 180) == 0 and f(175, 170, 180) == pytest.approx(0.5)


def test_cull_weights_by_the_normal_against_the_view_direction():
    weight, st = _cull([_dir(0), _dir(45), _dir(75), _dir(90), _dir(135), _dir(180)])
    assert weight == pytest.approx([1, 1, 0.5, 0, 0, 0], abs=1e-4)
    assert st.dropped == 3 and st.faded == 1
    weight, _ = _cull([_dir(75), _dir(75)], fade_deg=_f32([80, 30]), cull_deg=_f32([100, 90]))
    assert weight == pytest.approx([1, 0.25], abs=1e-4)  # per-curve (hairtype) angles


def test_cull_mean_or_root_normal_and_fallbacks():
    # root faces the eye, tip faces away at 100 degrees: the mean is at 50
    normals = [[_dir(0), _dir(100)]]
    assert _cull(normals, mean_normal=True)[0][0] == pytest.approx(1.0)
    weight, _ = _cull(normals, mean_normal=True, fade=40, cull=60)
    assert weight[0] == pytest.approx(0.5, abs=1e-3)
    assert _cull(normals, mean_normal=False, fade=40, cull=60)[0][0] == 1.0  # the root at 0 degrees
    # normals that cancel fall back to the root's; zero normals leave the hair alone
    weight, st = _cull([[_dir(100), [-v for v in _dir(100)]], [[0, 0, 0], [0, 0, 0]]])
    assert weight.tolist() == [0.0, 1.0] and st.no_data == 1
    assert _cull([_dir(120)], weight=_f32([0.0]))[1].judged == 0


def test_cull_only_as_far_as_the_hair_in_front_hides_it():
    """With the bake's depth, a hair facing away is culled in proportion to how hidden it is: V, the sphere
    model's transmittance towards the eye (t = 2 - d straight through, the normal facing away), gives
    weight 1 - (1 - factor) clamp(2 (1 - V / Vmax), 0, 1)."""
    away = [_dir(180)] * 4
    depth = _f32(np.zeros(8))  # on the surface: the eye ray crosses the whole unit sphere, t = 2
    optical = _f32([10.0, 1.0, -np.log(0.75 * 0.02) / 2, -np.log(0.5 * 0.02) / 2])  # V = e^-20, e^-2, .015, .01
    weight, st = _cull(away, depth=depth, optical=optical, max_visibility=0.02)
    assert weight == pytest.approx([0.0, 1.0, 0.5, 0.0], abs=1e-4)
    assert st.dropped == 2 and st.faded == 1
    # the culled hair never loses more than Vmax / 2 of its coverage under the model: V (1 - weight)
    V = np.exp(-2 * optical)
    assert np.all(V * (1 - weight) <= 0.01 + 1e-6)
    # a hair facing the eye is left alone whatever its depth; without depth the angle alone decides
    assert _cull([_dir(0)], depth=_f32([1, 1]), optical=50.0, max_visibility=0.02)[0][0] == 1.0
    assert _cull(away)[0].tolist() == [0.0] * 4
    with pytest.raises(ValueError, match="max_visibility"):
        _cull(away, depth=depth, optical=1.0, max_visibility=0.0)


def test_cull_transforms_normals_by_the_inverse_transpose():
    # object space squashed 10x along z: the surface normal (0, 1, 1) turns to (0, 1, 0.1) in camera space
    M = np.diag([1.0, 1.0, 10.0, 1.0])
    M[3, 2] = -10.0  # the hair at z = 0 in object space lands at depth 10
    pts = _f32([[0, -0.25, 0], [0, 0.25, 0]])  # centred on the view axis: the eye is along +Z
    n = _f32(np.tile(np.array([0, 1, 1]) / np.sqrt(2), (2, 1)))
    weight, _ = _core.cull_curves(_batch(pts, np.array([2], np.int32), LINEAR, BSPLINE, NONPERIODIC, M),
                                  core_view(VIEW), n, fade=60.0, cull=90.0, mean_normal=True)
    angle = np.degrees(np.arccos(0.1 / np.sqrt(1.01)))  # 84.3
    assert weight[0] == pytest.approx((90 - angle) / 30, abs=1e-3)


# -- level of detail ---------------------------------------------------------------------------

def test_lod_rank_is_stable_and_uniform():
    idx = np.arange(200_000, dtype=np.int64)
    r = _core.lod_rank(idx, 0)
    assert np.array_equal(r, _core.lod_rank(idx, 0)) and not np.array_equal(r, _core.lod_rank(idx, 1))
    assert r.min() >= 0 and r.max() < 1
    hist = np.histogram(r, bins=20, range=(0, 1))[0]
    assert np.abs(hist / (len(r) / 20) - 1).max() < 0.03


@pytest.mark.parametrize("band", [0.25, 0.5, 0.9])
def test_lod_threshold_keeps_the_expected_fraction_and_fades_continuously(band):
    ranks = (np.arange(100_000) + 0.5) / 100_000
    for f in (0.02, 0.1, 0.3, 0.6, 0.8, 0.9, 0.97, 1.0):
        s = _core.lod_threshold(f, band)
        w = np.clip((s - ranks) / (band * s), 0, 1)
        assert w.mean() == pytest.approx(_core.lod_expected(s, band), abs=2e-4), (band, f)
        assert f - 1e-6 <= _core.lod_expected(s, band) <= 1.0  # never fewer than asked for
        assert _core.lod_weight(0.3, s, band) == pytest.approx(np.clip((s - 0.3) / (band * s), 0, 1), abs=1e-6)
    assert _core.lod_expected(_core.lod_threshold(0.01, band), band) == pytest.approx(0.01, rel=0.05)
    s1 = _core.lod_threshold(1.0, band)
    assert _core.lod_weight(0.99999, s1, band) == 1.0  # f = 1: every hair at full weight
    # a hair's weight moves by at most 2 (ratio - 1) / band when the keep fraction moves by a ratio
    fs = np.geomspace(0.02, 1.0, 400)
    ratio = fs[1] / fs[0]
    for r in (0.01, 0.2, 0.5, 0.9, 0.999):
        w = np.array([_core.lod_weight(r, _core.lod_threshold(f, band), band) for f in fs])
        assert np.abs(np.diff(w)).max() <= 2 * (ratio - 1) / band + 1e-5, r
        assert w[-1] == 1.0


def _patch(n_hairs, size_px=20.0, length_px=6.0, width=0.001, seed=0):
    """Short straight hairs at depth 10 in a size x size pixel square at the image centre."""
    rng = np.random.default_rng(seed)
    c = rng.uniform(-size_px / 20, size_px / 20, (n_hairs, 2))
    a = rng.uniform(0, np.pi, n_hairs)
    d = np.stack([np.cos(a), np.sin(a)], 1) * (length_px / 20)
    p0 = np.concatenate([c - d, np.full((n_hairs, 1), -10.0)], 1)
    p1 = np.concatenate([c + d, np.full((n_hairs, 1), -10.0)], 1)
    pts = _f32(np.stack([p0, p1], 1).reshape(-1, 3))
    return pts, np.full(n_hairs, 2, np.int32), _f32(np.full(n_hairs, width))


def _lod(pts, counts, widths, weight=None, fallback_width_px=1.0, **kw):
    """lod_curves with FilterSettings' LOD settings but where given (hairs_per_pixel=...)."""
    d = FilterSettings()
    params = _core.LodParams(**{k: kw.get(k, getattr(d, f"lod_{k}")) for k in
                                ("hairs_per_pixel", "max_width_px", "band", "min_fraction", "cell_px", "seed")})
    return _core.lod_curves(_batch(pts, counts, LINEAR, BSPLINE, NONPERIODIC, EYE, widths, 1), core_view(VIEW),
                            params, fallback_width_px, weight=weight)


def test_lod_keeps_the_target_density_and_the_covered_area():
    pts, counts, widths = _patch(4000)  # 4000 x 12 px of hair over ~ 26 x 26 px: D ~ 70 hairs per pixel
    weight, scale, frac, st = _lod(pts, counts, widths, hairs_per_pixel=8.0)
    inner = np.abs(pts[::2, :2]).max(axis=1) < 0.6  # away from the patch's soft edge
    assert 8 / 120 < frac[inner].mean() < 8 / 40, frac[inner].mean()
    # expected covered area: sum of weight x width boost stays the hair count
    assert (weight * scale).sum() == pytest.approx(len(counts), rel=0.03)
    kept = weight > 0
    assert np.allclose(scale[kept], 1 / frac[kept]) and (scale[~kept] == 1).all()
    assert st.dropped == (weight == 0).sum() and st.dropped > 0.6 * len(counts)
    again = _lod(pts, counts, widths, hairs_per_pixel=8.0)
    assert np.array_equal(again[0], weight) and np.array_equal(again[1], scale)  # deterministic


def test_lod_leaves_sparse_thick_and_already_dropped_hair_alone():
    pts, counts, widths = _patch(30)  # ~ 0.5 hairs per pixel
    weight, scale, frac, st = _lod(pts, counts, widths, hairs_per_pixel=8.0)
    assert (weight == 1).all() and (scale == 1).all() and (frac == 1).all()
    pts, counts, _ = _patch(4000)
    weight, scale, frac, _ = _lod(pts, counts, _f32(np.full(4000, 0.15)), hairs_per_pixel=8.0)  # 1.5 px wide
    assert (weight == 1).all() and (scale == 1).all()
    w_in = _f32(np.r_[np.zeros(2000), np.ones(2000)])
    weight, _, _, st = _lod(pts, counts, _f32(np.full(4000, 0.001)), weight=w_in, hairs_per_pixel=8.0)
    assert (weight[:2000] == 0).all() and st.judged == 2000


def test_lod_drops_hairs_in_rank_order():
    pts, counts, widths = _patch(4000)
    ranks = _core.lod_rank(np.arange(4000, dtype=np.int64), 0)
    prev = None
    for d in (32.0, 16.0, 8.0, 4.0):
        weight, _, _, _ = _lod(pts, counts, widths, hairs_per_pixel=d)
        kept = weight > 0
        if prev is not None:
            assert not (kept & ~prev).any(), "a hair dropped at a higher density comes back at a lower one"
        prev = kept
        assert ranks[kept].mean() < ranks[~kept].mean()


# -- texture maps ----------------------------------------------------------------------------------

def _bilinear_ref(img, uv, wrap_s, wrap_t):
    """Independent numpy reference of the core's lookup (row 0 = top, texel centres at half-integers)."""
    H, W, _ = img.shape
    x, y = uv[:, 0] * W - 0.5, (1 - uv[:, 1]) * H - 0.5
    x0, y0 = np.floor(x).astype(int), np.floor(y).astype(int)
    fx, fy = (x - x0)[:, None], (y - y0)[:, None]

    def wrap(i, n, mode):
        return np.mod(i, n) if mode == 2 else np.clip(i, 0, n - 1)

    xs = [wrap(x0, W, wrap_s), wrap(x0 + 1, W, wrap_s)]
    ys = [wrap(y0, H, wrap_t), wrap(y0 + 1, H, wrap_t)]
    return ((1 - fx) * (1 - fy) * img[ys[0], xs[0]] + fx * (1 - fy) * img[ys[0], xs[1]]
            + (1 - fx) * fy * img[ys[1], xs[0]] + fx * fy * img[ys[1], xs[1]])


def test_texture_lookup_bilinear_wraps_and_flip():
    rng = np.random.default_rng(3)
    img = _f32(rng.random((5, 7, 3)))
    uv = _f32(rng.uniform(-0.3, 1.3, (1000, 2)))
    for ws, wt in ((2, 1), (1, 2), (2, 2), (1, 1)):
        got = _core.texture_lookup(img, uv, ws, wt, 0, 3)
        assert np.allclose(got, _bilinear_ref(img, uv.astype(np.float64), ws, wt), atol=1e-5)
    # texel centres are exact; v = 1 is the image's top row
    centre = _f32([[(2 + 0.5) / 7, 1 - (1 + 0.5) / 5]])
    assert np.allclose(_core.texture_lookup(img, centre, 1, 1, 0, 3)[0], img[1, 2])
    assert np.allclose(_core.texture_lookup(img, centre, 1, 1, 1, 1)[0], img[1, 2, 1])
    # black outside, mirror, grey maps repeat their channel, NaN keeps the fallback
    assert np.allclose(_core.texture_lookup(img, _f32([[-2.0, 0.5]]), 0, 0, 0, 3), 0)
    mirrored = _core.texture_lookup(img, _f32([[1.0 + 0.5 / 7, 1 - 0.5 / 5]]), 3, 3, 0, 3)[0]
    assert np.allclose(mirrored, img[0, 6], atol=1e-6)
    grey = _f32(rng.random((4, 4, 1)))
    g = _core.texture_lookup(grey, _f32([[0.3, 0.6]]), 1, 1, 0, 3)[0]
    assert g[0] == g[1] == g[2]
    assert _core.texture_lookup(img, _f32([[np.nan, 0.5]]), 1, 1, 0, 3, [0.1, 0.2, 0.3]).tolist() == \
        [pytest.approx([0.1, 0.2, 0.3])]


@pytest.mark.parametrize("level", [0.0, 0.4, 2.7, 8.0])
def test_lookups_in_place_equal_the_gathered_lookups(level):
    # maps.lookup_rows (the hairs' lookups written into their rows of the per-curve table) gives the
    # values of color_lookup / opacity_lookup on the gathered uv, bit for bit, fallback included
    tex = maps.load_texture(str(SAMPLES / "textures" / "tabby_stripes.tx"))
    rng = np.random.default_rng(int(level * 10))
    C = 20_000
    uv = _f32(rng.uniform(-0.5, 1.5, (C, 2)))
    uv[rng.choice(C, 50, replace=False)] = np.nan
    rows = np.sort(rng.choice(C, C // 2, replace=False)).astype(np.int64)
    fallback = [0.5, 0.33, 0.17]
    out = np.full((C, 3, 3), 7.0, np.float32)
    maps.lookup_rows(tex, uv, rows, level, 0, fallback, out, 1)
    assert np.array_equal(out[rows, 1], maps.color_lookup(tex, uv[rows], level, fallback))
    untouched = np.ones(C, bool)
    untouched[rows] = False
    assert (out[untouched] == 7.0).all() and (out[rows][:, [0, 2]] == 7.0).all()
    op = np.full((C, 2), 7.0, np.float32)
    maps.lookup_rows(tex, uv, rows, level, 0, 0.25, op[:, :, None], 0)
    assert np.array_equal(op[rows, 0], maps.opacity_lookup(tex, uv[rows], level, 0.25))
    with pytest.raises(ValueError, match="rows"):
        maps.lookup_rows(tex, uv, np.array([C], np.int64), level, 0, fallback, out, 1)


def test_mip_level_follows_how_many_hairs_share_a_texel():
    tex = maps.load_texture(str(SAMPLES / "textures" / "tabby_stripes.tx"))
    assert tex is not None and len(tex.levels) == 9 and tex.levels[0].shape == (128, 256, 3)
    assert tex.wrap == (maps.WRAP_CODES["periodic"], maps.WRAP_CODES["clamp"])
    grid = lambda n: _f32(np.stack(np.meshgrid(np.linspace(0, 1, n), np.linspace(0, 1, n)), -1).reshape(-1, 2))
    assert maps.mip_level(tex, grid(200)) == 0.0  # 40000 hairs over 32768 texels
    assert maps.mip_level(tex, grid(32)) == pytest.approx(0.5 * np.log2(32768 / 1024))
    assert maps.mip_level(tex, grid(2)) == 8.0 or maps.mip_level(tex, grid(2)) <= 8.0


def test_furball_body_hairs_take_the_tabby_stripes_at_their_root_uv():
    scene = build_scene(str(SAMPLES / "furball.usda"), diagnostics=Diagnostics(echo=False))
    hair = scene.hair_prims()[0]
    colors, opacity, shading = hairtype_tables(hair).per_curve()
    body, tuft = hair.hairtype == 0, hair.hairtype == 1
    mid = colors[body, 1]  # the mapped sample
    tex = maps.load_texture(str(SAMPLES / "textures" / "tabby_stripes.tx"))
    ref = _bilinear_ref(tex.levels[0], hair.root_uv[body].astype(np.float64), 2, 1)
    assert np.corrcoef(mid[:, 0], ref[:, 0])[0, 1] > 0.97
    assert mid[:, 0].min() < 0.15 and mid[:, 0].max() > 0.5, "dark and light stripes"
    assert np.allclose(colors[body, 0], [0.06, 0.04, 0.03]) and np.allclose(colors[body, 2], [0.85, 0.7, 0.5])
    assert np.allclose(colors[tuft], colors[tuft][0])  # no map: constants
    # only the hairs the filters kept are looked up; dropped ones keep the constant
    hair.curve_weight = _f32(np.r_[np.zeros(100), np.ones(hair.curve_count - 100)])
    c2 = hairtype_tables(hair).per_curve()[0]
    assert np.allclose(c2[100:], colors[100:]) and np.allclose(c2[:100][body[:100], 1], [0.5, 0.33, 0.17])


def test_curves_without_a_hairtype_keep_their_display_colour():
    scene = build_scene(str(SAMPLES / "furball.usda"), diagnostics=Diagnostics(echo=False))
    hair = scene.hair_prims()[0]
    from hairusd.prims import Primvar

    C = hair.curve_count
    hair.hairtype = np.where(np.arange(C) % 2 == 0, -1, hair.hairtype).astype(np.int32)
    rng = np.random.default_rng(0)
    own = _f32(rng.random((C, 3)))
    hair.display_color = Primvar("displayColor", own, "uniform")
    hair.display_opacity = Primvar("displayOpacity", _f32(np.full(C, 0.4)), "uniform")
    colors, opacity, _ = hairtype_tables(hair).per_curve()
    plain = np.arange(C) % 2 == 0
    assert np.allclose(colors[plain], own[plain][:, None, :]) and np.allclose(opacity[plain], 0.4)


# -- the filters in the pipeline ----------------------------------------------------------------------

@pytest.fixture(scope="module")
def baked_furball(tmp_path_factory):
    out = tmp_path_factory.mktemp("furball") / "furball_baked.usdc"
    r = subprocess.run(["hairusd", "bake", str(SAMPLES / "furball.usda"), "--output", str(out)],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    return out


@pytest.fixture(scope="module")
def furball(baked_furball):
    diag = Diagnostics(echo=False)
    base = build_scene(str(baked_furball), diagnostics=diag)
    base.hair_prims()
    view = resolve_view(base.cameras(), base.render_settings(), diag, None, None, RES)
    return base, view


def _render(base, view, settings, options=None):
    options = options or RenderOptions()
    scene = apply_filters(base, base.diagnostics, view, settings, options)
    return render_scene(scene, view, options), filter_stats(scene)


def test_hairtype_tables_built_ahead_of_the_filters_render_the_same_frame(furball):
    # the render command builds the tables from the validated prims on a thread while the filters run;
    # the filters only spare the lookups of the hairs they drop, which are not drawn: the same image
    import concurrent.futures

    from hairusd.render.frame import prefetch_hairtype_tables

    base, view = furball
    options = RenderOptions()
    plain, _ = _render(base, view, FilterSettings(), options)
    scene = apply_filters(base, base.diagnostics, view, FilterSettings(), options)
    with concurrent.futures.ThreadPoolExecutor(max_workers=1) as pool:
        tables = prefetch_hairtype_tables(base.hair_prims(), pool, base.diagnostics)
        scene.hair_prims()  # the filters, meanwhile
        ahead = render_scene(scene, view, options, hairtype_tables=tables)
    assert any(h.curve_weight is not None and (h.curve_weight == 0).any() for h in scene.hair_prims())
    for key in ("rgba", "depth", "hair_id", "transmittance"):
        assert np.array_equal(getattr(plain, key), getattr(ahead, key)), key


def _moved(view, eye, rotation=np.eye(3)):
    c2w = np.linalg.inv(view.world_to_camera)
    new = c2w.copy()
    new[:3, :3] = c2w[:3, :3] @ rotation
    new[3, :3] = eye
    return dataclasses.replace(view, world_to_camera=np.linalg.inv(new))


def _eye(view):
    return np.linalg.inv(view.world_to_camera)[3, :3]


def _dolly(view, m):
    return _moved(view, FURBALL_TARGET + m * (_eye(view) - FURBALL_TARGET))


def _orbit(view, deg):
    a = np.radians(deg)
    R = np.array([[np.cos(a), 0, -np.sin(a)], [0, 1, 0], [np.sin(a), 0, np.cos(a)]])
    return _moved(view, FURBALL_TARGET + (_eye(view) - FURBALL_TARGET) @ R, R)


def test_filters_off_change_nothing_and_clipping_changes_no_pixel(furball):
    base, view = furball
    plain = render_scene(base, view, RenderOptions())
    off, st = _render(base, view, FilterSettings.off())
    assert np.array_equal(off.rgba, plain.rgba) and st["hairs_clipped"] == st["hairs_culled"] == 0
    close = _dolly(view, 0.3)  # half the fur is out of view
    full, _ = _render(base, close, FilterSettings.off())
    clipped, st = _render(base, close, FilterSettings(cull=False, lod=False))
    assert st["hairs_clipped"] > 10_000
    assert clipped.stats["segments"] < 0.6 * full.stats["segments"]
    assert np.abs(clipped.rgba - full.rgba).max() < 1e-6


def test_culling_and_lod_drop_hairs_and_keep_the_look(furball):
    base, view = furball
    full, _ = _render(base, view, FilterSettings.off())
    culled, st = _render(base, view, FilterSettings(clip=False, lod=False, cull=True, cull_angles=(90.0, 125.0)))
    assert st["hairs_culled"] > 5000 and st["hairs_cull_faded"] > 1000
    assert np.abs(culled.rgba - full.rgba).mean() < 0.004
    lod, st = _render(base, view, FilterSettings(clip=False, cull=False))
    assert st["hairs_lod_dropped"] > 10_000 and 0.1 < st["lod_mean_fraction"] < 0.6
    assert lod.rgba[..., 3].sum() == pytest.approx(full.rgba[..., 3].sum(), rel=0.01)
    assert np.abs(lod.rgba - full.rgba).mean() < 0.01


def _animation(base, views, settings):
    frames = np.array([_render(base, v, settings)[0].rgba for v in views])
    return frames, np.abs(np.diff(frames, axis=0)).max()


def test_no_popping_over_a_camera_orbit_with_culling(furball):
    base, view = furball
    views = [_orbit(view, a) for a in np.linspace(0.0, 22.0, 12)]
    _, off = _animation(base, views, FilterSettings.off())
    _, on = _animation(base, views, FilterSettings(clip=False, lod=False, cull=True))  # hairtype angles: 60 -> 90
    assert on <= off + ORBIT_BOUND, (on, off)
    _, hard = _animation(base, views, FilterSettings(clip=False, lod=False, cull=True, cull_angles=(60.0, 60.0),
                                                     cull_max_visibility=None))  # the angle alone: a hard cut
    assert hard > off + ORBIT_BOUND, "a hard cut at the fade angle pops: the bound would catch it"


def test_no_popping_over_a_dolly_out_with_lod(furball):
    base, view = furball
    views = [_dolly(view, m) for m in np.geomspace(1.0, 2.0, 12)]
    full, off = _animation(base, views, FilterSettings.off())
    lod, on = _animation(base, views, FilterSettings(clip=False, cull=False))
    assert on <= off + DOLLY_BOUND, (on, off)
    alpha = lod[..., 3].sum(axis=(1, 2)) / full[..., 3].sum(axis=(1, 2))
    assert np.abs(alpha - 1).max() < 0.03, alpha


def test_lod_transitions_fade_instead_of_popping(furball):
    base, view = furball
    densities = np.geomspace(16.0, 4.0, 12)  # keep fraction falls 4x, as over a 4x dolly-out
    fade = np.array([_render(base, view, FilterSettings(clip=False, cull=False, lod_hairs_per_pixel=d))[0].rgba
                     for d in densities])
    hard = np.array([_render(base, view, FilterSettings(clip=False, cull=False, lod_hairs_per_pixel=d,
                                                        lod_band=0.001))[0].rgba for d in densities])
    step_fade, step_hard = np.abs(np.diff(fade, axis=0)).max(), np.abs(np.diff(hard, axis=0)).max()
    assert step_fade <= STILL_BOUND < step_hard, (step_fade, step_hard)
    alpha = fade[..., 3].sum(axis=(1, 2))
    assert np.abs(alpha / alpha[0] - 1).max() < 0.03


# -- command line ---------------------------------------------------------------------------------------

def _cli_stats(tmp_path, stage, *flags):
    r = subprocess.run(["hairusd", "render", str(stage), "-o", "x.exr", "--resolution", *map(str, RES),
                        "--json-stats", "s.json", *flags], cwd=tmp_path, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    return json.loads((tmp_path / "s.json").read_text()), r.stderr


def test_cli_switches_and_the_stats_they_change(tmp_path, baked_furball):
    default, _ = _cli_stats(tmp_path, baked_furball)
    assert default["hairs_culled"] == default["hairs_cull_faded"] == 0 and default["filters"]["cull"] is False
    on, _ = _cli_stats(tmp_path, baked_furball, "--cull")
    off, _ = _cli_stats(tmp_path, baked_furball, "--no-clip", "--no-cull", "--no-lod")
    # every hair reaches the renderer; those wholly behind the body are occluded, not drawn
    assert off["hairs_total"] == 30000 and off["hairs_occluded"] > 0
    assert off["hairs_rendered"] + off["hairs_occluded"] == off["hairs_total"]
    assert off["hairs_culled"] == off["hairs_lod_dropped"] == off["hairs_clipped"] == 0
    # with the furball's cull angles (90 -> 125) about a fifth of its 30k hairs face away far enough
    assert on["hairs_culled"] > 3000 and on["hairs_lod_dropped"] > 1000
    assert on["hairs_rendered"] == on["hairs_total"] - on["hairs_culled"] - on["hairs_lod_dropped"] - \
        on["hairs_clipped"] - on["hairs_occluded"]
    assert on["segments"] < 0.5 * off["segments"]
    assert {"filter_clip", "filter_cull", "filter_lod"} <= set(on["time_s"])
    no_cull, _ = _cli_stats(tmp_path, baked_furball, "--no-cull")
    assert no_cull["hairs_culled"] == 0 and no_cull["hairs_lod_dropped"] > on["hairs_lod_dropped"]
    no_lod, _ = _cli_stats(tmp_path, baked_furball, "--no-lod", "--cull")
    assert no_lod["hairs_lod_dropped"] == 0 and no_lod["hairs_culled"] == on["hairs_culled"]
    wide, _ = _cli_stats(tmp_path, baked_furball, "--no-lod", "--cull-angles", "120", "150")
    assert 0 < wide["hairs_culled"] < on["hairs_culled"] and wide["filters"]["cull_angles"] == [120, 150]
    r = subprocess.run(["hairusd", "render", str(baked_furball), "--cull-angles", "90", "60"], cwd=tmp_path,
                       capture_output=True, text=True)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and "--cull-angles" in r.stderr


def test_cli_unbaked_stage_renders_unculled_with_one_notice(tmp_path):
    stats, err = _cli_stats(tmp_path, SAMPLES / "furball.usda", "--frames", "1:2", "--sequential", "--cull")
    notes = [line for line in err.splitlines() if "note:" in line]
    assert len(notes) == 1 and "/furball/Fur" in notes[0] and "bake" in notes[0]
    assert all(s["hairs_culled"] == 0 and s["filters"]["cull"] is False for s in stats)
    assert stats[0]["notes"] == [notes[0].split("note: ", 1)[1]]


def test_cli_clips_hair_behind_the_camera(tmp_path):
    on, _ = _cli_stats(tmp_path, SAMPLES / "hardcases.usda")
    off, _ = _cli_stats(tmp_path, SAMPLES / "hardcases.usda", "--no-clip")
    assert on["hairs_clipped"] >= 1 and off["hairs_clipped"] == 0


def test_a_baked_groom_without_a_mesh_is_not_culled_and_says_why(tmp_path):
    """Culling assumes the body the hair grows from hides the hair facing away; a lawn of hair with no
    mesh under it has none, and its bake's normals point down through the empty underside for half of
    it: culling would punch holes, so it culls nothing there and says so."""
    from pxr import Gf, Usd, UsdGeom, Vt

    path = tmp_path / "lawn.usda"
    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    rng = np.random.default_rng(11)
    roots = np.c_[rng.uniform(-5, 5, 1500), np.zeros(1500), rng.uniform(-5, 5, 1500)]
    pts = np.stack([roots + [0, 0.4 * k, 0] for k in range(4)], axis=1).reshape(-1, 3).astype(np.float32)
    c = UsdGeom.BasisCurves.Define(stage, "/lawn")
    c.CreateTypeAttr("linear")
    c.CreateCurveVertexCountsAttr(Vt.IntArray([4] * 1500))
    c.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(pts))
    c.CreateWidthsAttr(Vt.FloatArray([0.03]))
    c.SetWidthsInterpolation(UsdGeom.Tokens.constant)
    cam = UsdGeom.Camera.Define(stage, "/cam")
    cam.AddTranslateOp().Set(Gf.Vec3d(0, 9, 9))
    cam.AddRotateXOp().Set(-45.0)
    stage.GetRootLayer().Save()
    bake = subprocess.run(["hairusd", "bake", str(path), "--resolution", "24"], capture_output=True, text=True)
    assert bake.returncode == 0, bake.stderr
    on, err = _cli_stats(tmp_path, path, "--cull")
    off, _ = _cli_stats(tmp_path, path, "--no-cull")
    assert on["hairs_culled"] == 0 and on["hairs_cull_faded"] == 0 and on["filters"]["cull"] is False
    assert sum(1 for ln in err.splitlines() if "not culled: the stage has no mesh" in ln) == 1
    assert on["hairs_rendered"] == off["hairs_rendered"] > 0
