"""The benchmark's stages, generated once and cached under the work folder (default bench_out/).

Each is written by a child process: on Linux a child's ru_maxrss starts from the RSS of the process that
spawned it (the kernel carries the old address space's high-water mark across exec), so a parent holding
generated arrays would inflate every measurement after it. A cached file carries a ``.src`` stamp of what
it was made from and of the file as written, and is rebuilt when either changed.
"""
from __future__ import annotations

import hashlib
import os
import subprocess
import sys
import time
from pathlib import Path

from bench.harness import REPO, TOOLS, child_env, run_module, say

READ_STAGE_VERSION = 1  # bump when the read stage's content changes: cached files are regenerated


def file_digest(path: Path) -> str:
    return hashlib.sha1(path.read_bytes()).hexdigest()[:16]


def stamp(digest: str, path: Path) -> str:
    """What a cached file was made from, and the file as written (size, mtime): a file changed since (a bake
    in place, say) no longer matches."""
    st = path.stat()
    return f"{digest} {st.st_size} {st.st_mtime_ns}"


def _fresh(path: Path, digest: str) -> bool:
    s = path.with_name(path.name + ".src")
    return path.is_file() and s.is_file() and s.read_text().strip() == stamp(digest, path)


def ensure_read_stage(work: Path, hairs: int, points: int) -> tuple[Path, float | None]:
    """The read benchmark's stage (bench.children.make_read_stage), generated first when missing; returns
    (path, seconds it took, or None when cached)."""
    path = work / f"bench_hair_{hairs}x{points}_v{READ_STAGE_VERSION}.usdc"
    if path.is_file():
        return path, None
    say(f"generating {path} ({hairs} hairs x {points} points) ...")
    out = run_module("bench.children.make_read_stage", [path, hairs, points], work if work.is_dir() else None,
                     "stage generation")
    secs = float(out.strip().splitlines()[-1])
    say(f"  written in {secs:.2f} s ({path.stat().st_size / 2**20:.0f} MiB)")
    return path, secs


def ensure_sample_bench(work: Path, name: str, hairs: int) -> Path:
    """``bench_<name>_<hairs>.usdc`` from tools/make_sample_stages.py (N hairs x 16 points, skin, camera,
    lights, hairtypes), cached under ``work/stages`` (a folder of its own: other benchmarks bake their
    ``work/bench_furball_N.usdc`` in place); regenerated when make_sample_stages.py or the file changed."""
    out = work / "stages"
    out.mkdir(parents=True, exist_ok=True)
    path = out / f"bench_{name}_{hairs}.usdc"
    digest = file_digest(TOOLS / "make_sample_stages.py")
    if _fresh(path, digest):
        return path
    say(f"generating {path.name} ({hairs} hairs x 16 points) ...")
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, str(TOOLS / "make_sample_stages.py"), "--out", str(out), "--only", name,
                           "--hairs", str(hairs), "-q"], cwd=out, env=child_env(), capture_output=True, text=True)
    if proc.returncode != 0 or not path.is_file():
        raise SystemExit(f"stage generation failed:\n{proc.stderr.strip()}")
    path.with_name(path.name + ".src").write_text(stamp(digest, path) + "\n")
    say(f"  written in {time.perf_counter() - t0:.1f} s ({path.stat().st_size / 2**20:.0f} MiB)")
    return path


def ensure_thin_furball(work: Path, hairs: int, width_scale: float) -> Path:
    """The furball benchmark stage with every width scaled: many thin hairs carry the material of fewer
    thick ones, so that the hair material is a fine-grained medium at the reference's resolution."""
    src = ensure_sample_bench(work, "furball", hairs)
    path = src.with_name(f"bench_furball_{hairs}_w{width_scale:g}.usdc")
    digest = file_digest(src.with_name(src.name + ".src"))
    if _fresh(path, digest):
        return path
    say(f"writing {path.name} (widths x {width_scale:g}) ...")
    tmp = path.with_name(f".{path.stem}.tmp{os.getpid()}.usdc")
    run_module("bench.children.thin_stage", [src, tmp, width_scale], work, "thin stage")
    os.replace(tmp, path)
    path.with_name(path.name + ".src").write_text(stamp(digest, path) + "\n")
    return path


def ensure_baked(work: Path, stage: Path) -> Path:
    """``filters_<stem>_baked.usdc``: the stage with its self-shadow bake (hair culling needs it), cached."""
    out = work / f"filters_{stage.stem}_baked.usdc"
    s = out.with_name(out.name + ".src")
    geo = stage.with_name(stage.stem + "_geo.usdc")
    digest = file_digest(stage) + (file_digest(geo) if geo.is_file() else "")
    if out.is_file() and s.is_file() and s.read_text().strip() == digest:
        return out
    say(f"baking {stage.name} -> {out.name} ...")
    run_module("hairusd.cli", ["bake", stage, "--output", out], work, "bake")
    s.write_text(digest + "\n")
    return out


def ensure_baked_furball(work: Path, hairs: int) -> Path:
    """bench_furball_N.usdc from tools/make_sample_stages.py, baked in place by `hairusd bake` (each once,
    cached)."""
    path = work / f"bench_furball_{hairs}.usdc"
    if not path.is_file():
        say(f"generating {path} ...")
        subprocess.run([sys.executable, str(TOOLS / "make_sample_stages.py"), "--only", "furball", "--hairs",
                        str(hairs), "--out", str(work)], check=True, env=child_env(), cwd=work)
    if not path.with_name(path.stem + ".selfshadow.usdc").is_file():
        say(f"baking {path} ...")
        subprocess.run([sys.executable, "-m", "hairusd.cli", "bake", str(path)], check=True, env=child_env(), cwd=work)
    return path


def sample_stage(name: str) -> Path:
    """A bundled sample stage (sample_stages/NAME.usda)."""
    return REPO / "sample_stages" / f"{name}.usda"
