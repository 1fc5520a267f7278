"""A copy of a stage with every BasisCurves prim's widths scaled (many thin hairs carrying the material of
fewer thick ones). argv: SRC DST FACTOR."""
import sys

import numpy as np

import hairusd  # noqa: F401
from pxr import Usd, UsdGeom, Vt


def main(src: str, dst: str, factor: str) -> None:
    stage = Usd.Stage.Open(src)
    for prim in stage.Traverse():
        if prim.IsA(UsdGeom.BasisCurves):
            attr = UsdGeom.BasisCurves(prim).GetWidthsAttr()
            attr.Set(Vt.FloatArray.FromNumpy(np.asarray(attr.Get(), np.float32) * np.float32(float(factor))))
    stage.GetRootLayer().Export(dst)


if __name__ == "__main__":
    main(*sys.argv[1:])
