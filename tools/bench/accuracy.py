"""Speed against error, one knob at a time: tessellation tolerance and piece length (``tolerance``),
culling angles and LOD density (``cull-lod``), the self-shadow method (``selfshadow``), each on the baked
sample stages, timed and compared with the stage's ``hairusd render --reference`` image (cached under
--work/reference/) and with the knob's own baseline (converged tessellation; no filters)."""
from __future__ import annotations

import json
import os
import statistics
from pathlib import Path

from bench.fmt import err, si
from bench.harness import machine, median, run_child, say
from bench.metrics import image_errors
from bench.stages import ensure_baked, file_digest, sample_stage

STAGES = ("hairball", "furball", "longhair")
RESOLUTION = (160, 120)
REFERENCE_VERSION = 2  # bump when the reference's look changes: cached reference images are rebuilt

TOLERANCES = (0.1, 0.25, 0.5, 1.0, 2.0, 4.0)
# at 160x120 the sample stages' spans are a pixel or two long and every setting gives one piece per
# span: a close-up at 320x240 (the camera at 0.4x its distance) is where the knobs act
TOLERANCE_RESOLUTION = (320, 240)
TOLERANCE_DISTANCE = 0.4
MAX_PIECES = (4.0, 8.0, 16.0, 32.0, 0.0)  # 0: off
CONVERGED = "converged (tolerance 0.02, piece 2)"
RENDER_OPTIONS_DEFAULTS = {"tolerance_px": 0.5, "max_piece_px": 16.0}  # checked against RenderOptions() (tolerance)

CULL_ANGLES = ((45.0, 90.0), (60.0, 100.0), (90.0, 125.0), (110.0, 150.0), (135.0, 180.0))
LOD_DENSITIES = (2.0, 4.0, 8.0, 16.0, 32.0, 64.0)
LOD_DEFAULT = 16.0

SELF_SHADOW_CONFIGS = {
    "none": {"options": {"self_shadow": "none"}, "filters": {"clip": True, "cull": False, "lod": False}},
    "skin normal": {"options": {"self_shadow": "skin"}, "filters": {"clip": True, "cull": False, "lod": False}},
    "voxel bake": {"options": {"self_shadow": "bake"}, "filters": {"clip": True, "cull": False, "lod": False}},
}

HELP = {"tolerance": "tessellation tolerance and max piece length: time and error against the reference",
        "cull-lod": "culling angles and LOD densities: time and error against the reference and the unfiltered render",
        "selfshadow": "self-shadow methods (none, skin normal, voxel bake): time and error against the reference"}


def add_arguments(p):
    p.add_argument("--stages", nargs="+", default=list(STAGES), choices=list(STAGES),
                   help="sample stages (default: all three), baked once into --work")


def ensure_reference_image(work: Path, stage: Path, res: tuple[int, int], distance: float = 1.0) -> tuple[Path, dict]:
    """``work/reference/<stage>_<W>x<H>.npy``: the stage's `--reference` render (premultiplied RGBA), built
    once (tens of seconds at 160x120) and cached with what it was made from and how long it took."""
    out = work / "reference"
    out.mkdir(parents=True, exist_ok=True)
    path = out / (f"{stage.stem}_{res[0]}x{res[1]}" + (f"_d{distance:g}" if distance != 1.0 else "") + ".npy")
    meta = path.with_suffix(".json")
    src = stage.with_name(stage.name + ".src")
    digest = f"v{REFERENCE_VERSION} " + file_digest(stage) + (" " + src.read_text().strip() if src.is_file() else "")
    if path.is_file() and meta.is_file():
        info = json.loads(meta.read_text())
        if info.get("digest") == digest:
            return path, info
    say(f"rendering the reference of {stage.name} at {res[0]}x{res[1]}"
        + (f", camera at {distance:g}x its distance" if distance != 1.0 else "") + " (once; cached) ...")
    tmp = path.with_name(f".{path.stem}.tmp{os.getpid()}.npy")
    r = run_child("reference_render", stage, work, timeout=1800,
                  args=(json.dumps({"resolution": list(res), "save": str(tmp), "distance": distance}),))
    os.replace(tmp, path)
    info = {"digest": digest, "wall_s": r["wall_s"], "times": r["times"], "peak_rss_mb": r["peak_rss_mb"],
            "others_cpu": r["others_cpu"], "hairs_rendered": r["hairs_rendered"]}
    meta.write_text(json.dumps(info, indent=1) + "\n")
    say(f"  reference in {r['wall_s']:.1f} s")
    return path, info


