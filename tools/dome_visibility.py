#!/usr/bin/env python3
"""The fibre model's dome visibility against the exact oracle, per point, on the grooms of tools/grooms.py
(issue 15's dome accuracy).

The fibre shader's dome term is A x radiance x (v + (1 - v) c) (src/shading/fiber_shading.hpp), v the
sky's visibility as the fibre sees it (under deep shadow maps weighted by its response over the dome map's
faces; under the sphere model on its specular cone). This measures v where the camera sees the hair: at
``--points`` control points drawn at random (seeded), each weighted by its visibility from the camera
(the oracle's light fraction towards the camera's position), with the eye direction towards the camera:

- ``exact``: the fibre's response-weighted visibility  sum_k S(d_k, E) V(d_k) / sum_k S(d_k, E)  over
  ``--directions`` directions evenly over the sphere (Fibonacci), V the oracle's light fraction (rays
  through the actual fibres), S the fibre model (FiberModel.evaluate, the colour's melanin): the v that
  makes the dome term exact for the open sky;
- ``open``: the unweighted mean of V over the sphere (ambient occlusion), for scale;
- ``cone4`` / ``cone16``: the oracle's V averaged over 4 / 16 directions on the specular cone
  theta_i = -theta_o (uniform in azimuth, as the shader takes them);
- ``bake``: the shader's dome visibility with the bake: the sphere model (``hairusd bake``'s normals and
  depths) averaged over the 4 cone directions, as shadow_terms.cpp takes it;
- ``dsmF``: a dome map of F faces (Fibonacci directions, the dome's map resolution, DSM_DOME_RESOLUTION)
  read as the shader read it before the response weighting: per cone direction the faces' light
  fractions weighted by max(0, cos)^2, averaged over the 4 cone directions;
- ``lobeF``: the same faces weighted by the fibre's response at each face's direction
  (sum_f S(d_f, E) V_f / sum_f S(d_f, E)): the exact weighting sampled at the map's faces, as the
  shader weights them now (shading/fiber_shading.hpp; without its forward-scattered T_k);
- ``olobeF``: the same with the oracle's V along the face directions (the weighting's own error,
  without the map's); ``facemeanF`` / ``oraclemeanF``: the faces' plain means, the map's and the
  oracle's (the map's own error).

Prints, per groom and colour, the camera-weighted mean of each v, and the dome term A x (v + (1 - v) c)
of the bake's and of the largest map's shader estimate relative to the exact one (A the fibre's albedo
towards the eye, c the mass colour); ``--json`` writes every estimate's.

    python tools/grooms.py --out grooms && python tools/dome_visibility.py --grooms grooms
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from hairusd import _core
from hairusd.errors import Diagnostics
from hairusd.scene.shader_networks import color_of_sigma
from hairusd.render.shadow_oracle import Light, ShadowOracle, control_point_params, dome_directions, evaluate_world

HERE = Path(__file__).resolve().parent
GROOMS = ("fur_sphere", "long_hair", "curly_clumps")
COLORS = {  # Cycles' melanin parametrisation (as tools/shading_vs_cycles.py)
    "blond": dict(melanin=0.2, melanin_redness=0.4),
    "brown": dict(melanin=0.8, melanin_redness=1.0),
    "black": dict(melanin=0.97, melanin_redness=0.1),
}
LUMA = np.array([0.2126, 0.7152, 0.0722])


def cone_directions(T: np.ndarray, E: np.ndarray, count: int) -> np.ndarray:
    """(count, N, 3) directions on each point's specular cone theta_i = -theta_o, uniform in azimuth from
    the eye's side (shadow_terms.cpp's cone_directions for count 4)."""
    so = np.clip((E * T).sum(axis=1, keepdims=True), -1.0, 1.0)
    En = E - T * so
    co = np.linalg.norm(En, axis=1, keepdims=True)
    side = np.cross(T, [0.0, 0.0, 1.0])
    side = np.where(np.linalg.norm(side, axis=1, keepdims=True) > 1e-6, side, [[1.0, 0.0, 0.0]])
    u = np.where(co > 1e-6, En / np.maximum(co, 1e-30), side / np.linalg.norm(side, axis=1, keepdims=True))
    w = np.cross(T, u)
    phi = 2 * np.pi * np.arange(count) / count
    return np.stack([-so * T + co * (np.cos(p) * u + np.sin(p) * w) for p in phi])


def bake_cone(scene, hair, sel: np.ndarray, cone: np.ndarray) -> np.ndarray:
    """(N,) the shader's dome visibility with the bake (``hairusd bake``'s sphere model, as the shading
    takes it: exp(-scale x density x penetration(n, d, depth)) averaged over the cone directions)."""
    from hairusd.bake.selfshadow import bake_scene
    from hairusd.render.reference import _receiver_density

    prim = (bake := bake_scene(scene)).prims[0]
    n = np.asarray(prim.normal, np.float64)[sel] @ hair.to_world[:3, :3]
    n = np.ascontiguousarray(n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-30), np.float32)
    d = np.ascontiguousarray(np.asarray(prim.depth, np.float32)[sel])
    optical = bake.scale * _receiver_density(hair)[np.repeat(np.arange(hair.curve_count), hair.counts)[sel]]
    return np.mean([np.exp(-optical * _core.sphere_penetration(n, np.ascontiguousarray(c, np.float32), d))
                    for c in cone], axis=0)


def map_cone(face_dirs: np.ndarray, per_face: np.ndarray, cone: np.ndarray) -> np.ndarray:
    """(N,) the shader's cone visibility from faces (F, 3) with fractions (F, N): per cone direction the
    max(0, cos)^2-weighted mean of the faces, the faces' mean where none is within 90 degrees."""
    mean = per_face.mean(axis=0)
    out = np.zeros(per_face.shape[1])
    for d in cone:
        c = np.maximum(0.0, d @ face_dirs.T) ** 2  # (N, F)
        den = c.sum(axis=1)
        num = (c * per_face.T).sum(axis=1)
        out += np.where(den > 0, num / np.maximum(den, 1e-30), mean)
    return out / len(cone)


