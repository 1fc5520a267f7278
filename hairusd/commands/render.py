"""`hairusd render`: a stage's hair to OpenEXR (+ PNG), one file per frame.

The scene filters (clip, cull, LOD: hairusd.scene.filters) wrap the scene index once the view is known;
``--no-clip``, ``--no-cull`` and ``--no-lod`` switch them off, and ``--json-stats`` reports what each
one dropped.
"""
from __future__ import annotations

import concurrent.futures
import json
import os
import resource
import sys
import time
from pathlib import Path

from hairusd import __version__
from hairusd.commands import frame_list, progress_bar
from hairusd.errors import Diagnostics, InputError
from hairusd.io.images import write_exr_and_png
from hairusd.render.delegate import RenderOptions
from hairusd.render.frame import hair_bounds, prefetch_hairtype_tables, render_scene
from hairusd.render.reference import REFERENCE_SPP, reference_options, render_reference
from hairusd.render.view import resolve_view
from hairusd.scene.filters import FilterSettings, apply_filters, filter_stats
from hairusd.scene.pipeline import build_scene
from hairusd.stage.reader import open_stage
from hairusd.sample import default_stage_path


def _frame_path(base: str, frame: float | None, many: bool) -> str:
    if not many:
        return base
    stem, ext = os.path.splitext(base)
    number = f"{int(frame):04d}" if float(frame).is_integer() else f"{frame:09.3f}"
    return f"{stem}.{number}{ext}"


def _peak_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def filter_settings(args) -> FilterSettings:
    """The scene filters the command line asks for."""
    angles = getattr(args, "cull_angles", None)
    if angles is not None:
        lo, hi = (float(a) for a in angles)
        if not (0.0 <= lo <= hi <= 180.0):
            raise InputError(f"--cull-angles {lo:g} {hi:g}: need 0 <= LO <= HI <= 180 (degrees)")
        angles = (lo, hi)
    density = getattr(args, "lod_density", None)
    if density is not None and not density > 0:
        raise InputError(f"--lod-density {density:g}: must be positive")
    settings = FilterSettings(clip=not getattr(args, "no_clip", False), cull=not getattr(args, "no_cull", False),
                              lod=not getattr(args, "no_lod", False), cull_angles=angles)
    if density is not None:
        settings.lod_hairs_per_pixel = float(density)
    return settings


