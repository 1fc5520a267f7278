"""The command line: `hairusd info | bake | render | preview` (docs/design.md §4).

argparse from the standard library: the contract is small and stable, and it
needs no dependency. Errors: one line on stderr, exit 2 for bad input or
usage, 1 for an internal fault; --debug shows the traceback.
"""
from __future__ import annotations

import argparse
import math
import os
import sys
import traceback

from hairusd import __version__
from hairusd.errors import Diagnostics, InputError, WriteError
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


def positive_int(text: str) -> int:
    """A count or a size: a whole number of at least 1 (every such option is checked the same way)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got '{text}'") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {value}")
    return value


def _finite_float(text: str, accept, requirement: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got '{text}'") from None
    if not (accept(value) and math.isfinite(value)):
        raise argparse.ArgumentTypeError(f"{requirement}, got {text}")
    return value


def positive_float(text: str) -> float:
    """A tolerance, a density, a width, a scale: a finite number above 0."""
    return _finite_float(text, lambda v: v > 0, "must be a positive number")


def non_negative_float(text: str) -> float:
    return _finite_float(text, lambda v: v >= 0, "must be 0 or more")


class _Parser(argparse.ArgumentParser):
    """Usage errors on one line, like every other error: what is wrong, and where the help is."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message} (see '{self.prog} --help')\n")


def _version() -> str:
    from pxr import Usd

    return f"hairusd {__version__} (usd-core {'.'.join(map(str, Usd.GetVersion()[1:]))})"


def _add_preview_args(p: argparse.ArgumentParser, default_size: tuple[int, int]) -> None:
    """The preview command's arguments."""
    p.add_argument("stage", help="the stage to show (baked, for self-shadowing and depth ranges)")
    p.add_argument("--screenshot", metavar="OUT.png",
                   help="render one frame offscreen to OUT.png and exit, instead of opening a window")
    p.add_argument("--mode", choices=("shaded", "shadow", "depth"),
                   help="the view: shaded (the default: the render's shading), shadow (transmittance towards the "
                        "key light) or depth (the baked depths; both need a bake); the m key switches them")
    p.add_argument("--shading", choices=("fiber", "kajiya-kay"), default="fiber",
                   help="the shaded view's hair shading model, as 'hairusd render --shading' (default: fiber)")
    p.add_argument("--depth-range", type=float, nargs=2, metavar=("LO", "HI"),
                   help="show the depth view, baked depths from LO (cyan) to HI (red) within 0..1 (needs a bake)")
    p.add_argument("--size", type=positive_int, nargs=2, metavar=("W", "H"),
                   help="window or screenshot size in pixels (default: the render settings' resolution, else "
                        f"{default_size[0]} {default_size[1]})")
    p.add_argument("--light", type=float, nargs=2, metavar=("AZIMUTH", "ELEVATION"),
                   help="the key light's direction in degrees about the stage's up axis (azimuth 0: from the "
                        "front, +Z for Y up; elevation 90: from above) instead of the stage's key light's")
    p.add_argument("--lobe", action="append", default=[], metavar="NAME=VALUE",
                   help="set an artist control of the hairtype (--hairtype) before the first frame: "
                        "R|TT|TRT.intensity|shift|width, R|TT|TRT.color=R,G,B, glint.intensity|width|variation "
                        "(repeatable)")
    p.add_argument("--hairtype", metavar="PATH",
                   help="the HairType prim that --lobe, the lobe slider and --write-lobes edit (default: the first)")
    p.add_argument("--write-lobes", action="store_true",
                   help="with --screenshot: write the hairtype's artist controls back to the stage (the layer "
                        "that defines the HairType prim where writable, else the root layer)")


