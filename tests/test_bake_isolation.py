"""Nothing else changes: a bake adds its layer (and, by default, one sublayer line) and no other opinion.

For each write mode the composed stage with the bake layer removed is diffed against the original
(flattened text, which holds every composed opinion), and the composed stage with the bake is
compared prim by prim, property by property, with the original: the only differences allowed are
the bake's own properties and, where the prim lacked it, HairAPI.
"""
from __future__ import annotations

import shutil
import subprocess

import numpy as np
from pxr import Sdf, Usd, UsdGeom, Vt

import hairusd  # noqa: F401
from hairusd import tokens

from helpers import REPO

BAKE_PROPERTIES = {tokens.SELF_SHADOW_NORMAL, tokens.SELF_SHADOW_DEPTH, tokens.SELF_SHADOW_SCALE,
                   tokens.BAKE_RESOLUTION, tokens.BAKE_VOXEL_SIZE, tokens.BAKE_DIRECTIONS, tokens.BAKE_TIME,
                   tokens.BAKE_VERSION}


def _bake(*args, cwd):
    r = subprocess.run(["hairusd", "bake", *map(str, args), "--resolution", "24", "--directions", "16"],
                       capture_output=True, text=True, cwd=cwd)
    assert r.returncode == 0, r.stderr
    # the bake ran in another process: layers this process still holds must be re-read
    for layer in Sdf.Layer.GetLoadedLayers():
        if layer.realPath and layer.realPath.startswith(str(cwd)):
            layer.Reload(force=True)
    return r


def _stage_copy(tmp_path, name="hairball"):
    for f in (f"{name}.usda", f"{name}_geo.usdc"):
        shutil.copy(REPO / "sample_stages" / f, tmp_path / f)
    return tmp_path / f"{name}.usda"


def _flat(stage: Usd.Stage) -> list[str]:
    """The composed stage as text, every opinion in it, without the layer header (which Flatten
    rewrites with the root layer's path); the stage metadata is compared by _metadata."""
    lines = stage.Flatten().ExportToString().splitlines()
    return lines[lines.index(")") + 1:] if lines[1] == "(" else lines[1:]


def _metadata(stage: Usd.Stage) -> dict:
    keys = set(stage.GetRootLayer().pseudoRoot.ListInfoKeys()) - {"subLayers", "subLayerOffsets"}
    return {k: stage.GetMetadata(k) for k in sorted(keys)}


def _snapshot(stage_path) -> Usd.Stage:
    """The composed original, frozen: its flattening in an anonymous layer (the files will change)."""
    return Usd.Stage.Open(Usd.Stage.Open(str(stage_path)).Flatten())


def _files(folder):
    return {p.name: p.read_bytes() for p in folder.iterdir() if p.is_file()}


def _without_sublayer(root_path, sublayer_name) -> Usd.Stage:
    """The stage composed from a copy of its root layer with the bake's sublayer entry removed."""
    root = Sdf.Layer.FindOrOpen(str(root_path))
    copy = Sdf.Layer.CreateAnonymous(".usda")
    copy.TransferContent(root)
    entries = [e for e in copy.subLayerPaths if e.endswith(sublayer_name)]
    assert len(entries) == 1, list(copy.subLayerPaths)
    copy.subLayerPaths.remove(entries[0])
    return Usd.Stage.Open(copy, pathResolverContext=Usd.Stage.Open(str(root_path)).GetPathResolverContext())


def _same(a, b) -> bool:
    if a is None or b is None:
        return a is b
    try:
        return bool(np.array_equal(np.asarray(a), np.asarray(b)))
    except (TypeError, ValueError):
        return a == b


def assert_only_bake_differs(original: Usd.Stage, baked: Usd.Stage, baked_prims: set[str]):
    paths_a = [str(p.GetPath()) for p in original.TraverseAll()]
    paths_b = [str(p.GetPath()) for p in baked.TraverseAll()]
    assert paths_a == paths_b
    for key in ("metersPerUnit", "upAxis", "defaultPrim", "renderSettingsPrimPath", "startTimeCode",
                "endTimeCode", "timeCodesPerSecond"):
        assert _same(original.GetMetadata(key), baked.GetMetadata(key)), key
    for path in paths_a:
        pa, pb = original.GetPrimAtPath(path), baked.GetPrimAtPath(path)
        assert pa.GetTypeName() == pb.GetTypeName() and pa.GetSpecifier() == pb.GetSpecifier(), path
        schemas_a, schemas_b = list(pa.GetAppliedSchemas()), list(pb.GetAppliedSchemas())
        if path in baked_prims and tokens.HAIR_API not in schemas_a:
            schemas_b.remove(tokens.HAIR_API)
        assert schemas_a == schemas_b, path
        meta_a = {k: v for k, v in pa.GetAllAuthoredMetadata().items() if k != "apiSchemas"}
        meta_b = {k: v for k, v in pb.GetAllAuthoredMetadata().items() if k != "apiSchemas"}
        assert meta_a.keys() == meta_b.keys() and all(_same(meta_a[k], meta_b[k]) for k in meta_a), path
        props_a = {p.GetName() for p in pa.GetAuthoredProperties()}
        props_b = {p.GetName() for p in pb.GetAuthoredProperties()}
        extra = props_b - props_a
        if path in baked_prims:
            assert extra <= BAKE_PROPERTIES and {tokens.SELF_SHADOW_NORMAL, tokens.SELF_SHADOW_DEPTH} <= extra, extra
        else:
            assert not extra, (path, extra)
        assert props_a <= props_b, (path, props_a - props_b)
        for name in props_a:
            a, b = pa.GetProperty(name), pb.GetProperty(name)
            if isinstance(a, Usd.Attribute):
                assert _same(a.Get(), b.Get()), (path, name)
                assert a.GetTimeSamples() == b.GetTimeSamples(), (path, name)
                assert {k: v for k, v in a.GetAllAuthoredMetadata().items()}.keys() == \
                    {k: v for k, v in b.GetAllAuthoredMetadata().items()}.keys(), (path, name)
            else:
                assert list(a.GetTargets()) == list(b.GetTargets()), (path, name)


