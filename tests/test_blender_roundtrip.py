"""Round trip with Blender (PyPI bpy 5.0.1 in its own venv, made by tools/blender_env.py).

Blender runs in a subprocess (tools/blender_roundtrip.py, the venv's Python) and the two sides
exchange only USD files: the stage, Blender's re-export, and a *dump* .usda of what Blender holds
(world matrix, curve offsets, every attribute). Without the venv every test here skips and says
how to make it.

(a) a stage hairusd baked (the sample hairball, with hairtypes) imports into Blender as hair curves:
    same curve count, point positions (relative error <= 1e-5), widths (2 x radius), and the custom
    primvars (hairtype, st, selfShadow:normal/depth) as attributes; Blender's re-export reads back in
    hairusd (the self-shadow data through Blender's a_b spelling).
(b) hair made in Blender (a hair Curves object with custom attributes) and exported converts, bakes
    and renders in hairusd with the same geometry.
Blender's quirks (reference/usd_curves.md) are pinned: nonperiodic catmullRom read as pinned,
a:b renamed a_b, uniform widths read wrongly, no metersPerUnit read as centimetres; each with what
hairusd does about it.
"""
from __future__ import annotations

import json
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from pxr import Sdf, Usd, UsdGeom, Vt

import hairusd  # noqa: F401
from hairusd.errors import Diagnostics
from hairusd.scene.pipeline import build_scene
from hairusd.validation import validate_stage

from helpers import REPO

SCRIPT = REPO / "tools" / "blender_roundtrip.py"
VENV = Path(os.environ.get("HAIRUSD_BPY_VENV") or Path.home() / ".cache" / "hairusd" / "bpy-venv").expanduser()
MAKE_IT = ("create it with `python tools/blender_env.py` (PyPI bpy 5.0.1 needs Python 3.11 and ~1 GB; "
           "see the README)")


@pytest.fixture(scope="module")
def blender():
    """Runs tools/blender_roundtrip.py with the bpy venv's Python; skips, saying why, without one."""
    python = VENV / "bin" / "python"
    if not (VENV / "hairusd-bpy.json").is_file() or not python.exists():
        pytest.skip(f"Blender round trip skipped: no ready bpy venv at {VENV}; {MAKE_IT}")
    if not SCRIPT.is_file():
        pytest.skip(f"Blender round trip skipped: {SCRIPT} not found (run the tests from the source tree)")
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV")}
    probe = subprocess.run([str(python), "-c", "import bpy"], capture_output=True, text=True, env=env, timeout=300)
    if probe.returncode != 0:
        last = (probe.stderr.strip().splitlines() or ["no output"])[-1]
        pytest.skip(f"Blender round trip skipped: bpy in {VENV} does not import ({last}); {MAKE_IT}")

    def run(*args, timeout=600):
        r = subprocess.run([str(python), str(SCRIPT), *map(str, args)], capture_output=True, text=True,
                           env=env, timeout=timeout)
        assert r.returncode == 0, f"blender_roundtrip.py {args[0]} failed:\n{r.stdout[-2000:]}\n{r.stderr[-4000:]}"
        return r
    return run


def hairusd_cli(*args, cwd=None):
    return subprocess.run(["hairusd", *map(str, args)], capture_output=True, text=True, cwd=cwd, timeout=600)


def read_dump(path) -> dict:
    """{object name: {"matrix": 4x4 (Blender: p_world = M @ [p, 1]), "counts", "attrs": {name: (domain,
    type, values)}}} from a tools/blender_roundtrip.py dump."""
    stage = Usd.Stage.Open(str(path))
    out = {}
    for prim in stage.GetPrimAtPath("/Objects").GetChildren():
        info = prim.GetCustomData()
        offsets = np.asarray(prim.GetAttribute("curveOffsets").Get())
        attrs = {}
        for child in prim.GetChildren():
            comps = int(child.GetAttribute("components").Get())
            values = np.asarray(child.GetAttribute("values").Get())
            attrs[child.GetAttribute("name").Get()] = (
                child.GetAttribute("domain").Get(), child.GetAttribute("dataType").Get(),
                values.reshape(-1, comps) if comps > 1 else values)
        m = np.array(prim.GetAttribute("matrixWorld").Get(), np.float64).reshape(4, 4)
        out[info["name"]] = {"matrix": m, "counts": np.diff(offsets), "attrs": attrs}
    return out


