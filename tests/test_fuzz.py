"""Fuzzing every command with mutated inputs: a seeded mutator over a text stage, a stage with its
geometry in a crate sublayer, the hairball sample stage and TressFX / cyHair files (counts, sizes,
NaN/inf, wrong types and interpolations, truncation, flipped bytes, huge header claims).

Each outcome of info, validate, render, bake and convert must be a clean exit: 0, 1 (validate's
"errors found" only) or 2; every stderr line hairusd's own (no traceback, no usd-core or NumPy
line); on failure at most three lines; no output left behind after a failure and no input changed
(except by a bake that succeeds); and memory that stays bounded on files that claim huge sizes (those
run as a child process under an address-space limit). Seeded: a failure names its seed, and reruns
the same. About 30 s on the development machine.
"""
from __future__ import annotations

import random
import re
import shutil
import struct
import subprocess
import warnings
from pathlib import Path

import numpy as np
import pytest

import hairusd  # noqa: F401  (schema first)
from hairusd import cli
from hairusd.convert import cyhair
from pxr import Gf, Sdf, Usd, UsdGeom, Vt

REPO = Path(__file__).resolve().parents[1]
SEEDS = range(int(__import__("os").environ.get("HAIRUSD_FUZZ_SEEDS", 40)))
COMMANDS = {
    "info": lambda stage, out: ["info", stage],
    "validate": lambda stage, out: ["validate", stage],
    "render": lambda stage, out: ["render", stage, "-o", out / "o.exr", "--resolution", "32", "24"],
    "bake": lambda stage, out: ["bake", stage, "--resolution", "16", "--directions", "4"],
    "convert": lambda stage, out: ["convert", stage, out / "c.usda"],
}


# -- the inputs ---------------------------------------------------------------------------------------
def text_stage(folder: Path) -> Path:
    """A small stage of every kind of data the reader takes, as a text layer."""
    path = folder / "hair.usda"
    stage = Usd.Stage.CreateNew(str(path))
    rng = np.random.default_rng(5)
    n, k = 12, 6
    roots = rng.uniform(-1, 1, (n, 3))
    t = np.linspace(0, 1, k)
    pts = (roots[:, None, :] + t[None, :, None] * np.array([0.0, 2.0, 0.3])).reshape(-1, 3).astype(np.float32)
    c = UsdGeom.BasisCurves.Define(stage, "/World/Hair")
    c.CreateTypeAttr("cubic")
    c.CreateBasisAttr("catmullRom")
    c.CreateWrapAttr("pinned")
    c.CreateCurveVertexCountsAttr(Vt.IntArray([k] * n))
    c.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(pts))
    c.CreateWidthsAttr(Vt.FloatArray.FromNumpy(np.linspace(0.05, 0.01, n * k).astype(np.float32)))
    c.SetWidthsInterpolation("vertex")
    pv = UsdGeom.PrimvarsAPI(c)
    pv.CreatePrimvar("displayColor", Sdf.ValueTypeNames.Color3fArray, "uniform").Set(
        Vt.Vec3fArray.FromNumpy(rng.uniform(0, 1, (n, 3)).astype(np.float32)))
    pv.CreatePrimvar("st", Sdf.ValueTypeNames.TexCoord2fArray, "uniform").Set(
        Vt.Vec2fArray.FromNumpy(rng.uniform(0, 1, (n, 2)).astype(np.float32)))
    idx = pv.CreatePrimvar("displayOpacity", Sdf.ValueTypeNames.FloatArray, "uniform")
    idx.Set(Vt.FloatArray([1.0, 0.5]))
    idx.SetIndices(Vt.IntArray([i % 2 for i in range(n)]))
    UsdGeom.Sphere.Define(stage, "/World/Skin").CreateRadiusAttr(0.5)
    mesh = UsdGeom.Mesh.Define(stage, "/World/Ground")
    mesh.CreatePointsAttr(Vt.Vec3fArray([(-2, -1, -2), (2, -1, -2), (2, -1, 2), (-2, -1, 2)]))
    mesh.CreateFaceVertexCountsAttr(Vt.IntArray([4]))
    mesh.CreateFaceVertexIndicesAttr(Vt.IntArray([0, 1, 2, 3]))
    cam = UsdGeom.Camera.Define(stage, "/World/Cam")
    cam.AddTranslateOp().Set(Gf.Vec3d(0, 1, 6))
    stage.GetRootLayer().Save()
    return path