def accuracy_case(work: Path, label: str, stage: Path, configs: dict, baseline: str | None, repeat: int,
                  res: tuple[int, int] = RESOLUTION, time_bake: bool = False, distance: float = 1.0) -> dict:
    """Every config of one stage rendered in fresh processes (interleaved, `repeat` rounds), timed, and
    compared with the stage's reference render (and with the `baseline` config's image, if given)."""
    import numpy as np
    ref_path, ref_info = ensure_reference_image(work, stage, res, distance)
    ref = np.load(ref_path).astype(np.float64)
    images = work / f".accuracy_{os.getpid()}"
    cfg = {"configs": configs, "resolution": list(res), "images": str(images), "time_bake": time_bake,
           "distance": distance}
    runs = []
    for i in range(repeat):
        runs.append(run_child("accuracy_renders", stage, work, timeout=900, args=(json.dumps(cfg),)))
        say(f"  {label}: run {i + 1}/{repeat}: {runs[-1]['wall_s']:.2f} s")
    imgs = {}
    for k, name in enumerate(configs):
        f = Path(f"{images}.{k}.npy")
        imgs[name] = np.load(f)
        f.unlink()
    rows = {}
    for name in configs:
        per = [r["configs"][name] for r in runs]
        med = {k: statistics.median(p[k] for p in per) for k in ("filters_s", "tessellate_s", "raster_s",
                                                                   "total_s", "cpu_s")}
        one = per[0]
        rows[name] = {"config": configs[name],
                      **{k: one[k] for k in ("hairs_tessellated", "segments", "fragments", "hairs_culled",
                                             "hairs_lod_dropped", "hairs_clipped", "self_shadow")},
                      **med, "vs_reference": image_errors(imgs[name], ref),
                      "vs_baseline": image_errors(imgs[name], imgs[baseline].astype(np.float64))
                      if baseline and name != baseline else None}
    case = {"stage": label, "path": str(stage), "resolution": list(res), "distance": distance, "baseline": baseline,
            "configs": rows, "runs": [{"wall_s": r["wall_s"], "others_cpu": r.get("others_cpu")} for r in runs],
            "reference": ref_info, "others_cpu_median": median([r.get("others_cpu") for r in runs]),
            "render_defaults": runs[0]["defaults"]}
    if time_bake:
        case["bake_s_median"] = statistics.median(r["bake_s"] for r in runs)
    return case


def _stages(work: Path, names) -> list[tuple[str, Path]]:
    return [(name, ensure_baked(work, sample_stage(name))) for name in names]


def tolerance_configs() -> dict:
    d = RENDER_OPTIONS_DEFAULTS
    configs = {CONVERGED: {"options": {"tolerance_px": 0.02, "max_piece_px": 2.0}}}
    for t in TOLERANCES:
        name = f"tolerance {t:g}" + (" (default)" if t == d["tolerance_px"] else "")
        configs[name] = {"options": {"tolerance_px": t}}
    for p in MAX_PIECES:
        if p == d["max_piece_px"]:
            continue  # the default row of the tolerance sweep
        configs[f"max piece {p:g}" if p else "max piece off"] = {"options": {"max_piece_px": p}}
    return configs


def filter_curve_configs() -> dict:
    configs = {"no filters": {"filters": {"clip": False, "cull": False, "lod": False}},
               "clip only": {"filters": {"clip": True, "cull": False, "lod": False}},
               "cull per hairtype (default)": {"filters": {"clip": True, "cull": True, "lod": False}}}
    for lo, hi in CULL_ANGLES:
        configs[f"cull {lo:g}-{hi:g}"] = {"filters": {"clip": True, "cull": True, "lod": False,
                                                      "cull_angles": [lo, hi]}}
    for dens in LOD_DENSITIES:
        configs[f"LOD {dens:g}" + (" (default)" if dens == LOD_DEFAULT else "")] = {
            "filters": {"clip": True, "cull": False, "lod": True, "lod_hairs_per_pixel": dens}}
    configs["all defaults"] = {"filters": {}}
    return configs


