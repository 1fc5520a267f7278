#!/usr/bin/env python
"""hairusd benchmarks: ``python tools/bench.py read|render|bake|preview|preview-light|filters|tolerance|cull-lod|selfshadow|modes|report``.

A thin entry point: the benchmark is the package tools/bench/ (its __init__ describes the parts).
"""
import sys

from bench.cli import main  # tools/ is this script's sys.path[0], and the package wins over this file

if __name__ == "__main__":
    sys.exit(main())