def crate_stage(folder: Path) -> Path:
    """A text root layer over a crate geometry sublayer (the sample stages' layout)."""
    text = text_stage(folder)
    layer = Sdf.Layer.FindOrOpen(str(text))
    geo = folder / "geo.usdc"
    layer.Export(str(geo))
    root = folder / "root.usda"
    root.write_text('#usda 1.0\n(\n    subLayers = [@./geo.usdc@]\n)\n')
    text.unlink()
    return root


def hairball(folder: Path) -> Path:
    for name in ("hairball.usda", "hairball_geo.usdc"):
        shutil.copy(REPO / "sample_stages" / name, folder / name)
    return folder / "hairball.usda"


def tfx_file(folder: Path) -> Path:
    """A TressFX 4.0 file: 160-byte header (version, strands, vertices per strand, offsets), float4 points."""
    rng = np.random.default_rng(2)
    strands, verts = 10, 8
    pts = rng.uniform(-5, 5, (strands, 1, 3)) + np.linspace(0, 1, verts)[None, :, None] * np.array([0, -8.0, 1])
    pos4 = np.concatenate([pts, np.ones((strands, verts, 1))], axis=2).astype("<f4")
    header = struct.pack("<f7I", 4.0, strands, verts, 160, 0, 0, 0, 0) + b"\0" * 128
    path = folder / "strands.tfx"
    path.write_bytes(header + pos4.tobytes())
    return path


def hair_file(folder: Path) -> Path:
    rng = np.random.default_rng(3)
    counts = rng.integers(2, 9, 15)
    total = int(counts.sum())
    pts = rng.uniform(-3, 3, (total, 3)).astype(np.float32)
    path = folder / "curly.hair"
    cyhair.write(str(path), pts, counts, thickness=np.full(total, 0.1, np.float32),
                 colors=rng.uniform(0, 1, (total, 3)).astype(np.float32))
    return path


BASES = {"text": text_stage, "crate": crate_stage, "hairball": hairball, "tfx": tfx_file, "hair": hair_file}


@pytest.fixture(scope="module")
def originals(tmp_path_factory):
    """Each base input's files (name -> bytes), and the file to run the commands on."""
    out = {}
    for name, make in BASES.items():
        folder = tmp_path_factory.mktemp(f"base_{name}")
        main = make(folder)
        out[name] = ({p.name: p.read_bytes() for p in folder.iterdir()}, main.name)
    return out


# -- the mutators -------------------------------------------------------------------------------------------
_NUMBER = re.compile(rb"-?\d+(?:\.\d+)?(?:e-?\d+)?")


def mutate_text(data: bytes, rng: random.Random) -> tuple[str, bytes]:
    kind = rng.choice(["number", "nonfinite", "type", "interpolation", "truncate", "flip", "count"])
    if kind in ("number", "nonfinite", "count"):
        spans = [m.span() for m in _NUMBER.finditer(data)]
        if kind == "count":  # a number inside curveVertexCounts or faceVertexCounts
            at = data.find(b"curveVertexCounts = [") if rng.random() < 0.8 else data.find(b"faceVertexCounts = [")
            spans = [s for s in spans if s[0] > at][:12] or spans
        a, b = rng.choice(spans)
        new = (rng.choice([b"nan", b"inf", b"-inf", b"1e38", b"-1e38"]) if kind == "nonfinite"
               else str(rng.choice([0, -1, 1, 2, 3, 7, 1000, 2 ** 31 - 1, -2 ** 31])).encode())
        return kind, data[:a] + new + data[b:]
    spots = [m.span() for m in re.finditer(rb"\b(?:point3f|float|int|color3f|texCoord2f|float3|double3)\[\]", data)]
    if kind == "type" and spots:  # one typed attribute of any prim (curves, mesh, camera) given another type
        a, b = rng.choice(spots)
        return kind, data[:a] + rng.choice([b"int[]", b"string[]", b"float[]", b"double3[]", b"bool", b"token"]) + data[b:]
    if kind == "interpolation":
        spots = [m.span(1) for m in re.finditer(rb'interpolation = "(\w*)"', data)]
        if spots:
            a, b = rng.choice(spots)
            return kind, data[:a] + rng.choice([b"bogus", b"", b"Vertex", b"faceVarying", b"constant"]) + data[b:]
        kind = "truncate"
    if kind == "truncate":
        return kind, data[:rng.randrange(len(data))]
    return "flip", flip(data, rng)  # (also where the layer has no typed attribute to change)


