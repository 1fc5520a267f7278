"""`hairusd bake` as a user runs it: where the bake goes, re-baking, nothing lost on failure."""
from __future__ import annotations

import hashlib
import os
import shutil
import signal
import subprocess
import time

import numpy as np
import pytest
from pxr import Sdf, Usd, UsdGeom, Vt

from helpers import REPO

FURBALL = REPO / "sample_stages" / "furball.usda"


def _hairusd(*args, cwd):
    return subprocess.run(["hairusd", *map(str, args)], capture_output=True, text=True, cwd=cwd)


def _fur_stage(path, hairs=400, points=6):
    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    UsdGeom.SetStageMetersPerUnit(stage, 0.01)
    rng = np.random.default_rng(3)
    d = rng.normal(size=(hairs, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    t = np.linspace(1.0, 1.5, points)
    pts = (d[:, None, :] * t[None, :, None]).reshape(-1, 3).astype(np.float32)
    curves = UsdGeom.BasisCurves.Define(stage, "/fur")
    curves.CreateTypeAttr("linear")
    curves.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(pts))
    curves.CreateCurveVertexCountsAttr(Vt.IntArray([points] * hairs))
    curves.CreateWidthsAttr(Vt.FloatArray([0.01]))
    curves.SetWidthsInterpolation("constant")
    stage.GetRootLayer().Save()
    return path


def _snapshot(folder):
    # digests, not contents: a failing comparison of megabytes would take pytest minutes to print
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(folder.iterdir()) if p.is_file()}


