"""The read benchmark's stage: N hairs x P points on a unit sphere (a head), cubic catmullRom pinned, vertex
widths, uniform st, .usdc, written atomically with usd-core + numpy. argv: PATH HAIRS POINTS; prints the
seconds it took.

Run as a child (see bench.stages.ensure_read_stage): the parent must not hold the generated arrays.
"""
from __future__ import annotations

import os
import sys
import time
from pathlib import Path

import numpy as np

import hairusd  # noqa: F401  (registers the schema before the stage is created)
from pxr import Gf, Sdf, Usd, UsdGeom, Vt


def strands(hairs: int, points: int, seed: int = 1):
    """(points (H*P, 3), counts, widths, st): strands growing out along the normal with a little curl."""
    rng = np.random.default_rng(seed)
    z = rng.uniform(-1.0, 1.0, hairs).astype(np.float32)
    phi = rng.uniform(0.0, 2 * np.pi, hairs).astype(np.float32)
    r = np.sqrt(1.0 - z * z)
    normal = np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=1)  # (H, 3)
    length = rng.uniform(0.3, 0.6, hairs).astype(np.float32)
    t = np.linspace(0.0, 1.0, points, dtype=np.float32)  # (P,)
    gravity = np.array([0.0, 0.0, -1.0], np.float32)
    pts = (normal[:, None, :] * (1.0 + length[:, None, None] * t[None, :, None])
           + gravity * (0.25 * length[:, None, None] * t[None, :, None] ** 2))
    pts += rng.normal(0.0, 0.004, size=pts.shape).astype(np.float32) * t[None, :, None]
    pts = np.ascontiguousarray(pts.reshape(-1, 3), dtype=np.float32)
    counts = np.full(hairs, points, np.int32)
    widths = np.ascontiguousarray(np.tile(np.linspace(0.004, 0.0005, points, dtype=np.float32), hairs))
    st = np.stack([(phi / (2 * np.pi)), (z + 1.0) * 0.5], axis=1).astype(np.float32)
    return pts, counts, widths, st


def make_stage(path: Path, hairs: int, points: int, seed: int = 1) -> float:
    """Write the benchmark stage (atomically); returns the seconds it took."""
    t0 = time.perf_counter()
    pts, counts, widths, st = strands(hairs, points, seed)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.stem + f".tmp{os.getpid()}" + path.suffix)
    stage = Usd.Stage.CreateNew(str(tmp))
    UsdGeom.SetStageMetersPerUnit(stage, 0.1)
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z)
    root = UsdGeom.Xform.Define(stage, "/World")
    stage.SetDefaultPrim(root.GetPrim())
    curves = UsdGeom.BasisCurves.Define(stage, "/World/fur")
    curves.CreateTypeAttr(UsdGeom.Tokens.cubic)
    curves.CreateBasisAttr(UsdGeom.Tokens.catmullRom)
    curves.CreateWrapAttr(UsdGeom.Tokens.pinned)
    curves.CreateCurveVertexCountsAttr(Vt.IntArray.FromNumpy(counts))
    curves.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(pts))
    curves.CreateWidthsAttr(Vt.FloatArray.FromNumpy(widths))
    curves.SetWidthsInterpolation(UsdGeom.Tokens.vertex)
    UsdGeom.PrimvarsAPI(curves).CreatePrimvar("st", Sdf.ValueTypeNames.TexCoord2fArray,
                                              UsdGeom.Tokens.uniform).Set(Vt.Vec2fArray.FromNumpy(st))
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    curves.CreateExtentAttr(Vt.Vec3fArray([Gf.Vec3f(*map(float, lo)), Gf.Vec3f(*map(float, hi))]))
    stage.GetRootLayer().Save()
    del stage
    os.replace(tmp, path)
    return time.perf_counter() - t0


if __name__ == "__main__":
    print(make_stage(Path(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3])))
