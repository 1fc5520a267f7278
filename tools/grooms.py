#!/usr/bin/env python3
"""The four grooms of issue 14, for measuring self-shadow methods against the exact oracle.

Deterministic (seeded numpy; the same stages on every run), each a single .usdc with one BasisCurves
prim (cubic catmullRom, pinned, vertex widths tapering to the tip), a camera, a DistantLight key and a
DomeLight fill; Y up:

- ``fur_sphere``: radial fur on a unit sphere (a skin mesh), 20k hairs x 8 points, 0.5 long;
- ``long_hair``: long hair hanging from a head (a unit sphere mesh), 5k hairs x 24 points, rooted on
  the scalp, out along the skin and then down under gravity, kept outside the head;
- ``curly_clumps``: 300 clumps x 40 hairs x 16 points on a unit sphere (a skin mesh), each hair a
  helix around its clump's axis;
- ``flat_lawn``: a flat groom on a 10 x 10 grid with no skin mesh: 50 x 50 jittered roots, hairs
  1.0 tall, leaning at random.

    python tools/grooms.py [--out DIR] [--only NAME ...]

tools/shadow_accuracy.py reads them.
"""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

import hairusd  # noqa: F401  registers the HairAPI/HairType schema before any stage is created
from pxr import Gf, Usd, UsdGeom, UsdLux, Vt

