"""The bake benchmark: (a) ``hairusd bake --resolution 128 --directions 64`` on a copy of 100k/300k/1M-hair
stages end to end, peak RSS; (b) speed vs error for resolutions 32/64/128/256 x K 16/64/256 against the
ray-marched ground truth (bench.ground_truth); (c) the sphere model's attenuation against ground-truth
transmittance."""
from __future__ import annotations

import json
import os
import shutil
import time
from pathlib import Path

from bench import ground_truth
from bench.fmt import fmt, hairs_label, si
from bench.harness import machine, medians, run_child, run_cli, run_module, say
from bench.metrics import CONE_REL
from bench.stages import ensure_sample_bench, ensure_thin_furball, file_digest

HELP = "bake the furball benchmark stage: 1M hairs end to end, speed vs error, transmittance"
RESOLUTIONS = (32, 64, 128, 256)
DIRECTIONS = (16, 64, 256)
PLOTTED = (128, 64)  # the (resolution, K) row whose transmittances the scatter plot shows


def add_arguments(p):
    p.add_argument("--quick", action="store_true", help="one repetition, 100k and 1M only, 1000 reference points")
    p.add_argument("--accuracy-hairs", type=int, default=1_000_000,
                   help="hairs of the furball stage for the speed/error table (default 1000000)")
    p.add_argument("--accuracy-width-scale", type=float, default=0.05,
                   help="width factor of that stage (default 0.05: 1M thin hairs carry the material of 50k)")
    p.add_argument("--samples", type=int, default=None,
                   help="control points in the reference (default 2000; 1000 with --quick)")


def ensure_bake_reference(work: Path, stage: Path, samples: int,
                          res: int = ground_truth.RESOLUTION) -> tuple[Path, dict]:
    """The stage's ground truth (bench.ground_truth, in its own process), cached under the work folder."""
    digest = file_digest(stage)[:8]
    path = work / (f"bakeref_{stage.stem}_{samples}_r{res}_d{ground_truth.DIRECTIONS}_v{ground_truth.VERSION}"
                   f"_{digest}.npz")
    if not path.is_file() or not Path(str(path) + ".json").is_file():
        say(f"building the brute-force reference {path.name} (once; cached) ...")
        run_module("bench.ground_truth", [stage, path, samples, res], work, "reference")
    info = json.loads(Path(str(path) + ".json").read_text())
    say(f"  reference: {info['samples']} control points x {info['directions']} directions, grid "
        f"{'x'.join(map(str, info['grid']))}, built in {info['total_s']:.1f} s")
    return path, info


def reference_slab_check(work: Path) -> dict:
    """The ground truth's march against a closed form: 400k random straight hairs (width 2e-4, length 0.15)
    with centres uniform in a 4 x 4 x 0.8 slab; from a point at height z inside it, the optical depth
    towards the top along direction d is sigma (0.9 - z) / d_z (the smearing of the edge by the hair
    length conserves it). Cached under the work folder."""
    path = work / f"bakeref_slab_v{ground_truth.VERSION}.npz"
    if not path.is_file() or not Path(str(path) + ".json").is_file():
        stage = work / ".slab.usdc"
        run_module("bench.children.slab_stage", [stage], work, "slab stage")
        try:
            run_module("bench.ground_truth", [stage, path, 300, 256, 256], work, "slab reference")
        finally:
            stage.unlink(missing_ok=True)
    r = run_child("slab_check", path, work)
    return {k: r[k] for k in ("points", "sigma", "vertical", "60 deg")}


def _cli_case(work: Path, stage: Path, hairs: int, res: int, k: int, repeat: int) -> dict:
    runs = []
    for i in range(repeat):
        copy = work / f".bakecopy_{os.getpid()}.usdc"
        sib = copy.with_name(copy.stem + ".selfshadow.usdc")
        shutil.copyfile(stage, copy)
        try:
            wall, st = run_cli(["bake", str(copy), "--resolution", str(res), "--directions", str(k)], work)
        finally:
            for f in (copy, sib):
                if f.exists():
                    f.unlink()
        runs.append({"process_wall_s": wall, "time_s": st["time_s"], "peak_rss_mb": st["peak_rss_mb"],
                     "grid": st["grid"], "points": st["points"], "skin_voxels": st["skin_voxels"],
                     "scale": st.get("scale"), "voxel_size": st["voxel_size"], "others_cpu": st["others_cpu"]})
        say(f"  bake {hairs_label(hairs)} hairs {res}^3 K={k}: run {i + 1}/{repeat}: {st['time_s']['total']:.2f} s "
            f"in the CLI ({wall:.2f} s process), {st['peak_rss_mb']:.0f} MB")
    phases = sorted({p for r in runs for p in r["time_s"]})
    med = medians(runs, ["process_wall_s", "peak_rss_mb", "others_cpu", *(f"time_s.{p}" for p in phases)])
    return {"hairs": hairs, "resolution": res, "directions": k, "stage": str(stage), "median": med,
            "phases": phases, "grid": runs[0]["grid"], "points": runs[0]["points"], "scale": runs[0]["scale"],
            "runs": runs}


