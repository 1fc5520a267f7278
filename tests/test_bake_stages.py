"""The self-shadow bake's stages one by one (src/bake: grid, deposit, skin, active, sweep, estimator,
interpolate), each through its own binding, against closed forms or brute-force numpy; then all of
them chained, which must give bake_self_shadow's results bit for bit (the driver runs the same
stages). tests/test_bake_kernel.py tests the bake as a whole on scenes.
"""
from __future__ import annotations

import numpy as np
import pytest

import hairusd  # noqa: F401  (registers the schema before anything opens a stage)
from hairusd import _core
from test_bake_kernel import dome, icosphere


def canonical_centres(grid) -> np.ndarray:
    """Voxel centres [nz, ny, nx, 3] (xyz), in float64."""
    nx, ny, nz = grid.dims
    z, y, x = np.meshgrid(np.arange(nz), np.arange(ny), np.arange(nx), indexing="ij")
    return np.asarray(grid.origin) + (np.stack([x, y, z], -1) + 0.5) * grid.voxel_size


def inputs(points, weights=None, skin=None):
    points = np.ascontiguousarray(points, np.float32)
    if weights is None:
        weights = np.zeros(len(points), np.float32)
    return _core.BakeInputs(points, np.ascontiguousarray(weights, np.float32), skin)


# ---- stage 1: the grid ----------------------------------------------------------------------

def test_grid_of_a_known_box():
    box = np.array([[0, 0, 0], [2, 1, 0.5], [0.3, 0.7, 0.1]], np.float32)
    g = _core.bake_grid(inputs(box), _core.BakeOptions(resolution=8, padding=2))
    assert g.voxel_size == 0.25                  # the longest side (2) over 8 voxels
    assert g.dims == (12, 8, 6)                  # 8, 4, 2 voxels across the box, 2 more on each side
    assert g.origin == (-0.5, -0.5, -0.5)        # centred on the box
    assert g.voxels == 12 * 8 * 6
    g0 = _core.bake_grid(inputs(box), _core.BakeOptions(resolution=8, padding=0))
    assert g0.dims == (8, 4, 2) and g0.origin == (0.0, 0.0, 0.0)
    # the bake itself uses that grid
    stats = _core.bake_self_shadow(inputs(box), _core.BakeOptions(resolution=8, directions=8)).stats
    assert (stats.grid, stats.origin, stats.voxel_size) == (g.dims, g.origin, g.voxel_size)


def test_grid_of_points_in_one_spot_and_of_no_finite_point():
    spot = np.full((5, 3), 2.0, np.float32)
    g = _core.bake_grid(inputs(spot, np.full(5, 0.01, np.float32)), _core.BakeOptions(resolution=4, padding=1))
    # the voxel size comes from the hair's own scale: sqrt(largest area) = 0.1 > 1e-3 x |coordinates|
    assert g.voxel_size == pytest.approx(0.1 / 4, rel=1e-7)
    assert g.dims == (3, 3, 3)                   # one voxel, one of padding around it
    np.testing.assert_allclose(np.asarray(g.origin) + 1.5 * g.voxel_size, 2.0, rtol=1e-12)
    with pytest.raises(ValueError, match="no finite point"):
        _core.bake_grid(inputs(np.full((3, 3), np.nan, np.float32)))


# ---- stage 2: the extinction deposit --------------------------------------------------------

