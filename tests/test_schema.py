"""The codeless schema: generated files reproduce, ship in the package, register before stages open."""
from __future__ import annotations

import filecmp
import shutil
import subprocess
import sys

import pytest
from pxr import Usd, UsdGeom

import hairusd
from hairusd.schema import SCHEMA_DIR

from helpers import REPO


def test_usdgenschema_reproduces_committed_files(tmp_path):
    pytest.importorskip("jinja2")
    work = tmp_path / "schemas"
    shutil.copytree(REPO / "schemas", work)
    for name in ("generatedSchema.usda", "plugInfo.json"):
        (work / name).unlink()
    # plugInfo placeholders are filled once by hand and survive regeneration: start from the committed one
    shutil.copy(REPO / "schemas" / "plugInfo.json", work / "plugInfo.json")
    subprocess.run([sys.executable, "-m", "pxr.Usd.usdGenSchema", "-q", "schema.usda", "."],
                   cwd=work, check=True)
    for name in ("generatedSchema.usda", "plugInfo.json"):
        assert (work / name).read_bytes() == (REPO / "schemas" / name).read_bytes(), name
    # and the validation mode agrees
    subprocess.run([sys.executable, "-m", "pxr.Usd.usdGenSchema", "-v", "-q", "schema.usda", "."],
                   cwd=REPO / "schemas", check=True)


def test_schema_ships_inside_the_package():
    for name in ("generatedSchema.usda", "plugInfo.json", "schema.usda"):
        assert (SCHEMA_DIR / name).is_file()
        assert filecmp.cmp(SCHEMA_DIR / name, REPO / "schemas" / name, shallow=False), name


def test_registered_on_import():
    assert hairusd.schema.schema_registered()
    stage = Usd.Stage.CreateInMemory()
    curves = UsdGeom.BasisCurves.Define(stage, "/hair")
    assert curves.GetPrim().ApplyAPI("HairAPI")
    assert curves.GetPrim().HasAPI("HairAPI")
    attr = curves.GetPrim().GetAttribute("primvars:hairtype")
    assert attr.GetMetadata("interpolation") == "uniform"  # a schema fallback: only with the plugin
    ht = stage.DefinePrim("/types/fur", "HairType")
    assert ht.IsA(Usd.Typed)
    assert abs(ht.GetAttribute("hairusd:specularExponent").Get() - 60.0) < 1e-6


def _run(code: str, cwd) -> subprocess.CompletedProcess:
    # cwd outside the repository so that the installed package is imported
    return subprocess.run([sys.executable, "-W", "always", "-c", code], capture_output=True, text=True, cwd=cwd)


def test_registration_too_late_is_reported(tmp_path):
    stage_file = tmp_path / "s.usda"
    stage = Usd.Stage.CreateNew(str(stage_file))
    stage.DefinePrim("/a", "Xform")  # composing a typed prim builds the schema registry
    stage.Save()
    # the schema registry is built when a stage file opens; registering after that cannot take
    code = (f"from pxr import Usd; Usd.Stage.Open({str(stage_file)!r}); import hairusd; "
            "print(hairusd.schema.schema_registered())")
    late = _run(code, tmp_path)
    assert late.returncode == 0, late.stderr
    assert late.stdout.strip() == "False"
    assert "did not register" in late.stderr and "PXR_PLUGINPATH_NAME" in late.stderr


def test_registration_first_is_silent(tmp_path):
    ok = _run("import hairusd; from pxr import Usd; print(hairusd.schema.schema_registered())", tmp_path)
    assert ok.returncode == 0, ok.stderr
    assert ok.stdout.strip() == "True"
    assert "did not register" not in ok.stderr
