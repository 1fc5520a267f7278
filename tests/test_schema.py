"""The codeless schema: generated files reproduce, ship in the package, register before stages open;
its fallbacks are hairusd's defaults (hairusd.defaults)."""
from __future__ import annotations

import filecmp
import shutil
import subprocess
import sys

import numpy as np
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


def test_defaults_are_the_schemas_fallbacks():
    from hairusd import defaults

    ht = defaults.HAIR_TYPE
    f32 = lambda v: np.asarray(v, np.float32).tolist()  # noqa: E731
    # the values schemas/schema.usda gives (and the README documents: culling fades from 90 to 125 degrees)
    assert f32(ht.color) == f32([(0.35, 0.22, 0.12)]) and ht.opacity.tolist() == [1.0]
    assert f32([ht.diffuse, ht.specular, ht.specular_exponent]) == f32([0.8, 0.3, 60.0])
    assert ht.specular_color == (1.0, 1.0, 1.0) and ht.shadow_density == 1.0 and ht.width_scale == 1.0
    assert (ht.cull_fade_angle, ht.cull_angle) == (90.0, 125.0)
    assert defaults.SELF_SHADOW_SCALE == 1.0 and defaults.FALLBACKS_FROM == "registry"
    assert defaults.HAIR_API_INTERPOLATION == {"primvars:hairtype": "uniform", "primvars:selfShadow:normal": "vertex",
                                               "primvars:selfShadow:depth": "vertex"}
    # as the registry holds them
    definition = Usd.SchemaRegistry().FindConcretePrimDefinition("HairType")
    assert ht.cull_angle == definition.GetAttributeFallbackValue("hairusd:cullAngle")
    assert ht.diffuse == definition.GetAttributeFallbackValue("hairusd:diffuse")


def test_defaults_without_the_registry_come_from_the_generated_schema(tmp_path):
    from hairusd import defaults

    # the registry built before hairusd is imported: the fallbacks come from the schema layer instead
    code = ("import warnings; warnings.simplefilter('ignore'); from pxr import Usd; Usd.SchemaRegistry(); "
            "import hairusd.defaults as d; assert d.FALLBACKS_FROM == 'generatedSchema.usda', d.FALLBACKS_FROM; "
            "print(repr((d.HAIR_TYPE, d.SELF_SHADOW_SCALE, d.HAIR_API_INTERPOLATION)))")
    late = _run(code, tmp_path)
    assert late.returncode == 0, late.stderr
    assert late.stdout.strip() == repr((defaults.HAIR_TYPE, defaults.SELF_SHADOW_SCALE,
                                        defaults.HAIR_API_INTERPOLATION))
