"""The accuracy sections' reference image: what ``hairusd render --reference`` renders (at the stage's
camera, or dollied), saved as premultiplied RGBA .npy. argv: STAGE CONFIG_JSON with ``resolution``,
``save`` and ``distance``."""
import json
import sys
import time

import numpy as np

import hairusd  # noqa: F401
from hairusd.errors import Diagnostics
from hairusd.render.frame import render
from hairusd.render.reference import REFERENCE_SPP, render_reference
from hairusd.render.view import resolve_view
from hairusd.scene.pipeline import build_scene

from bench.children.measure import emit, rss_mb
from bench.children.render_setup import dolly


def main(stage: str, cfg_json: str) -> None:
    cfg = json.loads(cfg_json)
    import_rss = rss_mb()
    t0 = time.perf_counter()
    if cfg.get("distance", 1.0) == 1.0:  # what `hairusd render --reference` does
        result, view, scene = render(stage, resolution=tuple(cfg["resolution"]), reference=True,
                                     diagnostics=Diagnostics(echo=False))
    else:  # the same at a dollied camera
        diag = Diagnostics(echo=False)
        scene = build_scene(stage, diagnostics=diag)
        view = dolly(scene, resolve_view(scene.cameras(), scene.render_settings(), diag, None, None,
                                         tuple(cfg["resolution"])), cfg["distance"])
        result = render_reference(scene, view, spp=REFERENCE_SPP)  # the oracle's shadows, as --reference
    wall = time.perf_counter() - t0
    np.save(cfg["save"], np.asarray(result.rgba, np.float32))
    emit(wall, import_rss, {"times": result.stats["times"], "hairs_rendered": result.stats["hairs_rendered"]})


if __name__ == "__main__":
    main(*sys.argv[1:])
