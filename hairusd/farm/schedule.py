"""Frame ranges on Dask: each frame a task, one progress bar, one summary, failures by frame.

Where it sits: ``hairusd render|bake STAGE --frames A:B[xSTEP]`` hands its frames here (the CLI's
commands do the per-frame work; hairusd.farm.tasks runs them in the workers, hairusd.farm.cluster
provides the workers).

- render: a task per frame runs ``hairusd render`` for that frame in a worker, writing the frame's
  EXR and PNG (each written to a temporary file and renamed, so that a lost worker leaves no partial
  output: the scheduler gives its frame to another worker, which writes it whole). ``resume`` skips
  frames whose outputs are complete.
- bake: a task per frame computes that frame's bake in a worker and returns the arrays; the client
  authors every frame as time samples into one layer and writes it once.
- A frame that fails (bad data at that time, say) is reported by frame with its error line; the other
  frames finish, and the command's exit code says that some failed.
"""
from __future__ import annotations

import os
import sys
import time
import uuid
from collections import Counter
from dataclasses import dataclass, field

from hairusd.errors import InputError
from hairusd.farm.cluster import frame_client
from hairusd.farm.frames import frame_output
from hairusd.farm.tasks import bake_frame, run_command_frame


@dataclass
class FrameJob:
    frame: float
    outputs: list[str]  # the EXR, then the PNG beside it
    args: object  # the command's parsed arguments for this frame alone


@dataclass
class RangeSummary:
    cluster: str = ""
    frames: list[dict] = field(default_factory=list)  # per finished frame: its --json-stats
    failed: list[dict] = field(default_factory=list)  # {"frame", "code", "error"}
    skipped: list[float] = field(default_factory=list)  # complete before the run (--resume)
    workers: dict = field(default_factory=dict)  # worker -> frames it rendered
    stage_opens: dict = field(default_factory=dict)  # worker -> times it opened the stage
    wall_s: float = 0.0
    task_s: float = 0.0  # the frames' own time in the workers, summed
    stale_removed: int = 0  # temporary files of lost workers removed after the range
    startup_s: float = 0.0  # connecting to the cluster, or starting the local one

    def as_dict(self) -> dict:
        return {"cluster": self.cluster, "frames": self.frames, "failed": self.failed, "skipped": self.skipped,
                "workers": self.workers, "stage_opens": self.stage_opens, "stale_removed": self.stale_removed,
                "time_s": {"wall": round(self.wall_s, 4), "cluster_startup": round(self.startup_s, 4),
                           "frames_summed": round(self.task_s, 4)}}


def _bar(progress, total: int, desc: str):
    """progress(total, desc, unit) where the caller gives one, else no bar (None)."""
    import contextlib

    return progress(total, desc, "frame") if progress is not None else contextlib.nullcontext()


def outputs_complete(paths: list[str]) -> bool:
    """Every file there and an image a reader accepts (the writers rename complete files into place,
    so this is a check against files that something else left, not against our own partial ones)."""
    import OpenImageIO as oiio

    for path in paths:
        if not os.path.isfile(path) or os.path.getsize(path) == 0:
            return False
        image = oiio.ImageInput.open(path)
        if image is None:
            oiio.geterror()
            return False
        image.close()
    return True


def render_jobs(args, stage_path: str, frames: list[float], output: str) -> list[FrameJob]:
    """One job per frame: the command's arguments with that frame alone and its outputs, named by the
    output's frame token (or .#### inserted)."""
    import argparse

    output = os.path.abspath(output)
    if not output.lower().endswith((".exr", ".png")):
        output = os.path.splitext(output)[0] + ".exr"
    jobs = []
    for frame in frames:
        named = frame_output(output, frame, many=True)
        frame_args = argparse.Namespace(**{**vars(args), "stage": stage_path, "frame": float(frame), "frames": None,
                                           "output": named, "json_stats": None, "sequential": True,
                                           "resume": False, "bake": False, "scheduler": None})
        stem = os.path.splitext(named)[0]
        outputs = [named] if named.lower().endswith(".png") else [named, stem + ".png"]
        jobs.append(FrameJob(frame, outputs, frame_args))
    if len({job.outputs[0] for job in jobs}) < len(jobs):
        raise InputError(f"-o {output}: several frames would write the same file (give the name a frame "
                         "token: out.####.exr, out.%04d.exr or out.$F4.exr)")
    return jobs