def run(args) -> int:
    stage_path = args.stage or str(default_stage_path())
    t_open = time.perf_counter()
    stage = open_stage(stage_path)
    t_open = time.perf_counter() - t_open  # counted in the first frame's read (and total)
    diag = Diagnostics(strict=args.strict)
    frames = frame_list(args.frames, args.frame)
    options = RenderOptions(min_width_px=max(0.0, float(getattr(args, "min_width", 0.0) or 0.0)),
                            self_shadow=getattr(args, "self_shadow", None) or "auto")
    tolerance = getattr(args, "tolerance", None)
    if tolerance is not None:
        if not tolerance > 0.0:
            raise InputError(f"--tolerance {tolerance:g}: must be a positive number of pixels")
        options.tolerance_px = float(tolerance)
    settings = filter_settings(args)
    spp = max(1, int(args.spp or 1))
    reference = bool(getattr(args, "reference", False))
    if reference:  # the ground truth: every hair, uniform fine tessellation, exact, 16 spp, true shadows
        options = reference_options(options)
        settings = FilterSettings.off()
        spp = max(spp, REFERENCE_SPP)
    notes: list[str] = []
    warned_unbaked = False
    all_stats = []
    for frame in frames:
        t0 = time.perf_counter() - t_open
        t_open = 0.0
        scene = build_scene(stage, time=frame, diagnostics=diag)
        hair = scene.hair_prims()
        t_read = time.perf_counter() - t0
        view = resolve_view(scene.cameras(), scene.render_settings(), diag, args.camera, args.settings,
                            tuple(args.resolution) if args.resolution else None,
                            frame_bounds=hair_bounds(scene) if not scene.cameras() else None)
        if not hair:
            diag.warn(f"{stage_path}: no renderable hair; the image shows meshes only")
        out = args.output or (view.product_name and os.path.basename(view.product_name)) or \
            f"{Path(stage_path).stem}.exr"
        if not out.lower().endswith(".exr"):
            out = os.path.splitext(out)[0] + ".exr"
        out = _frame_path(out, frame if frame is not None else 0, len(frames) > 1)
        scene = apply_filters(scene, diag, view, settings, options)
        # the hairtype tables do not need the filters: they are built on a thread while the filters'
        # core calls run without the GIL, and render_scene takes them
        with concurrent.futures.ThreadPoolExecutor(max_workers=1) as pool:
            tables = prefetch_hairtype_tables(hair, pool, diag)
            scene.hair_prims()
            fstats = filter_stats(scene)
            if fstats["cull_unbaked_prims"] and not notes:
                unbaked = fstats["cull_unbaked_prims"]
                more = f" and {len(unbaked) - 1} more prim(s)" if len(unbaked) > 1 else ""
                notes.append(f"{unbaked[0]}{more} without a self-shadow bake: rendered unculled "
                             f"(run 'hairusd bake' to cull)")
                print(f"hairusd: note: {notes[-1]}", file=sys.stderr)
            if options.self_shadow == "bake" and not reference and not warned_unbaked:
                unbaked = [h.path for h in scene.hair_prims() if not h.baked]
                warned_unbaked = bool(unbaked)
                if unbaked:
                    more = f" and {len(unbaked) - 1} more prim(s)" if len(unbaked) > 1 else ""
                    diag.warn(f"--self-shadow bake: {unbaked[0]}{more} without a self-shadow bake: rendered without "
                              "self-shadowing (run 'hairusd bake', or use --self-shadow skin)")
            with progress_bar(len(hair), "tessellate", "prim") as bar:
                draw = render_reference if reference else render_scene  # the reference: the oracle's shadows
                result = draw(scene, view, options, progress=bar, spp=spp, hairtype_tables=tables)
        t1 = time.perf_counter()
        times = dict(result.stats.pop("times"), read=t_read)
        for name, secs in fstats["time_s"].items():
            times[f"filter_{name}"] = secs
        header = {
            "hairusd:version": __version__, "hairusd:stage": stage_path, "hairusd:camera": view.camera_path,
            "hairusd:settings": view.settings_path or "", "hairusd:frame": "default" if frame is None else frame,
            "hairusd:time_s": json.dumps({k: round(v, 4) for k, v in times.items()}),
            "hairusd:tolerance_px": options.tolerance_px,
        }
        origin = (view.data_window[0], view.data_window[1]) if view.data_window else (0, 0)
        write_exr_and_png(out, result.rgba, result.depth, result.hair_id, result.transmittance, half=not args.float,
                          attributes=header, display=(view.width, view.height), origin=origin)
        times["write"] = time.perf_counter() - t1
        times["total"] = time.perf_counter() - t0
        stats = {
            "stage": stage_path, "output": out, "frame": frame, "camera": view.camera_path,
            "resolution": [view.width, view.height],
            "hairs_total": result.stats["hairs_total"], "hairs_clipped": fstats["hairs_clipped"],
            "hairs_culled": fstats["hairs_culled"], "hairs_lod_dropped": fstats["hairs_lod_dropped"],
            "hairs_rendered": result.stats["hairs_rendered"],
            "hairs_occluded": result.stats.get("hairs_occluded", 0),
            "hairs_cull_faded": fstats["hairs_cull_faded"], "hairs_lod_faded": fstats["hairs_lod_faded"],
            "lod_mean_fraction": fstats["lod_mean_fraction"],
            "self_shadow": {"requested": "reference (through the strands)" if reference else options.self_shadow,
                            "prims": dict(result.stats["self_shadow"])},
            "filters": {"clip": settings.clip, "cull": settings.cull and fstats["cull_baked_prims"] > 0,
                        "lod": settings.lod, "cull_angles": list(settings.cull_angles) if settings.cull_angles
                        else "per hairtype", "min_width_px": options.min_width_px},
            "segments": result.stats["segments"], "fragments": result.stats["fragments"],
            "fragments_composited": result.stats["composited"],
            "max_depth_complexity": result.stats["max_depth_complexity"],
            "time_s": {k: round(v, 4) for k, v in times.items()}, "peak_rss_mb": round(_peak_rss_mb(), 1),
            "warnings": list(diag.lines), "notes": list(notes),
        }
        all_stats.append(stats)
        # the scene's arrays are views into the stage's memory-mapped crate file: drop them before
        # the stage closes, which would otherwise copy each one still referenced out of the mapping
        # (page by page, each fault a TLB shootdown: 2-3 s of system time at 1M hairs)
        del scene, hair, result
        print(f"hairusd: wrote {out} ({view.width}x{view.height}, {stats['hairs_rendered']} hairs, "
              f"{times['total']:.2f} s)", file=sys.stderr)
    if args.json_stats:
        Path(args.json_stats).write_text(json.dumps(all_stats[0] if len(all_stats) == 1 else all_stats, indent=2))
    return 0
