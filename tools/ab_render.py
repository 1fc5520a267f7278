"""Two (or more) builds of hairusd rendering the same stage, interleaved: the A/B figures of the notes.

Install each build into its own folder first (`pip install --no-build-isolation --no-deps --target DIR
<checkout>`), then:

    python tools/ab_render.py STAGE DIR_A DIR_B [--rounds 6] [--resolution 1920 1080]

Every round renders once with each build, in fresh processes (`python -m hairusd.cli render` with
PYTHONPATH=DIR, from a temporary folder so that no source tree is imported); this machine's speed
drifts between runs, so builds are compared within rounds and medians are printed: process wall,
the CLI's `total` (stage read to EXR written) and each phase.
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


def render_once(build: str, stage: str, resolution: tuple[int, int], work: str) -> dict:
    stats = os.path.join(work, "stats.json")
    env = {**os.environ, "PYTHONPATH": os.path.abspath(build)}
    t = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", "hairusd.cli", "render", os.path.abspath(stage),
                           "-o", os.path.join(work, "ab.exr"), "--resolution", *map(str, resolution),
                           "--json-stats", stats], cwd=work, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t
    if proc.returncode != 0:
        raise SystemExit(f"{build}: render failed ({proc.returncode}): {proc.stderr.strip()}")
    with open(stats) as f:
        return {"wall": wall, **json.load(f)["time_s"]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("stage")
    ap.add_argument("builds", nargs="+", metavar="DIR")
    ap.add_argument("--rounds", type=int, default=6)
    ap.add_argument("--resolution", type=int, nargs=2, default=(1920, 1080), metavar=("W", "H"))
    args = ap.parse_args()
    runs: dict[str, list[dict]] = {b: [] for b in args.builds}
    with tempfile.TemporaryDirectory(prefix="ab_render.") as work:
        for _ in range(max(1, args.rounds)):
            for build in args.builds:
                runs[build].append(render_once(build, args.stage, tuple(args.resolution), work))
    for build, rs in runs.items():
        med = {k: statistics.median(r[k] for r in rs) for k in rs[0]}
        phases = " ".join(f"{k} {v:.2f}" for k, v in med.items() if k not in ("wall", "total"))
        print(f"{build}: n={len(rs)} wall {med['wall']:.2f} (min {min(r['wall'] for r in rs):.2f}) "
              f"total {med['total']:.2f} | {phases}")


if __name__ == "__main__":
    main()
