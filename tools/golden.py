#!/usr/bin/env python
"""Fingerprints of every image and bake array hairusd makes, for refactors that must change nothing.

    python tools/golden.py write golden.json      # before the change, with the old build installed
    python tools/golden.py check golden.json      # after it: exit 1 and name every output that differs

Each sample stage and each stage of the test data is rendered through the CLI (in this process) at
160x120 with several option sets (defaults; skin self-shadowing; 4 spp at a fine tolerance; filters
off), and each sample stage is baked and the baked stage rendered again. The fingerprint of an image
is the SHA-256 of its pixels per channel (read back from the EXR); of a bake, of every authored
self-shadow primvar array. Optionally (``--big N``) a furball of N hairs is made, baked and rendered at
1920x1080 too. Bit-identical outputs are the contract: nothing is compared within a tolerance.

``--extra-args "ARGS"`` adds ARGS to every render command (not to the bakes), e.g. ``--extra-args
"--shading kajiya-kay"`` to check the Kajiya-Kay shading against fingerprints written before the fibre
model became the default.
"""
from __future__ import annotations

import argparse
import contextlib
import hashlib
import io
import json
import shlex
import shutil
import sys
import tempfile
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
SAMPLES = sorted((REPO / "sample_stages").glob("*.usda"))
RESOLUTION = ("160", "120")
OPTION_SETS = {
    "default": [],
    "skin": ["--self-shadow", "skin"],
    "spp4_fine": ["--spp", "4", "--tolerance", "0.1"],
    "nofilters": ["--no-clip", "--no-cull", "--no-lod", "--self-shadow", "none"],
}


def testdata_stages() -> list[Path]:
    return sorted((REPO / "tests" / "data").glob("*/*.usd*"))


def cli(args: list[str]) -> int:
    from hairusd import cli as hairusd_cli

    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        try:
            return int(hairusd_cli.main([str(a) for a in args]) or 0)
        except SystemExit as exc:
            return int(exc.code or 0)


def image_digest(exr: Path) -> dict[str, str]:
    import OpenImageIO as oiio

    buf = oiio.ImageBuf(str(exr))
    spec = buf.spec()
    pixels = buf.get_pixels(oiio.FLOAT)
    return {name: hashlib.sha256(np.ascontiguousarray(pixels[..., c]).tobytes()).hexdigest()[:16]
            for c, name in enumerate(spec.channelnames)}


def bake_digest(stage_path: Path) -> dict[str, str]:
    from pxr import Usd, UsdGeom

    stage = Usd.Stage.Open(str(stage_path))
    out = {}
    for prim in stage.Traverse():
        if not prim.IsA(UsdGeom.BasisCurves):
            continue
        for attr in prim.GetAttributes():
            name = attr.GetName()
            if "selfShadow" not in name and "hairusd" not in name.lower():
                continue
            if name == "hairusd:bake:time":  # the bake's own timing, not its result
                continue
            value = attr.Get()
            if value is None:
                continue
            data = np.asarray(value)
            out[f"{prim.GetPath()}.{name}"] = hashlib.sha256(data.tobytes()).hexdigest()[:16]
    return out


# added to every render command (--extra-args)
EXTRA_RENDER_ARGS: list[str] = []


def render_digests(stage: Path, work: Path, tag: str, sets: dict[str, list[str]],
                   resolution=RESOLUTION) -> dict[str, object]:
    out: dict[str, object] = {}
    for name, opts in sets.items():
        exr = work / f"{tag}_{name}.exr"
        rc = cli(["render", stage, "-o", exr, "--resolution", *resolution, *opts, *EXTRA_RENDER_ARGS])
        out[f"{tag}:{name}"] = image_digest(exr) if rc == 0 and exr.exists() else f"exit {rc}"
    return out


def baked_digests(stage: Path, work: Path, tag: str) -> dict[str, object]:
    copy_dir = work / f"{tag}_baked"
    shutil.copytree(stage.parent, copy_dir, ignore=shutil.ignore_patterns("bench_*", "*.exr", "*.png"))
    staged = copy_dir / stage.name
    rc = cli(["bake", staged, "--resolution", "48"])
    if rc != 0:
        return {f"{tag}:bake": f"exit {rc}"}
    out: dict[str, object] = {f"{tag}:bake:{k}": v for k, v in bake_digest(staged).items()}
    out.update(render_digests(staged, work, f"{tag}_baked", {"default": []}))
    return out


def big_digests(hairs: int, work: Path) -> dict[str, object]:
    import subprocess

    subprocess.run([sys.executable, str(REPO / "tools" / "make_sample_stages.py"), "--only", "furball",
                    "--hairs", str(hairs), "--out", str(work), "-q"], check=True)
    stage = next(work.glob(f"bench_furball_{hairs}.usd*"))
    out = render_digests(stage, work, f"big{hairs}", {"default": []}, ("1920", "1080"))
    rc = cli(["bake", stage, "--in-place", "--resolution", "128"])
    if rc != 0:
        out[f"big{hairs}:bake"] = f"exit {rc}"
    out.update({f"big{hairs}:bake:{k}": v for k, v in bake_digest(stage).items()} if rc == 0 else {})
    out.update(render_digests(stage, work, f"big{hairs}_baked", {"default": []}, ("1920", "1080")))
    return out


def collect(big: int) -> dict[str, object]:
    import hairusd  # noqa: F401  schema registration first

    result: dict[str, object] = {}
    with tempfile.TemporaryDirectory(prefix="hairusd-golden-") as tmp:
        work = Path(tmp)
        for stage in SAMPLES:
            result.update(render_digests(stage, work, stage.stem, OPTION_SETS))
            result.update(baked_digests(stage, work, stage.stem))
        for stage in testdata_stages():
            tag = f"{stage.parent.name}/{stage.name}"
            result.update(render_digests(stage, work, tag.replace("/", "_"), {"default": []}))
        if big:
            result.update(big_digests(big, work))
    return result


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("mode", choices=("write", "check"))
    ap.add_argument("file", type=Path)
    ap.add_argument("--big", type=int, default=0, metavar="N", help="also a furball of N hairs at 1080p")
    ap.add_argument("--extra-args", default="", metavar="ARGS",
                    help="arguments added to every render command, one shell-quoted string")
    args = ap.parse_args()
    EXTRA_RENDER_ARGS[:] = shlex.split(args.extra_args)
    current = collect(args.big)
    if args.mode == "write":
        args.file.write_text(json.dumps(current, indent=1, sort_keys=True) + "\n")
        print(f"wrote {len(current)} fingerprints to {args.file}")
        return 0
    golden = json.loads(args.file.read_text())
    differ = sorted(k for k in set(golden) | set(current) if golden.get(k) != current.get(k))
    for key in differ:
        before, after = golden.get(key), current.get(key)
        if isinstance(before, dict) and isinstance(after, dict):
            channels = sorted(c for c in set(before) | set(after) if before.get(c) != after.get(c))
            print(f"DIFFERS {key}: channels {', '.join(channels)}")
        else:
            print(f"DIFFERS {key}: {before} -> {after}")
    print(f"{len(golden) - len(differ)} of {len(golden)} fingerprints identical")
    return 1 if differ else 0


if __name__ == "__main__":
    sys.exit(main())