def _accuracy_row(work: Path, stage: Path, ref_path: Path, res: int, k: int, args) -> dict:
    """One (resolution, K) of the speed/error table: timed bakes, the first also compared with the reference."""
    runs = []
    for i in range(args.repeat):
        cfg = {"resolution": res, "directions": k}
        if i == 0:
            cfg["reference"] = str(ref_path)
        runs.append(run_child("bake_api", stage, work, timeout=900, args=(json.dumps(cfg),)))
        say(f"  bake {hairs_label(args.accuracy_hairs)} {res}^3 K={k}: run {i + 1}/{args.repeat}: "
            f"{runs[-1]['wall_s']:.3f} s (kernel {runs[-1]['stats']['time_s']['kernel']:.3f})")
    acc = runs[0]["accuracy"]
    model_T = acc.pop("model_T", None)
    for r in runs:
        r.pop("accuracy", None)
    row = {"resolution": res, "directions": k, "grid": runs[0]["stats"]["grid"]}
    if (res, k) == PLOTTED:
        row["model_T"] = model_T  # for the scatter plot; left out of results.json
    return {**row, "median": medians(runs, ["wall_s", "stats.time_s.gather", "stats.time_s.kernel",
                                            "peak_rss_mb", "others_cpu"]),
            "accuracy": acc, "runs": runs}