GROOMS = ("fur_sphere", "long_hair", "curly_clumps", "flat_lawn")
DEFAULT_OUT = Path("grooms")
SEED = 14


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _tangent_frame(n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors across each unit normal (n: (K, 3))."""
    a = np.where(np.abs(n[:, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
    u = _unit(np.cross(n, a))
    return u, np.cross(n, u)


def _sphere_directions(rng, count: int) -> np.ndarray:
    return _unit(rng.normal(size=(count, 3)))


def sphere_mesh(radius: float = 1.0, rings: int = 32, segments: int = 64) -> tuple[np.ndarray, np.ndarray]:
    """A UV sphere: (V, 3) points and (T, 3) triangles, wound outwards."""
    theta = np.linspace(0.0, np.pi, rings + 1)
    phi = np.linspace(0.0, 2 * np.pi, segments, endpoint=False)
    t, p = np.meshgrid(theta, phi, indexing="ij")
    pts = radius * np.stack([np.sin(t) * np.cos(p), np.cos(t), np.sin(t) * np.sin(p)], -1).reshape(-1, 3)
    i, j = np.meshgrid(np.arange(rings), np.arange(segments), indexing="ij")
    a = i * segments + j
    b = i * segments + (j + 1) % segments
    c, d = a + segments, b + segments
    tris = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3), np.stack([b, d, c], -1).reshape(-1, 3)])
    area = np.linalg.norm(np.cross(pts[tris[:, 1]] - pts[tris[:, 0]], pts[tris[:, 2]] - pts[tris[:, 0]]), axis=1)
    return pts, tris[area > 1e-12]


def _tapered(hairs: int, points: int, root: float, tip: float) -> np.ndarray:
    return np.tile(np.linspace(root, tip, points), hairs)


def fur_sphere(rng) -> dict:
    n = _sphere_directions(rng, 20_000)
    u, v = _tangent_frame(n)
    tilt = rng.normal(0.0, 0.12, (len(n), 2))
    d = _unit(n + tilt[:, :1] * u + tilt[:, 1:] * v)
    s = np.linspace(0.0, 1.0, 8)
    pts = n[:, None] + 0.5 * s[None, :, None] * d[:, None]
    return dict(points=pts, widths=_tapered(len(n), 8, 0.005, 0.002), mesh=sphere_mesh(),
                camera=(0.0, 0.4, 5.0), key=(-35.0, 30.0))


def long_hair(rng) -> dict:
    count, points, length = 5000, 24, 3.0
    n = _sphere_directions(rng, 4 * count)
    n = n[(n[:, 1] > 0.05) & (n[:, 2] < 0.75)][:count]  # the scalp: the upper half, not the face
    step = length / (points - 1)
    d = _unit(n + [0.0, 0.3, 0.0])
    p = n * 1.0
    out = [p]
    for _ in range(points - 1):  # out along the skin first, then down: gravity bends the direction
        d = _unit(d + [0.0, -0.18, 0.0] + rng.normal(0.0, 0.02, d.shape))
        p = p + step * d
        r = np.linalg.norm(p, axis=1, keepdims=True)
        p = np.where(r < 1.03, p / r * 1.03, p)  # never inside the head
        out.append(p)
    pts = np.stack(out, 1)
    return dict(points=pts, widths=_tapered(count, points, 0.008, 0.003), mesh=sphere_mesh(),
                camera=(0.0, -0.8, 10.0), key=(-20.0, 40.0))


def curly_clumps(rng) -> dict:
    clumps, per, points, length, turns = 300, 40, 16, 0.6, 3.0
    n = _sphere_directions(rng, clumps)
    u, v = _tangent_frame(n)
    ang = rng.uniform(0, 2 * np.pi, (clumps, per))
    rad = 0.05 * np.sqrt(rng.uniform(0, 1, (clumps, per)))
    s = np.linspace(0.0, 1.0, points)
    phase = ang[..., None] + 2 * np.pi * turns * s  # (clumps, per, points)
    helix = (rad[..., None] + 0.04 * s) [..., None]
    across = np.cos(phase)[..., None] * u[:, None, None] + np.sin(phase)[..., None] * v[:, None, None]
    pts = n[:, None, None] * (1.0 + length * s)[None, None, :, None] + helix * across
    return dict(points=pts.reshape(clumps * per, points, 3), widths=_tapered(clumps * per, points, 0.004, 0.0015),
                mesh=sphere_mesh(), camera=(0.0, 0.3, 6.0), key=(-40.0, 25.0))


def flat_lawn(rng) -> dict:
    side, points, height = 50, 8, 1.0
    g = (np.arange(side) + 0.5) / side * 10.0 - 5.0
    x, z = np.meshgrid(g, g, indexing="ij")
    roots = np.stack([x.ravel(), np.zeros(side * side), z.ravel()], 1)
    roots[:, [0, 2]] += rng.uniform(-0.08, 0.08, (side * side, 2))
    lean = rng.normal(0.0, 0.25, (side * side, 3)) * [1.0, 0.0, 1.0]
    s = np.linspace(0.0, 1.0, points)
    pts = roots[:, None] + height * s[None, :, None] * _unit(lean + [0.0, 1.0, 0.0])[:, None]
    pts[..., 1] -= 0.1 * height * (s ** 2)[None, :] * np.linalg.norm(lean, axis=1)[:, None]  # a little droop
    return dict(points=pts, widths=_tapered(side * side, points, 0.02, 0.008), mesh=None,
                camera=(0.0, 4.0, 14.0), key=(-45.0, 30.0))


def write_groom(path: Path, groom: dict) -> None:
    """One stage: /Groom/Hair (and /Groom/Skin), /Camera looking at the origin, /Lights/Key and Fill."""
    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    root = UsdGeom.Xform.Define(stage, "/Groom")
    stage.SetDefaultPrim(root.GetPrim())
    pts = np.asarray(groom["points"], np.float32)
    curves = UsdGeom.BasisCurves.Define(stage, "/Groom/Hair")
    curves.CreateTypeAttr(UsdGeom.Tokens.cubic)
    curves.CreateBasisAttr(UsdGeom.Tokens.catmullRom)
    curves.CreateWrapAttr(UsdGeom.Tokens.pinned)
    curves.CreateCurveVertexCountsAttr(Vt.IntArray.FromNumpy(np.full(pts.shape[0], pts.shape[1], np.int32)))
    curves.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(np.ascontiguousarray(pts.reshape(-1, 3))))
    curves.CreateWidthsAttr(Vt.FloatArray.FromNumpy(np.asarray(groom["widths"], np.float32)))
    curves.SetWidthsInterpolation(UsdGeom.Tokens.vertex)
    flat = pts.reshape(-1, 3)
    curves.CreateExtentAttr(Vt.Vec3fArray([Gf.Vec3f(*map(float, flat.min(0))), Gf.Vec3f(*map(float, flat.max(0)))]))
    if groom["mesh"] is not None:
        mp, mt = groom["mesh"]
        mesh = UsdGeom.Mesh.Define(stage, "/Groom/Skin")
        mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(np.asarray(mp, np.float32)))
        mesh.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(np.full(len(mt), 3, np.int32)))
        mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(np.asarray(mt, np.int32).ravel()))
        mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
        mesh.CreateDisplayColorAttr(Vt.Vec3fArray([Gf.Vec3f(0.8, 0.55, 0.5)]))
    cam = UsdGeom.Camera.Define(stage, "/Camera")
    eye = Gf.Vec3d(*groom["camera"])
    cam.AddTransformOp().Set(Gf.Matrix4d().SetLookAt(eye, Gf.Vec3d(0, 0, 0), Gf.Vec3d(0, 1, 0)).GetInverse())
    cam.CreateFocalLengthAttr(50.0)
    cam.CreateHorizontalApertureAttr(36.0)
    cam.CreateVerticalApertureAttr(24.0)
    key = UsdLux.DistantLight.Define(stage, "/Lights/Key")
    key.AddRotateXYZOp().Set(Gf.Vec3f(float(groom["key"][0]), float(groom["key"][1]), 0.0))
    key.CreateIntensityAttr(2.0)
    UsdLux.DomeLight.Define(stage, "/Lights/Fill").CreateIntensityAttr(0.15)
    stage.GetRootLayer().Save()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", type=Path, default=DEFAULT_OUT)
    ap.add_argument("--only", nargs="+", choices=GROOMS)
    args = ap.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    for name in args.only or GROOMS:
        groom = globals()[name](np.random.default_rng(SEED))
        path = args.out / f"{name}.usdc"
        if path.exists():
            path.unlink()
        write_groom(path, groom)
        print(f"{path}: {groom['points'].shape[0]} hairs x {groom['points'].shape[1]} points")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
