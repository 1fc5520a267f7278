#!/usr/bin/env python3
"""Today's self-shadow modes against the exact oracle, per control point, on the grooms of tools/grooms.py.

For each groom: ``--points`` control points drawn at random (seeded) and ``--directions`` distant-light
directions evenly over the sphere (Fibonacci; light from below included, as a groom is lit from
anywhere). Per point and direction, the light fraction of

- ``exact``: the shadow oracle (hairusd/render/shadow_oracle.py: rays through the actual fibres at
  their widths, meshes opaque; the disk of the fibre's radius, 16 rays);
- ``none``: 1;
- ``skin``: the skin-normal sphere model (render/skin_shadow.py: ``_core.skin_shadow``);
- ``bake``: the voxel bake's sphere model (``hairusd bake``: bake/selfshadow.py's bake_scene, default
  resolution and 64 directions);

each sphere model as the shading takes it (src/shading: exp(-scale x density x penetration(n, L, d))
with the escape normal in world space). Prints, per groom and mode, Pearson's r and the mean absolute
error against exact over all points x directions, and the mean light fractions; ``--json`` writes
them with the per-direction figures.

    python tools/grooms.py --out grooms && python tools/shadow_accuracy.py --grooms grooms [--json OUT]
"""
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from hairusd import _core
from hairusd.errors import Diagnostics
from hairusd.render.shadow_oracle import Light, ShadowOracle, dome_directions, evaluate_world

GROOMS = ("fur_sphere", "long_hair", "curly_clumps", "flat_lawn")


def sphere_model(normal: np.ndarray, depth: np.ndarray, scale: float, hair, sel: np.ndarray,
                 directions: np.ndarray) -> np.ndarray:
    """(D, P) exp(-scale x density x penetration) at control points ``sel``, for world directions."""
    from hairusd.render.reference import _receiver_density

    n = np.asarray(normal, np.float64)[sel] @ hair.to_world[:3, :3]
    n = (n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-30)).astype(np.float32)
    d = np.ascontiguousarray(np.asarray(depth, np.float32)[sel])
    curve = np.repeat(np.arange(hair.curve_count), hair.counts)[sel]
    optical = scale * _receiver_density(hair)[curve]
    out = []
    for L in directions:
        Ls = np.ascontiguousarray(np.broadcast_to(L.astype(np.float32), n.shape))
        out.append(np.exp(-optical * _core.sphere_penetration(np.ascontiguousarray(n), Ls, d)))
    return np.array(out)


def mode_fractions(scene, hair, sel, directions) -> dict[str, np.ndarray]:
    """(D, P) light fractions of every mode at the selected control points."""
    from hairusd.bake.selfshadow import bake_scene
    from hairusd.render.skin_shadow import skin_self_shadow

    out = {"none": np.ones((len(directions), len(sel)))}
    skin = skin_self_shadow(hair, scene.meshes())
    out["skin"] = sphere_model(skin.normal, skin.depth, skin.scale, hair, sel, directions)
    bake = bake_scene(scene)
    prim = bake.prims[0]
    out["bake"] = sphere_model(prim.normal, prim.depth, bake.scale, hair, sel, directions)
    return out


def exact_fractions(scene, hair, sel, directions) -> np.ndarray:
    """(D, P) the oracle's light fractions at the selected control points (on the curve at each
    point's parameter: the point itself for Catmull-Rom)."""
    from hairusd.render.shadow_oracle import control_point_params

    oracle = ShadowOracle.from_prims(scene.hair_prims(), scene.meshes())
    curve, u = control_point_params(hair)
    pos, tangent, radius = evaluate_world(hair, curve[sel], u[sel])
    return np.array([oracle.light_fraction(pos, Light.distant(L), radius, tangent) for L in directions])


def compare(mode: np.ndarray, exact: np.ndarray) -> dict:
    m, e = mode.ravel(), exact.ravel()
    pearson = float(np.corrcoef(m, e)[0, 1]) if m.std() > 0 and e.std() > 0 else float("nan")
    return {"pearson": pearson, "mae": float(np.abs(m - e).mean()), "mean": float(m.mean()), "exact_mean": float(e.mean())}


def measure(stage: Path, points: int, directions: np.ndarray, seed: int) -> dict:
    from hairusd.scene.pipeline import build_scene

    t0 = time.perf_counter()
    scene = build_scene(str(stage), diagnostics=Diagnostics(echo=False))
    hair = scene.hair_prims()[0]
    sel = np.sort(np.random.default_rng(seed).choice(hair.point_count, min(points, hair.point_count), replace=False))
    exact = exact_fractions(scene, hair, sel, directions)
    t_exact = time.perf_counter() - t0
    modes = mode_fractions(scene, hair, sel, directions)
    result = {"stage": str(stage), "hairs": hair.curve_count, "points": int(len(sel)), "exact_s": t_exact,
              "total_s": time.perf_counter() - t0, "directions": directions.tolist(), "modes": {}}
    for name, frac in modes.items():
        entry = compare(frac, exact)
        entry["per_direction"] = [compare(frac[k], exact[k]) for k in range(len(directions))]
        result["modes"][name] = entry
    return result


def table(results: dict) -> str:
    lines = ["| groom | mode | Pearson vs exact | MAE | mean light (mode / exact) |", "|---|---|---|---|---|"]
    for groom, res in results.items():
        for mode, m in res["modes"].items():
            r = "—" if np.isnan(m["pearson"]) else f"{m['pearson']:.3f}"
            lines.append(f"| {groom} ({res['hairs']} hairs) | {mode} | {r} | {m['mae']:.3f} | "
                         f"{m['mean']:.3f} / {m['exact_mean']:.3f} |")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--grooms", type=Path, default=Path("grooms"), help="the folder tools/grooms.py wrote")
    ap.add_argument("--only", nargs="+", choices=GROOMS)
    ap.add_argument("--points", type=int, default=2000)
    ap.add_argument("--directions", type=int, default=6)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", type=Path)
    args = ap.parse_args(argv)
    directions = dome_directions(args.directions)
    results = {}
    for name in args.only or GROOMS:
        results[name] = measure(args.grooms / f"{name}.usdc", args.points, directions, args.seed)
        print(f"{name}: {results[name]['total_s']:.1f} s (exact {results[name]['exact_s']:.1f} s)", flush=True)
    print(table(results))
    if args.json:
        args.json.write_text(json.dumps(results, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
