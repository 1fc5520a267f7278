"""The benchmark's error measures: a bake against the ray-marched ground truth (bench.ground_truth), and
an image against a reference image (MAE, FLIP, light and alpha ratios)."""
from __future__ import annotations

import json

import numpy as np

from bench.ground_truth import skin_blocks

CONE_REL, CONE_ABS = 0.05, 0.005  # the escape cone: directions within 5% (+0.005) of the least optical depth


def _argmin_finite(tau):
    return np.argmin(np.where(np.isfinite(tau), tau, np.inf), axis=1)


def _angle_deg(a, b):
    return np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", a, b), -1, 1)))


def cone_centroid(tau, dirs):
    """Per row of tau (S, D; inf = blocked): the normalised mean of the directions whose optical depth is
    within CONE_REL (+ CONE_ABS) of the least -- a well-conditioned escape normal where the minimum is
    flat (in a slab tau grows as 1/cos: 5% at 18 degrees, so the bare argmin wanders on noise)."""
    t_min = np.min(np.where(np.isfinite(tau), tau, np.inf), axis=1, keepdims=True)
    w = (tau <= t_min * (1 + CONE_REL) + CONE_ABS).astype(np.float64)
    n = w @ dirs
    norm = np.linalg.norm(n, axis=1, keepdims=True)
    best = dirs[_argmin_finite(tau)]
    return np.where(norm > 1e-6, n / np.maximum(norm, 1e-12), best)


def reference_floor(fine_path: str, coarse_path: str) -> dict:
    """How much two references of the same points (e.g. 512 and 256 voxels) disagree: the floor under which
    the bake's errors cannot be told apart from the reference's own."""
    a, b = np.load(fine_path), np.load(coarse_path)
    if not np.array_equal(a["sample_index"], b["sample_index"]):
        raise ValueError("reference_floor: the references sample different points")
    ta, tb, d = a["tau"].astype(np.float64), b["tau"].astype(np.float64), a["dirs"]
    ok = np.isfinite(ta).any(1) & np.isfinite(tb).any(1)
    ia, ib = _argmin_finite(ta), _argmin_finite(tb)
    ang = _angle_deg(d[ia], d[ib])[ok]
    ang_c = _angle_deg(cone_centroid(ta, d), cone_centroid(tb, d))[ok]
    r = np.arange(len(ia))
    ma, mb = ta[r, ia], tb[r, ib]
    regret = (ta[r, ib] / np.maximum(ma, 1e-12) - 1)[ok & np.isfinite(ta[r, ib])]
    rel = (np.abs(mb - ma) / np.maximum(ma, 1e-12))[ok]
    fin = np.isfinite(ta) & np.isfinite(tb)
    per_dir = np.abs(ta[fin] - tb[fin]) / np.maximum(ta[fin], 1e-12)
    return {"normal_deg_median": float(np.median(ang)), "normal_deg_p90": float(np.percentile(ang, 90)),
            "normal_cone_deg_median": float(np.median(ang_c)), "normal_cone_deg_p90": float(np.percentile(ang_c, 90)),
            "regret_median": float(np.median(regret)), "depth_rel_median": float(np.median(rel)),
            "depth_rel_p90": float(np.percentile(rel, 90)), "depth_bias_median": float(np.median((mb - ma)[ok])),
            "per_direction_rel_median": float(np.median(per_dir))}


def transmittance_stats(T_m, T_h, T_s) -> dict:
    """Model T_m against the hair-only truth T_h and the truth with skin T_s (0 where skin blocks)."""
    def corr(x, y):
        return float(np.corrcoef(x, y)[0, 1]) if x.std() > 0 and y.std() > 0 else None
    return {"corr_hair": corr(T_m, T_h), "mae_hair": float(np.abs(T_m - T_h).mean()),
            "corr_skin": corr(T_m, T_s), "mae_skin": float(np.abs(T_m - T_s).mean()),
            "mae_unshadowed_hair": float(np.abs(1.0 - T_h).mean()),
            "mae_unshadowed_skin": float(np.abs(1.0 - T_s).mean()),
            "mean_ref_hair": float(T_h.mean()), "mean_model": float(T_m.mean())}


def sphere_transmittance(n, d, L, scale):
    """The bake's sphere model towards L: exp(-scale t(L)), t(L) = -(1-d)(n.L) + sqrt(1 - (1-d)^2 (1-(n.L)^2))."""
    nl = n @ L
    a = 1.0 - d
    t = -a * nl + np.sqrt(np.maximum(0.0, 1.0 - a * a * (1.0 - nl * nl)))
    return np.exp(-scale * t)


def _baked_at_samples(result, idx):
    """The bake's world-space unit normals and depths at the reference's sampled control points."""
    normals = []
    for p in result.prims:
        A = p.hair.to_world[:3, :3]
        n = p.normal.astype(np.float64)
        if not np.array_equal(A, np.eye(3)):
            n = n @ A
        normals.append(n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-30))
    depth = np.concatenate([p.depth for p in result.prims]).astype(np.float64)
    return np.concatenate(normals)[idx], depth[idx]


