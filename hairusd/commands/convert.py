"""`hairusd convert IN OUT.usd[a|c]`: TressFX .tfx (3.0, 4.0) or cyHair .hair to clean BasisCurves.

A USD stage as input (e.g. a Blender export) is rewritten as clean BasisCurves too: see
``hairusd.convert.usd_input``. The output is written atomically: a malformed input leaves no file.
"""
from __future__ import annotations

import json
import os
import sys
import time

from hairusd.convert import read_hair_file
from hairusd.convert.usd_writer import check_output_path, write_hair_stage
from hairusd.io import atomic

USD_INPUTS = (".usd", ".usda", ".usdc", ".usdz")


def run(args) -> int:
    t0 = time.perf_counter()
    out = check_output_path(args.output, [args.input])
    options = dict(root_width=args.width, tip_ratio=args.tip_ratio, meters_per_unit=args.meters_per_unit,
                   up_axis=args.up_axis)
    if os.path.splitext(args.input)[1].lower() in USD_INPUTS:
        from hairusd.convert.usd_input import convert_stage

        stats = convert_stage(args.input, out, root_name=args.name, **options)
    else:
        hair = read_hair_file(args.input, **options)
        t1 = time.perf_counter()
        for line in hair.warnings:
            print(f"hairusd: warning: {line}", file=sys.stderr)
        write_hair_stage(hair, out, root_name=args.name)
        stats = {"input": args.input, "format": hair.format, "curves": hair.curve_count,
                 "points": hair.point_count, "meters_per_unit": hair.meters_per_unit, "up_axis": hair.up_axis,
                 "notes": hair.notes, "warnings": hair.warnings,
                 "time_s": {"read": round(t1 - t0, 4), "write": round(time.perf_counter() - t1, 4)}}
    stats["output"] = out
    stats.setdefault("time_s", {})["total"] = round(time.perf_counter() - t0, 4)
    print(f"hairusd: converted {stats['curves']} curves ({stats['points']} points, {stats['format']}) "
          f"from {args.input} to {out} in {stats['time_s']['total']:.2f} s", file=sys.stderr)
    if args.json_stats:
        atomic.write_text(args.json_stats, json.dumps(stats, indent=2))
    return 0
