"""The bake's ground truth: optical depth ray-marched through the hair's actual strands.

Hair material: every curve sampled along its actual cubic (``_core.evaluate``, the renderer's curve
evaluation) at steps of at most half a reference voxel, each sample carrying width x arc length (what
``point_weights`` gives a control point), deposited trilinearly into a grid ``res`` voxels on the longest
axis and smoothed by a [1 2 1]/4 binomial per axis; extinction sigma = pi/4 * area / volume, as in the
bake's kernel. From each sampled control point, rays along ``n_dirs`` directions (a Fibonacci sphere) are
marched at half a voxel per step to the hair's hull (an ellipsoid around all hair) or the grid's edge; a
ray that meets the skin (the stage's ellipsoid mesh, intersected analytically) does not escape.
Reference normal: the argmin direction; reference depth: that least optical depth. Towards the light
directions the march ignores the skin (hair-only optical depth) and the skin hit is recorded beside it.

Minutes at the benchmark's sizes, so the benchmark runs it in its own process and caches the result:

    python -m bench.ground_truth STAGE OUT.npz SAMPLES [RES [DIRECTIONS]]     (cwd: tools/, or on PYTHONPATH)

``build_bake_reference`` writes OUT.npz (sample_index, sample_pos, dirs, tau, light_dirs, light_tau,
light_blocked, skin_centre, skin_radii, has_skin, info) and OUT.npz.json (the info). The march forks two
workers. The metrics that compare a bake with it are in ``bench.metrics``.
"""
from __future__ import annotations

import json
import os
import sys
import time
from pathlib import Path

import numpy as np

VERSION = 2  # bump when the reference's content changes: cached references are rebuilt
RESOLUTION = 512
DIRECTIONS = 1024
LIGHTS = {"key light": None, "top (+Y)": (0.0, 1.0, 0.0), "side (+X)": (1.0, 0.0, 0.0),
          "front (+Z)": (0.0, 0.0, 1.0), "below (-Y)": (0.0, -1.0, 0.0)}
PAD = 4  # voxels of empty grid around the hair
_SIGMA = None  # the extinction grid, shared with forked march workers


def fib_sphere(n: int) -> np.ndarray:
    """n directions spread evenly over the sphere (a Fibonacci lattice), (n, 3)."""
    i = np.arange(n) + 0.5
    z = 1.0 - 2.0 * i / n
    phi = i * np.pi * (3.0 - np.sqrt(5.0))
    r = np.sqrt(np.maximum(0.0, 1.0 - z * z))
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=1)


def ellipsoid_hits(o, d, centre, radii, k=1.0):
    """Roots t1 <= t2 of |(o + t d - centre) / radii| = k; NaN where the ray misses."""
    q0 = (o - centre) / radii
    qd = d / radii
    a = np.einsum("ij,ij->i", qd, qd)
    b = 2.0 * np.einsum("ij,ij->i", q0, qd)
    c = np.einsum("ij,ij->i", q0, q0) - k * k
    disc = b * b - 4.0 * a * c
    sq = np.sqrt(np.where(disc >= 0, disc, np.nan))
    return (-b - sq) / (2.0 * a), (-b + sq) / (2.0 * a)


def skin_blocks(o, d, skin, eps):
    """Whether each ray leaves through the skin ellipsoid (a hit at t > eps)."""
    if skin is None:
        return np.zeros(len(o), bool)
    t1, t2 = ellipsoid_hits(o, d, skin[0], skin[1])
    with np.errstate(invalid="ignore"):
        return (t1 > eps) | (t2 > eps)


def _march_worker(job):
    """Optical depth along rays (already in voxel units, sorted by length, longest first)."""
    pos, step, nsteps, dims = job
    nx, ny, _ = dims
    sigma = _SIGMA
    tau = np.zeros(len(pos), np.float32)
    px, py, pz = (np.ascontiguousarray(pos[:, k]) for k in range(3))
    sx, sy, sz = (np.ascontiguousarray(step[:, k]) for k in range(3))
    neg = -nsteps
    ix = np.empty(len(pos), np.int64)
    iy = np.empty(len(pos), np.int64)
    for j in range(int(nsteps.max()) if len(nsteps) else 0):
        n = int(np.searchsorted(neg, -j, side="left"))  # rays with nsteps > j: a prefix
        ixn, iyn = ix[:n], iy[:n]
        np.multiply(pz[:n].astype(np.int64), ny, out=iyn)
        iyn += py[:n].astype(np.int64)
        np.multiply(iyn, nx, out=ixn)
        ixn += px[:n].astype(np.int64)
        tau[:n] += sigma[ixn]
        px[:n] += sx[:n]
        py[:n] += sy[:n]
        pz[:n] += sz[:n]
    return tau


