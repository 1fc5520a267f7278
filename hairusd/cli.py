"""The command line: `hairusd info | bake | render | preview` (docs/design.md §4).

argparse from the standard library: the contract is small and stable, and it
needs no dependency. Errors: one line on stderr, exit 2 for bad input or
usage, 1 for an internal fault; --debug shows the traceback.
"""
from __future__ import annotations

import argparse
import os
import sys
import traceback

from hairusd.errors import Diagnostics, InputError
from hairusd.usd_diagnostics import routed


def _frames(text: str) -> tuple[float, float, float]:
    from hairusd.farm.frames import parse_frame_range

    try:
        return parse_frame_range(text)
    except InputError as exc:
        raise argparse.ArgumentTypeError(str(exc).removeprefix(f"--frames {text}: ")) from None


def _farm_options(p) -> None:
    """Where a frame range runs: Dask (an embedded local cluster, or the farm's scheduler)."""
    g = p.add_argument_group("frame ranges (--frames): each frame a Dask task")
    g.add_argument("--scheduler", metavar="ADDRESS",
                   help="submit the frames to this Dask scheduler (default: DASK_SCHEDULER_ADDRESS, else a "
                        "local cluster sized to this machine's cores)")
    g.add_argument("--sequential", action="store_true",
                   help="run the frames one after another in this process, without Dask")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="hairusd", description="Hair and fur for USD stages.")
    parser.add_argument("--debug", action="store_true", help="show tracebacks")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)

    p = sub.add_parser("info", help="what the stage holds: hair prims, cameras, lights, render settings")
    p.add_argument("stage")
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.add_argument("--frame", type=float, help="time code to read (default: start frame)")
    p.add_argument("--strict", action="store_true", help="a bad prim is an error, not a warning")

    p = sub.add_parser("bake", help="bake voxel self-shadow normals and depths into the stage")
    p.add_argument("stage")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--output", metavar="LAYER", help="write a new root layer that sublayers the original")
    g.add_argument("--in-place", action="store_true", help="write into the stage's root layer")
    p.add_argument("--resolution", type=int, help="voxels on the longest axis (default: from point density)")
    p.add_argument("--directions", type=int, default=64, help="escape directions per voxel (default 64)")
    p.add_argument("--frames", type=_frames, metavar="A:B[xSTEP]",
                   help="bake frames A..B (every STEP-th) as time samples of one layer")
    p.add_argument("--json-stats", metavar="FILE")
    p.add_argument("--strict", action="store_true")
    _farm_options(p)

    p = sub.add_parser("render", help="render the stage's hair to OpenEXR (+ PNG)")
    p.add_argument("stage", nargs="?", help="stage to render (default: the bundled sample stage)")
    p.add_argument("-o", "--output", metavar="OUT.exr")
    p.add_argument("--camera", metavar="PRIM")
    p.add_argument("--settings", metavar="PRIM")
    p.add_argument("--resolution", type=int, nargs=2, metavar=("W", "H"))
    p.add_argument("--spp", type=int, help="samples per pixel (default 1: coverage is analytic; N > 1 "
                   "supersamples ceil(sqrt(N))^2 and box-filters)")
    p.add_argument("--tolerance", type=float, metavar="PX",
                   help="tessellation tolerance: the ribbon stays within PX pixels of the curve (default 0.5)")
    p.add_argument("--reference", action="store_true",
                   help="the slow ground truth: every hair, fine uniform tessellation, exact compositing, "
                        "16 spp, self-shadowing counted through the actual strands")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--frame", type=float)
    g.add_argument("--frames", type=_frames, metavar="A:B[xSTEP]",
                   help="render frames A..B (every STEP-th), one image each: name them with -o out.####.exr, "
                        "out.%%04d.exr or out.$F4.exr (else .#### is added)")
    p.add_argument("--float", action="store_true", help="32-bit float EXR instead of half")
    p.add_argument("--json-stats", metavar="FILE")
    p.add_argument("--strict", action="store_true")
    p.add_argument("--self-shadow", choices=("auto", "bake", "skin", "none"), default="auto",
                   help="self-shadowing: the stage's voxel bake, the skin normal at each root with depth along "
                        "the hair (no bake needed), or none (default auto: the bake where the stage has one)")
    g = p.add_argument_group("scene filters (on by default)")
    g.add_argument("--no-clip", action="store_true", help="tessellate hairs outside the view too")
    g.add_argument("--no-cull", action="store_true", help="no hair culling by the baked self-shadow normal")
    g.add_argument("--no-lod", action="store_true", help="every hair at full count, whatever its screen size")
    g.add_argument("--cull-angles", type=float, nargs=2, metavar=("LO", "HI"),
                   help="culling fades from LO to HI degrees between normal and view (default: per hairtype)")
    g.add_argument("--lod-density", type=float, metavar="D",
                   help="LOD keeps about D hairs through each pixel where they are denser (default 16)")
    g.add_argument("--min-width", type=float, default=0.0, metavar="PX",
                   help="widen thinner hair to PX pixels, fainter in proportion (default 0: coverage is analytic)")
    _farm_options(p)
    p.add_argument("--resume", action="store_true",
                   help="with --frames: skip the frames whose EXR and PNG are already complete")
    p.add_argument("--bake", action="store_true",
                   help="with --frames: bake each frame's self-shadowing (a Dask task) before its render, which "
                        "uses it; the stage is not changed (run 'hairusd bake --frames' to keep a bake)")

    p = sub.add_parser("preview", help="interactive self-shadow and depth-range viewer")
    p.add_argument("stage")
    p.add_argument("--screenshot", metavar="OUT.png")
    p.add_argument("--depth-range", type=float, nargs=2, metavar=("LO", "HI"))
    p.add_argument("--size", type=int, nargs=2, metavar=("W", "H"))

    p = sub.add_parser("convert", help="TressFX .tfx / cyHair .hair (or a DCC's USD) to clean BasisCurves")
    p.add_argument("input", metavar="IN", help=".tfx (TressFX 3.0/4.0), .hair (cyHair) or a USD stage")
    p.add_argument("output", metavar="OUT", help="the stage to write: .usda, .usdc or .usd")
    p.add_argument("--meters-per-unit", type=float, metavar="M",
                   help="the input's unit in metres (default: 0.01, centimetres, for .tfx and .hair)")
    p.add_argument("--up-axis", choices=("Y", "Z"), type=str.upper,
                   help="the input's up axis (default: Y for .tfx, Z for .hair)")
    p.add_argument("--width", type=float, metavar="W",
                   help="root width (diameter) in scene units: .tfx default 0.0042 (2 x TressFX's fiber radius); "
                        ".hair default: the file's thickness")
    p.add_argument("--tip-ratio", type=float, metavar="R",
                   help="tip width / root width, linear along the strand (.tfx default 0.463, TressFX's "
                        "thin tip; .hair default: none)")
    p.add_argument("--name", help="name of the default prim (default: from the input file name)")
    p.add_argument("--json-stats", metavar="FILE")

    p = sub.add_parser("validate", help="check every BasisCurves prim (and run usd-core's validators)")
    p.add_argument("stage")
    p.add_argument("--json", action="store_true", help="machine-readable report")
    p.add_argument("--frame", type=float, help="time code to check (default: start frame)")
    p.add_argument("--no-usd-validators", action="store_true",
                   help="only hairusd's BasisCurves checks, not usd-core's built-in validators")
    return parser


