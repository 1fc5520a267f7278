"""tolerance, cull-lod, selfshadow: one stage rendered under each configuration (RenderOptions and
FilterSettings keywords), timed in a warm process, each image saved for the parent to compare with the
reference. argv: STAGE CONFIG_JSON with ``configs``, ``resolution``, ``images`` (path prefix),
``distance`` and ``time_bake`` (also time ``bake_scene`` once)."""
import dataclasses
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
    view = dolly(base, resolve_view(base.cameras(), base.render_settings(), diag, None, None,
                                    tuple(cfg["resolution"])), cfg.get("distance", 1.0))
    out = {}
    names = list(cfg["configs"])
    for i, name in enumerate([names[0]] + names):  # the first render warms up (texture loads, page cache)
        c = cfg["configs"][name]
        options = RenderOptions(**c.get("options", {}))
        settings = filter_settings(FilterSettings, c.get("filters", {}))
        c0 = time.process_time()
        t0 = time.perf_counter()
        scene = apply_filters(base, diag, view, settings, options)
        scene.hair_prims()
        t1 = time.perf_counter()
        result = render_scene(scene, view, options)
        t2 = time.perf_counter()
        cpu = time.process_time() - c0
        if i == 0:
            continue
        fs = filter_stats(scene)
        np.save(cfg["images"] + "." + str(names.index(name)) + ".npy", np.asarray(result.rgba, np.float32))
        times = result.stats["times"]
        out[name] = {"filters_s": t1 - t0, "tessellate_s": times["tessellate"], "raster_s": times["raster"],
                     "total_s": t2 - t0, "cpu_s": cpu, "hairs_tessellated": result.stats["hairs_rendered"],
                     "segments": result.stats["segments"], "fragments": result.stats["fragments"],
                     "hairs_culled": fs["hairs_culled"], "hairs_lod_dropped": fs["hairs_lod_dropped"],
                     "hairs_clipped": fs["hairs_clipped"], "self_shadow": result.stats.get("self_shadow")}
    extra = {"configs": out, "resolution": [view.width, view.height], "defaults": dataclasses.asdict(RenderOptions())}
    if cfg.get("time_bake"):  # what the bake costs (the voxel method's price, once per stage and frame)
        from hairusd.bake.selfshadow import bake_scene
        t0 = time.perf_counter()
        bake_scene(base)
        extra["bake_s"] = time.perf_counter() - t0
    emit(sum(v["total_s"] for v in out.values()), import_rss, extra)


if __name__ == "__main__":
    main(*sys.argv[1:])
