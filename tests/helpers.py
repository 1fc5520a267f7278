"""Shared test helpers: where the test data lives (tests/data, in the repository), running the CLI."""
from __future__ import annotations

import shutil
import sys
from pathlib import Path

import pytest

import hairusd  # noqa: F401  registers the schema before any test opens a stage

REPO = Path(__file__).resolve().parents[1]
TESTDATA = REPO / "tests" / "data"  # third-party files, each folder's origin and licence in its README.md
TESTDATA_STAGES = sorted(TESTDATA.glob("*/*.usd*"))
if not TESTDATA_STAGES:  # part of the repository: a checkout without it is broken, not a reason to skip
    raise RuntimeError(f"no test data stages under {TESTDATA}: the checkout is incomplete")


@pytest.fixture
def testdata():
    """The test data folder (tests/data)."""
    return TESTDATA


def run_here(args, capsys):
    """Run the CLI in this process: (exit code, stdout, stderr)."""
    from hairusd import cli

    capsys.readouterr()
    try:
        rc = cli.main([str(a) for a in args])
    except SystemExit as exc:
        rc = exc.code
    out = capsys.readouterr()
    return rc, out.out, out.err


def hairusd_script() -> list[str]:
    """The installed `hairusd` console script (the one beside this interpreter first)."""
    beside = Path(sys.executable).parent / "hairusd"
    if beside.is_file():
        return [str(beside)]
    found = shutil.which("hairusd")
    if found is None:
        pytest.skip("the hairusd console script is not installed")
    return [found]
