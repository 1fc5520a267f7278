"""The filters benchmark: the scene filters (clip, cull, LOD) at three camera distances on baked sample
stages: hairs tessellated, time, and the image error each filter costs against the unfiltered render."""
from __future__ import annotations

import json
import os
import statistics
from pathlib import Path

from bench.fmt import hairs_label, si
from bench.harness import machine, median, run_child, say
from bench.stages import ensure_baked, ensure_sample_bench, sample_stage

HELP = "scene filters (clip, cull, LOD): time and hairs tessellated vs the image error each costs"
CONFIGS = {  # name: FilterSettings keyword arguments
    "full": dict(clip=False, cull=False, lod=False),
    "clip": dict(clip=True, cull=False, lod=False),
    "cull": dict(clip=False, cull=True, lod=False),
    "cull 90-125": dict(clip=False, cull=True, lod=False, cull_angles=(90.0, 125.0)),
    "lod": dict(clip=False, cull=False, lod=True),
    "all": dict(clip=True, cull=True, lod=True),
}
VIEWS = {"default": 1.0, "close-up": 0.3, "far": 3.0}  # camera distance to its look-at point, x


def add_arguments(p):
    p.add_argument("--stages", nargs="+", default=["furball", "longhair"], choices=["furball", "longhair", "hairball"],
                   help="sample stages (default furball longhair); baked once into --work")
    p.add_argument("--hairs", type=int, help="use the furball benchmark stage with this many hairs instead")
    p.add_argument("--resolution", type=int, nargs=2, metavar=("W", "H"), help="default: the stage's (640 480)")


def _case(work: Path, label: str, path: Path, view_name: str, distance: float, args) -> dict:
    import numpy as np
    images = work / f".filters_{os.getpid()}"
    cfg = {"configs": CONFIGS, "distance": distance, "resolution": args.resolution, "images": str(images)}
    runs = []
    for i in range(args.repeat):
        runs.append(run_child("filter_renders", path, work, args=(json.dumps(cfg),)))
        say(f"  {label} {view_name}: run {i + 1}/{args.repeat}: {runs[-1]['wall_s']:.2f} s")
    imgs = {}
    for name in CONFIGS:
        f = Path(f"{images}.{name.replace(' ', '_')}.npy")
        imgs[name] = np.load(f)
        f.unlink()
    full = imgs["full"]
    rows = {}
    for name in CONFIGS:
        per = [r["configs"][name] for r in runs]
        med = {k: statistics.median(p[k] for p in per) for k in ("filters_s", "tessellate_s", "raster_s",
                                                                   "total_s", "cpu_s")}
        one = per[0]
        diff = np.abs(imgs[name] - full)
        rows[name] = {**{k: one[k] for k in ("hairs_total", "hairs_tessellated", "segments", "fragments",
                                             "hairs_clipped", "hairs_culled", "hairs_lod_dropped",
                                             "lod_mean_fraction")},
                      **med, "mae": float(diff.mean()), "mae_rgb": float(diff[..., :3].mean()),
                      "p999_abs_error": float(np.quantile(diff, 0.999)),
                      "alpha_ratio": float(imgs[name][..., 3].sum() / max(full[..., 3].sum(), 1e-30))}
    return {"stage": label, "path": str(path), "view": view_name, "distance": distance,
            "resolution": runs[0]["resolution"], "configs": rows,
            "others_cpu_median": median([r.get("others_cpu") for r in runs])}


def run(args) -> dict:
    work = Path(args.work).resolve()
    work.mkdir(parents=True, exist_ok=True)
    stages = []
    for name in args.stages:
        if args.hairs and name == "furball":
            stages.append((f"furball {hairs_label(args.hairs)}",
                           ensure_baked(work, ensure_sample_bench(work, "furball", args.hairs))))
        else:
            stages.append((name, ensure_baked(work, sample_stage(name))))
    record = {"benchmark": "filters", "repeat": args.repeat, "resolution": args.resolution, "cases": []}
    for label, path in stages:
        for view_name, distance in VIEWS.items():
            case = _case(work, label, path, view_name, distance, args)
            record["cases"].append(case)
            print("\n" + table(case))
    record["machine"] = machine(work)
    return record


def table(case: dict) -> str:
    full = case["configs"]["full"]
    w, h = case["resolution"]
    lines = [f"{case['stage']}, {case['view']} view (camera {case['distance']:g}x its distance), {w}x{h}; "
             f"median of the runs; error against the full render",
             "", "| filters | hairs tessellated | segments | fragments | filters (s) | tessellate (s) | raster (s) "
             "| total (s) | CPU (s) | speed-up (CPU) | MAE | alpha |",
             "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for name, r in case["configs"].items():
        lines.append(f"| {name} | {r['hairs_tessellated']} | {si(r['segments'])} | {si(r['fragments'])} "
                     f"| {r['filters_s']:.3f} | {r['tessellate_s']:.3f} | {r['raster_s']:.3f} | {r['total_s']:.3f} "
                     f"| {r['cpu_s']:.3f} | {full['cpu_s'] / max(r['cpu_s'], 1e-9):.2f}x | {r['mae']:.4f} "
                     f"| {r['alpha_ratio']:.3f} |")
    return "\n".join(lines)