def test_deposit_sums_weights_per_voxel_like_numpy():
    rng = np.random.default_rng(0)
    pts = rng.uniform(-1, 1, (5000, 3)).astype(np.float32)
    w = rng.uniform(0, 1e-3, 5000).astype(np.float32)
    w[::11] = np.nan
    w[5::11] = -1.0                              # non-finite and negative weights count 0
    pts[7::13] = np.nan                          # non-finite points are left out
    g = _core.bake_grid(inputs(pts, w), _core.BakeOptions(resolution=10))
    sigma, occupancy = _core.bake_deposit(g, inputs(pts, w))
    nx, ny, nz = g.dims
    assert sigma.shape == occupancy.shape == (nz, ny, nx)

    ok = np.isfinite(pts).all(1)
    gc = (pts[ok].astype(np.float64) - np.asarray(g.origin)) * (1.0 / g.voxel_size)
    c = np.clip(np.floor(gc), 0, np.array([nx, ny, nz]) - 1)
    ijk = c.astype(int)
    acc = np.zeros((nz, ny, nx))
    wk = w[ok].astype(np.float64)
    np.add.at(acc, (ijk[:, 2], ijk[:, 1], ijk[:, 0]), np.where(np.isfinite(wk) & (wk > 0), wk, 0.0))
    h = g.voxel_size
    expected = np.minimum(1e30, acc * (0.25 * np.pi / (h * h * h))).astype(np.float32)
    assert sigma.tobytes() == expected.tobytes()  # same sums in the same order

    octant = ((gc - c >= 0.5) * np.array([1, 2, 4])).sum(1)
    occ = np.zeros((nz, ny, nx), np.uint8)
    np.bitwise_or.at(occ, (ijk[:, 2], ijk[:, 1], ijk[:, 0]), (1 << octant).astype(np.uint8))
    np.testing.assert_array_equal(occupancy, occ)


# ---- stage 3: the skin voxels ---------------------------------------------------------------

def test_skin_voxels_of_a_sphere():
    tris = icosphere(3, radius=1.0)
    h = 0.1
    g = _core.BakeGrid((26, 26, 26), (-1.3, -1.3, -1.3), h)
    cls = _core.bake_skin(g, tris)
    assert cls.shape == (26, 26, 26) and set(np.unique(cls)) == {0, 1, 2}
    r = np.linalg.norm(canonical_centres(g), axis=-1)
    # the polyhedron lies between its faces' inradius and 1; a voxel touching it has its centre
    # within half a voxel diagonal of it
    t = tris.astype(np.float64)
    normal = np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])
    inradius = np.min(np.abs((normal * t[:, 0]).sum(1)) / np.linalg.norm(normal, axis=1))
    reach = np.sqrt(3) * (0.5 + 1e-4) * h + 1e-9       # (the test is a hair conservative)
    skin = cls == 1
    assert r[skin].min() >= inradius - reach and r[skin].max() <= 1 + reach
    assert (cls[r < inradius - reach] == 2).all()      # the inside is filled
    assert (cls[r > 1 + reach] == 0).all()             # the outside is free
    # conservative: every voxel that a point of a triangle lies in is skin
    u, v = np.meshgrid(np.linspace(0, 1, 9), np.linspace(0, 1, 9))
    keep = u + v <= 1
    bary = np.stack([1 - u[keep] - v[keep], u[keep], v[keep]], 1)
    on_surface = np.einsum("bk,tkc->tbc", bary, t).reshape(-1, 3)
    ijk = np.floor((on_surface - np.asarray(g.origin)) / h).astype(int)
    assert cls[ijk[:, 2], ijk[:, 1], ijk[:, 0]].min() == 1


def test_open_skin_has_no_inside_and_the_bake_counts_the_same_voxels():
    g = _core.BakeGrid((24, 24, 24), (-0.6, -0.6, -0.2), 0.05)
    cls = _core.bake_skin(g, dome())
    assert (cls == 1).sum() > 0 and (cls == 2).sum() == 0      # an open dome encloses nothing
    # the bake's counts are this stage's, on the bake's grid
    rng = np.random.default_rng(1)
    roots = rng.normal(size=(3000, 3))
    roots /= np.linalg.norm(roots, axis=1, keepdims=True)
    pts = (roots[:, None] * np.linspace(1, 1.3, 6)[None, :, None]).reshape(-1, 3)
    skin = icosphere(2)
    args = inputs(pts, np.full(len(pts), 1e-3), skin), _core.BakeOptions(resolution=20, directions=16)
    stats = _core.bake_self_shadow(*args).stats
    cls = _core.bake_skin(_core.bake_grid(*args), skin)
    assert (stats.skin_voxels, stats.inside_voxels) == ((cls == 1).sum(), (cls == 2).sum())
    assert stats.inside_voxels > 0


