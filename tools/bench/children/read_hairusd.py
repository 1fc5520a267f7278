"""read: hairusd's reader, ``build_scene(path).hair_prims()`` (open the stage, read every curve array into
numpy, validate). argv: STAGE."""
import sys
import time

import hairusd  # noqa: F401
from hairusd.errors import Diagnostics
from hairusd.scene.pipeline import build_scene

from bench.children.measure import emit, rss_mb


def main(stage: str) -> None:
    import_rss = rss_mb()
    t0 = time.perf_counter()
    diag = Diagnostics(echo=False)
    hair = build_scene(stage, diagnostics=diag).hair_prims()
    wall = time.perf_counter() - t0
    emit(wall, import_rss, {"curves": sum(h.curve_count for h in hair), "points": sum(h.point_count for h in hair),
                            "warnings": len(diag.lines)})


if __name__ == "__main__":
    main(*sys.argv[1:])
