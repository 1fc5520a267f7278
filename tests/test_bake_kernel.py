"""The self-shadow bake kernel (_core.bake_self_shadow): escape normals and optical depth.
(tests/test_bake_stages.py tests its stages one by one.)

Scenes are built here in numpy: radial fur on a triangulated sphere, vertical hair under an
overhanging dome, a smooth density blob checked against a brute-force ray march, and the hard
cases (one voxel, hair sealed in a skin box, a single hair, empty and NaN input).
"""
from __future__ import annotations

import numpy as np
import pytest

import hairusd  # noqa: F401  (registers the schema before anything opens a stage)
from hairusd import _core

NO_SKIN = np.zeros((0, 3, 3), np.float32)


def bake(points, weights, skin, resolution, directions, padding=2, debug=False, **outputs):
    """_core.bake_self_shadow with its typed inputs and options."""
    return _core.bake_self_shadow(_core.BakeInputs(points, weights, skin),
                                  _core.BakeOptions(resolution=resolution, directions=directions, padding=padding,
                                                    debug=debug), **outputs)


# ---- scene helpers ------------------------------------------------------------------------

def icosphere(subdivisions: int = 3, radius: float = 1.0) -> np.ndarray:
    """Triangles [T, 3, 3] of a closed sphere."""
    t = (1 + 5 ** 0.5) / 2
    verts = [(-1, t, 0), (1, t, 0), (-1, -t, 0), (1, -t, 0), (0, -1, t), (0, 1, t), (0, -1, -t),
             (0, 1, -t), (t, 0, -1), (t, 0, 1), (-t, 0, -1), (-t, 0, 1)]
    faces = [(0, 11, 5), (0, 5, 1), (0, 1, 7), (0, 7, 10), (0, 10, 11), (1, 5, 9), (5, 11, 4),
             (11, 10, 2), (10, 7, 6), (7, 1, 8), (3, 9, 4), (3, 4, 2), (3, 2, 6), (3, 6, 8),
             (3, 8, 9), (4, 9, 5), (2, 4, 11), (6, 2, 10), (8, 6, 7), (9, 8, 1)]
    v = [np.array(p, float) / np.linalg.norm(p) for p in verts]
    for _ in range(subdivisions):
        cache: dict = {}

        def mid(a, b):
            key = (min(a, b), max(a, b))
            if key not in cache:
                m = v[a] + v[b]
                v.append(m / np.linalg.norm(m))
                cache[key] = len(v) - 1
            return cache[key]

        new = []
        for a, b, c in faces:
            ab, bc, ca = mid(a, b), mid(b, c), mid(c, a)
            new += [(a, ab, ca), (b, bc, ab), (c, ca, bc), (ab, bc, ca)]
        faces = new
    return (np.array(v) * radius)[np.array(faces)].astype(np.float32)


def dome(radius=0.5, center=(0.0, 0.0, 0.4), n_lat=12, n_lon=48) -> np.ndarray:
    """Open upper hemisphere (rim at z = center z): an overhanging shell."""
    th = np.linspace(0, np.pi / 2, n_lat + 1)
    ph = np.linspace(0, 2 * np.pi, n_lon + 1)
    c = np.asarray(center, float)

    def p(i, j):
        return c + radius * np.array([np.cos(th[i]) * np.cos(ph[j]), np.cos(th[i]) * np.sin(ph[j]),
                                      np.sin(th[i])])

    tris = []
    for i in range(n_lat):
        for j in range(n_lon):
            tris.append([p(i, j), p(i, j + 1), p(i + 1, j + 1)])
            if i < n_lat - 1:
                tris.append([p(i, j), p(i + 1, j + 1), p(i + 1, j)])
    return np.array(tris, np.float32)


def square_floor(half=1.0, n=8, z=0.0) -> np.ndarray:
    g = np.linspace(-half, half, n + 1)
    tris = []
    for i in range(n):
        for j in range(n):
            a, b = [g[i], g[j], z], [g[i + 1], g[j], z]
            c, d = [g[i + 1], g[j + 1], z], [g[i], g[j + 1], z]
            tris += [[a, b, c], [a, c, d]]
    return np.array(tris, np.float32)