def run_tolerance(args) -> dict:
    work = Path(args.work).resolve()
    work.mkdir(parents=True, exist_ok=True)
    record = {"benchmark": "tolerance", "repeat": args.repeat, "cases": [],
              "note": "scene filters and self-shadowing at their defaults (the stages baked); only the knob varies"}
    for name, path in _stages(work, args.stages):
        case = accuracy_case(work, name, path, tolerance_configs(), CONVERGED, args.repeat,
                             res=TOLERANCE_RESOLUTION, distance=TOLERANCE_DISTANCE)
        wrong = {k: (v, case["render_defaults"].get(k)) for k, v in RENDER_OPTIONS_DEFAULTS.items()
                 if case["render_defaults"].get(k) != v}
        if wrong:
            raise SystemExit(f"RenderOptions defaults changed (the benchmark's, the library's): {wrong}; "
                             "update bench.accuracy.RENDER_OPTIONS_DEFAULTS")
        record["cases"].append(case)
        print("\n" + table(case, "setting"))
    record["machine"] = machine(work)
    return record


def run_cull_lod(args) -> dict:
    work = Path(args.work).resolve()
    work.mkdir(parents=True, exist_ok=True)
    record = {"benchmark": "cull-lod", "repeat": args.repeat, "cases": []}
    for name, path in _stages(work, args.stages):
        case = accuracy_case(work, name, path, filter_curve_configs(), "no filters", args.repeat)
        record["cases"].append(case)
        print("\n" + table(case, "filters"))
    record["machine"] = machine(work)
    return record


def run_selfshadow(args) -> dict:
    work = Path(args.work).resolve()
    work.mkdir(parents=True, exist_ok=True)
    record = {"benchmark": "selfshadow", "repeat": args.repeat, "cases": [],
              "note": "clipping on, culling and LOD off in every row (culling needs the bake): only the "
                      "self-shadow method differs"}
    for name, path in _stages(work, args.stages):
        case = accuracy_case(work, name, path, SELF_SHADOW_CONFIGS, None, args.repeat, time_bake=True)
        record["cases"].append(case)
        print("\n" + table(case, "self-shadow method"))
    record["machine"] = machine(work)
    return record


# -- the report's tables ------------------------------------------------------------------------------
def table(case: dict, what: str) -> str:
    w, h = case["resolution"]
    base = case.get("baseline")
    ref = case["reference"]
    first = next(iter(case["configs"].values()))
    d = case.get("distance", 1.0)
    lines = [f"**{case['stage']}**, {w}x{h}" + (f", close-up (camera at {d:g}x its distance)" if d != 1.0 else "")
             + f"; reference render {ref['wall_s']:.1f} s; medians of the runs"
             + (f"; `vs {base}`: error against that row's image" if base else ""), "",
             f"| {what} | hairs | segments | fragments | render (s) | tessellate (s) | CPU (s) | speed-up (CPU) "
             "| MAE | FLIP | light | alpha |" + (" MAE vs baseline | FLIP vs baseline |" if base else ""),
             "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|" + ("---:|---:|" if base else "")]
    ref_cpu = case["configs"][base]["cpu_s"] if base else first["cpu_s"]
    for name, r in case["configs"].items():
        v = r["vs_reference"]
        lines.append(f"| {name} | {si(r['hairs_tessellated'])} | {si(r['segments'])} | {si(r['fragments'])} "
                     f"| {r['total_s']:.3f} | {r['tessellate_s']:.3f} | {r['cpu_s']:.3f} "
                     f"| {ref_cpu / max(r['cpu_s'], 1e-9):.2f}x | {err(v, 'mae', '.4f')} | {err(v, 'flip', '.4f')} "
                     f"| {err(v, 'light_ratio', '.3f')} | {err(v, 'alpha_ratio', '.3f')} |"
                     + (f" {err(r['vs_baseline'], 'mae', '.4f')} | {err(r['vs_baseline'], 'flip', '.4f')} |"
                        if base else ""))
    if "bake_s_median" in case:
        lines += ["", f"The voxel bake itself (`bake_scene`, default resolution, K = 64): "
                      f"{case['bake_s_median']:.2f} s, once per stage (and frame) and not in the render times."]
    return "\n".join(lines)


