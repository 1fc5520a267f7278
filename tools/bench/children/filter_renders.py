"""filters: one stage rendered under each scene-filter configuration (clip, cull, LOD) at one camera
distance, each image saved for the parent to compare. argv: STAGE CONFIG_JSON with ``configs`` (name:
FilterSettings keywords), ``distance``, ``resolution`` (or null: the stage's) and ``images`` (path prefix)."""
import json
import sys
import time

import numpy as np

import hairusd  # noqa: F401
from hairusd.errors import Diagnostics
from hairusd.render.delegate import RenderOptions
from hairusd.render.frame import render_scene
from hairusd.render.view import resolve_view
from hairusd.scene.filters import FilterSettings, apply_filters, filter_stats
from hairusd.scene.pipeline import build_scene

from bench.children.measure import emit, rss_mb
from bench.children.render_setup import dolly, filter_settings


def main(stage: str, cfg_json: str) -> None:
    cfg = json.loads(cfg_json)
    import_rss = rss_mb()
    diag = Diagnostics(echo=False)
    base = build_scene(stage, diagnostics=diag)
    base.hair_prims()
    view = resolve_view(base.cameras(), base.render_settings(), diag, None, None,
                        tuple(cfg["resolution"]) if cfg["resolution"] else None)
    view = dolly(base, view, cfg["distance"])
    options = RenderOptions()
    out = {}
    names = list(cfg["configs"])
    for name in [names[0]] + names:  # the first render warms up (texture loads, page cache)
        c0 = time.process_time()
        t0 = time.perf_counter()
        scene = apply_filters(base, diag, view, filter_settings(FilterSettings, cfg["configs"][name]), options)
        scene.hair_prims()
        t1 = time.perf_counter()
        result = render_scene(scene, view, options)
        t2 = time.perf_counter()
        cpu = time.process_time() - c0
        fs = filter_stats(scene)
        np.save(cfg["images"] + "." + name.replace(" ", "_") + ".npy", result.rgba)
        times = result.stats["times"]
        out[name] = {"filters_s": t1 - t0, "tessellate_s": times["tessellate"], "raster_s": times["raster"],
                     "total_s": t2 - t0, "cpu_s": cpu, "hairs_total": result.stats["hairs_total"],
                     "hairs_tessellated": result.stats["hairs_rendered"], "segments": result.stats["segments"],
                     "fragments": result.stats["fragments"], "hairs_clipped": fs["hairs_clipped"],
                     "hairs_culled": fs["hairs_culled"], "hairs_lod_dropped": fs["hairs_lod_dropped"],
                     "lod_mean_fraction": fs["lod_mean_fraction"], "filter_time_s": fs["time_s"]}
    emit(sum(v["total_s"] for v in out.values()), import_rss,
         {"configs": out, "resolution": [view.width, view.height]})


if __name__ == "__main__":
    main(*sys.argv[1:])
