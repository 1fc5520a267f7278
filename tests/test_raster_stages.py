"""The raster's stages one at a time, through their own bindings: binning (raster_bins), the span walk
(raster_span_walk), the compositing resolve (composite_pixel), and the transmittance resolve that runs
the same stages as the image (raster_transmittance); ribbons are given in screen space (add_strips), so
that no tessellation is involved."""
from __future__ import annotations

import numpy as np
import pytest

from hairusd import _core

f32 = np.float32


def ribbons(*strips, rgb=None, alpha=None, hair_id=None):
    """Ribbons of one part per call of add_strips: each strip a list of (x, y, depth, half-width)."""
    rb = _core.Ribbons()
    pts = np.asarray([p for s in strips for p in s], f32)
    start = np.cumsum([0] + [len(s) for s in strips]).astype(np.int64)
    _core.add_strips(rb, pts, start, rgb=rgb, alpha=alpha, hair_id=hair_id)
    return rb


def random_segments(rng, n, W, H, reach=1.2):
    """n two-point strips around a W x H image (some partly or wholly off it), widths 0.1-4 px."""
    a = np.stack([rng.uniform(-0.2 * W, reach * W, n), rng.uniform(-0.2 * H, reach * H, n)], 1)
    b = a + rng.normal(scale=25, size=(n, 2))
    z = rng.uniform(1, 10, (n, 2))
    r = rng.uniform(0.05, 2.0, (n, 2))
    return [[(*a[i], z[i, 0], r[i, 0]), (*b[i], z[i, 1], r[i, 1])] for i in range(n)]


def padded_bounds(p, q, W, H):
    """The binning's pixel bounds of the segment p -> q, in float32 as the core computes them."""
    ra, rb = f32(p[3]) + f32(1), f32(q[3]) + f32(1)
    lx = min(f32(p[0]) - ra, f32(q[0]) - rb)
    hx = max(f32(p[0]) + ra, f32(q[0]) + rb)
    ly = min(f32(p[1]) - ra, f32(q[1]) - rb)
    hy = max(f32(p[1]) + ra, f32(q[1]) + rb)
    if not (hx >= 0 and lx < W and hy >= 0 and ly < H):
        return None
    return (max(0, int(np.floor(lx))), min(W - 1, int(np.floor(hx))),
            max(0, int(np.floor(ly))), min(H - 1, int(np.floor(hy))))


def bins_by_tile(tile_start, vertex, box):
    return {t: (vertex[tile_start[t]:tile_start[t + 1]], box[tile_start[t]:tile_start[t + 1]])
            for t in range(len(tile_start) - 1)}


# --- binning --------------------------------------------------------------------------------------