def remove_stale_temporaries(jobs: list[FrameJob]) -> int:
    """Removes the temporaries that workers lost mid-write left in the outputs' folders (the atomic
    writer's, named by their owner: only those whose owning process on this machine is gone; a farm
    machine's own are removed by the next write there). Returns how many it removed."""
    from hairusd.io import atomic

    folders = {os.path.dirname(path) for job in jobs for path in job.outputs}
    return sum(len(atomic.sweep_stale(folder)) for folder in sorted(folders))


def _first_error(lines: list[str]) -> str:
    for line in lines:
        if "error" in line:
            return line.removeprefix("hairusd: ")
    return lines[-1].removeprefix("hairusd: ") if lines else "failed with no message"


@dataclass(frozen=True)
class BakeOptions:
    """A bake per frame before its render (render --bake): the bake task's arguments."""
    resolution: int | None = None
    directions: int = 64
    strict: bool = False


def run_render_jobs(run_command, stage_path: str, jobs: list[FrameJob], *, scheduler: str | None = None,
                    resume: bool = False, bake: BakeOptions | None = None, progress=None) -> RangeSummary:
    """Renders the jobs on a Dask cluster, each by run_command(job.args) in a worker; returns what
    happened to each frame. With `bake`, each frame's render task depends on a bake task for that
    frame, whose arrays Dask hands it. progress(total, desc, unit) makes the progress bar."""
    from distributed import as_completed

    summary = RangeSummary()
    todo = jobs
    if resume:
        todo = [job for job in jobs if not outputs_complete(job.outputs)]
        summary.skipped = [job.frame for job in jobs if job not in todo]
    if not todo:
        return summary
    t0 = time.perf_counter()
    token = uuid.uuid4().hex[:8]
    warnings: Counter = Counter()
    with frame_client(len(todo), scheduler) as (client, described):
        summary.cluster = described
        summary.startup_s = time.perf_counter() - t0
        futures = {}
        for k, job in enumerate(todo):
            baked = None if bake is None else client.submit(
                bake_frame, stage_path, job.frame, bake.resolution, bake.directions, bake.strict, pure=False,
                key=f"hairusd-bake-{token}-{k}")
            futures[client.submit(run_command_frame, run_command, stage_path, job.args, baked, pure=False,
                                  key=f"hairusd-render-{token}-{k}")] = job
        with _bar(progress, len(todo), "frames") as bar:
            for future in as_completed(futures):
                job = futures[future]
                _collect_frame(summary, job, future, warnings)
                if bar is not None:
                    bar.update(1)
    summary.wall_s = time.perf_counter() - t0
    summary.stale_removed = remove_stale_temporaries(todo)
    summary.frames.sort(key=lambda s: s["frame"])
    summary.failed.sort(key=lambda f: f["frame"])
    for line, count in warnings.items():
        suffix = f" (in {count} frames)" if count > 1 else ""
        print(f"hairusd: {line}{suffix}", file=sys.stderr)
    return summary


def _task_failure(frame: float, exc: Exception) -> dict:
    """A frame whose task raised: bad input (a frame's bake, say) is code 2 with its one line; a worker
    that died too often, or an internal fault, code 1."""
    if isinstance(exc, InputError):
        return {"frame": frame, "code": 2, "error": str(exc)}
    return {"frame": frame, "code": 1, "error": f"{type(exc).__name__}: {exc}"}