def _cmd_info(args) -> int:
    from hairusd.info import collect_info, format_info, info_json

    diag = Diagnostics(strict=args.strict, echo=not args.json)
    info = collect_info(args.stage, time=args.frame, diagnostics=diag)
    print(info_json(info) if args.json else format_info(info))
    return 0


def _not_built(name: str):
    def run(args) -> int:
        raise InputError(f"'hairusd {name}' is not built yet in this version")
    return run


def _command(name: str):
    if name == "info":
        return _cmd_info
    try:
        module = __import__(f"hairusd.commands.{name}", fromlist=["run"])
    except ModuleNotFoundError as exc:
        if exc.name == f"hairusd.commands.{name}" or exc.name == "hairusd.commands":
            return _not_built(name)
        raise
    return module.run


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        with routed(enabled=not args.debug):  # usd-core's diagnostics as hairusd warnings
            return int(_command(args.command)(args) or 0)
    except InputError as exc:
        if args.debug:
            traceback.print_exc()
        print(f"hairusd: error: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # output piped into head & co.
        return 0
    except KeyboardInterrupt:
        print("hairusd: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # an internal fault: say so on one line
        if args.debug:
            traceback.print_exc()
        print(f"hairusd: internal error: {type(exc).__name__}: {exc} (rerun with --debug for the traceback)",
              file=sys.stderr)
        return 1


def run() -> None:
    """The console script: main() with one BLAS thread, then out of the process without tearing it down.

    By then every file is written and closed (the writers are atomic: a temporary file renamed into
    place), so what is left is freeing the stage, the scene's arrays and the ribbons one object at a
    time: 40-50 ms after a 1M-hair render, for nothing. Output streams are flushed first; atexit
    handlers do not run (none of ours is registered). Tests and other callers use main().
    """
    # numpy's OpenBLAS starts a thread per core and keeps them spinning after each matrix product,
    # on the cores the core's own threads need (every big loop is the core's; numpy's products here
    # are of 3x3 and 4x4 matrices): one BLAS thread, set before the commands first import numpy.
    # 1M-hair render: 2.88 -> 2.75 s wall, 4.84 -> 4.61 s CPU (medians of 6, interleaved)
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    code = main()
    try:
        sys.stdout.flush()
        sys.stderr.flush()
    except (BrokenPipeError, ValueError):  # a closed pipe or stream: nothing more to say
        pass
    os._exit(code)


if __name__ == "__main__":
    run()
