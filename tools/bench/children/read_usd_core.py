"""read: usd-core alone reading points, counts and widths into numpy: the floor for any reader of the same
file. argv: STAGE."""
import sys
import time

import numpy as np
from pxr import Usd, UsdGeom

from bench.children.measure import emit, rss_mb


def main(stage_path: str) -> None:
    import_rss = rss_mb()
    t0 = time.perf_counter()
    stage = Usd.Stage.Open(stage_path)
    curves, points = 0, 0
    for prim in stage.Traverse():
        if prim.IsA(UsdGeom.BasisCurves):
            c = UsdGeom.BasisCurves(prim)
            pts = np.asarray(c.GetPointsAttr().Get(), dtype=np.float32)
            counts = np.asarray(c.GetCurveVertexCountsAttr().Get(), dtype=np.int32)
            widths = np.asarray(c.GetWidthsAttr().Get(), dtype=np.float32)
            # usdc arrays may be zero-copy views of the mapped file: touch every value once, as a reader does
            float(pts.sum()) + float(counts.sum()) + float(widths.sum())
            curves += len(counts)
            points += len(pts)
    wall = time.perf_counter() - t0
    emit(wall, import_rss, {"curves": curves, "points": points, "warnings": 0})


if __name__ == "__main__":
    main(*sys.argv[1:])
