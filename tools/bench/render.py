"""The render benchmark: (a) 1M hairs x 16 points at 1920x1080 end to end through ``hairusd render
--json-stats`` (per-phase times, segments, fragments, fragments/s); (b) scaling 10k/100k/1M hairs at
1920x1080 and 640x480/1920x1080/3840x2160 at 100k; (c) what each optimisation buys against a plain path
on 20k hairs at 640x480 (RenderOptions through the Python API; time and the image's mean abs RGBA error
against the default), and (c') early termination at 1M (not with --quick)."""
from __future__ import annotations

import json
import os
import time
from pathlib import Path

from bench.fmt import fmt, hairs_label, si
from bench.harness import machine, medians, run_child, run_cli, say
from bench.stages import ensure_sample_bench

HELP = "render the furball benchmark stage: 1M hairs end to end, scaling, optimisations"
PHASES = ("read", "tessellate", "meshes", "raster", "write", "total")
DEFAULT_VARIANT = "default (adaptive, binning, early termination)"
VARIANTS = {  # (c): what each optimisation buys against a plain path, same stage, same run
    DEFAULT_VARIANT: {},
    "fixed tessellation (8 per span)": {"adaptive": False, "fixed_subdivisions": 8},
    "no binning": {"binning": False},
    "no early termination": {"early_termination": False},
    "plain (all three off)": {"adaptive": False, "fixed_subdivisions": 8, "binning": False,
                              "early_termination": False},
}


def add_arguments(p):
    p.add_argument("--quick", action="store_true", help="one repetition, no 1M early-termination comparison")
    p.add_argument("--opt-hairs", type=int, default=20_000, help="hairs for the optimisation table (default 20000)")
    p.add_argument("--opt-resolution", type=int, nargs=2, default=[640, 480], metavar=("W", "H"))


def _cli_case(work: Path, stage: Path, hairs: int, res: tuple[int, int], repeat: int) -> dict:
    out_dir = work / "render_out"
    out_dir.mkdir(exist_ok=True)
    runs = []
    for i in range(repeat):
        wall, st = run_cli(["render", str(stage), "-o", str(out_dir / f"furball_{hairs}_{res[0]}x{res[1]}.exr"),
                            "--resolution", str(res[0]), str(res[1])], work)
        runs.append({"process_wall_s": wall, "time_s": st["time_s"], "segments": st["segments"],
                     "fragments": st["fragments"], "fragments_composited": st.get("fragments_composited"),
                     "max_depth_complexity": st.get("max_depth_complexity"), "hairs_rendered": st["hairs_rendered"],
                     **{k: st.get(k) for k in ("hairs_total", "hairs_clipped", "hairs_culled", "hairs_lod_dropped")},
                     "peak_rss_mb": st["peak_rss_mb"], "others_cpu": st["others_cpu"]})
        say(f"  render {hairs_label(hairs)} hairs {res[0]}x{res[1]}: run {i + 1}/{repeat}: "
            f"{st['time_s']['total']:.2f} s in the CLI ({wall:.2f} s process), {st['fragments']} fragments")
    med = medians(runs, ["process_wall_s", *(f"time_s.{p}" for p in PHASES), "peak_rss_mb", "others_cpu"])
    first = runs[0]
    raster = med["time_s.raster"]
    return {"hairs": hairs, "resolution": list(res), "stage": str(stage), "median": med,
            "segments": first["segments"], "fragments": first["fragments"],
            "fragments_composited": first["fragments_composited"],
            "max_depth_complexity": first["max_depth_complexity"], "hairs_rendered": first["hairs_rendered"],
            "fragments_per_s_raster": first["fragments"] / raster if raster else None,
            "fragments_per_s_total": first["fragments"] / med["time_s.total"] if med["time_s.total"] else None,
            "runs": runs}


def _variant_record(options: dict, rs: list[dict]) -> dict:
    med = medians(rs, ["wall_s", "times.tessellate", "times.raster", "peak_rss_mb", "others_cpu"])
    compared = [r for r in rs if "mae_rgba" in r]
    return {"options": options, "median": med, "segments": rs[0]["segments"],
            "fragments": rs[0]["fragments"], "composited": rs[0]["composited"],
            "max_depth_complexity": rs[0]["max_depth_complexity"], "finite": all(r["finite"] for r in rs),
            "mae_rgba": max((r["mae_rgba"] for r in compared), default=None),
            "max_abs_rgba": max((r["max_abs_rgba"] for r in compared), default=None),
            "pixels_differing": max((r["pixels_differing"] for r in compared), default=None),
            "mean_rgba": rs[0]["mean_rgba"], "runs": rs}


