#!/usr/bin/env python
"""What culling costs in coverage: the share of a frame's alpha lost against `--no-cull`, per stage.

    python tools/cull_alpha.py STAGE [STAGE ...] [--resolution 320 240] [--cull-angles LO HI]

Each (baked) stage is rendered twice with the CLI, with `--cull` (and `--cull-angles` where given)
and with `--no-cull`; printed: the alpha lost, and the hairs culled and faded. The figures of the
notes' culling table come from this on the baked sample stages.
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import OpenImageIO as oiio


def alpha_sum(path: Path) -> float:
    return float(np.asarray(oiio.ImageBuf(str(path)).get_pixels(oiio.FLOAT))[..., 3].sum())


def render(stage: str, out: Path, resolution: list[str], flags: list[str]) -> dict:
    stats = out.with_suffix(".json")
    proc = subprocess.run([sys.executable, "-m", "hairusd.cli", "render", stage, "-o", str(out), "--resolution",
                           *resolution, "--json-stats", str(stats), *flags], capture_output=True, text=True)
    if proc.returncode != 0:
        raise SystemExit(f"{stage}: render failed: {proc.stderr.strip()}")
    return json.loads(stats.read_text())


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("stages", nargs="+")
    ap.add_argument("--resolution", nargs=2, default=["320", "240"])
    ap.add_argument("--cull-angles", nargs=2, metavar=("LO", "HI"))
    args = ap.parse_args()
    cull = ["--cull"] + (["--cull-angles", *args.cull_angles] if args.cull_angles else [])
    with tempfile.TemporaryDirectory(prefix="hairusd-cull-") as tmp:
        for stage in args.stages:
            on = render(stage, Path(tmp) / "on.exr", args.resolution, cull)
            render(stage, Path(tmp) / "off.exr", args.resolution, ["--no-cull"])
            lost = 1.0 - alpha_sum(Path(tmp) / "on.exr") / alpha_sum(Path(tmp) / "off.exr")
            print(f"{Path(stage).name}: alpha lost to culling {100 * lost:.1f}% ({on['hairs_culled']} culled, "
                  f"{on['hairs_cull_faded']} faded of {on['hairs_total']})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
