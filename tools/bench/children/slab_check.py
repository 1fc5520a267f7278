"""The slab ground truth against its closed form: from a point at height z inside the slab, the optical
depth towards the top along d is sigma (0.9 - z) / d_z, sigma = pi/4 x hair area / slab volume (the
smearing of the slab's edge by the hair length conserves it). argv: REFERENCE.npz."""
import sys
import time

import numpy as np

from bench.children.measure import emit, rss_mb
from bench.children.slab_stage import HAIRS, LENGTH, SLAB_HI, SLAB_LO, WIDTH


def slab_ratios(ref, hairs: int = HAIRS, width: float = WIDTH) -> dict:
    """The reference's optical depth over the closed form's at its sampled points well inside the slab,
    straight up and at 60 degrees: median and p10/p90 of the ratio."""
    X, dirs, tau = ref["sample_pos"], ref["dirs"], ref["tau"]
    inner = (X[:, 0] > 0.5) & (X[:, 0] < 3.5) & (X[:, 1] > 0.5) & (X[:, 1] < 3.5) & (X[:, 2] > 0.2) & (X[:, 2] < 0.8)
    volume = np.prod(np.subtract(SLAB_HI, SLAB_LO))
    s0 = np.pi / 4 * hairs * LENGTH * width / volume  # pi/4 area / volume of the hair-centre slab
    out = {"points": int(inner.sum()), "sigma": float(s0)}
    for name, k in (("vertical", int(np.argmax(dirs[:, 2]))), ("60 deg", int(np.argmin(np.abs(dirs[:, 2] - 0.5))))):
        q = tau[inner, k] / (s0 * (SLAB_HI[2] - X[inner, 2]) / dirs[k, 2])
        q = q[np.isfinite(q)]
        out[name] = {"median": float(np.median(q)), "p10": float(np.percentile(q, 10)),
                     "p90": float(np.percentile(q, 90))}
    return out


def main(ref_path: str) -> None:
    import_rss = rss_mb()
    t0 = time.perf_counter()
    extra = slab_ratios(np.load(ref_path))
    emit(time.perf_counter() - t0, import_rss, extra)


if __name__ == "__main__":
    main(*sys.argv[1:])