def _variants(work: Path, stage: Path, res, repeat: int, variants: dict, label: str) -> dict:
    ref = work / f".render_default_{os.getpid()}.npy"
    names = list(variants)
    runs: dict[str, list] = {n: [] for n in names}
    try:
        for i in range(repeat):  # interleaved: every variant once per round
            for name in names:
                cfg = {"resolution": list(res), "options": variants[name]}
                if name == names[0] and i == 0:
                    cfg["save"] = str(ref)
                else:
                    cfg["compare"] = str(ref)
                r = run_child("render_api", stage, work, timeout=900, args=(json.dumps(cfg),))
                runs[name].append(r)
                say(f"  {label} {name}: run {i + 1}/{repeat}: {r['wall_s']:.3f} s "
                    f"(tessellate {r['times']['tessellate']:.3f}, raster {r['times']['raster']:.3f})")
    finally:
        if ref.exists():
            ref.unlink()
    out = {}
    base = None
    for name in names:  # the first variant is the default, the others' baseline
        rec = _variant_record(variants[name], runs[name])
        base = rec["median"]["wall_s"] if base is None else base
        rec["slowdown_vs_default"] = rec["median"]["wall_s"] / base if base else None
        out[name] = rec
    return {"stage": str(stage), "hairs": None, "resolution": list(res), "variants": out}


def run(args) -> dict:
    work = Path(args.work).resolve()
    work.mkdir(parents=True, exist_ok=True)
    t_start = time.perf_counter()
    hair_counts = [10_000, 100_000, 1_000_000]
    resolutions = [(640, 480), (1920, 1080), (3840, 2160)]
    stages = {n: ensure_sample_bench(work, "furball", n) for n in sorted({*hair_counts, 100_000, args.opt_hairs})}
    cases = []
    for n in hair_counts:  # (a) + (b) hairs at 1920x1080
        cases.append(_cli_case(work, stages[n], n, (1920, 1080), args.repeat))
    for res in resolutions:  # (b) resolutions at 100k
        if res != (1920, 1080):
            cases.append(_cli_case(work, stages[100_000], 100_000, res, args.repeat))
    opt = _variants(work, stages[args.opt_hairs], tuple(args.opt_resolution), args.repeat, VARIANTS,
                    f"{hairs_label(args.opt_hairs)}@{args.opt_resolution[0]}x{args.opt_resolution[1]}")
    opt["hairs"] = args.opt_hairs
    at_scale = None
    if not args.quick:  # early termination where depth complexity is realistic (the plain path is not affordable)
        names = [DEFAULT_VARIANT, "no early termination"]
        at_scale = _variants(work, stages[1_000_000], (1920, 1080), args.repeat,
                             {n: VARIANTS[n] for n in names}, "1M@1920x1080")
        at_scale["hairs"] = 1_000_000
    record = {"benchmark": "render", "repeat": args.repeat, "quick": bool(args.quick), "cases": cases,
              "optimisations": opt, "optimisations_at_scale": at_scale, "machine": machine(work),
              "elapsed_s": time.perf_counter() - t_start}
    print("\n" + markdown(record))
    return record


# -- the report's tables ------------------------------------------------------------------------------
def _case(record, hairs, res):
    for c in record["cases"]:
        if c["hairs"] == hairs and tuple(c["resolution"]) == tuple(res):
            return c
    return None


def _end_to_end(a: dict, rep: int) -> list[str]:
    m = a["median"]
    seen = {p for r in a["runs"] for p in r["time_s"]}
    filters = sorted(p for p in seen if p.startswith("filter"))
    phases = [p for p in PHASES[:1] if p in seen] + filters + [p for p in PHASES[1:] if p in seen] + \
        sorted(seen - set(PHASES) - set(filters))
    pm = medians(a["runs"], [f"time_s.{p}" for p in phases])
    lines = [f"### (a) 1M hairs x 16 points at 1920x1080, end to end (`hairusd render`, median of {rep} "
             "fresh processes)", "", "| phase | median (s) |", "|---|---:|"]
    for p in phases:
        lines.append(f"| {p} | {fmt(pm.get('time_s.' + p), '.3f')} |")
    lines += [f"| process wall (interpreter start + imports + the above) | {fmt(m['process_wall_s'], '.3f')} |",
              "", f"segments {si(a['segments'])}, fragments {si(a['fragments'])} "
              f"(composited {si(a['fragments_composited'] or 0)}, max depth complexity "
              f"{a['max_depth_complexity']}), **{si(a['fragments_per_s_raster'])} fragments/s** in the raster "
              f"phase ({si(a['fragments_per_s_total'])}/s end to end), peak RSS "
              f"{fmt(m['peak_rss_mb'], '.0f')} MB; hairs rendered {si(a['hairs_rendered'])} of "
              f"{si(a['hairs'])} (the CLI's scene filters: clip, cull, LOD).", ""]
    return lines