def fiber_model(color: str) -> _core.FiberModel:
    from hairusd.defaults import FIBER_DEFAULTS as d

    p = _core.FiberParams(absorption=_core.FiberAbsorption.MELANIN, roughness=d.roughness,
                          radial_roughness=d.radial_roughness, alpha=d.alpha, eta=d.eta, **COLORS[color])
    return _core.FiberModel(p)


def response(model, T: np.ndarray, dirs: np.ndarray, E: np.ndarray) -> np.ndarray:
    """(K, N) the fibre's luminance response S(d_k, E) at each point."""
    t32, e32 = np.ascontiguousarray(T, np.float32), np.ascontiguousarray(E, np.float32)
    return np.array([np.asarray(model.evaluate(t32, np.ascontiguousarray(np.broadcast_to(d, T.shape), np.float32),
                                               e32)) @ LUMA for d in dirs])


def measure(stage: Path, points: int, directions: int, faces: tuple, seed: int) -> dict:
    sys.path.insert(0, str(HERE))
    from shadow_accuracy import dsm_maps

    from hairusd.render.shadow_maps import DSM_DOME_RESOLUTION, fibonacci_directions
    from hairusd.scene.pipeline import build_scene

    scene = build_scene(str(stage), diagnostics=Diagnostics(echo=False))
    hair = scene.hair_prims()[0]
    sel = np.sort(np.random.default_rng(seed).choice(hair.point_count, min(points, hair.point_count), replace=False))
    curve, u = control_point_params(hair)
    pos, T, radius = evaluate_world(hair, curve[sel], u[sel])
    eye = np.asarray(scene.cameras()[0].to_world, np.float64)[3, :3]
    E = eye - pos
    E /= np.linalg.norm(E, axis=1, keepdims=True)
    oracle = ShadowOracle.from_prims(scene.hair_prims(), scene.meshes())
    seen = oracle.light_fraction(pos, Light.point(eye), radius, T, 4)
    dirs = dome_directions(directions)
    V = np.array([oracle.light_fraction(pos, Light.distant(d), radius, T, 1, turn=k * 0.618034)
                  for k, d in enumerate(dirs)])

    def oracle_cone(count: int) -> np.ndarray:
        return np.mean([fraction_along(oracle, pos, radius, T, c) for c in cone_directions(T, E, count)], axis=0)

    vis = {"open": V.mean(axis=0), "cone4": oracle_cone(4), "cone16": oracle_cone(16)}
    cone4 = cone_directions(T, E, 4)
    vis["bake"] = bake_cone(scene, hair, sel, cone4)
    per_face_maps = {}
    for F in faces:
        fd = fibonacci_directions(F)
        maps = dsm_maps(scene, fd, DSM_DOME_RESOLUTION)
        p32, t32 = np.ascontiguousarray(pos, np.float32), np.ascontiguousarray(T, np.float32)
        per_face_maps[F] = (fd, np.array([m.light_fraction(p32, t32, "fibre") for m in maps]),
                            np.array([oracle.light_fraction(pos, Light.distant(d), radius, T, 1) for d in fd]))
        vis[f"dsm{F}"] = map_cone(fd, per_face_maps[F][1], cone4)
        vis[f"facemean{F}"] = per_face_maps[F][1].mean(axis=0)
        vis[f"oraclemean{F}"] = per_face_maps[F][2].mean(axis=0)
    result = {"stage": str(stage), "points": int(len(sel)), "seen": float(seen.sum()), "colors": {}}
    w = seen / max(seen.sum(), 1e-30)
    for color in COLORS:
        model = fiber_model(color)
        S = response(model, T, dirs, E)
        v = dict(vis, exact=(S * V).sum(axis=0) / np.maximum(S.sum(axis=0), 1e-30))
        for F, (fd, frac, exact_frac) in per_face_maps.items():
            Sf = response(model, T, fd, E)
            v[f"lobe{F}"] = (Sf * frac).sum(axis=0) / np.maximum(Sf.sum(axis=0), 1e-30)
            v[f"olobe{F}"] = (Sf * exact_frac).sum(axis=0) / np.maximum(Sf.sum(axis=0), 1e-30)
        A = np.asarray(model.albedo(np.ascontiguousarray(T, np.float32), np.ascontiguousarray(E, np.float32))) @ LUMA
        sig = np.asarray(model.sigma_a, np.float64)
        c = float(color_of_sigma(sig, model.params.radial_roughness) @ LUMA)
        term = {name: float((w * A * (x + (1 - x) * c)).sum()) for name, x in v.items()}
        result["colors"][color] = {"mass_color": c, "mean_v": {name: float((w * x).sum()) for name, x in v.items()},
                                   "term_over_exact": {name: t / term["exact"] for name, t in term.items()}}
    return result