def closed_box(lo, hi) -> np.ndarray:
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    c = np.array([[lo[0], lo[1], lo[2]], [hi[0], lo[1], lo[2]], [hi[0], hi[1], lo[2]], [lo[0], hi[1], lo[2]],
                  [lo[0], lo[1], hi[2]], [hi[0], lo[1], hi[2]], [hi[0], hi[1], hi[2]], [lo[0], hi[1], hi[2]]])
    f = [(0, 1, 2), (0, 2, 3), (4, 6, 5), (4, 7, 6), (0, 5, 1), (0, 4, 5), (1, 6, 2), (1, 5, 6),
         (2, 7, 3), (2, 6, 7), (3, 4, 0), (3, 7, 4)]
    return c[np.array(f)].astype(np.float32)


def hair_weights(heights, n_points, width):
    """Hair area per point: segment length x width (end points stand for half a segment)."""
    seg = np.asarray(heights, float)[:, None] / (n_points - 1)
    w = np.repeat(seg * width, n_points, axis=1)
    w[:, 0] *= 0.5
    w[:, -1] *= 0.5
    return w


def ray_hits(origins, dirs, tris):
    """Whether each ray (origin, dir) hits any triangle (Moller-Trumbore)."""
    v0 = tris[:, 0].astype(float)
    e1 = tris[:, 1] - v0
    e2 = tris[:, 2] - v0
    out = np.zeros(len(origins), bool)
    for s in range(0, len(origins), 1024):
        o = origins[s:s + 1024, None, :].astype(float)
        d = dirs[s:s + 1024, None, :].astype(float)
        p = np.cross(d, e2[None])
        det = (e1[None] * p).sum(-1)
        ok = np.abs(det) > 1e-12
        inv = 1.0 / np.where(ok, det, 1.0)
        tv = o - v0[None]
        u = (tv * p).sum(-1) * inv
        q = np.cross(tv, e1[None])
        v = (d * q).sum(-1) * inv
        t = (e2[None] * q).sum(-1) * inv
        out[s:s + 1024] = (ok & (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 1e-6)).any(1)
    return out


def assert_sane(r, n):
    normals, depth = r.normals, r.depth
    assert normals.shape == (n, 3) and normals.dtype == np.float32
    assert depth.shape == (n,) and depth.dtype == np.float32
    assert np.isfinite(normals).all() and np.isfinite(depth).all()
    assert (depth >= 0).all()
    if n:
        np.testing.assert_allclose(np.linalg.norm(normals, axis=1), 1.0, atol=1e-5)


# ---- (1) radial fur on a sphere -----------------------------------------------------------

def test_sphere_fur_normals_radial_and_depth_falls_to_the_tip():
    rng = np.random.default_rng(0)
    hairs, n_pts, length = 100_000, 8, 0.3
    roots = rng.normal(size=(hairs, 3))
    roots /= np.linalg.norm(roots, axis=1, keepdims=True)
    s = np.linspace(0, 1, n_pts)
    pts = (roots[:, None, :] * (1 + length * s[None, :, None])).astype(np.float32)
    w = hair_weights(np.full(hairs, length), n_pts, 0.005).astype(np.float32)
    r = bake(pts.reshape(-1, 3), w.reshape(-1), icosphere(3), 40, 64)
    assert_sane(r, hairs * n_pts)
    assert r.stats.skin_voxels > 0 and r.stats.inside_voxels > 0  # the closed sphere's inside is filled
    assert r.stats.enclosed_points == 0

    radial = pts / np.linalg.norm(pts, axis=2, keepdims=True)
    cos = (r.normals.reshape(hairs, n_pts, 3) * radial).sum(-1)
    angle = np.degrees(np.arccos(np.clip(cos, -1, 1)))
    assert np.mean(angle < 10) >= 0.95, np.percentile(angle, [50, 90, 95, 99])
    assert np.median(angle) < 5

    depth = r.depth.reshape(hairs, n_pts)
    steps = np.diff(depth, axis=1)
    assert (depth.mean(0)[1:] < depth.mean(0)[:-1]).all()          # falls on average, step by step
    assert np.mean((steps <= 0).all(1)) >= 0.99                     # and along (almost) every hair
    assert steps.max() <= 0.05 * depth.max()                        # the rest only by a hair
    assert depth[:, -1].mean() < 0.2 * depth[:, 0].mean()