def _scaling(record: dict, rep: int) -> list[str]:
    lines = [f"### (b) scaling (furball benchmark stages, `hairusd render`, median of {rep})", "",
             "| hairs | rendered | resolution | total (s) | min (s) | read | tessellate | raster | write "
             "| process wall (s) "
             "| segments | fragments | composited | max depth | fragments/s (raster) | peak RSS (MB) "
             "| others (CPUs) |",
             "|---:|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for c in sorted(record["cases"], key=lambda c: (c["hairs"], c["resolution"][0])):
        m = c["median"]
        lines.append(f"| {hairs_label(c['hairs'])} | {si(c['hairs_rendered'])} "
                     f"| {c['resolution'][0]}x{c['resolution'][1]} "
                     f"| {fmt(m['time_s.total'], '.3f')} "
                     f"| {fmt(min(r['time_s']['total'] for r in c['runs']), '.3f')} | {fmt(m['time_s.read'], '.3f')} "
                     f"| {fmt(m['time_s.tessellate'], '.3f')} | {fmt(m['time_s.raster'], '.3f')} "
                     f"| {fmt(m['time_s.write'], '.3f')} | {fmt(m['process_wall_s'], '.2f')} | {si(c['segments'])} "
                     f"| {si(c['fragments'])} | {si(c['fragments_composited'] or 0)} | {c['max_depth_complexity']} "
                     f"| {si(c['fragments_per_s_raster'] or 0)} | {fmt(m['peak_rss_mb'], '.0f')} "
                     f"| {fmt(m.get('others_cpu'), '.2f')} |")
    return lines


def _optimisations(o: dict, title: str, rep: int) -> list[str]:
    res = o["resolution"]
    lines = [f"### {title}: {hairs_label(o['hairs'])} hairs at {res[0]}x{res[1]} (Python API "
             f"`render_scene` with `RenderOptions`, median of {rep} fresh processes, interleaved)", "",
             "| variant | render (s) | x default | tessellate (s) | raster (s) | segments | fragments "
             "| composited | MAE RGBA vs default | max abs diff | pixels differing (>1e-3) | others (CPUs) |",
             "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for name, v in o["variants"].items():
        m = v["median"]
        lines.append(f"| {name} | {fmt(m['wall_s'], '.3f')} | {fmt(v['slowdown_vs_default'], '.2f')} "
                     f"| {fmt(m['times.tessellate'], '.3f')} | {fmt(m['times.raster'], '.3f')} "
                     f"| {si(v['segments'])} | {si(v['fragments'])} | {si(v['composited'])} "
                     f"| {fmt(v['mae_rgba'], '.2e')} | {fmt(v['max_abs_rgba'], '.2e')} "
                     f"| {fmt(v['pixels_differing'] and 100 * v['pixels_differing'], '.2f')}% "
                     f"| {fmt(m.get('others_cpu'), '.2f')} |")
    first = next(iter(o["variants"].values()))
    lines += ["", f"Mean RGBA of the default image: {first['mean_rgba']:.4f} (premultiplied linear); the default "
              "row's MAE compares its later repetitions with its first (determinism). `render_scene` draws "
              "every hair: the CLI's scene filters (clip, cull, LOD) are not applied on this path.", ""]
    return lines


def markdown(record: dict, plots: dict | None = None) -> str:
    lines = []
    rep = record["repeat"]
    a = _case(record, 1_000_000, (1920, 1080))
    if a:
        lines += _end_to_end(a, rep)
    lines += _scaling(record, rep)
    if plots and plots.get("render_scaling"):
        lines += ["", f"![render scaling]({plots['render_scaling']})"]
    lines.append("")
    for key, title in (("optimisations", "(c) what each optimisation buys"),
                       ("optimisations_at_scale", "(c') early termination at realistic depth complexity")):
        if record.get(key):
            lines += _optimisations(record[key], title, rep)
    return "\n".join(lines)