def march(o, d, t_end, origin, h, dims, ds):
    """Midpoint sums of the (nearest-voxel) extinction at steps ds from o along d for t in [0, t_end]."""
    import multiprocessing as mp
    nsteps = np.maximum(np.floor(t_end / ds), 0).astype(np.int64)
    order = np.argsort(-nsteps, kind="stable")
    pos = (((o - origin) / h) + d * (0.5 * ds / h))[order].astype(np.float32)
    step = (d * (ds / h))[order].astype(np.float32)
    ns = nsteps[order]
    jobs = [(pos[k::2], step[k::2], ns[k::2], dims) for k in range(2)]
    with mp.get_context("fork").Pool(2) as pool:
        parts = pool.map(_march_worker, jobs)
    tau = np.empty(len(o), np.float32)
    sorted_tau = np.empty(len(o), np.float32)
    sorted_tau[0::2], sorted_tau[1::2] = parts
    tau[order] = sorted_tau * np.float32(ds)
    return tau


def _world_points(hair) -> list[np.ndarray]:
    out = []
    for h in hair:
        A = h.to_world
        out.append((h.points.astype(np.float64) @ A[:3, :3] + A[3, :3]) if not np.array_equal(A, np.eye(4))
                   else h.points.astype(np.float64))
    return out


def _curve_samples(h, wp, h0: float):
    """One prim's material samples along its actual curves: (positions, width x arc length) chunks."""
    from hairusd import _core
    ty, bs, wr = h.codes
    counts = h.counts.astype(np.int64)
    segs = _core.segment_counts(h.counts, ty, bs, wr).astype(np.int64)
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    d = np.linalg.norm(np.diff(wp, axis=0), axis=1)
    d[(starts[1:] - 1)[starts[1:] - 1 < len(d)]] = 0.0  # no segment between two curves
    d = np.where(np.isfinite(d), d, 0.0)
    cmax = np.maximum.reduceat(np.concatenate([d, [0.0]]), np.minimum(starts, len(d)))
    m = np.clip(np.ceil(1.5 * cmax / h0), 1, 256).astype(np.int64)  # samples per span
    scale = abs(np.linalg.det(h.to_world[:3, :3])) ** (1.0 / 3.0)
    if h.widths is None:
        raise SystemExit("reference: hair without widths is not supported")
    n_curves = len(counts)
    for c0 in range(0, n_curves, 20000):
        c1 = min(n_curves, c0 + 20000)
        per = segs[c0:c1] * m[c0:c1]
        total = int(per.sum())
        if total == 0:
            continue
        curve = np.repeat(np.arange(c0, c1, dtype=np.int32), per)
        local = np.arange(total) - np.repeat(np.cumsum(per) - per, per)
        mm = np.repeat(m[c0:c1], per)
        u = ((local + 0.5) / mm).astype(np.float32)
        P, dP = _core.evaluate(h.points, 3, h.counts, ty, bs, wr, curve, u, True)
        P = np.asarray(P, np.float64).reshape(-1, 3)
        dP = np.asarray(dP, np.float64).reshape(-1, 3)
        if not np.array_equal(h.to_world, np.eye(4)):
            P = P @ h.to_world[:3, :3] + h.to_world[3, :3]
            dP = dP @ h.to_world[:3, :3]
        W, _ = _core.evaluate(np.ascontiguousarray(h.widths.values.reshape(-1), np.float32),
                              h.widths.interp_code, h.counts, ty, bs, wr, curve, u)
        W = np.maximum(np.asarray(W, np.float64).reshape(-1), 0.0) * scale
        mat = W * np.linalg.norm(dP, axis=1) / mm
        ok = np.isfinite(P).all(axis=1) & np.isfinite(mat)
        yield P[ok].astype(np.float32), mat[ok].astype(np.float32)


