"""`hairusd bake`: voxel self-shadow normals and depths, written back into the stage."""
from __future__ import annotations

import json
import os
import resource
import sys
import time

from hairusd.bake.selfshadow import bake_scene
from hairusd.commands import frame_list, progress_bar
from hairusd.errors import Diagnostics
from hairusd.io import atomic
from hairusd.scene.pipeline import build_scene
from hairusd.stage.reader import open_stage
from hairusd.stage.writer import BakeWriter


def _bake_range(args, stage, writer: BakeWriter, frames: list[float], t0: float) -> int:
    """--frames A:B: every frame's bake a task on Dask (hairusd.farm); this process authors them all as
    time samples into the one layer and writes it once."""
    from hairusd.farm.schedule import report_range, run_bake_frames, static_stage_note

    note = static_stage_note(stage)
    if note:
        print(f"hairusd: note: {note}", file=sys.stderr)
    results, summary = run_bake_frames(os.path.abspath(args.stage), frames, args.resolution, args.directions,
                                       args.strict, scheduler=getattr(args, "scheduler", None),
                                       progress=progress_bar)
    seen = set()
    for result in results:
        writer.add(result["prims"], result["scale"], result["stats"], result["frame"])
        summary.frames.append(dict(result["stats"], frame=result["frame"], worker=result["worker"]))
        for line in result["warnings"]:
            if line not in seen:
                seen.add(line)
                print(f"hairusd: {line}", file=sys.stderr)
    if results:
        target = writer.commit()
        print(f"hairusd: baked {len(results)} frame(s) into {target}{_edited_note(writer)}", file=sys.stderr)
    elif summary.failed:
        print("hairusd: no frame baked: the stage is unchanged", file=sys.stderr)
    summary.wall_s = time.perf_counter() - t0
    return report_range(summary, "baked", args.json_stats)


def _edited_note(writer: BakeWriter) -> str:
    """Which layer besides the bake layer the bake changed: the root that gained the subLayer."""
    if writer.edited:
        return f", and added it as a subLayer of {writer.edited}"
    if writer.mode == "sibling":
        return f" (already a subLayer of {writer.root.realPath}, which is unchanged)"
    if writer.mode == "output":
        return f" (a new root layer over {writer.root.realPath}, which is unchanged)"
    return ""


def run(args) -> int:
    t0 = time.perf_counter()
    stage = open_stage(args.stage)
    diag = Diagnostics(strict=args.strict)
    mode = "in_place" if args.in_place else "output" if args.output else "sibling"
    writer = BakeWriter(stage.GetRootLayer(), mode, args.output,
                        allow_read_only=bool(getattr(args, "allow_read_only", False)))
    frames = frame_list(args.frames)
    if len(frames) > 1 and not getattr(args, "sequential", False):
        return _bake_range(args, stage, writer, frames, t0)
    stats = {}
    # a step per frame for reading + voxel bake and for authoring, and one for writing the files
    with progress_bar(2 * len(frames) + 1, "bake", "step") as bar:
        for frame in frames:
            bar.set_postfix_str("voxels" if frame is None else f"frame {frame:g}: voxels")
            scene = build_scene(stage, time=frame, diagnostics=diag)
            result = bake_scene(scene, args.resolution, args.directions, diag, usd_arrays=True)
            bar.update(1)
            bar.set_postfix_str("authoring")
            writer.add(result.prims, result.scale, result.stats, frame)
            bar.update(1)
            stats = result.stats
            # the scene's arrays are views into the stage's memory-mapped crate file: drop them
            # before the stage closes, which would otherwise copy every one still referenced
            # out of the mapping first (seconds for a big stage)
            del scene, result
        bar.set_postfix_str("writing")
        t1 = time.perf_counter()
        target = writer.commit()
        bar.update(1)
    stats["time_s"]["write"] = round(time.perf_counter() - t1, 4)
    stats["time_s"]["total"] = round(time.perf_counter() - t0, 4)
    stats.update(output_layer=target, edited_layer=writer.edited, frames=[f for f in frames if f is not None],
                 peak_rss_mb=round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0, 1),
                 warnings=list(diag.lines))
    print(f"hairusd: baked {stats['hairs']} hairs ({stats['points']} points, grid {'x'.join(map(str, stats['grid']))}, "
          f"{stats['directions']} directions) into {target}{_edited_note(writer)} in {stats['time_s']['total']:.2f} s",
          file=sys.stderr)
    if args.json_stats:
        atomic.write_text(args.json_stats, json.dumps(stats, indent=2))
    return 0