def fraction_along(oracle, pos: np.ndarray, radius: np.ndarray, T: np.ndarray, dirs: np.ndarray) -> np.ndarray:
    """(N,) whether each point sees the sky along its own direction dirs (N, 3): one ray from the fibre's
    axis, started outside its own local cylinder (as the oracle's light_fraction)."""
    from hairusd.render.shadow_oracle import _cylinder_exit

    L = dirs / np.linalg.norm(dirs, axis=1, keepdims=True)
    h = _cylinder_exit(np.zeros((len(pos), 1, 3), np.float32), L.astype(np.float32), T.astype(np.float32),
                       radius.astype(np.float32))[:, 0] + np.float32(oracle.epsilon)
    return oracle.unblocked(pos + h[:, None] * L, L).astype(np.float64)


def table(results: dict) -> str:
    first = next(iter(next(iter(results.values()))["colors"].values()))
    names = list(first["mean_v"])
    shader = [n for n in ("bake", *sorted((n for n in names if n.startswith("lobe")), key=lambda n: int(n[4:])))][::-1]
    shader = ["bake"] + [n for n in shader if n != "bake"][:1]  # the bake, and the dsm with the most faces
    lines = ["| groom | colour | c | " + " | ".join(f"v {n}" for n in names) + " | " +
             " | ".join(f"term {n} / exact" for n in shader) + " |",
             "|---|---|---|" + "---|" * (len(names) + len(shader))]
    for groom, res in results.items():
        for color, r in res["colors"].items():
            lines.append(f"| {groom} | {color} | {r['mass_color']:.3f} | " +
                         " | ".join(f"{r['mean_v'][n]:.3f}" for n in names) + " | " +
                         " | ".join(f"{r['term_over_exact'][n]:.2f}" for n in shader) + " |")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--grooms", type=Path, default=Path("grooms"))
    ap.add_argument("--only", nargs="+", choices=GROOMS)
    ap.add_argument("--points", type=int, default=3000)
    ap.add_argument("--directions", type=int, default=256)
    ap.add_argument("--faces", type=int, nargs="+", default=[4, 8, 16])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", type=Path)
    args = ap.parse_args(argv)
    results = {g: measure(args.grooms / f"{g}.usdc", args.points, args.directions, tuple(args.faces), args.seed)
               for g in args.only or GROOMS}
    print(table(results))
    if args.json:
        args.json.write_text(json.dumps(results, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
