"""Renderer invariants against closed forms: Kajiya-Kay, coverage, occlusion, projected width."""
from __future__ import annotations

import math

import numpy as np
import pytest

from hairusd import _core

from helpers import tessellate

W = H = 96


def ortho_view(scale=1.0):
    # one scene unit = `scale` pixels; the camera at the origin looks down -Z
    return dict(width=W, height=H, sx=scale, sy=scale, cx=W / 2, cy=H / 2, ortho=True, near=0.0, far=1e6)


def distant(direction, radiance=(1.0, 1.0, 1.0)):
    d = np.asarray(direction, float)
    d = d / np.linalg.norm(d)
    return dict(kind=0, direction=d.tolist(), position=[0, 0, 0], radiance=list(radiance), area=1.0)


def render(points, counts, widths, lights, view=None, shading=(0.8, 0.3, 20.0, 1, 1, 1, 1), mesh=None, **kw):
    rb = _core.Ribbons()
    tessellate(rb, np.asarray(points, np.float32).reshape(-1, 3), np.asarray(counts, np.int32), 0, 0, 0,
                     np.eye(4), view or ortho_view(), lights, widths=np.asarray(widths, np.float32),
                     widths_interp=0 if np.size(widths) == 1 else 3,
                     color=np.array([1.0, 1.0, 1.0], np.float32), color_interp=0, shading=list(shading), **kw)
    tris, cols = (None, None) if mesh is None else mesh
    return _core.rasterize(rb, W, H, mesh_triangles=tris, mesh_colors=cols)


def kk_closed_form(T, L, E, kd, ks, p):
    T, L, E = (np.asarray(v, float) / np.linalg.norm(v) for v in (T, L, E))
    tl, te = T @ L, T @ E
    sl, se = math.sqrt(max(0.0, 1 - tl * tl)), math.sqrt(max(0.0, 1 - te * te))
    return kd * sl + ks * max(0.0, sl * se - tl * te) ** p


