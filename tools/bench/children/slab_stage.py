"""The ground truth's closed-form check: random straight linear hairs (by default 400k, width 2e-4,
length 0.15) with centres uniform in a 4 x 4 x 0.8 slab (see bench.bake.reference_slab_check and
bench.children.slab_check). argv: PATH."""
import sys

import numpy as np

import hairusd  # noqa: F401
from pxr import Usd, UsdGeom, Vt

HAIRS, POINTS, LENGTH, WIDTH = 400000, 9, 0.15, 0.0002
SLAB_LO, SLAB_HI = (0.0, 0.0, 0.1), (4.0, 4.0, 0.9)


def write_slab(path: str, hairs: int = HAIRS, width: float = WIDTH) -> None:
    rng = np.random.default_rng(0)
    c = rng.uniform(SLAB_LO, SLAB_HI, (hairs, 3))
    d = rng.normal(size=(hairs, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    s = np.linspace(-0.5, 0.5, POINTS)
    pts = (c[:, None, :] + LENGTH * s[None, :, None] * d[:, None, :]).reshape(-1, 3).astype(np.float32)
    stage = Usd.Stage.CreateNew(path)
    cv = UsdGeom.BasisCurves.Define(stage, "/slab")
    cv.CreateTypeAttr("linear")
    cv.CreateCurveVertexCountsAttr(Vt.IntArray.FromNumpy(np.full(hairs, POINTS, np.int32)))
    cv.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(pts))
    cv.CreateWidthsAttr(Vt.FloatArray([width]))
    cv.SetWidthsInterpolation("constant")
    stage.GetRootLayer().Save()


if __name__ == "__main__":
    write_slab(*sys.argv[1:])