# ---- stage 4: the active voxels -------------------------------------------------------------

def test_active_voxels_are_the_corners_around_the_points():
    rng = np.random.default_rng(2)
    pts = rng.uniform(0, 1, (300, 3)).astype(np.float32)
    g = _core.bake_grid(inputs(pts), _core.BakeOptions(resolution=12))
    _, occupancy = _core.bake_deposit(g, inputs(pts))
    active = _core.bake_active(g, occupancy)
    nx, ny, nz = g.dims
    i0 = np.floor((pts.astype(np.float64) - np.asarray(g.origin)) / g.voxel_size - 0.5).astype(int)
    corners = (i0[:, None, :] + np.array([[x, y, z] for z in (0, 1) for y in (0, 1) for x in (0, 1)])).reshape(-1, 3)
    inside = ((corners >= 0) & (corners < np.array([nx, ny, nz]))).all(1)
    c = corners[inside]
    expected = np.unique(c[:, 0] + nx * (c[:, 1] + ny * c[:, 2]))
    np.testing.assert_array_equal(active, expected)


# ---- stage 5: the sweep ---------------------------------------------------------------------

def bfloat16(x: np.ndarray) -> np.ndarray:
    """float32 rounded to bfloat16 (nearest, ties to even), as the sweep's codes keep tau."""
    u = np.ascontiguousarray(x, np.float32).view(np.uint32)
    code = (u + np.uint32(0x7FFF) + ((u >> np.uint32(16)) & np.uint32(1))) >> np.uint32(16)
    return (code << np.uint32(16)).astype(np.uint32).view(np.float32)


def reference_sweep(sigma, blocked, h, d):
    """The sweep written out in numpy, plane by plane, in the kernel's float32 order: per voxel
    (canonical [z, y, x]) the reported tau (bfloat16) and whether B_up < 0.5."""
    a = int(np.argmax(np.abs(d)))
    b, c = [i for i in range(3) if i != a]
    order = (a, c, b)                           # [plane, slow transverse, fast transverse]
    sig = sigma.transpose(2, 1, 0).transpose(order)
    blk = blocked.transpose(2, 1, 0).transpose(order)
    n2, n1, n0 = sig.shape
    da = abs(d[a])
    ob, oc = d[b] / da, d[c] / da
    fb, fc = int(np.floor(ob)), int(np.floor(oc))
    fx, fy = ob - fb, oc - fc
    if fb >= 1:
        fb, fx = 0, 1.0
    if fc >= 1:
        fc, fy = 0, 1.0
    w00, w10 = np.float32((1 - fx) * (1 - fy)), np.float32(fx * (1 - fy))
    w01, w11 = np.float32((1 - fx) * fy), np.float32(fx * fy)
    lf = np.float32(h / da)
    half = np.float32(0.5) * lf
    pT = np.zeros((n1 + 2, n0 + 2), np.float32)
    pB = np.zeros_like(pT)
    rt = np.zeros(sig.shape, np.float32)
    rb = np.zeros(sig.shape, np.float32)
    for k in (range(n2 - 1, -1, -1) if d[a] > 0 else range(n2)):
        def up(p):
            r0 = p[1 + fc:1 + fc + n1]
            r1 = p[2 + fc:2 + fc + n1]
            return (w00 * r0[:, 1 + fb:1 + fb + n0] + w10 * r0[:, 2 + fb:2 + fb + n0]
                    + w01 * r1[:, 1 + fb:1 + fb + n0] + w11 * r1[:, 2 + fb:2 + fb + n0])
        upT, upB = up(pT), up(pB)
        cT, cB = np.zeros_like(pT), np.zeros_like(pB)
        cT[1:-1, 1:-1] = sig[k] * lf + upT
        cB[1:-1, 1:-1] = np.maximum(blk[k], upB)
        rt[k] = np.minimum(half * sig[k] + upT, np.float32(1e37))
        rb[k] = upB
        pT, pB = cT, cB
    back = np.argsort(order)
    tau = rt.transpose(back).transpose(2, 1, 0)
    return bfloat16(tau), rb.transpose(back).transpose(2, 1, 0) < 0.5


