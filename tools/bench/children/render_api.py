"""render (c): one frame through the Python API, ``render_scene`` with ``RenderOptions`` (no scene filters,
no image writing). argv: STAGE CONFIG_JSON with ``resolution``, ``options`` (RenderOptions keywords) and
optionally ``save`` (write the image as .npy) or ``compare`` (an earlier image: MAE, max abs difference,
share of pixels differing)."""
import json
import sys
import time

import numpy as np

import hairusd  # noqa: F401
from hairusd.errors import Diagnostics
from hairusd.render.delegate import RenderOptions
from hairusd.render.frame import render_scene
from hairusd.render.view import resolve_view
from hairusd.scene.pipeline import build_scene

from bench.children.measure import emit, rss_mb


def main(stage: str, cfg_json: str) -> None:
    cfg = json.loads(cfg_json)
    import_rss = rss_mb()
    diag = Diagnostics(echo=False)
    t0 = time.perf_counter()
    scene = build_scene(stage, diagnostics=diag)
    scene.hair_prims()
    view = resolve_view(scene.cameras(), scene.render_settings(), diag, None, None, tuple(cfg["resolution"]))
    t1 = time.perf_counter()
    result = render_scene(scene, view, RenderOptions(**cfg["options"]))
    wall = time.perf_counter() - t1
    rgba = np.asarray(result.rgba, np.float32)
    extra = {"read_s": t1 - t0, "times": result.stats["times"], "segments": result.stats["segments"],
             "fragments": result.stats["fragments"], "composited": result.stats["composited"],
             "max_depth_complexity": result.stats["max_depth_complexity"],
             "hairs_rendered": result.stats["hairs_rendered"], "finite": bool(np.isfinite(rgba).all()),
             "mean_rgba": float(rgba.mean())}
    if cfg.get("save"):
        np.save(cfg["save"], rgba)
    if cfg.get("compare"):
        ref = np.load(cfg["compare"])
        diff = np.abs(rgba.astype(np.float64) - ref)
        extra.update(mae_rgba=float(diff.mean()), max_abs_rgba=float(diff.max()),
                     pixels_differing=float((diff.max(axis=2) > 1e-3).mean()))
    emit(wall, import_rss, extra)


if __name__ == "__main__":
    main(*sys.argv[1:])