def blender_world(obj) -> np.ndarray:
    p = obj["attrs"]["position"][2].astype(np.float64)
    m = obj["matrix"]
    return p @ m[:3, :3].T + m[:3, 3]


def usd_world(hair) -> np.ndarray:
    return hair.points.astype(np.float64) @ hair.to_world[:3, :3] + hair.to_world[3, :3]


def rel_err(a, b) -> float:
    return float(np.abs(np.asarray(a, np.float64) - b).max() / max(np.abs(b).max(), 1e-30))


def one_hair(stage_or_path):
    diag = Diagnostics(echo=False)
    hairs = build_scene(stage_or_path, diagnostics=diag).hair_prims()
    assert len(hairs) == 1, [h.path for h in hairs]
    return hairs[0], diag


def unit_conversion(meters_per_unit: float, up_axis: str) -> np.ndarray:
    """What Blender's importer puts above an imported stage: scale to metres, Y up turned to Z up."""
    c = np.eye(4) * meters_per_unit
    c[3, 3] = 1.0
    if up_axis == "Y":
        rx = np.array([[1, 0, 0, 0], [0, 0, -1, 0], [0, 1, 0, 0], [0, 0, 0, 1]], np.float64)  # +90 deg about X
        c = rx @ c
    return c


def curves_stage(path, *, wrap="pinned", widths=(0.1,) * 9, interp="vertex", mpu=1.0, up="Z"):
    stage = Usd.Stage.CreateNew(str(path))
    if mpu is not None:
        UsdGeom.SetStageMetersPerUnit(stage, mpu)
    UsdGeom.SetStageUpAxis(stage, up)
    c = UsdGeom.BasisCurves.Define(stage, "/C")
    stage.SetDefaultPrim(c.GetPrim())
    c.CreateTypeAttr("cubic"), c.CreateBasisAttr("catmullRom"), c.CreateWrapAttr(wrap)
    c.CreateCurveVertexCountsAttr([4, 5])
    pts = np.array([[i, j * 0.3, (i % 2) * 0.2] for j, n in enumerate([4, 5]) for i in range(n)], np.float32)
    c.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(pts))
    c.CreateWidthsAttr(list(widths))
    c.SetWidthsInterpolation(interp)
    c.CreateExtentAttr(UsdGeom.Curves.ComputeExtent(c.GetPointsAttr().Get(), c.GetWidthsAttr().Get()))
    stage.Save()
    return pts


# ------------------------------------------------------------------------------------------------
# (a) hairusd -> Blender -> hairusd


