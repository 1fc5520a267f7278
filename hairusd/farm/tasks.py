"""What a Dask worker runs for one frame: the CLI's own command, on the stage this worker keeps open.

Where it sits: hairusd.farm.schedule submits these functions; they run in worker processes (one frame
at a time per worker), here or on farm machines. The command a frame runs is handed in by the
commands layer, so that farm imports nothing above it.

A worker opens each stage once. The stages live in a per-process Usd.StageCache, made current around
each frame with Usd.StageCacheContext, so the commands' own Usd.Stage.Open finds the open stage and
reads the frame by time from it. Before each frame the worker's stage is reloaded, which rereads only
layers whose files changed on disk (a bake between two submissions, say) and is free otherwise.
"""
from __future__ import annotations

import contextlib
import copy
import io
import json
import os
import sys
import tempfile
from types import SimpleNamespace

_CACHE = None  # this worker's Usd.StageCache, made on first use
_OPENS: dict[str, int] = {}  # stage path -> times this worker opened it


def _stage_cache():
    global _CACHE
    if _CACHE is None:
        import hairusd  # noqa: F401  the schema registers before the first stage opens
        from pxr import Usd

        _CACHE = Usd.StageCache()
    return _CACHE


@contextlib.contextmanager
def worker_stage(stage_path: str):
    """Inside the block, Usd.Stage.Open(stage_path) returns this worker's stage for it (reloaded)."""
    from pxr import Sdf, Usd

    cache = _stage_cache()
    layer = Sdf.Layer.Find(stage_path)
    open_stages = cache.FindAllMatching(layer) if layer else []
    for stage in open_stages:
        stage.Reload()
    before = cache.Size()
    with Usd.StageCacheContext(cache):
        yield
    if cache.Size() > before:
        _OPENS[stage_path] = _OPENS.get(stage_path, 0) + cache.Size() - before


def stage_opens(stage_path: str) -> int:
    return _OPENS.get(stage_path, 0)


def worker_name() -> str:
    """This worker's address on the scheduler, or the process id outside a Dask worker."""
    try:
        from distributed import get_worker

        return get_worker().address
    except (ImportError, ValueError):
        return f"pid {os.getpid()}"


def _apply_bake(stage_path: str, bake: dict) -> None:
    """Authors a frame's bake (bake_frame's result) into this worker's stage's session layer, at the
    frame's time: the render that follows reads it as if the stage held it. The session layer is
    anonymous, so the next frame's reload clears it."""
    from pxr import Usd

    from hairusd.stage.writer import author_bake

    stage = Usd.Stage.Open(stage_path)  # inside worker_stage: this worker's stage
    author_bake(stage.GetSessionLayer(), bake["prims"], bake["scale"], bake["stats"], bake["frame"])


def run_command_frame(run_command, stage_path: str, args, bake: dict | None = None) -> dict:
    """One frame of a command in this worker: its exit code, stderr lines and --json-stats record.

    run_command is the command's own ``run(args)`` (the commands layer hands it over: Dask sends it by
    name), args its parsed arguments for this one frame; the stats file is the worker's own temporary
    file, read back and removed, so that the client needs no folder shared with the workers. Bad input
    is exit 2 and an internal fault exit 1, each with one line, as the CLI reports them. With `bake`
    (that frame's bake_frame result, from whichever worker computed it), the frame renders with it.
    """
    from hairusd.errors import InputError

    with tempfile.TemporaryDirectory(prefix="hairusd-frame-") as tmp:
        stats_path = os.path.join(tmp, "stats.json")
        frame_args = copy.copy(args)
        frame_args.json_stats = stats_path
        err = io.StringIO()
        with worker_stage(stage_path), contextlib.redirect_stderr(err):
            if bake is not None:
                _apply_bake(stage_path, bake)
            try:
                code = int(run_command(frame_args) or 0)
            except InputError as exc:
                print(f"hairusd: error: {exc}", file=sys.stderr)
                code = 2
            except Exception as exc:  # an internal fault: one line, as the CLI says it
                print(f"hairusd: internal error: {type(exc).__name__}: {exc}", file=sys.stderr)
                code = 1
        stats = None
        if os.path.exists(stats_path):
            with open(stats_path) as f:
                stats = json.load(f)
    return {"code": code, "stderr": err.getvalue().splitlines(), "stats": stats,
            "worker": worker_name(), "stage_opens": stage_opens(stage_path)}


def bake_frame(stage_path: str, frame: float | None, resolution: int | None, directions: int,
               strict: bool) -> dict:
    """The bake of one frame, computed in this worker and returned (the client authors every frame's
    arrays into one layer and writes it once, atomically)."""
    import numpy as np

    from hairusd.bake.selfshadow import PrimBake, bake_scene
    from hairusd.errors import Diagnostics
    from hairusd.scene.pipeline import build_scene
    from hairusd.stage.reader import open_stage

    diag = Diagnostics(strict=strict, echo=False)
    with worker_stage(stage_path):
        stage = open_stage(stage_path)
    scene = build_scene(stage, time=frame, diagnostics=diag)
    result = bake_scene(scene, resolution, directions, diag, usd_arrays=False)
    # only what the layer's authoring reads travels back: the prim's path and its two arrays, not the
    # prim's whole record (its points and primvars are the client's to read, if it needs them)
    prims = [PrimBake(hair=SimpleNamespace(path=b.hair.path), normal=np.asarray(b.normal), depth=np.asarray(b.depth))
             for b in result.prims]
    return {"frame": frame, "prims": prims, "scale": result.scale, "stats": result.stats,
            "warnings": list(diag.lines), "worker": worker_name(), "stage_opens": stage_opens(stage_path)}
