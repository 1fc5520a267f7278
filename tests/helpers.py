"""Shared test helpers: where the test data lives."""
from __future__ import annotations

import os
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
