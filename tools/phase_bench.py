"""Repeat one render phase in one process: tessellation (sync_hair), rasterisation (execute) or image
writing (the EXR and the PNG beside it), N times.

For A/B work on the core, where the end-to-end benchmark (tools/bench.py render) is too noisy to see a
few percent: the stage is read and filtered once, then the phase runs N times; the first run is cold
(fresh pages), the minimum and median of all are printed with the process CPU time of each. To compare
two builds, install each into its own folder (pip install --target) and run this script with
PYTHONPATH pointing at each in turn, interleaved (this machine's speed drifts between runs).

    python tools/phase_bench.py STAGE [--phase tessellate|raster|write|bake] [--repeat N] [--resolution W H]
                                [--save FRAME.npz] [--option NAME=VALUE ...]

--save writes the frame (rgba, depth, hair id, transmittance) after the last run, for bit-identity
checks between builds (numpy.array_equal on each).
"""
from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # as the console script sets it (hairusd.cli.run)
import numpy as np  # noqa: E402

import hairusd  # noqa: F401  (registers the schema before any stage opens)
from hairusd.errors import Diagnostics
from hairusd.render.delegate import HairRenderDelegate, RenderOptions
from hairusd.render.view import resolve_view
from hairusd.scene.filters import apply_filters
from hairusd.scene.pipeline import build_scene


def write_frame(path: str, frame) -> None:
    """The render command's image output: the EXR and the PNG beside it (written one after the other by
    builds older than write_exr_and_png, so that this compares with them)."""
    from hairusd.io import images

    arrays = (frame.rgba, frame.depth, frame.hair_id, frame.transmittance)
    if hasattr(images, "write_exr_and_png"):
        images.write_exr_and_png(path, *arrays)
    else:
        images.write_exr(path, *arrays)
        images.write_png(os.path.splitext(path)[0] + ".png", frame.rgba)


def bake_phase(scene, args, diag) -> None:
    """bake_scene (gather + kernel) N times on the read scene: the bake's A/B (and, under callgrind,
    (N=3 - N=1) / 2 is one bake's instructions)."""
    from hairusd.bake.selfshadow import bake_scene

    scene.hair_prims()
    walls, cpus = [], []
    for _ in range(max(1, args.repeat)):
        t, c = time.perf_counter(), time.process_time()
        bake_scene(scene, args.bake_resolution, 64, diag)
        walls.append(time.perf_counter() - t)
        cpus.append(time.process_time() - c)
    print(f"bake wall min {min(walls):.3f} med {statistics.median(walls):.3f} | cpu min {min(cpus):.3f} "
          f"med {statistics.median(cpus):.3f}")
    os._exit(0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("stage")
    ap.add_argument("--phase", choices=("tessellate", "raster", "write", "bake"), default="tessellate")
    ap.add_argument("--bake-resolution", type=int, default=96, help="voxels on the longest axis (--phase bake)")
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--resolution", type=int, nargs=2, default=(1920, 1080))
    ap.add_argument("--save", metavar="FRAME.npz")
    ap.add_argument("--option", action="append", default=[], metavar="NAME=VALUE",
                    help="a RenderOptions field for both phases, e.g. tile=64 (repeatable)")
    args = ap.parse_args()
    diag = Diagnostics(echo=False)
    scene = build_scene(args.stage, diagnostics=diag)
    if args.phase == "bake":
        bake_phase(scene, args, diag)
    view = resolve_view(scene.cameras(), scene.render_settings(), diag, None, None, tuple(args.resolution))
    options = RenderOptions()
    for item in args.option:
        name, _, text = item.partition("=")
        kind = type(getattr(options, name))
        setattr(options, name, text.lower() in ("1", "true", "yes") if kind is bool else kind(text))
    scene = apply_filters(scene, diag, view, None, options)
    hair = scene.hair_prims()  # the filters run here, once

    def synced() -> HairRenderDelegate:
        delegate = HairRenderDelegate(view, options, None)
        delegate.sync_lights(scene.lights(), diag)
        delegate.sync_meshes(scene.meshes())
        base = 0
        for prim in hair:
            delegate.sync_hair(prim, base)
            base += prim.curve_count
        return delegate

    walls, cpus = [], []
    delegate = synced() if args.phase != "tessellate" else None
    frame = delegate.execute() if args.phase == "write" else None
    out = os.path.join(tempfile.mkdtemp(prefix="phase_bench."), "frame.exr")
    for _ in range(max(1, args.repeat)):
        t, c = time.perf_counter(), time.process_time()
        if args.phase == "tessellate":
            delegate = synced()
        elif args.phase == "raster":
            result = delegate.execute()
        else:
            write_frame(out, frame)
        walls.append(time.perf_counter() - t)
        cpus.append(time.process_time() - c)
    print(f"{args.phase}: runs {[round(w, 3) for w in walls]} s, cpu {[round(c, 3) for c in cpus]} s")
    print(f"{args.phase} wall min {min(walls):.3f} med {statistics.median(walls):.3f} | cpu min {min(cpus):.3f} "
          f"med {statistics.median(cpus):.3f} | segments {delegate.stats['segments']} | hairs occluded "
          f"{delegate.stats['hairs_occluded']} (early {delegate.stats.get('hairs_occluded_early', '-')})")
    if args.save:
        result = delegate.execute()
        np.savez(args.save, rgba=result.rgba, depth=result.depth, hair_id=result.hair_id, tr=result.transmittance)
    os._exit(0)  # skip the teardown of the stage and the ribbons: not part of either phase


if __name__ == "__main__":
    main()
