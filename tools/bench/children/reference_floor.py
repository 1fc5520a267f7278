"""bake (b): how much two ground truths of the same points disagree (``bench.metrics.reference_floor``).
argv: FINE.npz COARSE.npz."""
import sys
import time

from bench.children.measure import emit, rss_mb
from bench.metrics import reference_floor


def main(fine: str, coarse: str) -> None:
    import_rss = rss_mb()
    t0 = time.perf_counter()
    extra = reference_floor(fine, coarse)
    emit(time.perf_counter() - t0, import_rss, extra)


if __name__ == "__main__":
    main(*sys.argv[1:])