def test_baked_stage_imports_into_blender(blender, tmp_path):
    for f in ("hairball.usda", "hairball_geo.usdc"):
        shutil.copy(REPO / "sample_stages" / f, tmp_path / f)
    stage_path = tmp_path / "hairball.usda"
    r = hairusd_cli("bake", stage_path, "--resolution", "32", "--directions", "16", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    hair, _ = one_hair(str(stage_path))
    assert hair.baked and hair.hair_types and hair.has_hair_api
    stage = Usd.Stage.Open(str(stage_path))
    mpu, up = UsdGeom.GetStageMetersPerUnit(stage), UsdGeom.GetStageUpAxis(stage)

    blender("import", stage_path, tmp_path / "dump.usda", "--export", tmp_path / "blender.usda")
    objs = read_dump(tmp_path / "dump.usda")
    assert list(objs) == ["Hair"], list(objs)
    obj = objs["Hair"]
    # hair curves, same curve count and points per curve
    np.testing.assert_array_equal(obj["counts"], hair.counts)
    # positions: object space as in the stage; world = Blender's unit/axis conversion x the stage's
    local = obj["attrs"]["position"][2]
    assert rel_err(local, hair.points) <= 1e-5
    expected_world = usd_world(hair) @ unit_conversion(mpu, up)[:3, :3].T
    assert rel_err(blender_world(obj), expected_world) <= 1e-5
    # widths: Blender holds radius = width / 2
    radius = obj["attrs"]["radius"]
    assert radius[:2] == ("POINT", "FLOAT")
    np.testing.assert_allclose(2.0 * radius[2], hair.widths.values, rtol=1e-6)
    # the custom primvars as attributes, per curve and per point
    attrs = obj["attrs"]
    assert attrs["hairtype"][:2] == ("CURVE", "INT")
    np.testing.assert_array_equal(attrs["hairtype"][2], hair.hairtype)
    assert attrs["st"][:2] == ("CURVE", "FLOAT2")
    np.testing.assert_allclose(attrs["st"][2], hair.root_uv, rtol=1e-6)
    assert attrs["selfShadow:normal"][:2] == ("POINT", "FLOAT_VECTOR")
    np.testing.assert_allclose(attrs["selfShadow:normal"][2], hair.self_shadow_normal, atol=1e-6)
    assert attrs["selfShadow:depth"][:2] == ("POINT", "FLOAT")
    np.testing.assert_allclose(attrs["selfShadow:depth"][2], hair.self_shadow_depth, atol=1e-6)
    assert attrs["displayColor"][0] == "CURVE"

    # back: Blender's export (Z up, metres, a:b written a_b) reads in hairusd with the same data
    back_stage = Usd.Stage.Open(str(tmp_path / "blender.usda"))
    assert UsdGeom.GetStageUpAxis(back_stage) == "Z" and UsdGeom.GetStageMetersPerUnit(back_stage) == 1.0
    back, diag = one_hair(back_stage)
    names = set(back.primvar_names)
    assert {"selfShadow_normal", "selfShadow_depth", "hairtype", "st"} <= names, names  # the a_b quirk
    assert "selfShadow:normal" not in names
    assert back.baked  # read through tokens.SELF_SHADOW_*_ALT
    np.testing.assert_allclose(back.self_shadow_depth, hair.self_shadow_depth, atol=1e-6)
    np.testing.assert_allclose(back.self_shadow_normal, hair.self_shadow_normal, atol=1e-6)
    back_api = UsdGeom.PrimvarsAPI(back_stage.GetPrimAtPath(back.path))
    np.testing.assert_array_equal(np.asarray(back_api.GetPrimvar("hairtype").Get()), hair.hairtype)
    assert back_api.GetPrimvar("hairtype").GetInterpolation() == "uniform"
    np.testing.assert_allclose(back.root_uv, hair.root_uv, rtol=1e-6)
    assert rel_err(usd_world(back), expected_world) <= 1e-5
    np.testing.assert_allclose(back.widths.values, hair.widths.values, rtol=1e-6)
    assert (back.curve_type, back.basis, back.wrap) == ("cubic", "catmullRom", "pinned")
    # Blender drops the schema: HairAPI and the hairTypes relationship do not survive the trip
    assert not back.has_hair_api and not back.hair_types
    # hairusd convert gives the export HairAPI and the colon names again; it validates clean and renders
    r = hairusd_cli("convert", tmp_path / "blender.usda", tmp_path / "clean.usda")
    assert r.returncode == 0, r.stderr
    clean = Usd.Stage.Open(str(tmp_path / "clean.usda"))
    assert not validate_stage(clean).errors
    again, _ = one_hair(clean)
    assert again.has_hair_api and again.baked and rel_err(usd_world(again), expected_world) <= 1e-5
    pv = UsdGeom.PrimvarsAPI(clean.GetPrimAtPath(again.path))
    assert pv.GetPrimvar("selfShadow:normal") and pv.GetPrimvar("selfShadow:depth")
    r = hairusd_cli("render", tmp_path / "clean.usda", "-o", tmp_path / "back.exr", "--resolution", "160", "120",
                    "--json-stats", tmp_path / "s.json")
    assert r.returncode == 0, r.stderr
    assert json.loads((tmp_path / "s.json").read_text())["hairs_total"] == hair.curve_count


# ------------------------------------------------------------------------------------------------
# (b) Blender -> hairusd


def test_blender_hair_converts_bakes_and_renders(blender, tmp_path):
    blender("make-hair", tmp_path / "fur.usda", tmp_path / "truth.usda", "--curves", "40")
    truth = read_dump(tmp_path / "truth.usda")["Fur"]
    hair, diag = one_hair(str(tmp_path / "fur.usda"))
    assert not diag.lines, diag.lines
    np.testing.assert_array_equal(hair.counts, truth["counts"])
    assert rel_err(usd_world(hair), blender_world(truth)) <= 1e-5
    np.testing.assert_allclose(hair.widths.values, 2.0 * truth["attrs"]["radius"][2], rtol=1e-6)
    assert hair.widths.interpolation == "vertex"
    assert (hair.curve_type, hair.basis, hair.wrap) == ("cubic", "catmullRom", "pinned")
    # every custom attribute as a primvar: per curve uniform, per point vertex; a:b written a_b
    stage = Usd.Stage.Open(str(tmp_path / "fur.usda"))
    api = UsdGeom.PrimvarsAPI(stage.GetPrimAtPath(hair.path))
    for name, blender_name, interp in (("clump_id", "clump_id", "uniform"), ("stiffness", "stiffness", "vertex"),
                                       ("groom_weight", "groom:weight", "vertex"), ("rest_dir", "rest_dir", "vertex"),
                                       ("tint", "tint", "uniform"),
                                       ("surface_uv_coordinate", "surface_uv_coordinate", "uniform")):
        pv = api.GetPrimvar(name)
        assert pv, name
        assert pv.GetInterpolation() == interp, name
        values = np.asarray(pv.Get())
        np.testing.assert_allclose(values.reshape(truth["attrs"][blender_name][2].shape),
                                   truth["attrs"][blender_name][2], rtol=1e-6, err_msg=name)
    np.testing.assert_allclose(hair.root_uv, truth["attrs"]["surface_uv_coordinate"][2], rtol=1e-6)
    assert not validate_stage(stage).errors

    # convert: clean BasisCurves, same geometry
    r = hairusd_cli("convert", tmp_path / "fur.usda", tmp_path / "clean.usda")
    assert r.returncode == 0, r.stderr
    clean = Usd.Stage.Open(str(tmp_path / "clean.usda"))
    rep = validate_stage(clean)
    assert not rep.findings, rep.format()
    c_hair, _ = one_hair(clean)
    assert rel_err(usd_world(c_hair), blender_world(truth)) <= 1e-5
    np.testing.assert_allclose(c_hair.root_uv, truth["attrs"]["surface_uv_coordinate"][2], rtol=1e-6)
    assert UsdGeom.PrimvarsAPI(clean.GetPrimAtPath(c_hair.path)).GetPrimvar("groom_weight")

    # bake and render, straight from Blender's file and from the converted one
    for src, name in ((tmp_path / "fur.usda", "fur"), (tmp_path / "clean.usda", "clean")):
        baked = tmp_path / f"{name}_baked.usda"
        r = hairusd_cli("bake", src, "--output", baked, "--resolution", "24", "--directions", "16")
        assert r.returncode == 0, r.stderr
        b_hair, _ = one_hair(str(baked))
        assert b_hair.baked and rel_err(usd_world(b_hair), blender_world(truth)) <= 1e-5
        stats = tmp_path / f"{name}.json"
        r = hairusd_cli("render", baked, "-o", tmp_path / f"{name}.exr", "--resolution", "160", "120",
                        "--json-stats", stats)
        assert r.returncode == 0, r.stderr
        s = json.loads(stats.read_text())
        assert s["hairs_total"] == 40 and s["hairs_rendered"] > 0, s

    # and back into Blender: the converted stage imports with the same world positions and widths
    blender("import", tmp_path / "clean.usda", tmp_path / "again.usda")
    again = read_dump(tmp_path / "again.usda")
    (obj,) = again.values()
    assert rel_err(blender_world(obj), blender_world(truth)) <= 1e-5
    np.testing.assert_allclose(obj["attrs"]["radius"][2], truth["attrs"]["radius"][2], rtol=1e-6)


# ------------------------------------------------------------------------------------------------
# Blender's quirks, pinned


def test_quirk_nonperiodic_catmullrom_read_as_pinned(blender, tmp_path):
    pts = curves_stage(tmp_path / "np.usda", wrap="nonperiodic")
    findings = validate_stage(Usd.Stage.Open(str(tmp_path / "np.usda"))).findings
    assert "NonperiodicCatmullRomBlender" in {f.code for f in findings}  # hairusd warns before the trip
    blender("import", tmp_path / "np.usda", tmp_path / "dump.usda", "--export", tmp_path / "out.usda")
    out_stage = Usd.Stage.Open(str(tmp_path / "out.usda"))
    out = UsdGeom.BasisCurves(out_stage.GetPrimAtPath("/root/C/C"))
    assert out.GetWrapAttr().Get() == "pinned"  # the quirk: Blender's catmull-rom reaches the end points
    np.testing.assert_allclose(np.asarray(out.GetPointsAttr().Get()), pts, atol=1e-6)


def test_quirk_uniform_widths_misread_and_convert_avoids_it(blender, tmp_path):
    widths = (0.1, 0.3)
    curves_stage(tmp_path / "u.usda", widths=widths, interp="uniform")
    blender("import", tmp_path / "u.usda", tmp_path / "dump.usda")
    radius = next(iter(read_dump(tmp_path / "dump.usda").values()))["attrs"]["radius"][2]
    expected = np.repeat(widths, [4, 5]) / 2
    # the quirk (Blender 5.0.1): the per-curve array is read as if per point; if this fails, Blender
    # fixed it and the UniformWidthsBlender warning can go
    assert not np.allclose(radius, expected), radius
    np.testing.assert_allclose(radius[:2], np.array(widths) / 2, rtol=1e-6)
    # hairusd's side: convert writes vertex widths, which Blender reads right
    r = hairusd_cli("convert", tmp_path / "u.usda", tmp_path / "u_clean.usda")
    assert r.returncode == 0, r.stderr
    blender("import", tmp_path / "u_clean.usda", tmp_path / "dump2.usda")
    radius = next(iter(read_dump(tmp_path / "dump2.usda").values()))["attrs"]["radius"][2]
    np.testing.assert_allclose(radius, expected, rtol=1e-6)


def test_quirk_missing_meters_per_unit_read_as_centimetres(blender, tmp_path):
    curves_stage(tmp_path / "nompu.usda", mpu=None)
    curves_stage(tmp_path / "m.usda", mpu=1.0)
    assert "MissingMetersPerUnitMetadata" in {f.code for f in validate_stage(
        Usd.Stage.Open(str(tmp_path / "nompu.usda"))).errors}  # hairusd validate says so
    scales = {}
    for name in ("nompu", "m"):
        blender("import", tmp_path / f"{name}.usda", tmp_path / f"{name}_dump.usda")
        m = next(iter(read_dump(tmp_path / f"{name}_dump.usda").values()))["matrix"]
        scales[name] = np.linalg.norm(m[:3, 0])
    assert scales["nompu"] == pytest.approx(0.01) and scales["m"] == pytest.approx(1.0)
    # hairusd's side: convert always authors metersPerUnit (here saying what the file meant)
    r = hairusd_cli("convert", tmp_path / "nompu.usda", tmp_path / "fixed.usda", "--meters-per-unit", "1")
    assert r.returncode == 0, r.stderr
    assert Sdf.Layer.FindOrOpen(str(tmp_path / "fixed.usda")).pseudoRoot.GetInfo("metersPerUnit") == 1.0
    blender("import", tmp_path / "fixed.usda", tmp_path / "fixed_dump.usda")
    m = next(iter(read_dump(tmp_path / "fixed_dump.usda").values()))["matrix"]
    assert np.linalg.norm(m[:3, 0]) == pytest.approx(1.0)


def test_converted_tressfx_imports_into_blender(blender, testdata, tmp_path):
    """A converted TressFX file (GPUOpen-Effects/TressFX ponytail, MIT) lands in Blender intact."""
    r = hairusd_cli("convert", testdata / "tressfx" / "ponytail_back_v3.tfx", tmp_path / "back.usda")
    assert r.returncode == 0, r.stderr
    hair, _ = one_hair(str(tmp_path / "back.usda"))
    blender("import", tmp_path / "back.usda", tmp_path / "dump.usda")
    (obj,) = read_dump(tmp_path / "dump.usda").values()
    np.testing.assert_array_equal(obj["counts"], np.full(517, 16))
    assert rel_err(blender_world(obj), usd_world(hair) @ unit_conversion(0.01, "Y")[:3, :3].T) <= 1e-5
    np.testing.assert_allclose(2 * obj["attrs"]["radius"][2], hair.widths.values, rtol=1e-6)
    np.testing.assert_allclose(obj["attrs"]["st"][2], hair.root_uv, rtol=1e-6)