def _collect_frame(summary: RangeSummary, job: FrameJob, future, warnings: Counter) -> None:
    try:
        result = future.result()
    except Exception as exc:  # the task itself failed (or the bake task it depends on)
        summary.failed.append(_task_failure(job.frame, exc))
        return
    worker = result["worker"]
    summary.workers[worker] = summary.workers.get(worker, 0) + 1
    summary.stage_opens[worker] = result["stage_opens"]
    for line in result["stderr"]:
        if line.startswith(("hairusd: warning:", "hairusd: note:")):  # said once for the range, counted
            warnings[line.removeprefix("hairusd: ")] += 1
        elif line.startswith("hairusd: wrote "):
            print(f"hairusd: frame {job.frame:g}: {line.removeprefix('hairusd: ')}", file=sys.stderr)
    if result["code"] != 0 or result["stats"] is None:
        summary.failed.append({"frame": job.frame, "code": result["code"], "error": _first_error(result["stderr"])})
        return
    stats = dict(result["stats"], frame=job.frame, worker=worker)
    summary.task_s += float(stats.get("time_s", {}).get("total", 0.0))
    summary.frames.append(stats)


def run_bake_frames(stage_path: str, frames: list[float], resolution: int | None, directions: int,
                    strict: bool, *, scheduler: str | None = None, progress=None) -> tuple[list[dict], RangeSummary]:
    """Every frame's bake computed on a Dask cluster, in frame order, with what failed."""
    from distributed import as_completed

    summary = RangeSummary()
    t0 = time.perf_counter()
    token = uuid.uuid4().hex[:8]
    done: list[dict] = []
    with frame_client(len(frames), scheduler) as (client, described):
        summary.cluster = described
        summary.startup_s = time.perf_counter() - t0
        futures = {client.submit(bake_frame, stage_path, frame, resolution, directions, strict, pure=False,
                                 key=f"hairusd-bake-{token}-{k}"): frame for k, frame in enumerate(frames)}
        with _bar(progress, len(frames), "bake") as bar:
            for future in as_completed(futures):
                frame = futures[future]
                try:
                    result = future.result()
                except Exception as exc:
                    summary.failed.append(_task_failure(frame, exc))
                else:
                    done.append(result)
                    summary.workers[result["worker"]] = summary.workers.get(result["worker"], 0) + 1
                    summary.stage_opens[result["worker"]] = result["stage_opens"]
                if bar is not None:
                    bar.update(1)
    summary.wall_s = time.perf_counter() - t0
    done.sort(key=lambda r: r["frame"])
    summary.failed.sort(key=lambda f: f["frame"])
    return done, summary


def static_stage_note(stage) -> str | None:
    """A note when no layer of the stage holds a time sample: every frame of a range is the same."""
    from hairusd.stage.reader import first_time_sample

    if first_time_sample(stage) is not None:
        return None
    return (f"{stage.GetRootLayer().identifier}: the stage holds no animation (no time samples): "
            "every frame is the same")


def report_range(summary: RangeSummary, verb: str, json_stats: str | None) -> int:
    """One line per failed frame and a closing line on stderr, the --json-stats summary; the exit
    code: 0 when every frame finished, else 2 when all failures were bad input, 1 otherwise."""
    import json

    from hairusd.io import atomic

    for failure in summary.failed:
        print(f"hairusd: frame {failure['frame']:g}: {failure['error']}", file=sys.stderr)
    finished = len(summary.frames)
    parts = [f"{verb} {finished} frame(s)"]
    if summary.skipped:
        parts.append(f"{len(summary.skipped)} already complete (--resume)")
    if summary.failed:
        failed = ", ".join(f"{f['frame']:g}" for f in summary.failed)
        parts.append(f"{len(summary.failed)} failed ({failed})")
    where = f" on {summary.cluster}" if summary.cluster else ""
    print(f"hairusd: {'; '.join(parts)}{where} in {summary.wall_s:.2f} s", file=sys.stderr)
    if json_stats:
        atomic.write_text(json_stats, json.dumps(summary.as_dict(), indent=2))
    if not summary.failed:
        return 0
    return 2 if all(f["code"] == 2 for f in summary.failed) else 1