def _transmittances(ref, n_b, d_b, scale) -> tuple[dict, list]:
    """Per light of the reference: the sphere model against the ground truth; and the model's values."""
    info = json.loads(str(ref["info"]))
    lights, T_m_all, T_h_all, T_s_all = {}, [], [], []
    for j, name in enumerate(info["lights"]):
        L = ref["light_dirs"][j]
        T_m = sphere_transmittance(n_b, d_b, L, scale)
        T_h = np.exp(-ref["light_tau"][:, j].astype(np.float64))
        T_s = np.where(ref["light_blocked"][:, j], 0.0, T_h)
        lights[name] = {"direction": L.tolist(), **transmittance_stats(T_m, T_h, T_s),
                        "blocked": float(ref["light_blocked"][:, j].mean())}
        T_m_all.append(T_m), T_h_all.append(T_h), T_s_all.append(T_s)
    if lights:
        lights["all lights"] = {**transmittance_stats(*(np.concatenate(v) for v in (T_m_all, T_h_all, T_s_all))),
                                "blocked": float(np.mean([v["blocked"] for v in lights.values()]))}
    return lights, T_m_all


def bake_accuracy(result, ref_path: str) -> dict:
    """The bake (a BakeResult) against the reference: normals, depths, sphere-model transmittance."""
    ref = np.load(ref_path)
    n_b, d_b = _baked_at_samples(result, ref["sample_index"])
    X = ref["sample_pos"]
    scale = float(result.scale)
    tau_b = d_b * scale
    tau_r, dirs = ref["tau"].astype(np.float64), ref["dirs"]
    ok = np.isfinite(tau_r).any(axis=1)
    best = _argmin_finite(tau_r)
    n_r, t_r = dirs[best], tau_r[np.arange(len(best)), best]
    ang = _angle_deg(n_b, n_r)[ok]
    ang_c = _angle_deg(n_b, cone_centroid(tau_r, dirs))[ok]
    t_ok = t_r[ok]
    rel = np.abs(tau_b[ok] - t_ok) / np.maximum(t_ok, 1e-12)
    dense = t_ok > 0.1
    # regret: the reference's optical depth along the baked normal (inverse-distance mean of the 3 nearest
    # reference directions) over the reference's least
    cos = n_b @ dirs.T
    near = np.argsort(-cos, axis=1)[:, :3]
    tn = np.take_along_axis(tau_r, near, axis=1)
    wn = 1.0 / np.maximum(np.degrees(np.arccos(np.clip(np.take_along_axis(cos, near, axis=1), -1, 1))), 0.5)
    along = (tn * wn).sum(1) / wn.sum(1)
    into = ~np.isfinite(along)
    regret = (along / np.maximum(t_r, 1e-12) - 1.0)[ok & ~into]
    fin = ok & ~into
    along_rel = np.abs(tau_b[fin] - along[fin]) / np.maximum(along[fin], 1e-12)
    skin_hit = np.zeros(len(X), bool)
    if bool(ref["has_skin"]):
        skin = (ref["skin_centre"], ref["skin_radii"])
        skin_hit = skin_blocks(X, n_b, skin, 1e-4 * float(skin[1].mean()))
    out = {"samples": int(ok.sum()), "scale": scale,
           "normal_deg_median": float(np.median(ang)), "normal_deg_p90": float(np.percentile(ang, 90)),
           "normal_deg_mean": float(ang.mean()),
           "normal_cone_deg_median": float(np.median(ang_c)), "normal_cone_deg_p90": float(np.percentile(ang_c, 90)),
           "depth_along_rel_median": float(np.median(along_rel)) if len(along_rel) else None,
           "depth_rel_median": float(np.median(rel)), "depth_rel_p90": float(np.percentile(rel, 90)),
           "depth_rel_median_tau_gt_0.1": float(np.median(rel[dense])) if dense.any() else None,
           "depth_abs_median": float(np.median(np.abs(tau_b[ok] - t_ok))),
           "depth_bias_median": float(np.median(tau_b[ok] - t_ok)),
           "ref_tau_median": float(np.median(t_ok)), "ref_tau_max": float(t_ok.max()),
           "regret_median": float(np.median(regret)) if len(regret) else None,
           "regret_p90": float(np.percentile(regret, 90)) if len(regret) else None,
           "normal_into_skin": float(skin_hit.mean())}
    lights, T_m_all = _transmittances(ref, n_b, d_b, scale)
    out["model_T"] = [np.round(t, 5).tolist() for t in T_m_all]
    out["transmittance"] = lights
    return out


# -- images -----------------------------------------------------------------------------------------
def srgb(rgba):
    """Premultiplied linear RGBA over black as the PNG shows it: sRGB in [0, 1] (FLIP's LDR input)."""
    c = np.clip(rgba[..., :3].astype(np.float64), 0.0, 1.0)
    return np.where(c <= 0.0031308, 12.92 * c, 1.055 * c ** (1 / 2.4) - 0.055).astype(np.float32)


def flip(reference, test) -> float | None:
    """Mean LDR FLIP (NVIDIA's flip-evaluator, default 67 pixels per degree) of the images over black; None
    when the package is not installed."""
    try:
        import flip_evaluator
    except ImportError:
        return None
    ref, tst = srgb(reference), srgb(test)
    _, mean, _ = flip_evaluator.evaluate(np.ascontiguousarray(ref), np.ascontiguousarray(tst), "LDR",
                                         inputsRGB=True, applyMagma=False)
    return float(mean)


def image_errors(img, ref) -> dict:
    """MAE and FLIP of img against ref, and their sums of light (RGB) and alpha over the reference's."""
    diff = np.abs(img.astype(np.float64) - ref)
    return {"mae": float(diff.mean()), "flip": flip(ref, img),
            "light_ratio": float(img[..., :3].sum() / max(float(ref[..., :3].sum()), 1e-30)),
            "alpha_ratio": float(img[..., 3].sum() / max(float(ref[..., 3].sum()), 1e-30))}
