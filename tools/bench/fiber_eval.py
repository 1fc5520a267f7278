"""The fiber-eval benchmark: the fibre model's per-vertex calls (FiberModel.evaluate, albedo,
scatter_fractions, shading/fiber_table.hpp) and the batch fibre shading (fiber_shade_vertices) on N random
vertices, in one core thread, in ns per evaluation (process CPU time, the fastest of --repeat calls in one
fresh process): the micro-benchmark of the fibre shading's per-vertex cost.

    python tools/bench.py fiber-eval [--vertices N] [--repeat R] [--seed S]
"""
from __future__ import annotations

import os
from pathlib import Path

from bench.harness import run_child, say

HELP = "the fibre model's evaluate / albedo / scatter_fractions on random vertices: ns per evaluation"


def add_arguments(p):
    p.add_argument("--vertices", type=int, default=200_000, help="random vertices per call (default 200000)")
    p.add_argument("--seed", type=int, default=1, help="the vertices' random seed (default 1)")


def run(args) -> dict:
    if args.vertices < 1:
        raise SystemExit("--vertices must be at least 1")
    work = Path(args.work).resolve()
    work.mkdir(parents=True, exist_ok=True)
    os.environ["HAIRUSD_THREADS"] = "1"  # the children inherit it: one core thread, CPU time per evaluation
    say(f"fiber-eval: {args.vertices} vertices, {args.repeat} calls each")
    rec = run_child("fiber_eval_calls", args.vertices, work, args=(args.repeat, args.seed))
    width = max(len(k) for k in rec["ns_per_eval"])
    print(f"\n{'call':<{width}}  ns / evaluation")
    for name, ns in rec["ns_per_eval"].items():
        print(f"{name:<{width}}  {'n/a' if ns is None else f'{ns:8.1f}':>8}")
    print(f"(one thread; others' CPU while it ran: {rec['others_cpu']:.2f} CPUs)" if rec.get("others_cpu") is not None
          else "(one thread)")
    return {"benchmark": "fiber-eval", **rec}
