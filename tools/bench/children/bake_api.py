"""bake (b): ``bake_scene`` through the Python API at one resolution and direction count; with
``reference`` in the config, the bake's accuracy against the ray-marched ground truth
(``bench.metrics.bake_accuracy``, not timed). argv: STAGE CONFIG_JSON."""
import json
import sys
import time

import hairusd  # noqa: F401
from hairusd.bake.selfshadow import bake_scene
from hairusd.errors import Diagnostics
from hairusd.scene.pipeline import build_scene

from bench.children.measure import emit, rss_mb


def main(stage: str, cfg_json: str) -> None:
    cfg = json.loads(cfg_json)
    import_rss = rss_mb()
    diag = Diagnostics(echo=False)
    t0 = time.perf_counter()
    scene = build_scene(stage, diagnostics=diag)
    scene.hair_prims()
    t1 = time.perf_counter()
    result = bake_scene(scene, cfg["resolution"], cfg["directions"], diag)
    wall = time.perf_counter() - t1
    extra = {"read_s": t1 - t0, "stats": result.stats}
    if cfg.get("reference"):
        from bench.metrics import bake_accuracy
        extra["accuracy"] = bake_accuracy(result, cfg["reference"])
    emit(wall, import_rss, extra)


if __name__ == "__main__":
    main(*sys.argv[1:])