# ---- (2) overhanging shell ----------------------------------------------------------------

def test_no_escape_through_an_overhanging_shell():
    """Short vertical hair under an open dome (rim at z = 0.4, radius 0.5) on a skin floor,
    inside a field of tall hair. From a point (r, z) under the dome an escaping ray must pass
    below the rim, so its elevation is at most atan((0.4 - z) / (0.5 - r))."""
    rng = np.random.default_rng(2)
    hairs, n_pts = 40_000, 8
    root = rng.uniform(-1, 1, (hairs, 2))
    rr = np.linalg.norm(root, axis=1)
    height = np.where(rr < 0.55, 0.3, 1.0)
    s = np.linspace(0, 1, n_pts)
    pts = np.zeros((hairs, n_pts, 3))
    pts[:, :, :2] = root[:, None, :]
    pts[:, :, 2] = height[:, None] * s[None, :]
    w = hair_weights(height, n_pts, 0.005)
    shell = dome()
    skin = np.concatenate([shell, square_floor()])
    r = bake(pts.reshape(-1, 3).astype(np.float32), w.reshape(-1).astype(np.float32),
             skin, 48, 64)
    assert_sane(r, hairs * n_pts)

    under = rr < 0.4
    p = pts[under][:, 1:].reshape(-1, 3)               # skip the roots on the floor
    n = r.normals.reshape(hairs, n_pts, 3)[under][:, 1:].reshape(-1, 3)
    bound = np.degrees(np.arctan2(0.4 - p[:, 2], 0.5 - np.linalg.norm(p[:, :2], axis=1)))
    elevation = np.degrees(np.arcsin(np.clip(n[:, 2], -1, 1)))
    excess = elevation - bound
    assert excess.max() < 8.0, np.sort(excess)[-10:]    # a voxel's worth of slack at the rim
    assert np.mean(excess > 0) < 0.01
    assert np.median(n[:, 2]) < 0.3                      # sideways, not up
    some = np.random.default_rng(0).choice(len(p), 2000, replace=False)
    assert np.mean(ray_hits(p[some], n[some], shell)) < 0.01   # the normal rays miss the shell


# ---- (3) brute-force reference ------------------------------------------------------------

def _smooth_blob(res):
    """A lattice of 8 points per voxel whose weights sample a smooth two-lobed density, so the
    kernel's extinction grid is noise-free; two zero-weight corner points fix the bounding box to
    [0, 2]^3 (grid aligned with the lattice)."""
    size = 2.0
    h = size / res
    u = (np.arange(2 * res) + 0.5) * h / 2
    q = np.stack(np.meshgrid(u, u, u, indexing="ij"), -1).reshape(-1, 3)
    c1, c2 = np.array([0.8, 1.0, 1.0]), np.array([1.4, 0.8, 1.2])
    rho = (3.0 * np.exp(-((q - c1) ** 2).sum(-1) / (2 * 0.35 ** 2))
           + 1.5 * np.exp(-((q - c2) ** 2).sum(-1) / (2 * 0.25 ** 2)))
    w = rho * (h / 2) ** 3 * 4 / np.pi          # extinction = voxel mean of rho
    keep = w > 1e-4 * w.max()
    pts = np.concatenate([q[keep], [[0, 0, 0], [size] * 3]]).astype(np.float32)
    return pts, np.concatenate([w[keep], [0, 0]]).astype(np.float32)


def _march(sigma, origin, h, starts, dirs, ds):
    """Optical depth from each start along each dir to the grid exit: midpoint sums of the
    piecewise-constant voxel extinction at steps ds."""
    nz, ny, nx = sigma.shape
    tau = np.zeros(len(starts))
    alive = np.ones(len(starts), bool)
    s = ds / 2
    while alive.any():
        g = np.floor((starts + dirs * s - origin) / h).astype(int)
        alive &= (g >= 0).all(1) & (g[:, 0] < nx) & (g[:, 1] < ny) & (g[:, 2] < nz)
        g = np.where(alive[:, None], g, 0)
        tau += np.where(alive, sigma[g[:, 2], g[:, 1], g[:, 0]], 0.0) * ds
        s += ds
    return tau


