"""The read benchmark: ``build_scene(path).hair_prims()`` (open the stage, read every curve array into
numpy, validate) against usd-core alone reading points/counts/widths into numpy, the floor for any
reader of the same file. The stage: N hairs x P points, cubic catmullRom pinned, vertex widths, uniform
st, .usdc (bench.children.make_read_stage)."""
from __future__ import annotations

import sys
from pathlib import Path

from bench.fmt import hairs_label
from bench.harness import machine, run_child, summarise
from bench.stages import ensure_read_stage

HELP = "read a large stage: hairusd's scene index + validation vs usd-core alone"
READERS = {"hairusd build_scene().hair_prims()": "read_hairusd",
           "usd-core alone (points, counts, widths)": "read_usd_core"}


def add_arguments(p):
    p.add_argument("--hairs", type=int, default=1_000_000, help="number of hairs (default 1000000)")
    p.add_argument("--points", type=int, default=16, help="points per hair (default 16)")


def _table(results: dict) -> list[str]:
    rows = ["| reader | median wall (s) | min–max (s) | median peak RSS (MB) | RSS after imports (MB) |",
            "|---|---:|---:|---:|---:|"]
    for name, s in results.items():
        rows.append(f"| {name} | {s['wall_s_median']:.3f} | {s['wall_s_min']:.3f}–{s['wall_s_max']:.3f} "
                    f"| {s['peak_rss_mb_median']:.0f} | {s['import_rss_mb_median']:.0f} |")
    return rows


def run(args) -> dict:
    work = Path(args.work).resolve()
    work.mkdir(parents=True, exist_ok=True)
    path, gen_s = ensure_read_stage(work, args.hairs, args.points)
    results = {}
    for name, program in READERS.items():
        runs = []
        for i in range(args.repeat):
            r = run_child(program, path, work)
            runs.append(r)
            print(f"  {name}: run {i + 1}/{args.repeat}: {r['wall_s']:.3f} s, {r['peak_rss_mb']:.0f} MB",
                  file=sys.stderr, flush=True)
        results[name] = summarise(runs)
        if runs[0]["curves"] != args.hairs or runs[0]["points"] != args.hairs * args.points:
            raise SystemExit(f"{name} read {runs[0]['curves']} curves / {runs[0]['points']} points; "
                             f"expected {args.hairs} / {args.hairs * args.points}")
    data_mb = args.hairs * args.points * (12 + 4) / 2**20 + args.hairs * (4 + 8) / 2**20
    print(f"\nread: {args.hairs} hairs x {args.points} points ({path.name}, "
          f"{path.stat().st_size / 2**20:.0f} MiB on disk, {data_mb:.0f} MiB of arrays), "
          f"median of {args.repeat} fresh processes\n")
    print("\n".join(_table(results)))
    return {"benchmark": "read", "stage": str(path), "hairs": args.hairs, "points_per_hair": args.points,
            "stage_bytes": path.stat().st_size, "array_mb": data_mb, "generate_s": gen_s,
            "repeat": args.repeat, "results": results, "machine": machine(work)}


def markdown(record: dict) -> str:
    rows = [f"### read: {hairs_label(record['hairs'])} hairs x {record['points_per_hair']} points "
            f"(median of {record['repeat']} fresh processes)", "", *_table(record["results"])]
    return "\n".join(rows) + "\n"
