"""Shared test helpers: where the test data lives."""
from __future__ import annotations

import os
import shutil
import sys
from pathlib import Path

import pytest

import hairusd  # noqa: F401  registers the schema before any test opens a stage

REPO = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ.get("HAIRUSD_SHARED", REPO.parent / "shared"))
TESTDATA = SHARED / "testdata"
TESTDATA_STAGES = sorted(p for p in TESTDATA.glob("*/*.usd*")) if TESTDATA.is_dir() else []


@pytest.fixture
def testdata():
    if not TESTDATA.is_dir():
        pytest.skip(f"shared test data not found at {TESTDATA} (set HAIRUSD_SHARED)")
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