def flip(data: bytes, rng: random.Random, lo: int = 0) -> bytes:
    b = bytearray(data)
    for _ in range(rng.choice([1, 3, 12])):
        i = rng.randrange(lo, len(b))
        b[i] ^= 1 << rng.randrange(8)
    return bytes(b)


def mutate_binary(data: bytes, rng: random.Random, header: int) -> tuple[str, bytes]:
    kind = rng.choice(["truncate", "flip", "flip_header", "huge_word"])
    if kind == "truncate":
        return kind, data[:rng.randrange(len(data))]
    if kind == "flip":
        return kind, flip(data, rng)
    if kind == "flip_header":
        return kind, flip(data[:header], rng) + data[header:]
    b = bytearray(data)  # an aligned 32-bit word of the header set to a huge or negative value
    at = 4 * rng.randrange(header // 4)
    struct.pack_into("<I", b, at, rng.choice([0xFFFFFFFF, 0x7FFFFFFF, 0x80000000, 1 << 24]))
    return kind, bytes(b)


def mutated(originals, base: str, seed: int) -> tuple[str, dict[str, bytes], str]:
    files, main = originals[base]
    rng = random.Random(f"{base}:{seed}")
    files = dict(files)
    if base == "text":
        kind, files[main] = mutate_text(files[main], rng)
    elif base in ("crate", "hairball"):
        geo = [n for n in files if n.endswith(".usdc")][0]
        if rng.random() < 0.3:
            text = [n for n in files if n.endswith(".usda")][0]
            kind, files[text] = mutate_text(files[text], rng)
        else:
            kind, files[geo] = mutate_binary(files[geo], rng, header=88)
    else:
        kind, files[main] = mutate_binary(files[main], rng, header=160 if base == "tfx" else 128)
    return kind, files, main


# -- the checks ------------------------------------------------------------------------------------------------
def write_all(folder: Path, files: dict[str, bytes]) -> None:
    for p in folder.iterdir():
        p.unlink()
    for name, data in files.items():
        (folder / name).write_bytes(data)


def snapshot(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in folder.iterdir()}


def check_outcome(command: str, rc, err: str, what: str) -> None:
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert rc in ((0, 1, 2) if command == "validate" else (0, 2)), f"{what}: exit {rc}\n{err[-3000:]}"
    assert "Traceback" not in err and "internal error" not in err, f"{what}\n{err[-3000:]}"
    foreign = [ln for ln in lines if not ln.startswith("hairusd: ")]
    assert not foreign, f"{what}: lines that are not hairusd's: {foreign[:5]}"
    if rc == 2:
        assert len(lines) <= 3, f"{what}: {len(lines)} lines on failure: {lines}"
        assert lines and lines[-1].startswith("hairusd: error: "), f"{what}: {lines}"


def run_commands(folder: Path, out: Path, files: dict[str, bytes], main: str, commands, what: str, capfd):
    for command in commands:
        write_all(folder, files)
        for p in out.iterdir():
            p.unlink()
        capfd.readouterr()
        with warnings.catch_warnings(record=True) as caught:  # (a NumPy warning would reach stderr)
            warnings.simplefilter("always")
            try:
                rc = cli.main([str(a) for a in COMMANDS[command](folder / main, out)])
            except SystemExit as exc:  # (argparse)
                rc = exc.code
        err = capfd.readouterr().err
        check_outcome(command, rc, err, f"{what} {command}")
        assert not caught, f"{what} {command}: {[f'{w.category.__name__}: {w.message}' for w in caught]}"
        after = snapshot(folder)
        if command == "bake" and rc == 0:
            assert set(files) <= set(after)  # the bake adds its layer and edits the root layer only
        else:
            assert after == files, f"{what} {command}: the input changed"
        if rc != 0:
            assert not list(out.iterdir()), f"{what} {command}: left {[p.name for p in out.iterdir()]}"


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("base", ["text", "crate"])
def test_fuzzed_stage(originals, tmp_path, capfd, base, seed):
    kind, files, main = mutated(originals, base, seed)
    folder, out = tmp_path / "in", tmp_path / "out"
    folder.mkdir(), out.mkdir()
    run_commands(folder, out, files, main, ["info", "validate", "render", "bake", "convert"],
                 f"{base} seed {seed} ({kind})", capfd)


@pytest.mark.parametrize("seed", range(4))
def test_fuzzed_sample_stage(originals, tmp_path, capfd, seed):
    kind, files, main = mutated(originals, "hairball", seed)
    folder, out = tmp_path / "in", tmp_path / "out"
    folder.mkdir(), out.mkdir()
    run_commands(folder, out, files, main, ["info", "render", "bake"], f"hairball seed {seed} ({kind})", capfd)


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("base", ["tfx", "hair"])
def test_fuzzed_hair_file(originals, tmp_path, capfd, base, seed):
    kind, files, main = mutated(originals, base, seed)
    folder, out = tmp_path / "in", tmp_path / "out"
    folder.mkdir(), out.mkdir()
    what = f"{base} seed {seed} ({kind})"
    run_commands(folder, out, files, main, ["convert"], what, capfd)
    converted = out / "c.usda"
    if converted.exists():  # what convert wrote renders cleanly too
        stage_dir = tmp_path / "converted"
        stage_dir.mkdir()
        shutil.move(str(converted), stage_dir / "c.usda")
        run_commands(stage_dir, out, {"c.usda": (stage_dir / "c.usda").read_bytes()}, "c.usda",
                     ["info", "render"], what + " converted", capfd)


# -- memory on files that claim huge sizes --------------------------------------------------------------------------
def huge_claims(folder: Path) -> list[tuple[str, list[str]]]:
    tfx = tfx_file(folder)
    data = bytearray(tfx.read_bytes())
    struct.pack_into("<2I", data, 4, 0x7FFFFFFF, 0x7FFFFFFF)  # 2^31 strands of 2^31 vertices
    tfx.write_bytes(bytes(data))
    hair = hair_file(folder)
    data = bytearray(hair.read_bytes())
    struct.pack_into("<2I", data, 4, 0x7FFFFFFF, 0x7FFFFFFF)  # hair count, point count
    hair.write_bytes(bytes(data))
    root = crate_stage(folder)
    geo = folder / "geo.usdc"
    data = bytearray(geo.read_bytes())
    # every array size in the crate file claims 2^40 elements: find the points array by its first point
    stage = Usd.Stage.Open(str(root))
    first = stage.GetPrimAtPath("/World/Hair").GetAttribute("points").Get()[0]
    del stage
    at = bytes(data).find(struct.pack("<3f", *first))
    struct.pack_into("<Q", data, at - 8, 1 << 40)
    geo.write_bytes(bytes(data))
    return [("tfx", ["convert", str(tfx), str(folder / "t.usda")]),
            ("hair", ["convert", str(hair), str(folder / "h.usda")]),
            ("crate", ["render", str(root), "-o", str(folder / "o.exr"), "--resolution", "32", "24"]),
            ("crate", ["bake", str(root)])]


LIMIT_GB = 4  # the address space each child may use: Python, usd-core and numpy take about 1.5


def test_huge_size_claims_stay_within_bounded_memory(tmp_path):
    from helpers import hairusd_script

    import resource

    limit = LIMIT_GB << 30

    def cap():  # (in the child, before it execs)
        resource.setrlimit(resource.RLIMIT_AS, (limit, limit))

    script = hairusd_script()
    for name, args in huge_claims(tmp_path):
        done = subprocess.run([*script, *args], capture_output=True, text=True, timeout=120, cwd=tmp_path,
                              preexec_fn=cap)
        check_outcome(args[0], done.returncode, done.stderr, f"{name} {args[0]} under a {LIMIT_GB} GB limit")
        assert done.returncode == 2, done.stderr
