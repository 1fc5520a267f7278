#!/usr/bin/env python
"""hairusd benchmarks: wall time and peak memory, each repetition in a fresh process.

    python tools/bench.py read [--hairs N] [--points P] [--repeat R] [--work DIR] [--json FILE]

Subcommands (add more with ``@benchmark``):

  read   build_scene(path).hair_prims() (open the stage, read every curve array into numpy,
         validate) against usd-core alone reading points/counts/widths into numpy: the floor for
         any reader of the same file.

The test stage (N hairs x P points, cubic catmullRom pinned, vertex widths, uniform st, .usdc) is
generated with usd-core + numpy once and cached under --work (default bench_out/).

Each repetition runs in its own interpreter (cwd = --work, so the installed hairusd is imported,
never the source tree) and reports its own wall time for the measured work only (imports excluded)
and its peak RSS (``resource.getrusage(RUSAGE_SELF).ru_maxrss``, which includes the interpreter and
the imported libraries: the ``import RSS`` column is that baseline).
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import textwrap
import time
from pathlib import Path

BENCHMARKS: dict[str, dict] = {}


def benchmark(name: str, help: str):
    """Register a subcommand: ``fn(args) -> dict`` (the JSON record); ``fn.add_arguments(parser)`` optional."""
    def wrap(fn):
        BENCHMARKS[name] = {"fn": fn, "help": help}
        return fn
    return wrap


# -- the stage ----------------------------------------------------------------------------------
STAGE_VERSION = 1  # bump when the generated content changes: cached files are regenerated


def stage_path(work: Path, hairs: int, points: int) -> Path:
    return work / f"bench_hair_{hairs}x{points}_v{STAGE_VERSION}.usdc"


def make_stage(path: Path, hairs: int, points: int, seed: int = 1) -> float:
    """Write the benchmark stage (atomically); returns the seconds it took."""
    import numpy as np

    import hairusd  # noqa: F401  (registers the schema before the stage is created)
    from pxr import Gf, Sdf, Usd, UsdGeom, Vt

    t0 = time.perf_counter()
    rng = np.random.default_rng(seed)
    # roots on a unit sphere (a head), strands growing out along the normal with a little curl
    z = rng.uniform(-1.0, 1.0, hairs).astype(np.float32)
    phi = rng.uniform(0.0, 2 * np.pi, hairs).astype(np.float32)
    r = np.sqrt(1.0 - z * z)
    normal = np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=1)  # (H, 3)
    length = rng.uniform(0.3, 0.6, hairs).astype(np.float32)
    t = np.linspace(0.0, 1.0, points, dtype=np.float32)  # (P,)
    gravity = np.array([0.0, 0.0, -1.0], np.float32)
    pts = (normal[:, None, :] * (1.0 + length[:, None, None] * t[None, :, None])
           + gravity * (0.25 * length[:, None, None] * t[None, :, None] ** 2))
    pts += rng.normal(0.0, 0.004, size=pts.shape).astype(np.float32) * t[None, :, None]
    pts = np.ascontiguousarray(pts.reshape(-1, 3), dtype=np.float32)
    counts = np.full(hairs, points, np.int32)
    widths = np.ascontiguousarray(np.tile(np.linspace(0.004, 0.0005, points, dtype=np.float32), hairs))
    st = np.stack([(phi / (2 * np.pi)), (z + 1.0) * 0.5], axis=1).astype(np.float32)

    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.stem + f".tmp{os.getpid()}" + path.suffix)
    stage = Usd.Stage.CreateNew(str(tmp))
    UsdGeom.SetStageMetersPerUnit(stage, 0.1)
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z)
    root = UsdGeom.Xform.Define(stage, "/World")
    stage.SetDefaultPrim(root.GetPrim())
    curves = UsdGeom.BasisCurves.Define(stage, "/World/fur")
    curves.CreateTypeAttr(UsdGeom.Tokens.cubic)
    curves.CreateBasisAttr(UsdGeom.Tokens.catmullRom)
    curves.CreateWrapAttr(UsdGeom.Tokens.pinned)
    curves.CreateCurveVertexCountsAttr(Vt.IntArray.FromNumpy(counts))
    curves.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(pts))
    curves.CreateWidthsAttr(Vt.FloatArray.FromNumpy(widths))
    curves.SetWidthsInterpolation(UsdGeom.Tokens.vertex)
    UsdGeom.PrimvarsAPI(curves).CreatePrimvar("st", Sdf.ValueTypeNames.TexCoord2fArray,
                                              UsdGeom.Tokens.uniform).Set(Vt.Vec2fArray.FromNumpy(st))
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    curves.CreateExtentAttr(Vt.Vec3fArray([Gf.Vec3f(*map(float, lo)), Gf.Vec3f(*map(float, hi))]))
    stage.GetRootLayer().Save()
    del stage
    os.replace(tmp, path)
    return time.perf_counter() - t0


def ensure_stage(work: Path, hairs: int, points: int) -> tuple[Path, float | None]:
    """The cached stage, generated first when missing.

    Generation runs in a child process: this parent must stay small, because on Linux a child's
    ru_maxrss starts from the RSS of the process that spawned it (the kernel carries the old address
    space's high-water mark across exec), so a parent holding the generated arrays would inflate every
    measurement after it.
    """
    path = stage_path(work, hairs, points)
    if path.is_file():
        return path, None
    print(f"generating {path} ({hairs} hairs x {points} points) ...", file=sys.stderr, flush=True)
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    proc = subprocess.run([sys.executable, str(Path(__file__).resolve()), "_make_stage", str(path), str(hairs),
                           str(points)], cwd=work if work.is_dir() else None, env=env, capture_output=True,
                          text=True)
    if proc.returncode != 0:
        raise SystemExit(f"stage generation failed:\n{proc.stderr.strip()}")
    secs = float(proc.stdout.strip().splitlines()[-1])
    print(f"  written in {secs:.2f} s ({path.stat().st_size / 2**20:.0f} MiB)", file=sys.stderr, flush=True)
    return path, secs


# -- measuring in a fresh process ---------------------------------------------------------------
CHILD_PRELUDE = """
import json, resource, sys, time
def _rss_mb():
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # KiB on Linux
def _hwm_mb():  # the same from /proc (this address space only), as a cross-check
    try:
        for line in open("/proc/self/status"):
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return None
"""

CHILD_FOOTER = """
print(json.dumps({"wall_s": _wall, "peak_rss_mb": _rss_mb(), "vm_hwm_mb": _hwm_mb(),
                  "import_rss_mb": _import_rss, **_extra}))
"""


def run_child(body: str, path: Path, cwd: Path, timeout: float = 600) -> dict:
    """Runs ``body`` (which sets _wall, _import_rss, _extra) in a new interpreter, returns its record."""
    code = CHILD_PRELUDE + textwrap.dedent(body) + CHILD_FOOTER
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    proc = subprocess.run([sys.executable, "-c", code, str(path)], cwd=cwd, capture_output=True, text=True,
                          timeout=timeout, env=env)
    if proc.returncode != 0:
        raise RuntimeError(f"benchmark child failed ({proc.returncode}):\n{proc.stderr.strip()}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def summarise(runs: list[dict]) -> dict:
    walls = [r["wall_s"] for r in runs]
    rss = [r["peak_rss_mb"] for r in runs]
    return {
        "wall_s_median": statistics.median(walls), "wall_s_min": min(walls), "wall_s_max": max(walls),
        "peak_rss_mb_median": statistics.median(rss),
        "import_rss_mb_median": statistics.median(r["import_rss_mb"] for r in runs),
        "runs": runs,
    }


def machine(cwd: Path) -> dict:
    code = ("import json, numpy, hairusd; from pxr import Usd; print(json.dumps({'numpy': numpy.__version__, "
            "'usd': '.'.join(map(str, Usd.GetVersion())), 'hairusd': hairusd.__version__}))")
    proc = subprocess.run([sys.executable, "-c", code], cwd=cwd, capture_output=True, text=True)
    versions = json.loads(proc.stdout) if proc.returncode == 0 else {}
    return {"python": platform.python_version(), "platform": platform.platform(), "cpus": os.cpu_count(),
            **versions}


# -- read -----------------------------------------------------------------------------------------
READ_HAIRUSD = """
import hairusd
from hairusd.errors import Diagnostics
from hairusd.scene.pipeline import build_scene
_import_rss = _rss_mb()
t0 = time.perf_counter()
diag = Diagnostics(echo=False)
hair = build_scene(sys.argv[1], diagnostics=diag).hair_prims()
_wall = time.perf_counter() - t0
_extra = {"curves": sum(h.curve_count for h in hair), "points": sum(h.point_count for h in hair),
          "warnings": len(diag.lines)}
"""

READ_USD_CORE = """
import numpy as np
from pxr import Usd, UsdGeom
_import_rss = _rss_mb()
t0 = time.perf_counter()
stage = Usd.Stage.Open(sys.argv[1])
curves, points = 0, 0
for prim in stage.Traverse():
    if prim.IsA(UsdGeom.BasisCurves):
        c = UsdGeom.BasisCurves(prim)
        pts = np.asarray(c.GetPointsAttr().Get(), dtype=np.float32)
        counts = np.asarray(c.GetCurveVertexCountsAttr().Get(), dtype=np.int32)
        widths = np.asarray(c.GetWidthsAttr().Get(), dtype=np.float32)
        # usdc arrays may be zero-copy views of the mapped file: touch every value once, as a reader does
        _checksum = float(pts.sum()) + float(counts.sum()) + float(widths.sum())
        curves += len(counts)
        points += len(pts)
_wall = time.perf_counter() - t0
_extra = {"curves": curves, "points": points, "warnings": 0}
"""


@benchmark("read", help="read a large stage: hairusd's scene index + validation vs usd-core alone")
def bench_read(args) -> dict:
    work = Path(args.work).resolve()
    work.mkdir(parents=True, exist_ok=True)
    path, gen_s = ensure_stage(work, args.hairs, args.points)
    readers = {"hairusd build_scene().hair_prims()": READ_HAIRUSD,
               "usd-core alone (points, counts, widths)": READ_USD_CORE}
    results = {}
    for name, body in readers.items():
        runs = []
        for i in range(args.repeat):
            r = run_child(body, path, work)
            runs.append(r)
            print(f"  {name}: run {i + 1}/{args.repeat}: {r['wall_s']:.3f} s, {r['peak_rss_mb']:.0f} MB",
                  file=sys.stderr, flush=True)
        results[name] = summarise(runs)
        if runs[0]["curves"] != args.hairs or runs[0]["points"] != args.hairs * args.points:
            raise SystemExit(f"{name} read {runs[0]['curves']} curves / {runs[0]['points']} points; "
                             f"expected {args.hairs} / {args.hairs * args.points}")
    data_mb = args.hairs * args.points * (12 + 4) / 2**20 + args.hairs * (4 + 8) / 2**20
    rows = ["| reader | median wall (s) | min–max (s) | median peak RSS (MB) | RSS after imports (MB) |",
            "|---|---:|---:|---:|---:|"]
    for name, s in results.items():
        rows.append(f"| {name} | {s['wall_s_median']:.3f} | {s['wall_s_min']:.3f}–{s['wall_s_max']:.3f} "
                    f"| {s['peak_rss_mb_median']:.0f} | {s['import_rss_mb_median']:.0f} |")
    print(f"\nread: {args.hairs} hairs x {args.points} points ({path.name}, "
          f"{path.stat().st_size / 2**20:.0f} MiB on disk, {data_mb:.0f} MiB of arrays), "
          f"median of {args.repeat} fresh processes\n")
    print("\n".join(rows))
    return {"benchmark": "read", "stage": str(path), "hairs": args.hairs, "points_per_hair": args.points,
            "stage_bytes": path.stat().st_size, "array_mb": data_mb, "generate_s": gen_s,
            "repeat": args.repeat, "results": results, "machine": machine(work)}


bench_read.add_arguments = lambda p: (
    p.add_argument("--hairs", type=int, default=1_000_000, help="number of hairs (default 1000000)"),
    p.add_argument("--points", type=int, default=16, help="points per hair (default 16)"),
)


# -- command line ---------------------------------------------------------------------------------
def build_parser() -> argparse.ArgumentParser:
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--work", default="bench_out", help="folder for generated stages (default bench_out/)")
    common.add_argument("--repeat", type=int, default=5, help="fresh-process repetitions (default 5)")
    common.add_argument("--json", metavar="FILE", help="write the results as JSON")
    parser = argparse.ArgumentParser(prog="bench.py", description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="command", metavar="BENCHMARK", required=True)
    for name, entry in BENCHMARKS.items():
        p = sub.add_parser(name, parents=[common], help=entry["help"])
        add = getattr(entry["fn"], "add_arguments", None)
        if add:
            add(p)
    return parser


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["_make_stage"]:  # internal: generation in a child process (see ensure_stage)
        print(make_stage(Path(argv[1]), int(argv[2]), int(argv[3])))
        return 0
    args = build_parser().parse_args(argv)
    if args.repeat < 1:
        raise SystemExit("--repeat must be at least 1")
    record = BENCHMARKS[args.command]["fn"](args)
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(record, indent=2) + "\n")
        print(f"\nwrote {args.json}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
