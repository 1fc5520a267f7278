#!/usr/bin/env python
"""Regenerates the small reference renders that tests/test_render_stages.py compares against.

    python tools/make_reference_images.py        # writes tests/reference/<stage>.exr

Run it after an intended change of the look (and say why in the commit); the test's thresholds
catch unintended ones.
"""
from __future__ import annotations

import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
STAGES = ("hairball", "furball", "longhair", "hardcases")
RESOLUTION = (160, 120)


def render_reference(name: str):
    import hairusd  # noqa: F401
    from hairusd.errors import Diagnostics
    from hairusd.render.frame import render

    result, _, _ = render(str(REPO / "sample_stages" / f"{name}.usda"), resolution=RESOLUTION,
                          diagnostics=Diagnostics(echo=False))
    return result


def main() -> int:
    import OpenImageIO as oiio

    out_dir = REPO / "tests" / "reference"
    out_dir.mkdir(parents=True, exist_ok=True)
    for name in STAGES:
        rgba = render_reference(name).rgba
        spec = oiio.ImageSpec(RESOLUTION[0], RESOLUTION[1], 4, oiio.HALF)
        spec.attribute("compression", "zip")
        buf = oiio.ImageBuf(spec)
        buf.set_pixels(oiio.ROI(), rgba)
        if not buf.write(str(out_dir / f"{name}.exr")):
            print(buf.geterror(), file=sys.stderr)
            return 1
        print(f"wrote tests/reference/{name}.exr")
    return 0


if __name__ == "__main__":
    sys.exit(main())