INTRO = (
    "Each knob on its own (the rest as each section says), on the sample stages baked (`hairusd bake`, "
    "cached in the work folder), at 160x120 (the tessellation sweep: a 320x240 close-up). Error: mean absolute "
    "error (MAE) of premultiplied linear RGBA against "
    "the stage's `hairusd render --reference` image at the same camera and resolution (every hair, "
    "uniform fine tessellation, exact compositing, 16 spp, self-shadowing counted through the actual "
    "strands; cached in `bench_out/reference/`), and mean FLIP (NVIDIA's `flip-evaluator`, LDR, 67 "
    "pixels per degree) of the two images over black in sRGB, as the PNGs show them. `light` and "
    "`alpha`: the image's sum of RGB and of alpha over the reference's. Times: the render (filters + "
    "tessellation + raster) in a warm process, median of the fresh-process runs; at this size they are "
    "tens of milliseconds and noisy, the segment and fragment counts are exact. Commands: `python "
    "tools/bench.py tolerance|cull-lod|selfshadow`, or `python tools/bench.py report --sections "
    "tolerance,cull-lod,selfshadow` to merge them into this report.")
TOLERANCE_TEXT = (
    "Adaptive tessellation splits each segment until its projected control polygon is within "
    "`tolerance_px` of the chord, and no piece is longer than `max_piece_px` on screen (shading is "
    "per vertex). At 160x120 the sample stages' spans are a pixel or two long and every setting gives "
    "the same pieces, so this sweep is a close-up: 320x240 with the camera at 0.4x its distance "
    "(reference at the same view). `vs baseline`: against the same fast path with a converged tessellation "
    "(tolerance 0.02 px, pieces <= 2 px), which isolates the knob from the other approximations "
    "(self-shadow model, culling, LOD), whose error is the floor of the MAE column.")
CULL_LOD_TEXT = (
    "Hair culling by the baked self-shadow normal (fade from the first angle to the second, between "
    "the normal and the view; `per hairtype` is each hairtype's `cullFadeAngle`/`cullAngle`) with LOD "
    "off, and LOD at several densities (hairs kept per pixel where denser) with culling off; clipping "
    "on in both. `vs baseline`: against the unfiltered render (`no filters`), i.e. what the filter "
    "alone changes; MAE: against the reference, where the self-shadow model's error is the floor. "
    "The same filters at 640x480 and other camera distances: `python tools/bench.py filters`.")
SELF_SHADOW_TEXT = (
    "`--self-shadow none|skin|bake`. Skin normal: the sphere model with the normal of the skin "
    "vertex nearest each root (the stage's meshes; the first segment's direction where there is "
    "none) and as depth the share of the hair's width x length above the point's height over the skin, "
    "scaled by the hair layer's optical depth ((pi/4) x hair area per skin area, the density from the "
    "roots near each root, the area thinned by (R / (R + height))^2 with the skin mesh's curvature 1/R "
    "under the root): no bake, computed at render "
    "time (in the tessellate time). Voxel bake: the stage's `hairusd bake` data. Clipping on, culling "
    "and LOD off in every row, so that only the self-shadowing differs. The plot's last column: "
    "these rows, MAE and FLIP against CPU time.")


def markdown(records: dict, plots: dict) -> list[str]:
    """The report's accuracy sections (each only when its record is there)."""
    doc = []
    if not any(records.get(k) for k in ("tolerance", "cull-lod", "selfshadow")):
        return doc
    doc += ["## Speed against error (issue 7)", "", INTRO, ""]
    if plots.get("accuracy_knobs"):
        doc += [f"![time against error per knob]({plots['accuracy_knobs']})", ""]
    for key, title, text, what in (
            ("tolerance", "### Tessellation: `tolerance_px` and `max_piece_px`", TOLERANCE_TEXT, "setting"),
            ("cull-lod", "### Culling angles and LOD density", CULL_LOD_TEXT, "filters"),
            ("selfshadow", "### Self-shadow method: none, skin normal, voxel bake", SELF_SHADOW_TEXT,
             "self-shadow method")):
        rec = records.get(key)
        if rec:
            doc += [title, "", text, ""]
            for case in rec["cases"]:
                doc += [table(case, what), ""]
    return doc
