#!/usr/bin/env python
"""Frame ranges on Dask against the plain sequential loop, on the animated stage (issue 17's benchmark).

    python tools/farm_bench.py [--hairs 100000] [--frames 1:24] [--resolution 1920 1080] [--rounds 1]

Makes ``bench_out/farm/furball_wind_<N>.usdc`` (tools/make_sample_stages.py --wind N) when it is not
there, then renders the range both ways in fresh processes, interleaved round by round:
``hairusd render --frames A:B`` (an embedded LocalCluster sized to the cores) and the same with
``--sequential`` (one process, frame after frame). Prints the medians and a JSON record:

- wall of each way, and the Dask way's cluster start-up (starting the LocalCluster's worker processes);
- the frames' own time (each frame's ``total``, stage read to EXR written) summed;
- the scheduling and stage overhead per frame: (the range's wall after start-up) x workers - the
  frames' own time, over the frames;
- frames per hour against the number of machines like this one (1 to 100), from the measured
  per-frame cost and overhead, with the assumption named.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
OUT = REPO / "bench_out" / "farm"
MACHINES = (1, 2, 5, 10, 20, 50, 100)


def hairusd() -> list[str]:
    exe = Path(sys.executable).with_name("hairusd")
    return [str(exe)] if exe.exists() else [sys.executable, "-m", "hairusd.cli"]


def stage_for(hairs: int) -> Path:
    path = OUT / f"furball_wind_{hairs}.usdc"
    if not path.exists():
        subprocess.run([sys.executable, str(REPO / "tools" / "make_sample_stages.py"), "--wind", str(hairs),
                        "--out", str(OUT)], check=True)
    return path


def render_range(stage: Path, frames: str, resolution: list[str], sequential: bool, work: Path) -> dict:
    stats = work / "range.json"
    args = [*hairusd(), "render", str(stage), "--frames", frames, "-o", str(work / "f.####.exr"),
            "--resolution", *resolution, "--json-stats", str(stats)]
    if sequential:
        args.append("--sequential")
    t0 = time.perf_counter()
    proc = subprocess.run(args, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise SystemExit(f"render failed ({proc.returncode}): {proc.stderr.strip()[-2000:]}")
    data = json.loads(stats.read_text())
    per_frame = data["frames"] if isinstance(data, dict) else data
    return {"wall": wall, "frames_total": sum(f["time_s"]["total"] for f in per_frame),
            "startup": data["time_s"]["cluster_startup"] if isinstance(data, dict) else 0.0,
            "range_wall": data["time_s"]["wall"] if isinstance(data, dict) else wall,
            "workers": len(data.get("workers", {})) if isinstance(data, dict) else 1,
            "cluster": data.get("cluster", "sequential") if isinstance(data, dict) else "sequential",
            "frames": len(per_frame)}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--hairs", type=int, default=100_000)
    ap.add_argument("--frames", default="1:24")
    ap.add_argument("--resolution", nargs=2, default=["1920", "1080"])
    ap.add_argument("--rounds", type=int, default=1)
    ap.add_argument("--json", type=Path, help="write the record here too")
    args = ap.parse_args()
    stage = stage_for(args.hairs)
    runs = {"dask": [], "sequential": []}
    for _ in range(args.rounds):
        for way in ("dask", "sequential"):
            with tempfile.TemporaryDirectory(prefix="hairusd-farm-bench-") as tmp:
                runs[way].append(render_range(stage, args.frames, args.resolution, way == "sequential", Path(tmp)))
    keys = ("wall", "frames_total", "startup", "range_wall")
    med = {way: {k: statistics.median(r[k] for r in rs) for k in keys} for way, rs in runs.items()}
    frames = runs["dask"][0]["frames"]
    workers = runs["dask"][0]["workers"]
    startup = med["dask"]["startup"]
    # the workers' time on the range, less the frames' own: scheduling, the stage's reload, the command's
    # set-up in the worker and the results' way back, per frame
    busy = (med["dask"]["range_wall"] - startup) * workers
    overhead = (busy - med["dask"]["frames_total"]) / frames
    per_frame_machine = med["sequential"]["wall"] / frames  # one machine's cost per frame, all its cores
    per_frame_worker = busy / frames  # a worker's time per frame
    record = {
        "stage": str(stage), "hairs": args.hairs, "frames": frames, "resolution": args.resolution,
        "cores": os.cpu_count(), "dask_cluster": runs["dask"][0]["cluster"], "rounds": args.rounds,
        "wall_s": {"dask": round(med["dask"]["wall"], 3), "sequential": round(med["sequential"]["wall"], 3)},
        "frames_total_s": {"dask": round(med["dask"]["frames_total"], 3),
                           "sequential": round(med["sequential"]["frames_total"], 3)},
        "cluster_startup_s": round(startup, 3), "overhead_per_frame_s": round(overhead, 4),
        "frames_per_hour": {str(m): round(m * 3600.0 * workers / per_frame_worker, 1)
                            for m in MACHINES},
        "frames_per_hour_assumption": ("machines like this one, each a Dask worker set of the same layout; a "
                                       "frame's cost as measured here (cluster start-up paid once per shot, "
                                       "not per frame); the scheduler's own limit (thousands of tasks a "
                                       "second) and the shared disk's bandwidth not reached"),
        "sequential_per_frame_s": round(per_frame_machine, 4),
    }
    print(json.dumps(record, indent=2))
    if args.json:
        args.json.write_text(json.dumps(record, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