@pytest.mark.parametrize("tile", [32, 24])
def test_binning_lists_each_segment_in_exactly_the_tiles_its_bounds_overlap(tile):
    # several parts (the workers bin them in parallel) of random segments, some off the image; a
    # non-power-of-two tile too (division instead of a shift)
    W, H = 200, 150
    rng = np.random.default_rng(5)
    rb = _core.Ribbons()
    verts = []
    for _ in range(4):
        strips = random_segments(rng, 80, W, H)
        _core.add_strips(rb, np.asarray([p for s in strips for p in s], f32), np.arange(0, 161, 2, dtype=np.int64))
        verts += [p for s in strips for p in s]
    tile_start, vertex, box, z = _core.raster_bins(rb, W, H, tile=tile)
    nx, ny = -(-W // tile), -(-H // tile)
    assert len(tile_start) == nx * ny + 1 and tile_start[-1] == len(vertex)
    expected = {}
    for v in range(0, len(verts), 2):
        p, q = verts[v], verts[v + 1]
        bounds = padded_bounds(p, q, W, H)
        if bounds is None:
            continue
        x0, x1, y0, y1 = bounds
        for j in range(y0 // tile, y1 // tile + 1):
            for k in range(x0 // tile, x1 // tile + 1):
                bx, by = k * tile, j * tile
                expected[(j * nx + k, v)] = (max(x0, bx) - bx, min(x1, bx + tile - 1) - bx,
                                             max(y0, by) - by, min(y1, by + tile - 1) - by)
    got = {}
    for t, (vs, boxes) in bins_by_tile(tile_start, vertex, box).items():
        assert (np.diff(vs) > 0).all(), "a bin keeps strip order, whichever worker filled it"
        for v, b in zip(vs, boxes):
            got[(t, int(v))] = tuple(int(c) for c in b)
    assert got == expected
    assert 0 < len({v for _, v in got}) < len(verts) // 2  # some segments miss the image
    near = np.minimum(np.array(verts)[vertex, 2], np.array(verts)[vertex + 1, 2]).astype(f32)
    assert np.array_equal(z, near)


def test_every_pixel_a_segment_covers_lies_inside_its_box_in_its_tile():
    W, H, tile = 160, 120, 32
    rb = ribbons(*random_segments(np.random.default_rng(8), 150, W, H))
    tile_start, vertex, box, _ = _core.raster_bins(rb, W, H, tile=tile)
    boxes = {}
    for t, (vs, bs) in bins_by_tile(tile_start, vertex, box).items():
        for v, b in zip(vs, bs):
            boxes[(t, int(v))] = b
    sv, x, y, _, cov = _core.raster_span_walk(rb, W, H)
    assert len(sv) > 5000 and (cov > 0).all()
    nx = -(-W // tile)
    for v, px, py in zip(sv, x, y):
        t = (py // tile) * nx + px // tile
        x0, x1, y0, y1 = boxes[(t, int(v))]
        assert x0 <= px - (px // tile) * tile <= x1 and y0 <= py - (py // tile) * tile <= y1


def test_a_bin_sorted_by_depth_is_stable_and_orders_negative_depths():
    # more than 64 entries in one tile (the radix sort, not the small-bin sort), depths from a few
    # values with ties, negative ones (orthographic views) among them
    rng = np.random.default_rng(2)
    depths = rng.choice(np.array([-3.5, -0.25, 0.0, 0.5, 2.0, 1e4], f32), 300)
    strips = [[(rng.uniform(2, 28), rng.uniform(2, 28), z, 0.5), (rng.uniform(2, 28), rng.uniform(2, 28), z, 0.5)]
              for z in depths]
    rb = ribbons(*strips)
    start, vertex, _, z = _core.raster_bins(rb, 30, 30, tile=32)
    start_s, vertex_s, _, z_s = _core.raster_bins(rb, 30, 30, tile=32, depth_sorted=True)
    assert len(start) == 2 and len(vertex) == 300
    order = np.argsort(z, kind="stable")
    assert np.array_equal(vertex_s, vertex[order]) and np.array_equal(z_s, z[order])
    # and a small bin (below 64 entries) the same way
    small = ribbons(*strips[:40])
    _, v, _, zz = _core.raster_bins(small, 30, 30)
    _, v_s, _, _ = _core.raster_bins(small, 30, 30, depth_sorted=True)
    assert np.array_equal(v_s, v[np.argsort(zz, kind="stable")])


# --- span walk ------------------------------------------------------------------------------------

def walk(rb, W, H, box_scan=False):
    v, x, y, t, cov = _core.raster_span_walk(rb, W, H, box_scan=box_scan)
    order = np.lexsort((x, y, v))
    return v[order], x[order], y[order], t[order], cov[order]


def test_the_span_walk_finds_every_pixel_that_a_scan_of_the_whole_box_finds():
    # the walk tests only the spans its bounds allow: it must miss no covered pixel, at any angle,
    # width (sub-pixel to wide), length (down to a dot) and joint (bent strips)
    rng = np.random.default_rng(11)
    W, H = 120, 90
    strips = random_segments(rng, 200, W, H)
    for _ in range(30):  # bent strips: their joints cut the segments on the bisector
        p = rng.uniform(10, 80, 2)
        pts = []
        for _ in range(6):
            pts.append((*p, rng.uniform(1, 5), rng.uniform(0.1, 3)))
            p = p + rng.normal(scale=8, size=2)
        strips.append(pts)
    strips += [[(40.3, 40.6, 2.0, 1.5), (40.3 + 5e-5, 40.6, 2.0, 1.5)],  # dot-like: a disc
               [(10.5, 10.5, 2.0, 0.7), (10.5, 60.5, 2.0, 0.7)], [(10.5, 70.5, 2.0, 0.7), (90.5, 70.5, 2.0, 0.7)]]
    rb = ribbons(*strips)
    spans, scan = walk(rb, W, H), walk(rb, W, H, box_scan=True)
    assert len(spans[0]) > 10000
    for a, b in zip(spans, scan):
        assert np.array_equal(a, b)


def test_span_walk_coverage_sums_to_the_trapezoid_area_along_an_axis():
    # along an axis the cross-section coverage is the exact box filter: each column of pixel centres
    # sums to the ribbon's width 2r there, and the 50 columns whose centres are on the segment sample
    # its linear width at their midpoints
    for r0, r1 in ((1.25, 1.25), (0.3, 2.1)):
        horizontal = ribbons([(10.0, 20.3, 1.0, r0), (60.0, 20.3, 1.0, r1)])
        vertical = ribbons([(20.3, 10.0, 1.0, r0), (20.3, 60.0, 1.0, r1)])
        for rb in (horizontal, vertical):
            _, x, y, t, cov = walk(rb, 80, 80)
            assert cov.sum() == pytest.approx(50 * (r0 + r1), rel=2e-5)
            assert t.min() >= 0 and t.max() <= 1


@pytest.mark.parametrize("angle", [7.0, 30.0, 63.0, 121.0, 200.0])
@pytest.mark.parametrize("r0, r1", [(0.2, 0.2), (1.25, 1.25), (3.0, 3.0), (0.4, 2.5)])
def test_span_walk_coverage_sums_to_the_trapezoid_area_at_an_angle(angle, r0, r1):
    # off the axes the coverage is the ribbon's cross-section over the pixel along the normal at the
    # centre line's nearest point: summed over the pixel lattice, a unit-density sampling of the
    # trapezoid, whose errors across the ribbon average out over 120 px at a generic angle (an
    # angle of small rational slope, 45 degrees itself, samples the same phases on every line)
    a = np.radians(angle)
    L = 120.0
    p0 = np.array([100 - 0.5 * L * np.cos(a) + 0.31, 100 - 0.5 * L * np.sin(a) + 0.17])
    p1 = p0 + L * np.array([np.cos(a), np.sin(a)])
    _, _, _, _, cov = walk(ribbons([(*p0, 1.0, r0), (*p1, 1.0, r1)]), 200, 200)
    assert cov.sum() == pytest.approx(L * (r0 + r1), rel=0.01)


def test_consecutive_segments_share_their_joint_without_gaps_or_double_coverage():
    # a straight strip cut into collinear pieces covers exactly the pixels of the uncut segment, each
    # once, with the same coverage
    whole = ribbons([(12.3, 17.6, 1.0, 1.7), (103.9, 61.1, 1.0, 1.7)])
    cuts = np.linspace(0, 1, 6)[:, None] * np.array([103.9 - 12.3, 61.1 - 17.6]) + np.array([12.3, 17.6])
    pieces = ribbons([(*c, 1.0, 1.7) for c in cuts])
    _, xw, yw, _, cw = walk(whole, 120, 90)
    _, xp, yp, _, cp = walk(pieces, 120, 90)
    order = np.lexsort((xp, yp))
    assert len(xp) == len(xw) and len(np.unique(yp * 1000 + xp)) == len(xp)
    assert np.array_equal(xp[order], xw) and np.array_equal(yp[order], yw)
    np.testing.assert_allclose(cp[order], cw, atol=1e-5)
    # a bending arc: no pixel is covered by two of its segments, and the coverage is the arc's area
    ang = np.linspace(0, np.pi * 0.9, 19)
    arc = [(60 + 40 * np.cos(t), 60 + 40 * np.sin(t), 1.0, 1.5) for t in ang]
    _, x, y, _, cov = walk(ribbons(arc), 120, 120)
    assert len(np.unique(y * 1000 + x)) == len(x)
    assert cov.sum() == pytest.approx(40 * np.pi * 0.9 * 3.0, rel=0.01)


# --- the compositing resolve ----------------------------------------------------------------------

def composite_reference(z, rgba, trans, ids, threshold=None, mesh=None):
    """Front-to-back 'over' in float32, in the core's order of operations."""
    T, c, tr, best, hid, used = f32(1), np.zeros(3, f32), f32(0), f32(0), -1, 0
    for i in np.argsort(z, kind="stable"):
        c = (c + T * rgba[i, :3]).astype(f32)
        w = f32(T * rgba[i, 3])
        tr = f32(tr + w * trans[i])
        if w > best:
            best, hid = w, int(ids[i])
        T = f32(T * (f32(1) - rgba[i, 3]))
        used += 1
        if threshold is not None and T < threshold:
            break
    alpha = f32(1) - T
    shadow = tr / alpha if alpha > 0 else f32(1)
    depth = f32(z.min()) if len(z) else np.inf
    if mesh is not None:
        c = (c + T * np.asarray(mesh[0], f32)).astype(f32)
        alpha, depth = f32(1), min(depth, f32(mesh[1]))
    return np.array([*c, alpha], f32), depth, hid, shadow, used


def random_fragments(rng, n, alpha_range):
    z = rng.permutation(np.linspace(1, 9, n)).astype(f32) + f32(rng.uniform(0, 0.01))
    a = rng.uniform(*alpha_range, n).astype(f32)
    rgba = np.concatenate([rng.uniform(0, 1, (n, 3)).astype(f32) * a[:, None], a[:, None]], 1).astype(f32)
    return z, rgba, rng.uniform(0, 1, n).astype(f32), rng.integers(0, 1000, n).astype(np.int32)


@pytest.mark.parametrize("n, alpha_range", [(0, (0.1, 0.2)), (1, (0.5, 0.5)), (12, (0.05, 0.4)),
                                             (40, (0.01, 0.05)), (40, (0.6, 0.99))])
@pytest.mark.parametrize("early", [True, False])
def test_the_compositing_resolve_is_front_to_back_over_exactly(n, alpha_range, early):
    # fragments in no order; 40 faint ones outlast the first chunk of 16 that is sorted alone, 40
    # dense ones turn the pixel opaque inside it (and, early terminating, stop there)
    rng = np.random.default_rng(n + 100 * early)
    z, rgba, trans, ids = random_fragments(rng, n, alpha_range)
    opt = _core.RasterOptions(early_termination=early)
    fb = _core.composite_pixel(z, rgba, trans, ids, options=opt)
    want, depth, hid, shadow, used = composite_reference(z, rgba, trans, ids, opt.opaque_threshold if early else None)
    assert np.array_equal(fb.rgba, want)
    assert fb.depth == depth and fb.hair_id == hid and fb.transmittance == shadow
    assert fb.stats.composited == used
    if early and alpha_range[0] > 0.5:
        assert used < n
    # over a mesh: the hair over its colour, alpha 1, the nearer depth
    for mesh_depth in (5.0, 100.0):
        fb = _core.composite_pixel(z, rgba, trans, ids, options=opt, mesh_rgb=np.array([0.2, 0.5, 0.9], f32),
                                   mesh_depth=mesh_depth)
        want, depth, *_ = composite_reference(z, rgba, trans, ids, opt.opaque_threshold if early else None,
                                              mesh=((0.2, 0.5, 0.9), mesh_depth))
        assert np.array_equal(fb.rgba, want) and fb.depth == depth


# --- the second resolve: transmittance functions through the same stages ----------------------------

def transmittance_scene(rng, n=400, W=96, H=80):
    strips = random_segments(rng, n, W, H, reach=1.0)
    alpha = rng.uniform(0.2, 0.9, 2 * n).astype(f32)
    return ribbons(*strips, alpha=alpha)


@pytest.mark.parametrize("early", [True, False])
@pytest.mark.parametrize("with_mesh", [False, True])
def test_the_transmittance_resolve_sees_the_fragments_the_image_composites(early, with_mesh):
    # the same binning, span walk, cuts and per-pixel sort with another resolve: per pixel, 1 minus
    # the last transmittance is the image's hair alpha (bit for bit), the first node's depth the
    # image's depth, one node per fragment composited; over the mesh a last node (its depth, 0)
    W, H = 96, 80
    rb = transmittance_scene(np.random.default_rng(4), W=W, H=H)
    opt = _core.RasterOptions(early_termination=early)
    layer = None
    if with_mesh:  # the left half, at a depth among the hair's
        tris = np.array([[0, 0, 5, 48, 0, 5, 48, H, 5], [0, 0, 5, 48, H, 5, 0, H, 5]], f32)
        layer = _core.MeshLayer(tris, np.array([[0.3, 0.3, 0.3]] * 2, f32), W, H)
    fb = _core.rasterize(rb, W, H, mesh_layer=layer, options=opt)
    deep = _core.raster_transmittance(rb, W, H, mesh_layer=layer, options=opt)
    assert deep.stats.fragments == fb.stats.fragments > 10000
    assert deep.stats.composited == fb.stats.composited
    start = deep.start
    assert len(start) == W * H + 1 and start[0] == 0 and start[-1] == len(deep.depth) == len(deep.transmittance)
    count = np.diff(start)
    mesh_depth = _core.rasterize(_core.Ribbons(), W, H, mesh_layer=layer).depth.ravel()
    mesh = np.isfinite(mesh_depth).reshape(H, W)
    hair_nodes = count - mesh.ravel()
    assert hair_nodes.sum() == fb.stats.composited
    last_hair = np.where(hair_nodes > 0, start[:-1] + hair_nodes - 1, 0)
    T = np.where(hair_nodes > 0, deep.transmittance[last_hair], f32(1))
    hair_alpha = np.where(mesh.ravel(), np.nan, fb.rgba[..., 3].ravel())
    free = ~mesh.ravel()
    assert np.array_equal(f32(1) - T[free], hair_alpha[free])
    first = np.where(count > 0, deep.depth[np.minimum(start[:-1], len(deep.depth) - 1)], np.inf)
    assert np.array_equal(first, fb.depth.ravel())
    pixel = np.repeat(np.arange(W * H), count)
    same = pixel[1:] == pixel[:-1]
    assert (np.diff(deep.depth)[same] >= 0).all() and (np.diff(deep.transmittance)[same] <= 0).all()
    if with_mesh:
        ends = start[1:][mesh.ravel()] - 1
        assert np.array_equal(deep.depth[ends], mesh_depth[mesh.ravel()]) and np.all(deep.transmittance[ends] == 0)
        assert mesh.mean() == pytest.approx(0.5)


def test_a_stack_of_ribbons_has_the_closed_form_transmittance():
    # six wide ribbons of opacity a across one pixel, at depths 1..6 given far to near: behind the
    # k-th the transmittance is (1 - a)^k
    a = f32(0.3)
    strips = [[(0.0, 4.5, z, 20.0), (9.0, 4.5, z, 20.0)] for z in (6.0, 3.0, 1.0, 5.0, 2.0, 4.0)]
    deep = _core.raster_transmittance(ribbons(*strips, alpha=np.full(12, a, f32)), 9, 9)
    p = 4 * 9 + 4
    nodes = slice(deep.start[p], deep.start[p + 1])
    assert np.array_equal(deep.depth[nodes], np.arange(1, 7, dtype=f32))
    want = np.cumprod(np.full(6, f32(1) - a, f32), dtype=f32)
    np.testing.assert_array_equal(deep.transmittance[nodes], want)


# --- the bindings reject mis-sized input, naming it ---------------------------------------------

def test_the_raster_bindings_reject_mis_sized_arrays_naming_them():
    rb = ribbons([(1.0, 1.0, 1.0, 1.0), (5.0, 5.0, 1.0, 1.0)])
    tri = np.zeros((2, 9), f32)
    with pytest.raises(ValueError, match=r"mesh_triangles must have shape \(T, 9\) or \(T, 3, 3\).*got \(2, 8\)"):
        _core.rasterize(rb, 8, 8, mesh_triangles=np.zeros((2, 8), f32), mesh_colors=np.zeros((2, 3), f32))
    with pytest.raises(ValueError, match=r"mesh_colors must have shape \(2, 3\).*got \(3, 3\)"):
        _core.rasterize(rb, 8, 8, mesh_triangles=tri, mesh_colors=np.zeros((3, 3), f32))
    with pytest.raises(ValueError, match=r"mesh_triangles needs mesh_colors of shape \(2, 3\)"):
        _core.rasterize(rb, 8, 8, mesh_triangles=tri)
    with pytest.raises(ValueError, match="mesh_colors without mesh_triangles"):
        _core.rasterize(rb, 8, 8, mesh_colors=np.zeros((2, 3), f32))
    layer = _core.MeshLayer(tri, np.zeros((2, 3), f32), 8, 6)
    with pytest.raises(ValueError, match="mesh_layer is 8x6 but the image is 8x8"):
        _core.rasterize(rb, 8, 8, mesh_layer=layer)
    with pytest.raises(ValueError, match="mesh_layer is 8x6 but the image is 8x8"):
        _core.raster_transmittance(rb, 8, 8, mesh_layer=layer)
    with pytest.raises(ValueError, match="at least 1x1"):
        _core.rasterize(rb, 0, 8)
    # (T, 3, 3) triangles are the same triangles as (T, 9)
    quad = np.array([[0, 0, 5, 8, 0, 5, 8, 8, 5], [0, 0, 5, 8, 8, 5, 0, 8, 5]], f32)
    col = np.array([[0.1, 0.2, 0.3]] * 2, f32)
    flat = _core.rasterize(rb, 8, 8, mesh_triangles=quad, mesh_colors=col)
    corners = _core.rasterize(rb, 8, 8, mesh_triangles=quad.reshape(2, 3, 3), mesh_colors=col)
    assert np.array_equal(flat.rgba, corners.rgba) and (flat.rgba[..., 3] == 1).all()
    with pytest.raises(ValueError, match=r"composite_pixel: rgba must have shape \(3, 4\).*got \(3, 3\)"):
        _core.composite_pixel(np.zeros(3, f32), np.zeros((3, 3), f32), np.zeros(3, f32), np.zeros(3, np.int32))
    with pytest.raises(ValueError, match=r"add_strips: points must have shape \(N, 4\).*got \(4, 3\)"):
        _core.add_strips(_core.Ribbons(), np.zeros((4, 3), f32), np.array([0, 4]))
    with pytest.raises(ValueError, match=r"add_strips: alpha must have shape \(4,\), one per point, got \(2,\)"):
        _core.add_strips(_core.Ribbons(), np.zeros((4, 4), f32), np.array([0, 4]), alpha=np.ones(2, f32))
    with pytest.raises(ValueError, match="every strip needs 2 points"):
        _core.add_strips(_core.Ribbons(), np.zeros((4, 4), f32), np.array([0, 1, 4]))
    with pytest.raises(ValueError, match="opaque_threshold"):
        _core.RasterOptions(opaque_threshold=1.5)


def test_raster_options_and_stats_are_typed():
    opt = _core.RasterOptions(tile=16, binning=False)
    assert (opt.tile, opt.binning, opt.early_termination) == (16, False, True)
    opt.early_termination = False
    rb = ribbons([(2.0, 2.0, 1.0, 1.0), (30.0, 20.0, 1.0, 1.0)])
    fb = _core.rasterize(rb, 40, 30, options=opt)
    assert fb.stats.tiles == 3 * 2 and fb.stats.bin_entries == 0 and fb.stats.fragments > 0
    assert fb.rgba.shape == (30, 40, 4) and fb.rgba.dtype == f32 and fb.hair_id.dtype == np.int32
    assert fb.rgba is fb.rgba  # one array per plane, not a copy per access
    binned = _core.rasterize(rb, 40, 30, options=_core.RasterOptions(tile=16, early_termination=False))
    assert binned.stats.bin_entries >= 2 and np.array_equal(binned.rgba, fb.rgba)