def test_default_bake_adds_its_layer_and_one_line(tmp_path):
    stage_path = _stage_copy(tmp_path)
    before_files = _files(tmp_path)
    original = _snapshot(stage_path)
    flat_before, meta_before = _flat(Usd.Stage.Open(str(stage_path))), _metadata(Usd.Stage.Open(str(stage_path)))
    _bake(stage_path, cwd=tmp_path)
    after_files = _files(tmp_path)
    # the geometry layer untouched, one new file, the root layer gains exactly one line
    assert after_files["hairball_geo.usdc"] == before_files["hairball_geo.usdc"]
    assert set(after_files) - set(before_files) == {"hairball.selfshadow.usdc"}
    old, new = before_files["hairball.usda"].decode().splitlines(), after_files["hairball.usda"].decode().splitlines()
    assert len(new) == len(old) + 1
    added = [ln for ln in new if ln not in old]
    assert len(added) == 1 and "hairball.selfshadow.usdc" in added[0]
    assert [ln for ln in new if ln != added[0]] == old
    # the bake layer holds overs and the bake's properties only
    bake = Sdf.Layer.FindOrOpen(str(tmp_path / "hairball.selfshadow.usdc"))
    specs = []
    bake.Traverse(bake.pseudoRoot.path, specs.append)
    for path in specs:
        if path.IsPropertyPath():
            assert path.name in BAKE_PROPERTIES, path
        elif path.IsPrimPath():
            spec = bake.GetPrimAtPath(path)
            assert spec.specifier == Sdf.SpecifierOver and not spec.typeName, path
            assert set(spec.ListInfoKeys()) <= {"specifier", "apiSchemas"}, (path, spec.ListInfoKeys())
    # composed without the bake layer: identical to the original, opinion for opinion
    stripped = _without_sublayer(stage_path, "hairball.selfshadow.usdc")
    assert _flat(stripped) == flat_before and _metadata(stripped) == meta_before
    # composed with it: only the bake's properties added
    assert_only_bake_differs(original, Usd.Stage.Open(str(stage_path)), {"/hairball/Hair"})


def test_output_mode_leaves_every_file_as_it_was(tmp_path):
    stage_path = _stage_copy(tmp_path)
    before_files = _files(tmp_path)
    original = _snapshot(stage_path)
    flat_before, meta_before = _flat(Usd.Stage.Open(str(stage_path))), _metadata(Usd.Stage.Open(str(stage_path)))
    _bake(stage_path, "--output", tmp_path / "shot_baked.usda", cwd=tmp_path)
    after = _files(tmp_path)
    assert {k: v for k, v in after.items() if k in before_files} == before_files
    assert set(after) - set(before_files) == {"shot_baked.usda"}
    baked_layer = Sdf.Layer.FindOrOpen(str(tmp_path / "shot_baked.usda"))
    assert list(baked_layer.subLayerPaths) == ["hairball.usda"]
    copy = Sdf.Layer.CreateAnonymous(".usda")
    copy.TransferContent(baked_layer)
    for prim in list(copy.rootPrims):
        del copy.rootPrims[prim.name]
    stripped = Usd.Stage.Open(copy, pathResolverContext=Usd.Stage.Open(str(stage_path)).GetPathResolverContext())
    assert _flat(stripped) == flat_before and _metadata(stripped) == meta_before
    assert_only_bake_differs(original, Usd.Stage.Open(str(tmp_path / "shot_baked.usda")), {"/hairball/Hair"})


def test_in_place_adds_only_the_bake_opinions(tmp_path):
    stage_path = _stage_copy(tmp_path)
    original_layer = Sdf.Layer.CreateAnonymous(".usda")
    original_layer.TransferContent(Sdf.Layer.FindOrOpen(str(stage_path)))
    original = _snapshot(stage_path)
    meta_before = _metadata(Usd.Stage.Open(str(stage_path)))
    geo_before = (tmp_path / "hairball_geo.usdc").read_bytes()
    _bake(stage_path, "--in-place", cwd=tmp_path)
    assert (tmp_path / "hairball_geo.usdc").read_bytes() == geo_before
    layer = Sdf.Layer.CreateAnonymous(".usda")
    layer.TransferContent(Sdf.Layer.OpenAsAnonymous(str(stage_path)))
    spec = layer.GetPrimAtPath("/hairball/Hair")
    for name in list(spec.properties.keys()):
        if name in BAKE_PROPERTIES:
            spec.RemoveProperty(spec.properties[name])
    assert layer.ExportToString() == original_layer.ExportToString()
    assert_only_bake_differs(original, Usd.Stage.Open(str(stage_path)), {"/hairball/Hair"})
    after = Usd.Stage.Open(str(stage_path))
    assert _metadata(after) == meta_before