def build_parser() -> argparse.ArgumentParser:
    from hairusd.preview.viewer import DEFAULT_SIZE
    from hairusd.render.view import DEFAULT_RESOLUTION

    parser = _Parser(prog="hairusd", description="Hair and fur for USD stages.")
    parser.add_argument("--version", action="version", version=_version())
    parser.add_argument("--debug", action="store_true", help="show tracebacks")
    # --debug after the command too; SUPPRESS keeps the value given before it
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--debug", action="store_true", default=argparse.SUPPRESS, help="show tracebacks")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)

    def command(name: str, help: str) -> argparse.ArgumentParser:
        return sub.add_parser(name, help=help, parents=[common])

    p = command("info", "what the stage holds: hair prims, cameras, lights, render settings")
    p.add_argument("stage")
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.add_argument("--frame", type=float, help="time code to read (default: start frame)")
    p.add_argument("--strict", action="store_true", help="a bad prim is an error, not a warning")

    p = command("bake", "bake voxel self-shadow normals and depths into the stage")
    p.add_argument("stage")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--output", metavar="LAYER", help="write a new root layer that sublayers the original")
    g.add_argument("--in-place", action="store_true", help="write into the stage's root layer")
    p.add_argument("--resolution", type=positive_int, metavar="N",
                   help="voxels on the longest axis (default: from point density)")
    p.add_argument("--directions", type=positive_int, default=64, metavar="K",
                   help="escape directions per voxel (default 64)")
    p.add_argument("--frames", type=_frames, metavar="A:B[xSTEP]",
                   help="bake frames A..B (every STEP-th) as time samples of one layer")
    p.add_argument("--json-stats", metavar="FILE", help="write the bake's figures and timings as JSON to FILE")
    p.add_argument("--strict", action="store_true", help="a bad prim is an error, not a warning")
    p.add_argument("--allow-read-only", action="store_true",
                   help="write a layer whose file is read-only (mode bits without w, e.g. chmod 444), keeping "
                        "its mode (default: refuse)")
    _farm_options(p)

    p = command("render", "render the stage's hair to OpenEXR (+ PNG)")
    p.add_argument("stage", nargs="?", help="stage to render (default: the bundled sample stage)")
    p.add_argument("-o", "--output", metavar="OUT",
                   help="OUT.exr writes OUT.exr and its sRGB preview OUT.png; OUT.png writes the PNG alone "
                        "(default: the render product's name, else STAGE.exr)")
    p.add_argument("--camera", metavar="PRIM",
                   help="the Camera prim to render through (default: the render settings' camera, else the "
                        "stage's first camera, else one framing all hair)")
    p.add_argument("--settings", metavar="PRIM",
                   help="the RenderSettings prim to use (default: the stage's renderSettingsPrimPath, else its "
                        "first)")
    p.add_argument("--resolution", type=positive_int, nargs=2, metavar=("W", "H"),
                   help="image size in pixels (default: the render settings' resolution, else "
                        f"{DEFAULT_RESOLUTION[0]} {DEFAULT_RESOLUTION[1]})")
    p.add_argument("--spp", type=positive_int, metavar="N",
                   help="samples per pixel (default 1: coverage is analytic; N > 1 supersamples ceil(sqrt(N))^2 "
                        "and box-filters)")
    p.add_argument("--tolerance", type=positive_float, metavar="PX",
                   help="tessellation tolerance: the ribbon stays within PX pixels of the curve (default 0.5)")
    p.add_argument("--reference", action="store_true",
                   help="the slow ground truth: every hair, fine uniform tessellation, exact compositing, "
                        "16 spp, self-shadowing counted through the actual strands")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--frame", type=float, metavar="F",
                   help="time code to render (default: the stage's start time code, where it has a time range)")
    g.add_argument("--frames", type=_frames, metavar="A:B[xSTEP]",
                   help="render frames A..B (every STEP-th), one image each, as Dask tasks: name them with "
                        "-o out.####.exr, out.%%04d.exr or out.$F4.exr (else .#### is added)")
    blur = p.add_mutually_exclusive_group()
    blur.add_argument("--shutter", type=float, nargs=2, metavar=("OPEN", "CLOSE"),
                      help="motion blur over OPEN..CLOSE, in time codes relative to the frame (default: the "
                           "camera's shutter:open and shutter:close; 0 0 renders the frame's instant)")
    blur.add_argument("--no-motion-blur", action="store_true",
                      help="render the frame's instant, whatever the camera's shutter")
    p.add_argument("--float", action="store_true", help="32-bit float EXR instead of half")
    p.add_argument("--json-stats", metavar="FILE",
                   help="write the render's figures (hairs drawn and dropped, segments, timings) as JSON to FILE")
    p.add_argument("--strict", action="store_true", help="a bad prim is an error, not a warning")
    p.add_argument("--shading", choices=("fiber", "kajiya-kay"), default=None,
                   help="hair shading: the physically based fibre model with multiple scattering (default fiber), "
                        "or the seed's Kajiya-Kay")
    p.add_argument("--self-shadow", choices=("auto", "bake", "skin", "dsm", "none"), default="auto",
                   help="self-shadowing: the stage's voxel bake, the skin normal at each root with depth along "
                        "the hair (no bake needed), dsm (deep shadow maps per light through all the hair and "
                        "onto the meshes), or none (default auto: the bake where the stage has one)")
    g = p.add_argument_group("scene filters (clip and LOD on by default, culling with --cull)")
    g.add_argument("--no-clip", action="store_true", help="tessellate hairs outside the view too")
    cull = g.add_mutually_exclusive_group()
    cull.add_argument("--cull", action="store_true",
                      help="cull hair whose baked self-shadow normal faces away from the eye (the seed's culling; "
                           "only as far as the bake's sphere model says the hair in front hides it; off by "
                           "default: the exact occlusion test already drops what the meshes hide, and culling "
                           "can remove hair that shows through gaps)")
    cull.add_argument("--no-cull", action="store_true", help="no culling (the default)")
    g.add_argument("--no-lod", action="store_true", help="every hair at full count, whatever its screen size")
    g.add_argument("--cull-angles", type=float, nargs=2, metavar=("LO", "HI"),
                   help="culling (implies --cull) fades from LO to HI degrees between normal and view (default: "
                        "per hairtype)")
    g.add_argument("--lod-density", type=positive_float, metavar="D",
                   help="LOD keeps about D hairs through each pixel where they are denser (default 16)")
    g.add_argument("--min-width", type=non_negative_float, default=0.0, metavar="PX",
                   help="widen thinner hair to PX pixels, fainter in proportion (default 0: coverage is analytic)")
    _farm_options(p)
    p.add_argument("--resume", action="store_true",
                   help="with --frames: skip the frames whose EXR and PNG are already complete")
    p.add_argument("--bake", action="store_true",
                   help="with --frames: bake each frame's self-shadowing (a Dask task) before its render, which "
                        "uses it; the stage is not changed (run 'hairusd bake --frames' to keep a bake)")

    p = command("preview", "live lighting preview: the hair shaded as the render shades it, under a key light "
                           "you turn; self-shadow and depth-range views")
    _add_preview_args(p, DEFAULT_SIZE)

    p = command("convert", "TressFX .tfx / cyHair .hair (or a DCC's USD) to clean BasisCurves")
    p.add_argument("input", metavar="IN", help=".tfx (TressFX 3.0/4.0), .hair (cyHair) or a USD stage")
    p.add_argument("output", metavar="OUT", help="the stage to write: .usda, .usdc or .usd")
    p.add_argument("--meters-per-unit", type=positive_float, metavar="M",
                   help="the input's unit in metres (default: 0.01, centimetres, for .tfx and .hair)")
    p.add_argument("--up-axis", choices=("Y", "Z"), type=str.upper,
                   help="the input's up axis (default: Y for .tfx, Z for .hair)")
    p.add_argument("--width", type=positive_float, metavar="W",
                   help="root width (diameter) in scene units: .tfx default 0.0042 (2 x TressFX's fiber radius); "
                        ".hair default: the file's thickness")
    p.add_argument("--tip-ratio", type=non_negative_float, metavar="R",
                   help="tip width / root width, linear along the strand (.tfx default 0.463, TressFX's "
                        "thin tip; .hair default: none)")
    p.add_argument("--name", help="name of the default prim (default: from the input file name)")
    p.add_argument("--json-stats", metavar="FILE", help="write the conversion's figures as JSON to FILE")

    p = command("validate", "check every BasisCurves prim (and run usd-core's validators)")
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
    except InputError as exc:  # bad input (2), or an output that could not be written (1)
        if args.debug:
            traceback.print_exc()
        print(f"hairusd: error: {exc}", file=sys.stderr)
        return 1 if isinstance(exc, WriteError) else 2
    except BrokenPipeError:  # output piped into head & co.
        return 0
    except KeyboardInterrupt:
        print("hairusd: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # an internal fault: say so on one line
        if args.debug:
            traceback.print_exc()
        print(f"hairusd: internal error: {type(exc).__name__}: {_one_line(str(exc))} "
              "(rerun with --debug for the traceback)", file=sys.stderr)
        return 1


def _one_line(text: str, limit: int = 300) -> str:
    """A library's message (usd-core's run to several lines of source locations) as one line, cut."""
    flat = " ".join(text.split())
    return flat if len(flat) <= limit else flat[:limit - 3] + "..."


def run() -> None:
    """The console script: main() with one BLAS thread, then out of the process without tearing it down.

    SIGINT and SIGTERM are taken by ``hairusd.interrupts`` (blocked in every thread since
    ``hairusd_launch``). By then every file is written and closed (the writers are atomic: a temporary file renamed into
    place), so what is left is freeing the stage, the scene's arrays and the ribbons one object at a
    time: 40-50 ms after a 1M-hair render, for nothing. Output streams are flushed first; atexit
    handlers do not run (none of ours is registered). Tests and other callers use main().
    """
    # numpy's OpenBLAS starts a thread per core and keeps them spinning after each matrix product,
    # on the cores the core's own threads need (every big loop is the core's; numpy's products here
    # are of 3x3 and 4x4 matrices): one BLAS thread, set before the commands first import numpy.
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    from hairusd import interrupts

    interrupts.install()  # SIGINT and SIGTERM: one line and out, but never inside a commit
    code = main()
    try:
        sys.stdout.flush()
        sys.stderr.flush()
    except (BrokenPipeError, ValueError):  # a closed pipe or stream: nothing more to say
        pass
    os._exit(code)


if __name__ == "__main__":
    run()
