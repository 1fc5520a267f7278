"""Frame ranges on Dask (hairusd.farm): names, the range's command line, and real clusters.

The cluster tests run real Dask processes on 127.0.0.1, no mocks: an embedded LocalCluster, and an
external `dask scheduler` with two `dask worker` processes that the test starts. A worker is killed
(SIGKILL) while the scheduler says it is rendering a frame: that frame is rendered again elsewhere
and every output is whole.
"""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import OpenImageIO as oiio
import pytest

import hairusd  # noqa: F401  registers the schema first
from hairusd import cli
from hairusd.errors import InputError
from hairusd.farm.cluster import local_layout
from hairusd.farm.frames import frame_output, frames_in_range, parse_frame_range
from hairusd.farm.schedule import outputs_complete, render_jobs
from pxr import Gf, Sdf, Usd, UsdGeom, Vt

from helpers import REPO, hairusd_script

HAIRBALL = REPO / "sample_stages" / "hairball.usda"
SMALL = ["--resolution", "96", "72"]


# -- frame ranges and names -------------------------------------------------------------------------
def test_frame_ranges_with_and_without_a_step():
    assert parse_frame_range("1:24") == (1.0, 24.0, 1.0)
    assert frames_in_range(*parse_frame_range("1:24x6")) == [1.0, 7.0, 13.0, 19.0]
    assert frames_in_range(*parse_frame_range("1:2x0.25")) == [1.0, 1.25, 1.5, 1.75, 2.0]
    assert frames_in_range(*parse_frame_range("-2:0")) == [-2.0, -1.0, 0.0]
    for bad in ("1-24", "3:1", "1:24x0", "1:24x-1", "a:b"):
        with pytest.raises(InputError):
            parse_frame_range(bad)


@pytest.mark.parametrize("name, frame, expected", [
    ("out.####.exr", 7, "out.0007.exr"),
    ("out.##.exr", 7, "out.07.exr"),
    ("out.%04d.exr", 12, "out.0012.exr"),
    ("out.%d.exr", 12, "out.12.exr"),
    ("out.$F4.exr", 3, "out.0003.exr"),
    ("out.$F.exr", 3, "out.3.exr"),
    ("out.exr", 5, "out.0005.exr"),  # no token: .#### before the extension
    ("out.####.exr", 1.25, "out.0001.250.exr"),
    ("out.####.exr", -3, "out.-0003.exr"),
    ("shots/a.b/out.####.exr", 2, "shots/a.b/out.0002.exr"),  # only the file name carries the token
])
def test_output_names_follow_the_conventions_users_type(name, frame, expected):
    assert frame_output(name, frame, many=True) == expected


def test_one_frame_of_a_tokened_name_is_still_numbered_and_names_may_not_collide(tmp_path):
    assert frame_output("out.####.exr", 9, many=False) == "out.0009.exr"
    assert frame_output("out.exr", 9, many=False) == "out.exr"
    args = cli.build_parser().parse_args(["render", str(HAIRBALL)])
    jobs = render_jobs(args, str(HAIRBALL), [1.0, 2.0], str(tmp_path / "out.%04d.exr"))
    assert [Path(j.outputs[0]).name for j in jobs] == ["out.0001.exr", "out.0002.exr"]
    assert [Path(j.outputs[1]).name for j in jobs] == ["out.0001.png", "out.0002.png"]
    with pytest.raises(InputError, match="same file"):  # names keep three decimals of a sub-frame
        render_jobs(args, str(HAIRBALL), [1.0001, 1.0002], str(tmp_path / "out.####.exr"))


def test_a_frames_arguments_are_the_users_with_that_frame_alone(tmp_path):
    argv = ["render", "stage.usda", "--resolution", "320", "240", "--spp", "4", "--no-cull", "--self-shadow", "skin",
            "--frames", "1:4", "-o", "x.####.exr", "--resume"]
    args = cli.build_parser().parse_args(argv)
    jobs = render_jobs(args, "/abs/stage.usda", [1.0, 2.0], str(tmp_path / "x.####.exr"))
    a = jobs[1].args
    assert (a.frame, a.frames, a.output, a.stage) == (2.0, None, str(tmp_path / "x.0002.exr"), "/abs/stage.usda")
    assert (a.resolution, a.spp, a.no_cull, a.self_shadow) == ([320, 240], 4, True, "skin")
    assert a.sequential and not a.resume and a.json_stats is None
    assert vars(args)["frame"] is None  # the user's arguments are not changed


