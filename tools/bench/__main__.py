"""``python -m bench ...`` (with tools/ on the path): the same as ``python tools/bench.py ...``."""
import sys

from bench.cli import main

sys.exit(main())