def _extinction_grid(P, mat, lo, hi, res: int):
    """Trilinear deposit of the material, [1 2 1]/4 smoothing per axis, sigma = pi/4 area / volume:
    (flat sigma grid, origin, voxel size, dims)."""
    lo = np.minimum(lo, P.min(axis=0))
    hi = np.maximum(hi, P.max(axis=0))
    h_ref = float((hi - lo).max()) / res
    origin = lo - PAD * h_ref
    dims = (np.ceil((hi - lo) / h_ref).astype(int) + 2 * PAD)
    nx, ny, nz = (int(v) for v in dims)
    nvox = nx * ny * nz
    grid = np.zeros(nvox, np.float64)
    chunk = 4_000_000
    for s0 in range(0, len(P), chunk):
        g = (P[s0:s0 + chunk].astype(np.float64) - origin) / h_ref - 0.5
        i0 = np.floor(g).astype(np.int64)
        f = g - i0
        wm = mat[s0:s0 + chunk]
        idx, wts = [], []
        for cx in (0, 1):
            for cy in (0, 1):
                for cz in (0, 1):
                    wts.append(wm * (f[:, 0] if cx else 1 - f[:, 0]) * (f[:, 1] if cy else 1 - f[:, 1])
                               * (f[:, 2] if cz else 1 - f[:, 2]))
                    idx.append(((i0[:, 2] + cz) * ny + (i0[:, 1] + cy)) * nx + (i0[:, 0] + cx))
        grid += np.bincount(np.concatenate(idx), weights=np.concatenate(wts), minlength=nvox)
        del idx, wts
    g3 = grid.reshape(nz, ny, nx).astype(np.float32)
    del grid
    for axis in range(3):
        a = g3
        smooth = a * np.float32(0.5)
        sl = [slice(None)] * 3
        sl2 = [slice(None)] * 3
        sl[axis], sl2[axis] = slice(1, None), slice(None, -1)
        smooth[tuple(sl)] += np.float32(0.25) * a[tuple(sl2)]
        smooth[tuple(sl2)] += np.float32(0.25) * a[tuple(sl)]
        g3 = smooth
        del a
    g3 *= np.float32(np.pi / 4.0 / h_ref ** 3)
    return g3.reshape(-1), origin, h_ref, dims, lo, hi


def _skin_ellipsoid(meshes):
    """(centre, radii) of the stage's skin, which must be one ellipsoid (the furball's); None without meshes."""
    if not meshes:
        return None
    mp_ = np.concatenate([m.points.astype(np.float64) @ m.to_world[:3, :3] + m.to_world[3, :3] for m in meshes])
    c = 0.5 * (mp_.min(axis=0) + mp_.max(axis=0))
    r = 0.5 * (mp_.max(axis=0) - mp_.min(axis=0))
    q = np.linalg.norm((mp_ - c) / r, axis=1)
    if np.abs(q - 1.0).max() > 2e-3:
        raise SystemExit("reference: the stage's skin is not one ellipsoid (use a furball benchmark stage)")
    return c, r


def _light_directions(lights):
    """LIGHTS' directions (towards the light), the key light's from the stage's first distant light."""
    key = next((li for li in lights if li.kind == "distant"), None)
    names, dirs = [], []
    for name, v in LIGHTS.items():
        if v is None:
            if key is None:
                continue
            v = key.to_world[2, :3] / np.linalg.norm(key.to_world[2, :3])
        names.append(name)
        dirs.append(np.asarray(v, np.float64) / np.linalg.norm(v))
    return names, np.array(dirs)