def test_local_layout_never_oversubscribes_the_cores():
    for cores in (1, 2, 8, 16):
        for frames in (1, 2, 3, 24):
            layout = local_layout(frames, cores)
            assert layout.workers * layout.threads_per_frame <= cores
            assert layout.workers == min(frames, cores)
    assert local_layout(1, 8).threads_per_frame == 8  # one frame takes every core


# -- real clusters ---------------------------------------------------------------------------------
def _run_cli(args, timeout=240, env=None):
    return subprocess.run([*hairusd_script(), *map(str, args)], capture_output=True, text=True, timeout=timeout,
                          env={**os.environ, **(env or {})})


def _readable(path: Path) -> bool:
    return outputs_complete([str(path)])


def test_a_range_on_a_local_cluster_renders_each_frame_once_each_worker_opening_the_stage_once(tmp_path):
    stats = tmp_path / "range.json"
    proc = _run_cli(["render", HAIRBALL, "--frames", "1:5", "-o", tmp_path / "ball.$F4.exr", *SMALL, "--cull",
                     "--json-stats", stats])
    assert proc.returncode == 0, proc.stderr
    for frame in range(1, 6):
        assert _readable(tmp_path / f"ball.{frame:04d}.exr") and _readable(tmp_path / f"ball.{frame:04d}.png")
        assert f"frame {frame}: wrote" in proc.stderr
    summary = json.loads(stats.read_text())
    assert [f["frame"] for f in summary["frames"]] == [1.0, 2.0, 3.0, 4.0, 5.0] and not summary["failed"]
    assert summary["cluster"].startswith("local cluster")
    assert sum(summary["workers"].values()) == 5
    assert set(summary["stage_opens"].values()) == {1}  # 5 frames, each worker opened the stage once
    assert "every frame is the same" in proc.stderr  # the sample stage has no animation
    notes = [ln for ln in proc.stderr.splitlines() if "without a self-shadow bake" in ln]
    assert len(notes) == 1 and "(in 5 frames)" in notes[0]  # each frame's note, said once
    # the frames are the sequential loop's images
    seq = _run_cli(["render", HAIRBALL, "--frames", "1:2", "-o", tmp_path / "seq.####.exr", *SMALL,
                    "--sequential"], env={"HAIRUSD_THREADS": "1"})
    assert seq.returncode == 0, seq.stderr
    a = oiio.ImageBuf(str(tmp_path / "ball.0002.exr")).get_pixels(oiio.FLOAT)
    b = oiio.ImageBuf(str(tmp_path / "seq.0002.exr")).get_pixels(oiio.FLOAT)
    assert np.array_equal(a, b)


def test_resume_skips_exactly_the_finished_frames(tmp_path):
    out = tmp_path / "r.####.exr"
    assert _run_cli(["render", HAIRBALL, "--frames", "1:3", "-o", out, *SMALL]).returncode == 0
    (tmp_path / "r.0002.exr").unlink()
    (tmp_path / "r.0003.png").write_bytes(b"")  # an empty file is not a finished frame
    before = (tmp_path / "r.0001.exr").stat().st_mtime_ns
    stats = tmp_path / "resume.json"
    proc = _run_cli(["render", HAIRBALL, "--frames", "1:3", "-o", out, *SMALL, "--resume", "--json-stats", stats])
    assert proc.returncode == 0, proc.stderr
    summary = json.loads(stats.read_text())
    assert summary["skipped"] == [1.0] and [f["frame"] for f in summary["frames"]] == [2.0, 3.0]
    assert (tmp_path / "r.0001.exr").stat().st_mtime_ns == before
    assert all(_readable(tmp_path / f"r.000{k}.{ext}") for k in (1, 2, 3) for ext in ("exr", "png"))


def _animated_stage(path: Path, bad_frame: int | None = None) -> Path:
    """Straight hairs moving along x over frames 1..3; at bad_frame the widths fit no interpolation."""
    stage = Usd.Stage.CreateNew(str(path))
    stage.SetStartTimeCode(1)
    stage.SetEndTimeCode(3)
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    curves = UsdGeom.BasisCurves.Define(stage, "/Hair")
    curves.CreateTypeAttr("linear")
    rng = np.random.default_rng(3)
    roots = rng.uniform(-1, 1, (200, 3)) * [1, 0, 1]
    pts = np.concatenate([roots + [0, 0.5 * k, 0] for k in range(4)], axis=1).reshape(-1, 3)
    curves.CreateCurveVertexCountsAttr(Vt.IntArray([4] * 200))
    widths = curves.CreateWidthsAttr()
    curves.SetWidthsInterpolation(UsdGeom.Tokens.vertex)
    for frame in (1, 2, 3):
        moved = pts + [0.3 * frame, 0, 0]
        curves.GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(moved.astype(np.float32)), frame)
        n = 7 if frame == bad_frame else len(pts)
        widths.Set(Vt.FloatArray([0.02] * n), frame)
    cam = UsdGeom.Camera.Define(stage, "/Cam")
    cam.AddTranslateOp().Set(Gf.Vec3d(0.5, 1, 6))
    stage.GetRootLayer().Save()
    return path