def test_default_bake_adds_one_sublayer_line_and_rebake_replaces(tmp_path):
    stage_path = _fur_stage(tmp_path / "fur.usda")
    before = stage_path.read_text().splitlines()
    r = _hairusd("bake", stage_path, "--resolution", "24", "--directions", "32", "--json-stats", "s.json", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    after = stage_path.read_text().splitlines()
    added = [ln for ln in after if ln not in before]
    assert len(after) - len(before) in (1, 3)  # the line, plus the subLayers brackets when there were none
    assert any("fur.selfshadow.usdc" in ln for ln in added)
    layer = tmp_path / "fur.selfshadow.usdc"
    assert layer.is_file()
    import json
    stats = json.loads((tmp_path / "s.json").read_text())
    for key in ("hairs", "points", "grid", "voxel_size", "directions", "skin_voxels", "time_s", "output_layer"):
        assert key in stats
    stage = Usd.Stage.Open(str(stage_path))
    prim = stage.GetPrimAtPath("/fur")
    assert prim.HasAPI("HairAPI")
    n = np.asarray(prim.GetAttribute("primvars:selfShadow:normal").Get())
    d = np.asarray(prim.GetAttribute("primvars:selfShadow:depth").Get())
    assert n.shape == (2400, 3) and d.shape == (2400,)
    assert np.isfinite(n).all() and np.allclose(np.linalg.norm(n, axis=1), 1, atol=1e-4)
    assert d.min() >= 0 and d.max() <= 1
    assert prim.GetAttribute("hairusd:selfShadow:scale").Get() > 0
    # bake again: still one sublayer entry, data replaced
    r = _hairusd("bake", stage_path, "--resolution", "16", "--directions", "16", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert stage_path.read_text().count("fur.selfshadow.usdc") == 1
    fresh = Sdf.Layer.OpenAsAnonymous(str(layer))  # this process still caches the first bake's layer
    assert fresh.GetAttributeAtPath("/fur.hairusd:bake:resolution").default == 16


def test_output_leaves_the_original_untouched(tmp_path):
    stage_path = _fur_stage(tmp_path / "fur.usda")
    original = stage_path.read_bytes()
    r = _hairusd("bake", stage_path, "--output", "baked.usda", "--resolution", "16", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert stage_path.read_bytes() == original
    stage = Usd.Stage.Open(str(tmp_path / "baked.usda"))
    assert stage.GetPrimAtPath("/fur").GetAttribute("primvars:selfShadow:depth").Get() is not None
    assert UsdGeom.GetStageMetersPerUnit(stage) == pytest.approx(0.01)


def test_in_place_writes_into_the_root_layer(tmp_path):
    stage_path = _fur_stage(tmp_path / "fur.usda")
    r = _hairusd("bake", stage_path, "--in-place", "--resolution", "16", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert not (tmp_path / "fur.selfshadow.usdc").exists()
    layer = Sdf.Layer.OpenAsAnonymous(str(stage_path))
    assert layer.GetAttributeAtPath("/fur.primvars:selfShadow:normal") is not None


def test_errors_are_one_line(tmp_path):
    empty = tmp_path / "empty.usda"
    Usd.Stage.CreateNew(str(empty)).Save()
    r = _hairusd("bake", empty, cwd=tmp_path)
    assert r.returncode == 2 and "no hair to bake" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    r = _hairusd("bake", tmp_path / "missing.usda", cwd=tmp_path)
    assert r.returncode == 2 and "no such file" in r.stderr
    ro = tmp_path / "ro"
    ro.mkdir()
    stage_path = _fur_stage(ro / "fur.usda")
    before = _snapshot(ro)
    os.chmod(ro, 0o555)
    try:
        if os.access(ro, os.W_OK):
            pytest.skip("running as a user who can write anywhere (root)")
        r = _hairusd("bake", stage_path, cwd=tmp_path)
        assert r.returncode == 2 and "not writable" in r.stderr
    finally:
        os.chmod(ro, 0o755)
    assert _snapshot(ro) == before


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGKILL])
def test_interrupted_bake_leaves_the_stage_as_it_was(tmp_path, sig):
    stage_path = _fur_stage(tmp_path / "fur.usda", hairs=20000, points=16)
    before = _snapshot(tmp_path)
    # the child gets SIGINT's default disposition whatever this process inherited (a shell's background
    # job ignores SIGINT, and a Python started so never installs its KeyboardInterrupt handler)
    proc = subprocess.Popen(["hairusd", "bake", str(stage_path), "--resolution", "200", "--directions", "256"],
                            cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    time.sleep(1.5)
    if proc.poll() is not None:
        pytest.skip("the bake finished before it could be interrupted")
    proc.send_signal(sig)
    proc.wait(timeout=60)
    after = _snapshot(tmp_path)
    for name, data in before.items():
        assert after[name] == data, f"{name} changed"
    assert "fur.selfshadow.usdc" not in after
    if sig == signal.SIGINT:  # a graceful stop also removes its temporary files
        assert set(after) == set(before)


def test_bake_then_render_the_sample_stage(tmp_path):
    if not FURBALL.is_file():
        pytest.skip("sample stages not generated")
    for f in FURBALL.parent.iterdir():
        if f.is_file():
            shutil.copy(f, tmp_path / f.name)
    if (FURBALL.parent / "textures").is_dir():
        shutil.copytree(FURBALL.parent / "textures", tmp_path / "textures")
    r = _hairusd("bake", "furball.usda", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    r = _hairusd("render", "furball.usda", "-o", "out.exr", "--resolution", "160", "120", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "out.exr").is_file() and (tmp_path / "out.png").is_file()


def test_the_command_writes_exactly_the_bake(tmp_path):
    """The CLI hands the kernel USD's own arrays to write into: the layer holds bake_scene's values."""
    from hairusd.bake.selfshadow import bake_scene
    from hairusd.scene.pipeline import build_scene

    for f in ("hairball.usda", "hairball_geo.usdc"):
        shutil.copy(REPO / "sample_stages" / f, tmp_path / f)
    r = _hairusd("bake", "hairball.usda", "--output", "baked.usdc", "--resolution", "24", "--directions", "16",
                 cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    expected = bake_scene(build_scene(tmp_path / "hairball.usda"), 24, 16).prims
    assert len(expected) == 1
    # the path the command takes (one prim, no transform): the kernel writes into USD arrays, same values
    direct = bake_scene(build_scene(tmp_path / "hairball.usda"), 24, 16, usd_arrays=True).prims
    assert direct[0].usd_values is not None
    assert np.asarray(direct[0].usd_values[0]).tobytes() == expected[0].normal.tobytes()
    assert np.asarray(direct[0].usd_values[1]).tobytes() == expected[0].depth.tobytes()
    layer = Sdf.Layer.FindOrOpen(str(tmp_path / "baked.usdc"))
    path = expected[0].hair.path
    normal = np.asarray(layer.GetAttributeAtPath(f"{path}.primvars:selfShadow:normal").default)
    depth = np.asarray(layer.GetAttributeAtPath(f"{path}.primvars:selfShadow:depth").default)
    assert normal.tobytes() == expected[0].normal.tobytes() and depth.tobytes() == expected[0].depth.tobytes()