def test_sweep_of_uniform_extinction_is_the_path_length_to_the_exit():
    nx, ny, nz, h, s = 8, 6, 10, 0.25, 0.5
    g = _core.BakeGrid((nx, ny, nz), (0, 0, 0), h)
    sigma = np.full((nz, ny, nx), s, np.float32)
    blocked = np.zeros_like(sigma)
    blocked[2] = 1.0                                       # a wall of skin across the plane z = 2
    every = np.arange(g.voxels)
    tilt = np.array([1.0, 0.0, 2.0]) / np.sqrt(5.0)        # dx/dz = 1/2
    tau, escapes = _core.bake_sweep(g, sigma, blocked, every, np.array([[0.0, 0.0, 1.0], tilt]))
    z = every // (nx * ny)
    x = every % nx
    up = nz - 1 - z + 0.5                                   # planes to the top face, own voxel half
    np.testing.assert_array_equal(tau[:, 0], s * h * up)   # exact: sums of 1/8 in float32
    np.testing.assert_array_equal(escapes[:, 0], z >= 2)   # the wall's own voxels ignore their skin
    # tilted: where every voxel the scheme reads upstream is in the grid (x to x + planes), so that
    # the ray leaves through the top face, tau = sigma x slant path (to bfloat16 precision)
    top = x + (nz - 1 - z) <= nx - 1
    np.testing.assert_allclose(tau[top, 1], (s * h * up / (2 / np.sqrt(5)))[top], rtol=2 ** -8)
    assert top.sum() > 50


def test_sweep_matches_the_recurrence_written_in_numpy():
    rng = np.random.default_rng(3)
    nx, ny, nz, h = 7, 5, 6, 0.2
    g = _core.BakeGrid((nx, ny, nz), (-1, 2, 0.5), h)
    sigma = rng.exponential(2.0, (nz, ny, nx)).astype(np.float32)
    blocked = (rng.uniform(size=(nz, ny, nx)) < 0.15).astype(np.float32)
    dirs = np.concatenate([_core.bake_directions(24), [[1, 0, 0], [0, -1, 0], [0, 0, -1], [0.6, 0.8, 0]]])
    active = np.sort(rng.choice(g.voxels, 60, replace=False))
    tau, escapes = _core.bake_sweep(g, sigma, blocked, active, dirs)
    assert tau.shape == escapes.shape == (60, len(dirs)) and escapes.dtype == bool
    for j, d in enumerate(dirs):
        ref_tau, ref_escape = reference_sweep(sigma, blocked, h, d)
        assert tau[:, j].tobytes() == ref_tau.reshape(-1)[active].tobytes(), j
        np.testing.assert_array_equal(escapes[:, j], ref_escape.reshape(-1)[active])


# ---- stage 6: the estimator -----------------------------------------------------------------

def reference_estimate(tau, ok, dirs):
    """The soft-minimum escape normal of bake.hpp in float64 numpy, for one voxel."""
    k = len(dirs)
    if not ok.any():
        return dirs[np.argmin(tau)], -1.0
    tmin = tau[ok].min()
    w = np.where(ok, np.exp(-(tau - tmin) / (0.2 + 0.5 * tmin)), 0.0)
    spacing = np.sqrt(4 * np.pi / k)
    cn = np.cos(min(np.pi / 3, 2 * spacing))
    cos = dirs @ dirs.T
    np.fill_diagonal(cos, -2)
    score = w + np.where(cos > cn, (cos - cn) / (1 - cn), 0) @ w
    c = dirs[np.argmax(np.where(ok, score, -np.inf))]
    for _ in range(2):
        wc = np.where(dirs @ c >= np.cos(np.pi / 2), w, 0)
        s = wc @ dirs
        if not (wc.sum() > 0 and np.linalg.norm(s) > 1e-6 * wc.sum()):
            break
        t = s / np.linalg.norm(s)
        if not ok[np.argsort(-(dirs @ t))[:3]].all():
            break
        moved = np.abs(t - c).sum()
        c = t
        if moved < 1e-3:
            break
    near = np.clip(dirs @ c - np.cos(min(np.pi, 1.5 * spacing)), 0, None) * ok
    depth = (near * tau).sum() / near.sum() if near.sum() > 0 else tmin
    return c, max(tmin, depth)