def test_a_frame_that_fails_is_reported_by_frame_and_the_others_finish(tmp_path):
    stage = _animated_stage(tmp_path / "anim.usda", bad_frame=2)
    stats = tmp_path / "s.json"
    proc = _run_cli(["render", stage, "--frames", "1:3", "-o", tmp_path / "a.####.exr", *SMALL, "--strict",
                     "--json-stats", stats])
    assert proc.returncode == 2, proc.stderr
    summary = json.loads(stats.read_text())
    assert [f["frame"] for f in summary["frames"]] == [1.0, 3.0]
    assert [f["frame"] for f in summary["failed"]] == [2.0] and "/Hair" in summary["failed"][0]["error"]
    assert "frame 2: error:" in proc.stderr and "1 failed (2)" in proc.stderr
    assert not (tmp_path / "a.0002.exr").exists() and _readable(tmp_path / "a.0003.exr")
    assert "every frame is the same" not in proc.stderr


def test_a_baked_range_on_dask_equals_the_sequential_bake(tmp_path):
    stage = _animated_stage(tmp_path / "anim.usda")
    seq_dir = tmp_path / "seq"
    seq_dir.mkdir()
    seq_stage = seq_dir / "anim.usda"
    seq_stage.write_bytes(stage.read_bytes())
    proc = _run_cli(["bake", stage, "--frames", "1:3", "--resolution", "24"])
    assert proc.returncode == 0, proc.stderr
    assert "baked 3 frame(s)" in proc.stderr
    seq = _run_cli(["bake", seq_stage, "--frames", "1:3", "--resolution", "24", "--sequential"])
    assert seq.returncode == 0, seq.stderr
    a, b = Usd.Stage.Open(str(stage)), Usd.Stage.Open(str(seq_stage))
    for name in ("primvars:selfShadow:normal", "primvars:selfShadow:depth"):
        attr_a, attr_b = a.GetPrimAtPath("/Hair").GetAttribute(name), b.GetPrimAtPath("/Hair").GetAttribute(name)
        assert attr_a.GetTimeSamples() == attr_b.GetTimeSamples() == [1.0, 2.0, 3.0]
        for t in (1.0, 2.0, 3.0):
            assert np.array_equal(np.asarray(attr_a.Get(t)), np.asarray(attr_b.Get(t)))


def test_a_range_on_an_external_scheduler_with_two_workers(tmp_path):
    bindir = Path(sys.executable).parent
    sched_file = tmp_path / "scheduler.json"
    procs = [subprocess.Popen([str(bindir / "dask"), "scheduler", "--scheduler-file", str(sched_file), "--port", "0",
                               "--no-dashboard", "--host", "127.0.0.1"], stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL)]
    try:
        for _ in range(300):
            if sched_file.exists() and sched_file.stat().st_size:
                break
            time.sleep(0.1)
        address = json.loads(sched_file.read_text())["address"]
        for _ in range(2):
            procs.append(subprocess.Popen([str(bindir / "dask"), "worker", address, "--nthreads", "1",
                                           "--no-dashboard", "--host", "127.0.0.1"],
                                          stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                          env={**os.environ, "HAIRUSD_THREADS": "1"}))
        from distributed import Client

        with Client(address, timeout="30s") as client:
            client.wait_for_workers(2, timeout=60)
        stats = tmp_path / "ext.json"
        proc = _run_cli(["render", HAIRBALL, "--frames", "1:4", "-o", tmp_path / "e.%04d.exr", *SMALL,
                         "--scheduler", address, "--json-stats", stats])
        assert proc.returncode == 0, proc.stderr
        summary = json.loads(stats.read_text())
        assert summary["cluster"] == f"scheduler {address}" and len(summary["workers"]) == 2
        assert all(_readable(tmp_path / f"e.000{k}.exr") for k in range(1, 5))
        # DASK_SCHEDULER_ADDRESS reaches the same scheduler
        proc = _run_cli(["render", HAIRBALL, "--frames", "5:6", "-o", tmp_path / "e.%04d.exr", *SMALL],
                        env={"DASK_SCHEDULER_ADDRESS": address})
        assert proc.returncode == 0 and f"scheduler {address}" in proc.stderr, proc.stderr
    finally:
        for p in procs[::-1]:
            p.send_signal(signal.SIGTERM)
        for p in procs:
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()