def test_bake_on_a_prim_without_hair_api_adds_only_hair_api_and_the_bake(tmp_path):
    """A DCC-like stage: curves with no HairAPI and no hairtypes; the bake adds HairAPI and its data."""
    stage_path = tmp_path / "dcc.usda"
    stage = Usd.Stage.CreateNew(str(stage_path))
    UsdGeom.SetStageMetersPerUnit(stage, 1.0)
    UsdGeom.SetStageUpAxis(stage, "Z")
    root = UsdGeom.Xform.Define(stage, "/root")
    stage.SetDefaultPrim(root.GetPrim())
    rng = np.random.default_rng(1)
    d = rng.normal(size=(300, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    pts = (d[:, None, :] * np.linspace(1.0, 1.4, 6)[None, :, None]).reshape(-1, 3).astype(np.float32)
    c = UsdGeom.BasisCurves.Define(stage, "/root/Fur")
    c.CreateTypeAttr("cubic"), c.CreateBasisAttr("catmullRom"), c.CreateWrapAttr("pinned")
    c.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(pts))
    c.CreateCurveVertexCountsAttr(Vt.IntArray([6] * 300))
    c.CreateWidthsAttr(Vt.FloatArray([0.01] * len(pts)))
    c.SetWidthsInterpolation("vertex")
    UsdGeom.PrimvarsAPI(c).CreatePrimvar("clump_id", Sdf.ValueTypeNames.IntArray, "uniform").Set(list(range(300)))
    stage.Save()
    original = _snapshot(stage_path)
    assert not original.GetPrimAtPath("/root/Fur").HasAPI(tokens.HAIR_API)
    flat_before, meta_before = _flat(Usd.Stage.Open(str(stage_path))), _metadata(Usd.Stage.Open(str(stage_path)))
    _bake(stage_path, cwd=tmp_path)
    baked = Usd.Stage.Open(str(stage_path))
    assert baked.GetPrimAtPath("/root/Fur").HasAPI(tokens.HAIR_API)
    stripped = _without_sublayer(stage_path, "dcc.selfshadow.usdc")
    assert _flat(stripped) == flat_before and _metadata(stripped) == meta_before
    assert_only_bake_differs(original, baked, {"/root/Fur"})


def test_default_bake_on_a_crate_root_layer_adds_one_sublayer_and_keeps_the_rest(tmp_path):
    """A binary root layer gains its sublayer entry by a copy saved over itself (its values stay
    where they are): the same layer, opinion for opinion, plus the one entry; a re-bake adds none."""
    text_root = _stage_copy(tmp_path)
    stage_path = tmp_path / "hairball_root.usdc"
    assert Sdf.Layer.FindOrOpen(str(text_root)).Export(str(stage_path))
    text_root.unlink()
    before = stage_path.read_bytes()
    assert before.startswith(b"PXR-USDC")
    layer_before = Sdf.Layer.OpenAsAnonymous(str(stage_path)).ExportToString()
    original = _snapshot(stage_path)
    flat_before, meta_before = _flat(Usd.Stage.Open(str(stage_path))), _metadata(Usd.Stage.Open(str(stage_path)))
    geo_before = (tmp_path / "hairball_geo.usdc").read_bytes()
    _bake(stage_path, cwd=tmp_path)
    assert (tmp_path / "hairball_geo.usdc").read_bytes() == geo_before
    assert not [p.name for p in tmp_path.iterdir() if p.name.startswith(".hairusd-")]
    after = Sdf.Layer.OpenAsAnonymous(str(stage_path))
    assert list(after.subLayerPaths)[0] == "hairball_root.selfshadow.usdc"
    edited = Sdf.Layer.CreateAnonymous(".usda")
    edited.TransferContent(after)
    edited.subLayerPaths.remove("hairball_root.selfshadow.usdc")
    assert edited.ExportToString() == layer_before
    stripped = _without_sublayer(stage_path, "hairball_root.selfshadow.usdc")
    assert _flat(stripped) == flat_before and _metadata(stripped) == meta_before
    assert_only_bake_differs(original, Usd.Stage.Open(str(stage_path)), {"/hairball/Hair"})
    # re-bake (not through _bake: it would reload the layers the stripped stage holds, anchored to no file)
    r = subprocess.run(["hairusd", "bake", str(stage_path), "--resolution", "16", "--directions", "8"],
                       capture_output=True, text=True, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert list(Sdf.Layer.OpenAsAnonymous(str(stage_path)).subLayerPaths).count("hairball_root.selfshadow.usdc") == 1