def test_estimator_without_escape_and_with_one_escape():
    k = 48
    dirs = _core.bake_directions(k).astype(np.float32)
    tau = bfloat16(np.random.default_rng(4).uniform(0.5, 3, (3, k)).astype(np.float32))
    escapes = np.zeros((3, k), bool)
    escapes[1, 17] = True                                 # voxel 1: one direction escapes
    escapes[2, :] = True                                  # voxel 2: all do
    normals, depth = _core.bake_estimate(tau, escapes)
    # nothing escapes: depth -1 and the least-tau direction, the enclosed points' fallback
    assert depth[0] == -1 and normals[0].tobytes() == dirs[np.argmin(tau[0])].tobytes()
    # one escape: its direction and its tau
    assert normals[1].tobytes() == dirs[17].tobytes()
    np.testing.assert_allclose(depth[1], tau[1, 17], rtol=1e-6)
    assert depth[2] >= tau[2].min()


def test_estimator_matches_the_soft_minimum_in_numpy():
    """Smooth optical-depth fields over the sphere (a minimum towards m, some with the half-space
    below a plane blocked) against reference_estimate. The kernel's float32 arithmetic and its
    exp approximation (1e-4 relative) move the normal by a small fraction of a degree."""
    rng = np.random.default_rng(5)
    k = 64
    dirs32 = _core.bake_directions(k).astype(np.float32)
    dirs = dirs32.astype(np.float64)
    fields, oks = [], []
    for i in range(40):
        m = rng.normal(size=3)
        m /= np.linalg.norm(m)
        tau = 0.3 + rng.uniform(0.5, 4) * (1 - dirs @ m) + 0.05 * rng.uniform(size=k)
        ok = np.ones(k, bool)
        if i % 2:
            u = rng.normal(size=3)
            ok = dirs @ (u / np.linalg.norm(u)) > -0.3
        fields.append(bfloat16(tau.astype(np.float32)))
        oks.append(ok)
    normals, depth = _core.bake_estimate(np.array(fields), np.array(oks))
    for i, (tau, ok) in enumerate(zip(fields, oks)):
        c, dep = reference_estimate(tau.astype(np.float64), ok, dirs)
        angle = np.degrees(np.arccos(np.clip(normals[i] @ c, -1, 1)))
        assert angle < 0.2, (i, angle)
        assert depth[i] == pytest.approx(dep, rel=1e-4), i


# ---- stage 7: the interpolation to the points -----------------------------------------------

def unit_rows(v):
    return (v / np.linalg.norm(v, axis=-1, keepdims=True)).astype(np.float32)


def interpolation_scene(rng, nx=6, ny=5, nz=4):
    g = _core.BakeGrid((nx, ny, nz), (0, 0, 0), 0.25)
    normals = unit_rows(np.array([0.2, -0.1, 1.0]) + 0.3 * rng.normal(size=(nz, ny, nx, 3)))
    depth = rng.uniform(0, 5, (nz, ny, nx)).astype(np.float32)
    return g, normals, depth, np.zeros((nz, ny, nx), np.uint8)


def test_interpolation_is_exact_at_voxel_centres():
    g, vn, vd, cls = interpolation_scene(np.random.default_rng(6))
    centres = canonical_centres(g).reshape(-1, 3).astype(np.float32)
    normals, depth, counts = _core.bake_interpolate(g, vn, vd, cls, centres, 9.0)
    assert depth.tobytes() == vd.reshape(-1).tobytes()
    np.testing.assert_allclose(normals, vn.reshape(-1, 3), atol=1e-7)
    assert (counts.enclosed, counts.fallback, counts.skin, counts.invalid) == (0, 0, 0, 0)