def test_a_worker_killed_mid_frame_means_a_retried_frame_never_a_partial_file(tmp_path):
    """The test submits the frames itself, waits until the scheduler has a frame running on a worker,
    and kills that worker's process: the frame runs again, every output is whole."""
    from distributed import as_completed

    from hairusd.farm.cluster import frame_client
    from hairusd.farm.schedule import remove_stale_temporaries
    from hairusd.commands.render import run as render_command
    from hairusd.farm.tasks import run_command_frame

    stage = str(REPO / "sample_stages" / "furball.usda")
    args = cli.build_parser().parse_args(["render", stage, "--resolution", "320", "240", "--spp", "16"])
    jobs = render_jobs(args, stage, [1.0, 2.0, 3.0, 4.0], str(tmp_path / "k.####.exr"))
    with frame_client(len(jobs), cores=2) as (client, _):
        futures = {client.submit(run_command_frame, render_command, stage, job.args, pure=False,
                                 key=f"kill-test-{k}"): job
                   for k, job in enumerate(jobs)}
        victim, victim_keys = None, []
        for _ in range(600):
            busy = {w: keys for w, keys in client.processing().items() if keys}
            if busy:
                victim, victim_keys = next(iter(busy.items()))
                break
            time.sleep(0.05)
        assert victim is not None
        pid = client.run(os.getpid, workers=[victim])[victim]
        time.sleep(0.3)  # well inside a frame (each takes seconds at 16 spp)
        os.kill(pid, signal.SIGKILL)
        results = {f.key: f.result() for f in as_completed(futures)}
        assert all(r["code"] == 0 for r in results.values()), [r["stderr"] for r in results.values()]
        for key in victim_keys:  # the killed worker's frame was rendered by another worker
            assert results[key]["worker"] != victim
    for job in jobs:  # whole before any cleanup: the writers rename complete files into place
        assert outputs_complete(job.outputs)
    # what the lost worker may have left is its temporaries alone, which the sweep that
    # run_render_jobs runs after every range removes
    before = {p.name for p in tmp_path.iterdir() if p.name.startswith(".")}
    assert remove_stale_temporaries(jobs) == len(before)
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []


def test_render_with_bake_renders_each_frame_with_that_frames_bake_and_leaves_the_stage(tmp_path):
    """render --frames --bake: a bake task per frame, its render depending on it, equal to baking the
    range into the stage first and rendering that (same core thread count as the cluster's workers)."""
    stage = _animated_stage(tmp_path / "anim.usda")
    before = stage.read_bytes()
    stats = tmp_path / "b.json"
    proc = _run_cli(["render", stage, "--frames", "1:3", "--bake", "-o", tmp_path / "b.####.exr", *SMALL,
                     "--json-stats", stats])
    assert proc.returncode == 0, proc.stderr
    assert stage.read_bytes() == before and not (tmp_path / "anim.selfshadow.usdc").exists()
    summary = json.loads(stats.read_text())
    assert all(f["self_shadow"]["prims"] for f in summary["frames"])
    copy = tmp_path / "copy"
    copy.mkdir()
    (copy / "anim.usda").write_bytes(before)
    env = {"HAIRUSD_THREADS": "1"}
    assert _run_cli(["bake", copy / "anim.usda", "--frames", "1:3", "--sequential"], env=env).returncode == 0
    seq = _run_cli(["render", copy / "anim.usda", "--frames", "1:3", "--sequential", "-o", copy / "s.####.exr",
                    *SMALL], env=env)
    assert seq.returncode == 0, seq.stderr
    for frame in (1, 2, 3):
        a = oiio.ImageBuf(str(tmp_path / f"b.000{frame}.exr")).get_pixels(oiio.FLOAT)
        b = oiio.ImageBuf(str(copy / f"s.000{frame}.exr")).get_pixels(oiio.FLOAT)
        assert np.array_equal(a, b), frame
    unbaked = _run_cli(["render", stage, "--frames", "1:3", "--sequential", "-o", tmp_path / "u.####.exr", *SMALL],
                       env=env)
    assert unbaked.returncode == 0
    u = oiio.ImageBuf(str(tmp_path / "u.0002.exr")).get_pixels(oiio.FLOAT)
    assert not np.array_equal(u, oiio.ImageBuf(str(tmp_path / "b.0002.exr")).get_pixels(oiio.FLOAT))
