"""The benchmark's command line: one subcommand per section, the options they share, and the set-up every
measuring run needs (the quiet-machine wait, the hairusd snapshot)."""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import bench
from bench import accuracy, bake, fiber_eval, filters, modes, preview, preview_light, read, render, report
from bench.harness import QUIET, snapshot_hairusd

# name: (run(args) -> record, add_arguments(parser), help)
COMMANDS = {
    "read": (read.run, read.add_arguments, read.HELP),
    "render": (render.run, render.add_arguments, render.HELP),
    "bake": (bake.run, bake.add_arguments, bake.HELP),
    "report": (report.run, report.add_arguments, report.HELP),
    "preview": (preview.run, preview.add_arguments, preview.HELP),
    "preview-light": (preview_light.run, preview_light.add_arguments, preview_light.HELP),
    "filters": (filters.run, filters.add_arguments, filters.HELP),
    "tolerance": (accuracy.run_tolerance, accuracy.add_arguments, accuracy.HELP["tolerance"]),
    "cull-lod": (accuracy.run_cull_lod, accuracy.add_arguments, accuracy.HELP["cull-lod"]),
    "selfshadow": (accuracy.run_selfshadow, accuracy.add_arguments, accuracy.HELP["selfshadow"]),
    "modes": (modes.run, modes.add_arguments, modes.HELP),
    "fiber-eval": (fiber_eval.run, fiber_eval.add_arguments, fiber_eval.HELP),
}
SNAPSHOTTED = ("read", "render", "bake", "report", "tolerance", "cull-lod", "selfshadow", "modes")


def build_parser() -> argparse.ArgumentParser:
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--work", default="bench_out", help="folder for generated stages (default bench_out/)")
    common.add_argument("--repeat", type=int, default=None,
                        help="fresh-process repetitions (default 5 for read, 3 for render/bake/report, 1 with --quick)")
    common.add_argument("--json", metavar="FILE", help="write the results as JSON")
    common.add_argument("--wait-quiet", type=float, default=30.0, metavar="S",
                        help="wait up to S s before each run for an idle machine, 20 S in all (default 30; 0: no)")
    parser = argparse.ArgumentParser(prog="bench.py", description=bench.__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="command", metavar="BENCHMARK", required=True)
    for name, (_, add_arguments, help_text) in COMMANDS.items():
        add_arguments(sub.add_parser(name, parents=[common], help=help_text))
    return parser


def main(argv=None) -> int:
    args = build_parser().parse_args(sys.argv[1:] if argv is None else argv)
    if args.repeat is None:
        args.repeat = 1 if getattr(args, "quick", False) else 5 if args.command == "read" else 3
    if args.repeat < 1:
        raise SystemExit("--repeat must be at least 1")
    QUIET["wait_s"] = max(0.0, args.wait_quiet)
    QUIET["budget_s"] = 20.0 * QUIET["wait_s"]
    if args.command in SNAPSHOTTED and not getattr(args, "from_json", None):
        snapshot_hairusd(Path(args.work).resolve())
    record = COMMANDS[args.command][0](args)
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(record, indent=2) + "\n")
        print(f"\nwrote {args.json}", file=sys.stderr)
    return 0
