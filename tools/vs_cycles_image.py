#!/usr/bin/env python3
"""The README's image of hairusd beside Cycles: a grid of the cases that tools/shading_vs_cycles.py wrote
with ``--images DIR --json FILE``, one row per case (Cycles, then each shading), each tile captioned with
its renderer, time and FLIP against Cycles.

    python tools/shading_vs_cycles.py --grooms G --width 160 --spp 128 --self-shadow dsm --images DIR --json F
    python tools/vs_cycles_image.py --images DIR --json F --out docs/images/vs_cycles.png \\
        --cases fur_sphere:brown:key long_hair:blond:key curly_clumps:black:key fur_sphere:blond:dome
"""
from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw

BACKGROUND = (64, 64, 64)  # the tiles' transparent parts over grey, as in a viewer
GAP = 4
CAPTION = 24  # pixels under each tile: two lines of the default font


def tile(path: Path) -> Image.Image:
    """A case's PNG over the grey background."""
    rgba = Image.open(path).convert("RGBA")
    out = Image.new("RGBA", rgba.size, BACKGROUND + (255,))
    return Image.alpha_composite(out, rgba).convert("RGB")


def caption(name: str, row: dict | None, cycles_s: float, spp: int | None) -> tuple[str, str]:
    if row is None:
        seconds = f"{cycles_s:.0f} s" if math.isfinite(cycles_s) else "time not recorded"
        return "Cycles" + (f", {spp} spp" if spp else ""), seconds
    return f"hairusd {name}", f"{row['hairusd_s']:.2f} s, FLIP {row['flip']:.3f}"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--images", type=Path, required=True)
    ap.add_argument("--json", type=Path, required=True)
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--cases", nargs="+", required=True, metavar="GROOM:COLOUR:LIGHT")
    ap.add_argument("--shading", nargs="+", default=["fiber", "kajiya-kay"])
    ap.add_argument("--spp", type=int, help="Cycles' samples per pixel, for its caption")
    ap.add_argument("--scale", type=int, default=2, help="tiles enlarged this many times (nearest)")
    args = ap.parse_args(argv)
    rows = {(r["groom"], r["color"], r["light"], r["shading"]): r for r in json.loads(args.json.read_text())}
    grid = []
    for case in args.cases:
        groom, color, light = case.split(":")
        stem = f"{groom}_{color}_{light}"
        cycles_s = next((r["cycles_s"] for k, r in rows.items() if k[:3] == (groom, color, light)), float("nan"))
        cells = [(tile(args.images / f"{stem}_cycles.png"), caption("", None, cycles_s, args.spp))]
        for shading in args.shading:
            row = rows.get((groom, color, light, shading))
            if row is None:
                raise SystemExit(f"vs_cycles_image: {args.json} has no {case} row for {shading}")
            cells.append((tile(args.images / f"{stem}_{shading}.png"), caption(shading, row, cycles_s, args.spp)))
        grid.append((f"{color} {groom.replace('_', ' ')}, {light}", cells))
    w, h = (np.array(grid[0][1][0][0].size) * args.scale).tolist()
    cols = len(grid[0][1])
    sheet = Image.new("RGB", (cols * (w + GAP) + GAP, len(grid) * (h + CAPTION + 12 + GAP) + GAP), (255, 255, 255))
    draw = ImageDraw.Draw(sheet)
    for r, (title, cells) in enumerate(grid):
        y = GAP + r * (h + CAPTION + 12 + GAP)
        draw.text((GAP, y), title, fill=(0, 0, 0))
        for c, (img, (line1, line2)) in enumerate(cells):
            x = GAP + c * (w + GAP)
            sheet.paste(img.resize((w, h), Image.NEAREST), (x, y + 12))
            draw.text((x, y + 12 + h + 1), line1, fill=(0, 0, 0))
            draw.text((x, y + 12 + h + 12), line2, fill=(0, 0, 0))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    sheet.save(args.out)
    print(f"vs_cycles_image: wrote {args.out} ({len(grid)} cases x {cols})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
