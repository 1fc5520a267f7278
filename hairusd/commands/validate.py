"""`hairusd validate STAGE`: BasisCurves checks by hairusd's rules plus usd-core's validators.

Exit 0 when there are no errors (warnings allowed), 1 when there are errors, 2 when the stage
cannot be opened. The report lists findings by prim path; ``--json`` prints it as JSON.
"""
from __future__ import annotations

from pxr import Usd

from hairusd.stage.reader import open_stage
from hairusd.validation import validate_stage


def run(args) -> int:
    stage = open_stage(args.stage)
    time = Usd.TimeCode(float(args.frame)) if args.frame is not None else None
    report = validate_stage(stage, time, builtins=not args.no_usd_validators)
    print(report.to_json() if args.json else report.format())
    return 1 if report.errors else 0
