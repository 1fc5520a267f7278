"""`hairusd bake`: voxel self-shadow normals and depths, written back into the stage."""
from __future__ import annotations

import json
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
            # out of the mapping first (1-2 s at 16M points)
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