def run(args) -> dict:
    work = Path(args.work).resolve()
    work.mkdir(parents=True, exist_ok=True)
    t_start = time.perf_counter()
    sizes = [100_000, 1_000_000] if args.quick else [100_000, 300_000, 1_000_000]
    cli = []
    for n in sizes:  # (a) end to end through the CLI, on a copy (the bake adds a sublayer line)
        cli.append(_cli_case(work, ensure_sample_bench(work, "furball", n), n, 128, 64, args.repeat))
    # (b) + (c) speed vs error on a small stage, against the brute-force reference
    small = ensure_thin_furball(work, args.accuracy_hairs, args.accuracy_width_scale)
    samples = args.samples or (1000 if args.quick else 2000)
    ref_path, ref_info = ensure_bake_reference(work, small, samples)
    coarse_path, _ = ensure_bake_reference(work, small, samples, ground_truth.RESOLUTION // 2)
    slab = reference_slab_check(work)
    floor = run_child("reference_floor", ref_path, work, args=(str(coarse_path),))
    for key in ("wall_s", "peak_rss_mb", "vm_hwm_mb", "import_rss_mb"):
        floor.pop(key, None)
    table = [_accuracy_row(work, small, ref_path, res, k, args) for res in RESOLUTIONS for k in DIRECTIONS]
    record = {"benchmark": "bake", "repeat": args.repeat, "quick": bool(args.quick), "cli": cli,
              "accuracy_stage": str(small), "accuracy_hairs": args.accuracy_hairs, "reference": ref_info,
              "reference_path": str(ref_path), "reference_floor": floor,
              "reference_floor_resolution": ground_truth.RESOLUTION // 2,
              "accuracy_width_scale": args.accuracy_width_scale, "reference_slab_check": slab,
              "table": table, "machine": machine(work), "elapsed_s": time.perf_counter() - t_start}
    print("\n" + markdown(record))
    return record


# -- the report's tables ------------------------------------------------------------------------------
def _end_to_end(record: dict, rep: int) -> list[str]:
    lines = [f"### (a) end to end (`hairusd bake STAGE --resolution 128 --directions 64` on a copy of the furball "
             f"benchmark stage, median of {rep} fresh processes)", "",
             "| hairs | points | grid | read+gather (s) | kernel (s) | write (s) | total in CLI (s) | min (s) "
             "| process wall (s) | s per M points | peak RSS (MB) | others (CPUs) |",
             "|---:|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for c in record["cli"]:
        m = c["median"]
        lines.append(f"| {hairs_label(c['hairs'])} | {si(c['points'])} | {'x'.join(map(str, c['grid']))} "
                     f"| {fmt(m.get('time_s.gather'), '.3f')} | {fmt(m.get('time_s.kernel'), '.3f')} "
                     f"| {fmt(m.get('time_s.write'), '.3f')} | {fmt(m.get('time_s.total'), '.3f')} "
                     f"| {fmt(min(r['time_s']['total'] for r in c['runs']), '.3f')} "
                     f"| {fmt(m['process_wall_s'], '.2f')} | {fmt(m['time_s.total'] / c['points'] * 1e6, '.3f')} "
                     f"| {fmt(m['peak_rss_mb'], '.0f')} | {fmt(m.get('others_cpu'), '.2f')} |")
    lines += ["", "`total in CLI` is the command's own `time_s.total` (stage open to layer written); `process wall` "
              "adds the interpreter start and imports. `read+gather` is `bake_scene`'s gather phase (scene read, "
              "world points, weights). The phases do not add up to the total: the stage open and scene index, "
              "`bake_scene`'s work after the kernel (depth normalisation) and the layer authoring before the "
              "commit (`write`) are in no phase.", ""]
    return lines


def _speed_vs_error(record: dict, rep: int) -> list[str]:
    ri = record["reference"]
    lines = [f"### (b) speed vs error ({hairs_label(record['accuracy_hairs'])} hairs x 16 points furball with "
             f"widths x {record['accuracy_width_scale']:g}, {ri['samples']} sampled control points; Python API "
             f"`bake_scene`, median of {rep} fresh processes)", "",
             "Thin hairs: the widths are scaled so that 1M hairs carry the material of 50k sample-width hairs. With "
             "50k real hairs (strands ~0.1 apart, wider than the reference's voxel) the per-ray optical depth "
             "through the gaps between strands is so noisy that the least over 1000 directions says more about "
             "that noise than about the escape direction; 1M thin hairs make the material a fine-grained medium "
             "at the reference's resolution, and the table's times are those of a 1M-hair bake.", "",
             f"Reference: the hair's actual cubic curves sampled every <= {ri['voxel_size'] / 1.5:.3g} units "
             f"({si(ri['curve_samples'])} samples, width x arc length each) into a "
             f"{'x'.join(map(str, ri['grid']))} grid (voxel {ri['voxel_size']:.4f}, {ri['resolution']} on the "
             "longest axis, trilinear deposit + [1 2 1]/4 smoothing), sigma = pi/4 area/volume, ray-marched at "
             f"half-voxel steps along {ri['directions']} directions (Fibonacci, spacing "
             f"~{(4 * 3.14159 / ri['directions']) ** 0.5 * 57.3:.1f} deg) from each sampled control point; rays "
             "into the skin (the analytic ellipsoid) do not escape. Reference depth = the least optical depth; "
             "reference normal = its argmin direction, and (better conditioned) the escape-cone centroid: the "
             f"mean of the directions within {100 * CONE_REL:.0f}% of the least. Built in {ri['total_s']:.0f} s "
             "(cached under the work folder).", "",
             "| resolution | K | grid | time (s) | min (s) | kernel (s) | normal vs argmin: median (deg) | p90 "
             "| normal vs cone centroid: median (deg) | p90 | regret median | depth rel err median | p90 "
             "| depth bias median | depth vs ref along baked normal | normal into skin | scale | others (CPUs) |",
             "|---:|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for row in record["table"]:
        a, m = row["accuracy"], row["median"]
        lines.append(f"| {row['resolution']} | {row['directions']} | {'x'.join(map(str, row['grid']))} "
                     f"| {fmt(m['wall_s'], '.3f')} | {fmt(min(r['wall_s'] for r in row['runs']), '.3f')} "
                     f"| {fmt(m['stats.time_s.kernel'], '.3f')} "
                     f"| {a['normal_deg_median']:.1f} | {a['normal_deg_p90']:.1f} "
                     f"| {a['normal_cone_deg_median']:.1f} | {a['normal_cone_deg_p90']:.1f} "
                     f"| {fmt(a['regret_median'], '.3f')} | {a['depth_rel_median']:.3f} | {a['depth_rel_p90']:.3f} "
                     f"| {a['depth_bias_median']:+.3f} | {fmt(a['depth_along_rel_median'], '.3f')} "
                     f"| {100 * a['normal_into_skin']:.2f}% | {a['scale']:.2f} | {fmt(m.get('others_cpu'), '.2f')} |")
    fl = record.get("reference_floor")
    if fl:
        lines.append(f"| *reference {record['reference_floor_resolution']} vs {ri['resolution']}* | | | | | "
                     f"| *{fl['normal_deg_median']:.1f}* | *{fl['normal_deg_p90']:.1f}* "
                     f"| *{fl['normal_cone_deg_median']:.1f}* | *{fl['normal_cone_deg_p90']:.1f}* "
                     f"| *{fl['regret_median']:.3f}* | *{fl['depth_rel_median']:.3f}* | *{fl['depth_rel_p90']:.3f}* "
                     f"| *{fl['depth_bias_median']:+.3f}* | | | | |")
    a0 = record["table"][0]["accuracy"]
    lines += ["", f"Reference optical depth at the sampled points: median {a0['ref_tau_median']:.3f}, max "
              f"{a0['ref_tau_max']:.2f}. `time` is `bake_scene` (gather + kernel; the stage read before it and the "
              "layer write after it are not included). Depth error compares absolute optical depth (depth x scale "
              "of each bake) with the reference's least; bias = median of (baked - reference). Regret: the "
              "reference's optical depth along the *baked* normal over its least, minus 1. `depth vs ref along "
              "baked normal`: the baked depth against the reference's depth in the baked normal's direction (the "
              "depth error without the normal's). Normal into skin: baked normals whose ray meets the skin. The "
              "italic row is the reference against itself at half its resolution: errors near it are at the "
              "reference's own floor.", ""]
    sc = record.get("reference_slab_check")
    if sc:
        v, o = sc["vertical"], sc["60 deg"]
        lines += [f"Reference check against a closed form (400k random straight hairs in a slab, {sc['points']} "
                  "points inside it; optical depth to the top = sigma (0.9 - z) / d_z): reference / closed form = "
                  f"{v['median']:.3f} vertically (p10-p90 {v['p10']:.2f}-{v['p90']:.2f}: the randomness of the "
                  f"hairs), {o['median']:.3f} at 60 degrees. (Each point also sees its own hair, smoothed over "
                  "a voxel: about pi/4 w / (2 sigma_s sqrt(2 pi)) of optical depth; with 50k sample-width hairs "
                  "that is ~0.07 against a median depth of ~0.3, one more reason for the thin-hair stage, where it "
                  "is < 0.01.)",
                  ""]
    return lines


def _transmittance(record: dict) -> list[str]:
    show = [r for r in record["table"] if r["directions"] == 64]
    lights = list(show[0]["accuracy"]["transmittance"]) if show else []
    lines = ["### (c) the sphere model's attenuation against ground-truth transmittance", "",
             "Ground truth: exp(-tau_ref(L)) from each sampled control point towards a distant light L, tau_ref "
             "the reference march (hair only; \"with skin\" sets it to 0 where the ray meets the skin). Model: "
             "exp(-scale * t(L)), t(L) = -(1-d)(n.L) + sqrt(1 - (1-d)^2 (1-(n.L)^2)) with the baked n, d and "
             "scale (density 1: the reference's medium). `T=1 MAE` is the error of no self-shadowing at all.", "",
             "| resolution (K=64) | light | corr (hair) | MAE (hair) | T=1 MAE (hair) | corr (with skin) "
             "| MAE (with skin) | T=1 MAE (with skin) | skin-blocked | mean T ref (hair) | mean T model |",
             "|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for row in show:
        for name in lights:
            t = row["accuracy"]["transmittance"][name]
            if name != "all lights" and row["resolution"] != 128:
                continue
            lines.append(f"| {row['resolution']} | {name} | {fmt(t['corr_hair'], '.3f')} | {t['mae_hair']:.3f} "
                         f"| {t['mae_unshadowed_hair']:.3f} | {fmt(t['corr_skin'], '.3f')} | {t['mae_skin']:.3f} "
                         f"| {t['mae_unshadowed_skin']:.3f} | {100 * t['blocked']:.0f}% | {t['mean_ref_hair']:.3f} "
                         f"| {t['mean_model']:.3f} |")
    lines.append("")
    return lines


def markdown(record: dict, plots: dict | None = None) -> str:
    rep = record["repeat"]
    lines = _end_to_end(record, rep) + _speed_vs_error(record, rep)
    if plots and plots.get("bake_tradeoff"):
        lines += [f"![bake speed vs error]({plots['bake_tradeoff']})", ""]
    return "\n".join(lines + _transmittance(record))