def test_sweep_matches_brute_force_ray_march():
    """Per voxel and direction, the sweep's optical depth against a ray march at h/10 steps over
    the same extinction grid (no skin), for 80 voxels inside the blob (least depth > 10% of the
    largest). Measured at resolution 16, K = 64: per-direction relative error median 0.020 (p90
    0.050); least depth median 0.013 (p90 0.027); the argmin direction is the reference's for 66%
    of voxels (median angular error 0, p90 one sample spacing, 26 deg); the escape normal (a soft
    minimum, not the argmin) has, under the reference, a depth 0.5% below the reference's sampled
    minimum (median; p90 1.7% above); the reported depth is within 3.6% (median) of the
    reference's depth along the normal. Bounds below have ~2x margin."""
    res, k = 16, 64
    pts, w = _smooth_blob(res)
    r = bake(pts, w, NO_SKIN, res, k, debug=True)
    nx, ny, nz = r.stats.grid
    h = r.stats.voxel_size
    origin = np.array(r.stats.origin)
    assert r.debug.voxel_tau.shape == (r.stats.active_voxels, k)

    g = np.floor((pts.astype(float) - origin) / h).astype(int)
    sigma = np.zeros((nz, ny, nx))
    np.add.at(sigma, (g[:, 2], g[:, 1], g[:, 0]), w.astype(float))
    sigma *= np.pi / 4 / h ** 3

    dirs = _core.bake_directions(k).astype(float)
    np.testing.assert_allclose(np.linalg.norm(dirs, axis=1), 1, atol=1e-6)
    vi = r.debug.voxel_index
    centre = origin + (np.stack([vi % nx, (vi // nx) % ny, vi // (nx * ny)], 1) + 0.5) * h
    # voxels in the blob: the kernel's least depth picks them, the reference judges them
    kernel_tau = r.debug.voxel_tau.astype(float)
    inside = np.flatnonzero(kernel_tau.min(1) > 0.1 * kernel_tau.min(1).max())
    sel = np.random.default_rng(0).choice(inside, min(80, len(inside)), replace=False)
    m = len(sel)
    ref = _march(sigma, origin, h, np.repeat(centre[sel], k, 0), np.tile(dirs, (m, 1)), h / 10).reshape(m, k)
    ker = kernel_tau[sel]
    ref_min = ref.min(1)

    rel = np.abs(ker - ref) / ref
    assert np.median(rel) < 0.05 and np.percentile(rel, 90) < 0.15, (np.median(rel), np.percentile(rel, 90))
    min_err = np.abs(ker.min(1) - ref_min) / ref_min
    assert np.median(min_err) < 0.04, np.median(min_err)
    argmin_angle = np.degrees(np.arccos(np.clip((dirs[ker.argmin(1)] * dirs[ref.argmin(1)]).sum(1), -1, 1)))
    assert np.median(argmin_angle) < 1.0 and np.percentile(argmin_angle, 90) < 35, np.percentile(argmin_angle, [50, 90])

    normal = r.debug.voxel_normal[sel].astype(float)
    along = _march(sigma, origin, h, centre[sel], normal, h / 10)
    regret = along / ref_min - 1
    assert np.median(regret) < 0.03 and np.percentile(regret, 90) < 0.08, np.percentile(regret, [50, 90])
    depth_err = np.abs(r.debug.voxel_depth[sel] - along) / along
    assert np.median(depth_err) < 0.08, np.median(depth_err)


def test_directions_are_a_deterministic_even_sphere():
    d = _core.bake_directions(64)
    np.testing.assert_array_equal(d, _core.bake_directions(64))
    np.testing.assert_allclose(d.mean(0), 0, atol=0.02)
    cos = d @ d.T
    np.fill_diagonal(cos, -1)
    nearest = np.degrees(np.arccos(cos.max(1)))
    assert 15 < nearest.min() and nearest.max() < 35


# ---- (4) hard cases -----------------------------------------------------------------------

def test_empty_input():
    r = bake(np.zeros((0, 3), np.float32), np.zeros(0, np.float32), NO_SKIN, 64, 64)
    assert_sane(r, 0)
    assert r.stats.grid == (0, 0, 0) and r.stats.invalid_points == 0


def test_all_points_in_one_voxel():
    pts = np.full((50, 3), 0.25, np.float32)
    r = bake(pts, np.full(50, 1e-4, np.float32), NO_SKIN, 128, 64)
    assert_sane(r, 50)
    assert min(r.stats.grid) >= 1 and r.stats.voxel_size > 0
    assert r.depth.max() > 0
    far = np.full((50, 3), 1e5, np.float32)                       # float32 spacing 0.0078 here
    r = bake(far, np.full(50, 1e-4, np.float32), NO_SKIN, 64, 64)
    assert_sane(r, 50)


def test_hair_sealed_in_a_closed_skin_box():
    rng = np.random.default_rng(3)
    inner = rng.uniform(-0.5, 0.5, (2000, 3))
    outer = rng.uniform(-1.5, 1.5, (4000, 3))
    outer = outer[np.abs(outer).max(1) > 1.1]
    pts = np.concatenate([inner, outer]).astype(np.float32)
    r = bake(pts, np.full(len(pts), 1e-3, np.float32), closed_box([-0.8] * 3, [0.8] * 3), 32, 64)
    assert_sane(r, len(pts))
    assert r.stats.inside_voxels > 0
    assert r.stats.enclosed_points == len(inner)  # every sealed point, no other
    np.testing.assert_allclose(r.depth[:len(inner)], r.stats.max_depth)
    assert r.stats.max_depth > 0


def test_single_hair_and_single_point():
    pts = np.stack([np.zeros(12), np.zeros(12), np.linspace(0, 1, 12)], 1).astype(np.float32)
    r = bake(pts, np.full(12, 1e-3, np.float32), NO_SKIN, 32, 64)
    assert_sane(r, 12)
    assert abs(r.normals[6, 2]) < 0.5  # mid-hair escapes sideways
    r = bake(pts[:1], np.zeros(1, np.float32), NO_SKIN, 32, 64)
    assert_sane(r, 1)
    assert r.depth[0] == 0


def test_nan_and_inf_points_and_weights():
    rng = np.random.default_rng(1)
    pts = rng.normal(size=(1000, 3)).astype(np.float32)
    bad = np.zeros(1000, bool)
    bad[::7] = True
    pts[::7] = np.nan
    pts[3, 1] = np.inf
    bad[3] = True
    w = np.full(1000, 1e-3, np.float32)
    w[1::5] = np.nan
    w[2::5] = -1
    w[4] = np.inf
    r = bake(pts, w, NO_SKIN, 32, 64)
    assert_sane(r, 1000)
    assert r.stats.invalid_points == bad.sum()
    np.testing.assert_array_equal(r.normals[bad], np.tile([0, 0, 1], (bad.sum(), 1)))
    assert (r.depth[bad] == 0).all()
    pts[:] = np.nan
    r = bake(pts, w, icosphere(1), 32, 64)
    assert_sane(r, 1000)
    assert r.stats.invalid_points == 1000


def test_skin_without_hair_near_it_and_bad_triangles():
    pts = np.random.default_rng(4).uniform(0, 1, (500, 3)).astype(np.float32)
    tris = np.concatenate([icosphere(1, radius=50.0), np.full((2, 3, 3), np.nan, np.float32)])
    r = bake(pts, np.full(500, 1e-3, np.float32), tris, 16, 32)
    assert_sane(r, 500)
    assert r.stats.skin_voxels == 0 and r.stats.enclosed_points == 0


def test_deterministic_across_calls():
    pts = np.random.default_rng(5).normal(size=(20000, 3)).astype(np.float32)
    w = np.full(20000, 1e-3, np.float32)
    a = bake(pts, w, icosphere(2, 0.5), 24, 48)
    b = bake(pts, w, icosphere(2, 0.5), 24, 48)
    np.testing.assert_array_equal(a.normals, b.normals)
    np.testing.assert_array_equal(a.depth, b.depth)


def test_results_written_into_given_usd_arrays_are_the_same():
    """out_normals/out_depth (USD's fresh arrays, read-only to numpy) receive exactly the bake's values."""
    from pxr import Vt

    pts = np.random.default_rng(5).normal(size=(20000, 3)).astype(np.float32)
    w = np.full(20000, 1e-3, np.float32)
    a = bake(pts, w, icosphere(2, 0.5), 24, 48)
    vn, vd = Vt.Vec3fArray(20000), Vt.FloatArray(20000)
    b = bake(pts, w, icosphere(2, 0.5), 24, 48, out_normals=np.asarray(vn), out_depth=np.asarray(vd))
    assert b.normals is None and b.depth is None and b.stats.grid == a.stats.grid
    assert np.asarray(vn).tobytes() == a.normals.tobytes() and np.asarray(vd).tobytes() == a.depth.tobytes()
    d = a.depth * np.float32(0.25)
    _core.scale_into_unit(np.asarray(vd), np.float32(0.25))
    assert np.asarray(vd).tobytes() == np.clip(d, 0, 1).tobytes()
    with pytest.raises(ValueError):
        bake(pts, w, NO_SKIN, 8, 8, out_normals=np.zeros(5, np.float32), out_depth=np.asarray(vd))
    with pytest.raises(ValueError):
        bake(pts, w, NO_SKIN, 8, 8, out_normals=np.asarray(vn))


@pytest.mark.parametrize("kwargs", [dict(resolution=0), dict(directions=0), dict(padding=-1),
                                    dict(resolution=4096)])
def test_bad_parameters_and_oversized_grids_are_refused(kwargs):
    args = dict(resolution=8, directions=8, padding=2)
    args.update(kwargs)
    pts = np.random.default_rng(6).uniform(0, 1, (10, 3)).astype(np.float32)
    with pytest.raises(ValueError):
        bake(pts, np.ones(10, np.float32), NO_SKIN, **args)


def test_mismatched_arrays_are_refused_naming_the_argument_and_shape():
    pts = np.zeros((10, 3), np.float32)
    with pytest.raises(ValueError, match=r"weights must be float32, one per point, of shape \(10,\), got \(9,\)"):
        bake(pts, np.ones(9, np.float32), NO_SKIN, 8, 8)
    with pytest.raises(ValueError, match=r"skin_triangles must be float32 of shape \(N, 3, 3\), got \(4, 3\)"):
        bake(pts, np.ones(10, np.float32), np.zeros((4, 3), np.float32), 8, 8)
    with pytest.raises(ValueError, match=r"points must be float32 of shape \(N, 3\), got \(30,\)"):
        bake(pts.reshape(-1), np.ones(10, np.float32), NO_SKIN, 8, 8)
    with pytest.raises(ValueError, match=r"out_normals must be float32 of shape \(10, 3\), got \(30,\)"):
        bake(pts, np.ones(10, np.float32), NO_SKIN, 8, 8, out_normals=np.zeros(30, np.float32),
             out_depth=np.zeros(10, np.float32))


@pytest.mark.parametrize("stage", ["hairball", "longhair"])
def test_point_hair_areas_in_one_pass_equals_point_weights(stage):
    # bake_scene's one-pass core weights and the numpy formula they replace give the same float32 values
    from helpers import REPO

    from hairusd.bake.selfshadow import _to_world, point_weights
    from hairusd.scene.primvars import point_widths
    from hairusd.scene.validate import transform_width_scale
    from hairusd.scene.pipeline import build_scene

    for h in build_scene(str(REPO / "sample_stages" / f"{stage}.usda")).hair_prims():
        w = np.ascontiguousarray(_to_world(h), np.float32)
        fast = _core.point_hair_areas(w, h.counts, np.ascontiguousarray(point_widths(h), np.float32),
                                      float(transform_width_scale(h)))
        slow = point_weights(h, _core.point_length_shares(w, h.counts), 1e-3)
        assert fast.dtype == slow.dtype == np.float32 and fast.tobytes() == slow.tobytes()