def build_bake_reference(stage: str, out: str, samples: int, res: int = RESOLUTION, n_dirs: int = DIRECTIONS,
                         seed: int = 7) -> dict:
    """March the stage's ground truth from ``samples`` random control points; writes ``out`` (.npz) and
    ``out.json``, returns the info (grid, timings, lights)."""
    import hairusd  # noqa: F401
    from hairusd.errors import Diagnostics
    from hairusd.scene.pipeline import build_scene
    global _SIGMA
    t0 = time.perf_counter()
    scene = build_scene(stage, diagnostics=Diagnostics(echo=False))
    hair = [h for h in scene.hair_prims() if h.instance is None and h.prototype_key == h.path]
    world_pts = _world_points(hair)
    ctrl = np.concatenate(world_pts)
    finite = np.isfinite(ctrl).all(axis=1)
    lo0, hi0 = ctrl[finite].min(axis=0), ctrl[finite].max(axis=0)
    h0 = float((hi0 - lo0).max()) / res
    # 1. the hair material along the actual curves; 2. the grid
    sp, sm = [], []
    for h, wp in zip(hair, world_pts):
        for p, m in _curve_samples(h, wp, h0):
            sp.append(p)
            sm.append(m)
    P = np.concatenate(sp)
    mat = np.concatenate(sm).astype(np.float64)
    material_area = float(mat.sum())
    _SIGMA, origin, h_ref, dims, lo, hi = _extinction_grid(P, mat, lo0, hi0, res)
    del P
    nx, ny, nz = (int(v) for v in dims)
    t_grid = time.perf_counter() - t0
    # 3. the skin, and the hull every ray ends on: an ellipsoid around all hair (skin-shaped where there is skin)
    skin = _skin_ellipsoid(scene.meshes())
    hc, hr = (skin if skin is not None else (0.5 * (lo + hi), 0.5 * (hi - lo) + h_ref))
    kq = np.linalg.norm((ctrl[finite] - hc) / hr, axis=1).max()
    k_hull = float(kq + (PAD + 2) * h_ref / hr.min())
    box_lo = origin + 1.01 * h_ref
    box_hi = origin + (dims - 1.01) * h_ref

    def t_end_of(o, d):
        with np.errstate(divide="ignore", invalid="ignore"):
            inv = 1.0 / np.where(d == 0, 1e-30, d)
            ta, tb = (box_lo - o) * inv, (box_hi - o) * inv
            t_box = np.maximum(ta, tb).min(axis=1)  # the ray starts inside the box
            _, t2 = ellipsoid_hits(o, d, hc, hr, k_hull)
        return np.maximum(0.0, np.fmin(t_box, np.where(np.isfinite(t2), t2, np.inf)))

    # 4. the sampled control points and their rays
    rng = np.random.default_rng(seed)
    cand = np.flatnonzero(finite)
    pick = np.sort(rng.choice(cand, size=min(samples, len(cand)), replace=False))
    X = ctrl[pick]
    S = len(X)
    dirs = fib_sphere(n_dirs)
    o = np.repeat(X, n_dirs, axis=0)
    d = np.tile(dirs, (S, 1))
    eps = 1e-4 * float(skin[1].mean()) if skin is not None else 0.0
    free = ~skin_blocks(o, d, skin, eps)
    ds = 0.5 * h_ref
    t1 = time.perf_counter()
    tau = np.full(S * n_dirs, np.inf, np.float32)
    tau[free] = march(o[free], d[free], t_end_of(o[free], d[free]), origin, h_ref, (nx, ny, nz), ds)
    tau = tau.reshape(S, n_dirs)
    # 5. towards the lights: hair-only optical depth, the skin hit beside it
    names, light_dirs = _light_directions(scene.lights())
    L = len(light_dirs)
    lo_ = np.repeat(X, L, axis=0)
    ld = np.tile(light_dirs, (S, 1))
    light_tau = march(lo_, ld, t_end_of(lo_, ld), origin, h_ref, (nx, ny, nz), ds).reshape(S, L)
    light_blocked = skin_blocks(lo_, ld, skin, eps).reshape(S, L)
    t_march = time.perf_counter() - t1
    info = {"version": VERSION, "stage": str(stage), "resolution": res, "grid": [nx, ny, nz],
            "voxel_size": h_ref, "step": ds, "directions": n_dirs, "samples": S, "rays": int(free.sum()) + S * L,
            "curve_samples": int(sum(len(a) for a in sm)), "material_area": material_area,
            "skin": None if skin is None else {"centre": skin[0].tolist(), "radii": skin[1].tolist()},
            "hull_k": k_hull, "grid_s": t_grid, "march_s": t_march, "total_s": time.perf_counter() - t0,
            "lights": names}
    tmp = out + f".tmp{os.getpid()}.npz"
    np.savez_compressed(tmp, sample_index=pick.astype(np.int64), sample_pos=X, dirs=dirs, tau=tau,
                        light_dirs=light_dirs, light_tau=light_tau, light_blocked=light_blocked,
                        skin_centre=np.zeros(3) if skin is None else skin[0],
                        skin_radii=np.zeros(3) if skin is None else skin[1], has_skin=skin is not None,
                        info=json.dumps(info))
    Path(out + ".json").write_text(json.dumps(info, indent=1) + "\n")
    os.replace(tmp, out)
    return info


def main(argv: list[str]) -> int:
    if len(argv) not in (3, 4, 5):
        print("usage: python -m bench.ground_truth STAGE OUT.npz SAMPLES [RES [DIRECTIONS]]", file=sys.stderr)
        return 2
    extra = {"n_dirs": int(argv[4])} if len(argv) > 4 else {}
    res = int(argv[3]) if len(argv) > 3 else RESOLUTION
    print(json.dumps(build_bake_reference(argv[0], argv[1], int(argv[2]), res, **extra)))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