def test_interpolation_between_centres_is_trilinear():
    rng = np.random.default_rng(7)
    g, vn, vd, cls = interpolation_scene(rng)
    nx, ny, nz = g.dims
    h = g.voxel_size
    # points whose 8 surrounding centres are all in the grid, and the NaN point
    pts = (0.5 + rng.uniform(0, 1, (500, 3)) * (np.array([nx, ny, nz]) - 1)) * h
    pts = np.concatenate([pts, [[np.nan, 0, 0]]]).astype(np.float32)
    normals, depth, counts = _core.bake_interpolate(g, vn, vd, cls, pts, 9.0)
    gc = pts[:-1].astype(np.float64) / h - 0.5
    i0 = np.floor(gc).astype(int)
    f = gc - i0
    sum_n, sum_d = np.zeros((500, 3)), np.zeros(500)
    for cx in (0, 1):
        for cy in (0, 1):
            for cz in (0, 1):
                w = np.prod(np.where([cx, cy, cz], f, 1 - f), axis=1)
                x, y, z = i0[:, 0] + cx, i0[:, 1] + cy, i0[:, 2] + cz
                sum_n += w[:, None] * vn[z, y, x]
                sum_d += w * vd[z, y, x]
    np.testing.assert_allclose(depth[:-1], sum_d, rtol=1e-6)
    np.testing.assert_allclose(normals[:-1], sum_n / np.linalg.norm(sum_n, axis=1, keepdims=True), atol=1e-6)
    assert normals[-1].tolist() == [0, 0, 1] and depth[-1] == 0 and counts.invalid == 1


def test_interpolation_of_enclosed_rooted_and_disagreeing_points():
    g, vn, vd, cls = interpolation_scene(np.random.default_rng(8))
    h = g.voxel_size
    centre = canonical_centres(g)
    # enclosed: no corner escapes; the own voxel's (least tau) normal and the grid's max depth
    normals, depth, counts = _core.bake_interpolate(g, vn, np.full_like(vd, -1), np.full_like(cls, 2),
                                                     centre[1:3, 1:3, 1:3].reshape(-1, 3).astype(np.float32), 7.5)
    assert counts.enclosed == 8 and (depth == 7.5).all()
    assert normals.tobytes() == vn[1:3, 1:3, 1:3].reshape(-1, 3).tobytes()
    # a root: its own voxel is skin (escaping), its neighbours free; the skin corner weighs half
    cls_root = cls.copy()
    cls_root[1, 1, 1] = 1
    p = (centre[1, 1, 1] + [0.25 * h, 0, 0]).astype(np.float32)
    normals, depth, counts = _core.bake_interpolate(g, vn, vd, cls_root, p[None], 7.5)
    w_own, w_next = 0.75 * 0.5, 0.25
    expected = (w_own * np.float64(np.float32(-4) - (np.float32(-4) - vd[1, 1, 1])) + w_next * vd[1, 1, 2])
    np.testing.assert_allclose(depth[0], expected / (w_own + w_next), rtol=1e-6)
    assert counts.skin == 1
    # opposite normals a quarter of the way: the mean is too short, the nearer corner's is taken
    vn_split = vn.copy()
    vn_split[1, 1, 1], vn_split[1, 1, 2] = [1, 0, 0], [-1, 0, 0]
    normals, depth, counts = _core.bake_interpolate(g, vn_split, vd, cls, p[None], 7.5)
    assert counts.fallback == 1 and normals[0].tolist() == [1, 0, 0]


# ---- all stages chained ---------------------------------------------------------------------