@pytest.mark.parametrize("light", [(0, 0, 1), (1, 0, 1), (0, 1, 1), (0.3, -0.5, 0.8), (-1, 0.2, -0.3), (1, 0, 0)])
def test_single_straight_hair_matches_kajiya_kay(light):
    # a wide straight hair along x: centre pixels are fully covered and shaded exactly
    fb = render([[-30, 0, -10], [30, 0, -10]], [2], [12.0], [distant(light)])
    value = fb.rgba[H // 2, W // 2, 0]
    expected = kk_closed_form((1, 0, 0), light, (0, 0, 1), 0.8, 0.3, 20.0)
    assert fb.rgba[H // 2, W // 2, 3] == pytest.approx(1.0)
    assert value == pytest.approx(expected, rel=0.01, abs=1e-6)


def test_back_lighting_lights_the_hair():
    # light behind the hair (towards -Z from the viewer): Kajiya-Kay keeps it lit
    fb = render([[-30, 0, -10], [30, 0, -10]], [2], [12.0], [distant((0, 0.2, -1))])
    assert fb.rgba[H // 2, W // 2, 0] > 0.5


@pytest.mark.parametrize("angle", [0.0, 17.0, 45.0, 90.0, 133.0])
def test_total_alpha_of_thin_hairs_matches_analytic_coverage(angle):
    # 9 parallel thin hairs (0.3 px wide), 60 px long, rotated: alpha sums to length x width
    a = math.radians(angle)
    d, n = np.array([math.cos(a), math.sin(a), 0.0]), np.array([-math.sin(a), math.cos(a), 0.0])
    pts = []
    for k in range(-4, 5):
        c = n * (k * 4.0) + np.array([0.0, 0.0, -10.0])
        pts += [c - d * 30, c - d * 10, c + d * 10, c + d * 30]  # 3 segments each
    fb = render(pts, [4] * 9, [0.3], [distant((0, 0, 1))])
    total = fb.rgba[..., 3].sum()
    assert total == pytest.approx(9 * 60 * 0.3, rel=0.02)


def test_hair_behind_an_opaque_mesh_contributes_nothing():
    # a triangle at depth 5 covering the centre, hair at depth 10 behind it
    tri = np.array([[[0, 0, 5], [W, 0, 5], [W / 2, H, 5]]], np.float32).reshape(1, 9)
    col = np.array([[0.2, 0.3, 0.4]], np.float32)
    fb = render([[-20, -5, -10], [20, -5, -10]], [2], [6.0], [distant((0, 0, 1))], mesh=(tri, col))
    centre = fb.rgba[H // 2 - 5 + 0, W // 2]
    assert np.allclose(centre[:3], col[0], atol=1e-6) and centre[3] == 1.0
    assert (fb.hair_id == -1).all()
    # and the same hair in front of it does show
    fb = render([[-20, -5, -2], [20, -5, -2]], [2], [6.0], [distant((0, 0, 1))], mesh=(tri, col))
    assert (fb.hair_id == 0).any()


def perspective_view(focal=96.0):
    # a pinhole at the origin looking down -Z, `focal` pixels of focal length
    return dict(width=W, height=H, sx=focal, sy=focal, cx=W / 2, cy=H / 2, ortho=False, near=0.1, far=1e6)


# (type, basis, wrap, points per hair, widths per vertex): the early test (the control points' box)
# grows the box for Catmull-Rom and reads pinned phantoms; vertex widths vary along the hair
OCCLUSION_CURVES = {"linear, constant width": (0, 0, 0, 3, False),
                    "catmullRom, vertex widths": (1, 2, 0, 6, True),
                    "pinned bspline, vertex widths": (1, 1, 2, 5, True),
                    "bezier, uniform width": (1, 0, 0, 4, None)}


@pytest.mark.parametrize("projection", ["ortho", "perspective"])
@pytest.mark.parametrize("curves", list(OCCLUSION_CURVES))
def test_occlusion_culling_drops_only_hair_wholly_behind_the_mesh(curves, projection):
    # a square of mesh at depth 20 over the image's centre; random hairs in front, behind, across
    # its edge and straddling its depth: the occluder drops some (most from their control points'
    # box, before any sample), and the image is bit-identical
    ty, bs, wr, per, vertex_widths = OCCLUSION_CURVES[curves]
    ortho = projection == "ortho"
    view = ortho_view() if ortho else perspective_view()
    # the quad covers the same pixels (24..72) in both views: at depth 20, 24 px = 5 units in perspective
    q = 24.0 if ortho else 5.0
    quad = np.array([[-q, -q, -20, q, -q, -20, q, q, -20], [-q, -q, -20, q, q, -20, -q, q, -20]], np.float32)
    if ortho:
        quad[:, [0, 3, 6]] += 48
        quad[:, [1, 4, 7]] += 48
        quad[:, [2, 5, 8]] *= -1
    else:  # the mesh layer takes screen positions and depth
        quad = quad.reshape(-1, 3)
        quad = np.c_[W / 2 + 96 * quad[:, 0] / 20, H / 2 - 96 * quad[:, 1] / 20, np.full(len(quad), 20)]
        quad = quad.reshape(2, 9).astype(np.float32)
    cols = np.array([[0.2, 0.3, 0.4], [0.2, 0.3, 0.4]], np.float32)
    layer = _core.MeshLayer(quad, cols, W, H)
    rng = np.random.default_rng(7)
    n = 400
    s = 1.0 if ortho else 0.125  # scene units per pixel at depth 8..40, roughly
    depth = rng.uniform(5, 40, n)
    a = np.c_[rng.uniform(-40, 40, (n, 2)) * (1.0 if ortho else depth[:, None] / 96), -depth]
    step = np.c_[rng.uniform(-8, 8, (n, 2)) * (1.0 if ortho else depth[:, None] / 96), rng.uniform(-6, 6, n)]
    t = np.linspace(0, 1, per)
    pts = (a[:, None, :] + t[None, :, None] * step[:, None, :] + rng.normal(0, s, (n, per, 3)) * (t * (1 - t))[None, :, None])
    pts = pts.reshape(-1, 3).astype(np.float32)
    if vertex_widths is None:  # one width per hair
        widths, interp = rng.uniform(0.5, 3.0, n).astype(np.float32), 1
    elif vertex_widths:
        widths, interp = rng.uniform(0.5, 3.0, n * per).astype(np.float32), 3
    else:
        widths, interp = np.array([1.5], np.float32), 0
    if not ortho:
        widths = widths * np.float32(s)
    lights = [distant((0.2, 0.4, 1))]
    images = {}
    for occ in (None, layer):
        rb = _core.Ribbons()
        st = tessellate(rb, pts, np.full(n, per, np.int32), ty, bs, wr, np.eye(4), view, lights,
                              widths=widths, widths_interp=interp, occluder=occ,
                              color=np.array([1.0, 1.0, 1.0], np.float32), color_interp=0)
        images[occ is not None] = (_core.rasterize(rb, W, H, mesh_layer=layer), st)
    (plain, st0), (culled, st1) = images[False], images[True]
    assert st0.curves_occluded == 0 and 20 < st1.curves_occluded < n - 20
    assert st1.curves_occluded_early > st1.curves_occluded // 2
    assert st1.segments < st0.segments
    for key in ("rgba", "depth", "hair_id", "transmittance"):
        assert np.array_equal(getattr(plain, key), getattr(culled, key)), key


# hairs against the quad's edge (pixels 24..72) in screen coordinates, 10 units behind it: (points,
# (type, basis), width, dropped). A hair reaching past the edge by its width, or by a Catmull-Rom
# curve's overshoot beyond its control points (all inside: the curve dips to y = 23.5, 22.5 with its
# width), must be drawn; the others are dropped
EDGE_HAIRS = {"inside": ([(30, 48), (60, 48)], (0, 0), 2.0, 1),
              "past the edge": ([(30, 48), (80, 48)], (0, 0), 2.0, 0),
              "inside, its width past the edge": ([(30, 26), (60, 26)], (0, 0), 6.0, 0),
              "its width inside": ([(30, 32), (60, 32)], (0, 0), 6.0, 1),
              "catmullRom overshooting the edge": ([(30, 64), (32, 28), (66, 28), (68, 64)], (1, 2), 2.0, 0),
              "catmullRom inside": ([(30, 64), (32, 40), (66, 40), (68, 64)], (1, 2), 2.0, 1)}


@pytest.mark.parametrize("hair", list(EDGE_HAIRS))
def test_occlusion_culling_at_the_edge_of_the_mesh(hair):
    quad = np.array([[24, 24, 20, 72, 24, 20, 72, 72, 20], [24, 24, 20, 72, 72, 20, 24, 72, 20]], np.float32)
    layer = _core.MeshLayer(quad, np.full((2, 3), 0.3, np.float32), W, H)
    lights = [distant((0.2, 0.4, 1))]
    points, (ty, bs), width, dropped = EDGE_HAIRS[hair]
    pts = np.array([[x - W / 2, H / 2 - y, -30] for x, y in points], np.float32)  # ortho: screen = centre + (x, -y)
    rb = _core.Ribbons()
    st = tessellate(rb, pts, np.array([len(pts)], np.int32), ty, bs, 0, np.eye(4), ortho_view(), lights,
                          widths=np.array([width], np.float32), widths_interp=0, occluder=layer)
    assert st.curves_occluded == dropped
    if not dropped:  # and what shows past the edge is drawn
        fb = _core.rasterize(rb, W, H, mesh_layer=layer)
        free = np.ones((H, W), bool)
        free[24:72, 24:72] = False  # the pixels the quad leaves uncovered
        assert fb.rgba[..., 3][free].sum() > 1.0


@pytest.mark.parametrize("angle", [0.0, 30.0, 60.0, 89.0, 90.0])
def test_projected_width_equals_authored_width(angle):
    # a hair in the plane x-z, tilted `angle` degrees towards the camera: on screen its width stays 8 px
    a = math.radians(angle)
    d = np.array([math.cos(a), 0.0, math.sin(a)])
    c = np.array([0.0, 0.0, -100.0])
    fb = render([c - d * 30, c + d * 30], [2], [8.0], [distant((0, 0, 1))])
    alpha = fb.rgba[..., 3]
    assert np.isfinite(fb.rgba).all()
    if angle < 89.5:
        column = alpha[:, W // 2]  # across the hair at its centre
        assert column.sum() == pytest.approx(8.0, abs=0.5)
    else:  # tangent parallel to the view ray: a dot of the hair's diameter, no hole, no NaN
        assert alpha.sum() == pytest.approx(math.pi * 16.0, rel=0.25)
        assert alpha[H // 2, W // 2] == pytest.approx(1.0)


def tessellate_curve(points, **kw):
    """One pinned catmull-rom curve through `points` (ortho view, 1 unit = 1 px): the ribbon's centre line."""
    rb = _core.Ribbons()
    pts = np.asarray(points, np.float32)
    st = tessellate(rb, pts, np.array([len(pts)], np.int32), 1, 2, 2, np.eye(4), ortho_view(),
                          [distant((0, 0, 1))], widths=np.array([1.0], np.float32), widths_interp=0, **kw)
    a = rb.arrays()
    return st, np.stack([a["x"], a["y"]], axis=1).astype(float)


def polyline_distance(points, line):
    """Distance of each point to the polyline `line` (N x 2)."""
    a, b = line[:-1], line[1:]
    ab = b - a
    t = np.clip(((points[:, None] - a) * ab).sum(-1) / np.maximum((ab * ab).sum(-1), 1e-12), 0, 1)
    return np.linalg.norm(points[:, None] - (a + t[..., None] * ab), axis=-1).min(axis=1)


def test_adaptive_tessellation_merges_a_straight_run_of_control_points():
    # 41 control points on a straight 100 px hair: one piece per max_piece_px, not one per segment
    pts = [[-50 + 2.5 * k, 3.0, -10.0] for k in range(41)]
    st, _ = tessellate_curve(pts, max_piece_px=16.0)
    assert st.segments == math.ceil(100 / 16)
    st, _ = tessellate_curve(pts, max_piece_px=0.0)
    assert st.segments == 1


@pytest.mark.parametrize("tolerance", [0.1, 0.5, 2.0])
def test_adaptive_tessellation_stays_within_its_tolerance(tolerance):
    # a half circle of radius 30 px through 25 control points, in the image plane
    phi = np.linspace(0, math.pi, 25)
    pts = np.stack([30 * np.cos(phi), 30 * np.sin(phi), np.full_like(phi, -10.0)], axis=1)
    _, fine = tessellate_curve(pts, adaptive=False, fixed_subdivisions=64, max_piece_px=0.0)
    st, coarse = tessellate_curve(pts, tolerance_px=tolerance, max_piece_px=0.0)
    assert polyline_distance(fine, coarse).max() <= tolerance * 1.02
    # and it does not oversample: the sagitta of a chord c on radius R is c^2 / 8R, so about
    # arc / sqrt(8 R tol) pieces suffice, or 180 / 10 where the turn limit (10 degrees) binds
    enough = max(math.ceil(math.pi * 30 / math.sqrt(8 * 30 * tolerance)), 18)
    assert st.segments <= 2 * enough


def test_adaptive_tessellation_follows_a_turn_towards_the_viewer():
    # a quarter circle in the plane x-z (radius 20): a straight 20 px line on screen, but its tangent
    # turns 90 degrees, and the shading with it; merged pieces turn no more than about 10 degrees
    phi = np.linspace(0, math.pi / 2, 41)
    pts = np.stack([20 * np.sin(phi), np.zeros_like(phi), -50 + 20 * np.cos(phi)], axis=1)
    st, _ = tessellate_curve(pts, max_piece_px=16.0)
    assert st.segments >= 7


def test_early_termination_does_not_change_the_image_beyond_its_threshold():
    rng = np.random.default_rng(1)
    pts = []
    for _ in range(300):
        y, z = rng.uniform(-20, 20), rng.uniform(-50, -5)
        pts += [[-40, y, z], [40, y + rng.uniform(-5, 5), z]]
    args = (pts, [2] * 300, [2.0], [distant((0.2, 0.4, 1))])
    exact = render(*args)
    rb = _core.Ribbons()
    tessellate(rb, np.asarray(pts, np.float32), np.full(300, 2, np.int32), 0, 0, 0, np.eye(4), ortho_view(),
                     [distant((0.2, 0.4, 1))], widths=np.array([2.0], np.float32), widths_interp=0,
                     color=np.array([1.0, 1.0, 1.0], np.float32), color_interp=0,
                     shading=[0.8, 0.3, 20.0, 1, 1, 1, 1])
    plain = _core.rasterize(rb, W, H, options=_core.RasterOptions(early_termination=False, binning=False))
    assert np.abs(exact.rgba - plain.rgba).max() < 2e-3
    assert exact.stats.composited <= plain.stats.composited


def test_segments_hidden_behind_opaque_hair_are_skipped_without_changing_the_image():
    # 40 layers of wide opaque hair, the nearest first in the input: once the front layers make the
    # pixels opaque, the binned raster skips the segments behind them unfetched (by their pixel
    # bounds against each 8x8 block's farthest cut); the image must be exactly the one the unbinned
    # path (which has no bounds to skip by) composites with the same early termination
    rng = np.random.default_rng(3)
    pts = []
    for k in range(40):
        for y in np.linspace(-44, 44, 12):
            z = -5.0 - k - rng.uniform(0, 0.5)
            pts += [[-46, y + rng.uniform(-1, 1), z], [46, y + rng.uniform(-1, 1), z]]
    n = len(pts) // 2
    rb = _core.Ribbons()
    tessellate(rb, np.asarray(pts, np.float32), np.full(n, 2, np.int32), 0, 0, 0, np.eye(4), ortho_view(),
                     [distant((0.2, 0.4, 1))], widths=np.array([9.0], np.float32), widths_interp=0,
                     color=np.array([1.0, 1.0, 1.0], np.float32), color_interp=0,
                     shading=[0.8, 0.3, 20.0, 1, 1, 1, 1])
    binned = _core.rasterize(rb, W, H)
    unbinned = _core.rasterize(rb, W, H, options=_core.RasterOptions(binning=False))
    assert binned.stats.segments_hidden > rb.segments // 2
    assert unbinned.stats.segments_hidden == 0
    for key in ("rgba", "depth", "hair_id", "transmittance"):
        assert np.array_equal(getattr(binned, key), getattr(unbinned, key)), key


def test_compositing_without_early_termination_agrees_over_an_opaque_backdrop():
    # a backdrop covering every tile at depth 40, hair in front of it and behind it, given in no depth
    # order: without early termination the segments are not depth-sorted, so a tile closed by the
    # backdrop must skip the ones behind it, not stop at the first (the reference mode's path)
    rng = np.random.default_rng(2)
    pts = []
    for _ in range(300):
        y, z = rng.uniform(-40, 40), rng.choice([rng.uniform(-35, -5), rng.uniform(-80, -45)])
        pts += [[-45, y, z], [45, y + rng.uniform(-5, 5), z]]
    tri = np.array([[0, 0, 40, W, 0, 40, W, H, 40], [0, 0, 40, W, H, 40, 0, H, 40]], np.float32)
    col = np.array([[0.2, 0.3, 0.4], [0.2, 0.3, 0.4]], np.float32)
    rb = _core.Ribbons()
    tessellate(rb, np.asarray(pts, np.float32), np.full(300, 2, np.int32), 0, 0, 0, np.eye(4), ortho_view(),
                     [distant((0.2, 0.4, 1))], widths=np.array([2.0], np.float32), widths_interp=0,
                     color=np.array([1.0, 1.0, 1.0], np.float32), color_interp=0,
                     shading=[0.8, 0.3, 20.0, 1, 1, 1, 1])
    exact = _core.rasterize(rb, W, H, mesh_triangles=tri, mesh_colors=col)
    assert (exact.hair_id >= 0).mean() > 0.3
    for binning in (True, False):
        plain = _core.rasterize(rb, W, H, mesh_triangles=tri, mesh_colors=col,
                                options=_core.RasterOptions(early_termination=False, binning=binning))
        assert np.abs(exact.rgba - plain.rgba).max() < 2e-3
        assert (plain.hair_id == exact.hair_id).mean() > 0.99


def test_hair_crossing_the_near_plane_is_cut_on_it():
    # perspective camera, near = 1: a hair from 5 units in front to 5 behind the camera
    view = dict(width=W, height=H, sx=50.0, sy=50.0, cx=W / 2, cy=H / 2, ortho=False, near=1.0, far=1e6)
    rb = _core.Ribbons()
    st = tessellate(rb, np.array([[0.3, 0.2, -5.0], [0.3, 0.2, 5.0]], np.float32), np.array([2], np.int32),
                          0, 0, 0, np.eye(4), view, [distant((0, 0, 1))], widths=np.array([0.02], np.float32),
                          widths_interp=0)
    depth = rb.arrays()["z"]
    assert st.segments == 1 and len(depth) == 2
    assert depth.min() == pytest.approx(1.0, rel=1e-3) and depth.max() == pytest.approx(5.0)
    fb = _core.rasterize(rb, W, H)
    assert np.isfinite(fb.rgba).all() and fb.rgba[..., 3].sum() > 0


def test_hairtype_tables_by_row_draw_what_per_curve_copies_draw():
    # the tessellator reads a curve's hairtype attributes from its table row (hairtype_row) or from
    # per-curve copies of the same rows: the images are identical, and a row outside the tables is refused
    rng = np.random.default_rng(3)
    n = 60
    a = np.c_[rng.uniform(-40, 40, (n, 2)), -rng.uniform(5, 40, n)]
    pts = np.stack([a, a + rng.uniform(-10, 10, (n, 3))], axis=1).reshape(-1, 3).astype(np.float32)
    shading = np.array([[0.8, 0.3, 20, 1, 0.9, 0.8, 1, 1.0], [0.5, 0.6, 80, 1, 1, 1, 2, 2.0],
                        [0.2, 0.1, 10, 0.5, 0.5, 1, 0.5, 0.5]], np.float32)
    color = rng.uniform(0, 1, (3, 4, 3)).astype(np.float32)
    opacity = rng.uniform(0.3, 1, (3, 2)).astype(np.float32)
    row = rng.integers(0, 3, n).astype(np.int32)
    common = dict(widths=np.array([2.0], np.float32), widths_interp=0)
    lights = [distant((0.2, 0.4, 1)), distant((-1, 0.3, 0.2))]

    def draw(**kw):
        rb = _core.Ribbons()
        tessellate(rb, pts, np.full(n, 2, np.int32), 0, 0, 0, np.eye(4), ortho_view(), lights, **common, **kw)
        return _core.rasterize(rb, W, H)

    by_row = draw(hairtype_row=row, hairtype_shading=shading, hairtype_color=color, hairtype_opacity=opacity)
    copies = draw(curve_shading=shading[row], strand_color=color[row], strand_opacity=opacity[row])
    mixed = draw(hairtype_row=row, hairtype_shading=shading, strand_color=color[row], hairtype_opacity=opacity)
    for key in ("rgba", "depth", "hair_id", "transmittance"):
        assert np.array_equal(getattr(by_row, key), getattr(copies, key)), key
        assert np.array_equal(getattr(mixed, key), getattr(copies, key)), key
    assert by_row.rgba[..., 3].sum() > 50
    with pytest.raises(ValueError, match="set_hairtypes: row 3 of curve"):
        draw(hairtype_row=np.where(row == 2, 3, row).astype(np.int32), hairtype_shading=shading)


@pytest.mark.parametrize("tile", [32, 7])
def test_every_pixel_is_written_with_no_hair_at_all(tile):
    # the frame's planes start uninitialised: the raster must write every pixel of every tile, partial
    # tiles at the right and bottom edges included, with nothing to draw (and with a mesh alone)
    fb = _core.rasterize(_core.Ribbons(), 45, 38, options=_core.RasterOptions(tile=tile))
    assert (fb.rgba == 0).all() and np.isinf(fb.depth).all()
    assert (fb.hair_id == -1).all() and (fb.transmittance == 1).all()
    quad = np.array([[0, 0, 5, 45, 0, 5, 45, 38, 5]], np.float32)
    fb = _core.rasterize(_core.Ribbons(), 45, 38, mesh_triangles=quad, mesh_colors=np.array([[0.5, 0.25, 1.0]], np.float32),
                         options=_core.RasterOptions(tile=tile))
    covered = fb.rgba[..., 3] == 1
    assert covered.sum() > 500 and (fb.hair_id == -1).all() and (fb.transmittance == 1).all()
    assert np.isinf(fb.depth[~covered]).all() and np.allclose(fb.depth[covered], 5, atol=1e-5)