def test_stages_chained_give_the_bake_bit_for_bit():
    rng = np.random.default_rng(9)
    roots = rng.normal(size=(4000, 3))
    roots /= np.linalg.norm(roots, axis=1, keepdims=True)
    pts = (roots[:, None] * np.linspace(1, 1.4, 8)[None, :, None]).reshape(-1, 3).astype(np.float32)
    pts[::97] = np.nan
    skin = icosphere(2)
    ins = inputs(pts, rng.uniform(0, 2e-3, len(pts)), skin)
    options = _core.BakeOptions(resolution=24, directions=32)
    whole = _core.bake_self_shadow(ins, options)

    g = _core.bake_grid(ins, options)
    sigma, occupancy = _core.bake_deposit(g, ins)
    cls = _core.bake_skin(g, skin)
    active = _core.bake_active(g, occupancy)
    tau, escapes = _core.bake_sweep(g, sigma, (cls != 0).astype(np.float32), active, _core.bake_directions(32))
    normal, depth = _core.bake_estimate(tau, escapes)
    # the voxel records: the active voxels' estimates, the others read as inside without escape
    nx, ny, nz = g.dims
    vn = np.tile(np.float32([0, 0, 1]), (g.voxels, 1))
    vd = np.full(g.voxels, -1, np.float32)
    vc = np.full(g.voxels, 2, np.uint8)
    vn[active], vd[active], vc[active] = normal, depth, cls.reshape(-1)[active]
    # the enclosed depth: the largest escape depth as the records store it (skin: -4 - depth)
    stored = np.where(vc[active] == 0, depth, np.float32(-4) - (np.float32(-4) - depth))
    max_depth = float(np.max(np.where(depth >= 0, stored, 0)))
    normals, point_depth, counts = _core.bake_interpolate(g, vn.reshape(nz, ny, nx, 3), vd.reshape(nz, ny, nx),
                                                          vc.reshape(nz, ny, nx), pts, max_depth)
    s = whole.stats
    assert (s.grid, s.origin, s.voxel_size, s.active_voxels) == (g.dims, g.origin, g.voxel_size, len(active))
    assert s.max_depth == max_depth
    assert (s.enclosed_points, s.fallback_points, s.skin_points, s.invalid_points) == (
        counts.enclosed, counts.fallback, counts.skin, counts.invalid)
    assert normals.tobytes() == whole.normals.tobytes() and point_depth.tobytes() == whole.depth.tobytes()


# ---- the bindings refuse mis-shaped input ---------------------------------------------------

def test_stage_bindings_name_the_argument_and_the_shape_they_need():
    g = _core.BakeGrid((4, 3, 2), (0, 0, 0), 1.0)
    good = np.zeros((2, 3, 4), np.float32)
    dirs = _core.bake_directions(4)
    with pytest.raises(ValueError, match=r"bake_sweep: sigma must be float32 of shape \(2, 3, 4\), got \(4, 3, 2\)"):
        _core.bake_sweep(g, np.zeros((4, 3, 2), np.float32), good, np.arange(3), dirs)
    with pytest.raises(ValueError, match=r"bake_sweep: directions must be float64 of shape \(N, 3\), got \(4, 2\)"):
        _core.bake_sweep(g, good, good, np.arange(3), dirs[:, :2].copy())
    with pytest.raises(ValueError, match="unit vectors"):
        _core.bake_sweep(g, good, good, np.arange(3), 2 * dirs)
    with pytest.raises(ValueError, match="outside the grid"):
        _core.bake_sweep(g, good, good, np.array([24]), dirs)
    with pytest.raises(ValueError, match=r"bake_estimate: escapes must be bool, like tau, of shape \(3, 4\)"):
        _core.bake_estimate(np.ones((3, 4), np.float32), np.ones((3, 5), bool))
    with pytest.raises(ValueError, match=r"voxel_normals must be float32 of shape \(2, 3, 4, 3\), got \(2, 3, 4\)"):
        _core.bake_interpolate(g, good, good, good.astype(np.uint8), np.zeros((1, 3), np.float32), 1.0)
    with pytest.raises(ValueError, match=r"bake_active: occupancy must be uint8"):
        _core.bake_active(g, np.zeros(24, np.uint8))
    with pytest.raises(ValueError, match="voxel_size"):
        _core.BakeGrid((4, 3, 2), (0, 0, 0), 0.0)
