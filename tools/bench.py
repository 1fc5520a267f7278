#!/usr/bin/env python
"""hairusd benchmarks: wall time and peak memory, each repetition in a fresh process.

    python tools/bench.py read   [--hairs N] [--points P] [--repeat R] [--work DIR] [--json FILE]
    python tools/bench.py render [--quick] [--repeat R] [--work DIR] [--json FILE]
    python tools/bench.py bake   [--quick] [--repeat R] [--work DIR] [--json FILE]
    python tools/bench.py tolerance|cull-lod|selfshadow [--stages S ...] [--repeat R] [--work DIR]
    python tools/bench.py report [--quick] [--repeat R] [--work DIR] [--out docs/bench] [--sections A,B]

(``pip install '.[bench]'`` first: matplotlib for the plots, flip-evaluator for FLIP.)

Subcommands (add more with ``@benchmark``):

  read    build_scene(path).hair_prims() (open the stage, read every curve array into numpy,
          validate) against usd-core alone reading points/counts/widths into numpy: the floor for
          any reader of the same file.
  render  (a) 1M hairs x 16 points at 1920x1080 end to end through ``hairusd render --json-stats``
          (per-phase times, segments, fragments, fragments/s); (b) scaling 10k/100k/1M hairs at
          1920x1080 and 640x480/1920x1080/3840x2160 at 100k; (c) what each optimisation buys
          against a plain path on 20k hairs at 640x480 (RenderOptions through the Python API; time
          and the image's mean abs RGBA error against the default), and (c') early termination at
          1M (not with --quick).
  bake    (a) ``hairusd bake --resolution 128 --directions 64`` on a copy of 100k/300k/1M-hair
          stages end to end, peak RSS; (b) speed vs error for resolutions 32/64/128/256 x K
          16/64/256 against a brute-force ray-march reference (see build_bake_reference);
          (c) the sphere model's attenuation against ground-truth transmittance.
  tolerance, cull-lod, selfshadow
          time against error for each knob on the baked sample stages: MAE and FLIP against the
          stage's `hairusd render --reference` image (cached under --work/reference/) and against the
          knob's baseline (converged tessellation; no filters).
  report  runs every section and writes docs/bench/README.md, results.json and plots;
          ``--sections`` reruns only some and merges them into the existing results.json.

The render/bake stages are tools/make_sample_stages.py's furball benchmark stages (``--only furball
--hairs N``), generated once and cached under --work (default bench_out/), as are the bake's
reference npz files (minutes to build the first time). The read stage (N hairs x P points, cubic
catmullRom pinned, vertex widths, uniform st, .usdc) is generated here with usd-core + numpy.

Each repetition runs in its own interpreter (cwd = --work, so the installed hairusd is imported,
never the source tree) and reports its own wall time for the measured work only (imports excluded)
and its peak RSS (``resource.getrusage(RUSAGE_SELF).ru_maxrss``, which includes the interpreter and
the imported libraries: the ``import RSS`` column is that baseline). CLI runs report the command's
own --json-stats times beside the process wall (interpreter start and imports included). The
1-minute load average before every run is recorded: on this 2-core machine anything else running
inflates the times.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import re
import shutil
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
    env = _clean_env()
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


QUIET = {"wait_s": 0.0, "threshold": 0.15, "budget_s": 0.0}  # from --wait-quiet (main); budget: 20x, in all


def _cpu_snapshot() -> tuple[float, float, float]:
    """(busy CPU seconds of the whole machine, CPU seconds of this process's waited-for children, now)."""
    busy = 0.0
    try:
        with open("/proc/stat") as f:
            v = [int(x) for x in f.readline().split()[1:9]]
        busy = (sum(v) - v[3] - v[4]) / os.sysconf("SC_CLK_TCK")  # all but idle and iowait
    except (OSError, ValueError):
        pass
    import resource
    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    return busy, ru.ru_utime + ru.ru_stime, time.perf_counter()


def _others_cpu(before, after) -> float | None:
    """CPUs' worth of work by processes other than the measured child while it ran (0 = a quiet machine)."""
    wall = after[2] - before[2]
    if wall <= 0 or after[0] == 0:
        return None
    return max(0.0, (after[0] - before[0]) - (after[1] - before[1])) / wall


def _wait_quiet() -> float:
    """Wait (up to --wait-quiet seconds) until the machine is idle (< 15% of its CPUs busy over 1 s)."""
    t0 = time.perf_counter()
    ncpu = os.cpu_count() or 1
    while True:
        a = _cpu_snapshot()
        time.sleep(1.0)
        b = _cpu_snapshot()
        busy = (b[0] - a[0]) / (b[2] - a[2]) / ncpu
        waited = time.perf_counter() - t0
        if busy < QUIET["threshold"] or waited >= min(QUIET["wait_s"], QUIET["budget_s"]):
            QUIET["budget_s"] = max(0.0, QUIET["budget_s"] - waited)
            return waited
        time.sleep(4.0)


def _measured(cmd: list[str], cwd: Path, timeout: float, env: dict) -> tuple[subprocess.CompletedProcess, dict]:
    """Run cmd after waiting for a quiet machine; returns (process, {process_wall_s, others_cpu, waited_s})."""
    waited = _wait_quiet() if QUIET["wait_s"] > 0 else 0.0
    before = _cpu_snapshot()
    proc = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, timeout=timeout, env=env)
    after = _cpu_snapshot()
    return proc, {"process_wall_s": after[2] - before[2], "others_cpu": _others_cpu(before, after),
                  "waited_s": round(waited, 1)}


def run_child(body: str, path: Path, cwd: Path, timeout: float = 600, args: tuple = ()) -> dict:
    """Runs ``body`` (which sets _wall, _import_rss, _extra) in a new interpreter, returns its record.
    The child's argv is ``[-c, path, *args]``."""
    code = CHILD_PRELUDE + textwrap.dedent(body) + CHILD_FOOTER
    env = _clean_env()
    proc, meta = _measured([sys.executable, "-c", code, str(path), *map(str, args)], cwd, timeout, env)
    if proc.returncode != 0:
        raise RuntimeError(f"benchmark child failed ({proc.returncode}):\n{proc.stderr.strip()}")
    record = json.loads(proc.stdout.strip().splitlines()[-1])
    return {**record, "others_cpu": meta["others_cpu"], "waited_s": meta["waited_s"]}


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
    code = ("import json, os, time, numpy, hairusd; from hairusd import _core; from pxr import Usd; "
            "print(json.dumps({'numpy': numpy.__version__, "
            "'usd': '.'.join(map(str, Usd.GetVersion())), 'hairusd': hairusd.__version__, "
            "'hairusd_installed': os.path.dirname(hairusd.__file__), "
            "'core_built': time.strftime('%Y-%m-%d %H:%M:%S', time.localtime(os.path.getmtime(_core.__file__)))}))")
    proc = subprocess.run([sys.executable, "-c", code], cwd=cwd, capture_output=True, text=True, env=_clean_env())
    versions = json.loads(proc.stdout) if proc.returncode == 0 else {}
    git = {}
    try:
        head = subprocess.run(["git", "-C", str(Path(__file__).resolve().parent.parent), "rev-parse", "--short",
                               "HEAD"], capture_output=True, text=True)
        dirty = subprocess.run(["git", "-C", str(Path(__file__).resolve().parent.parent), "status", "--porcelain"],
                               capture_output=True, text=True)
        if head.returncode == 0:
            changed = [line[3:] for line in dirty.stdout.splitlines()
                       if not line[3:].startswith(("tools/", "docs/"))]
            git = {"commit": head.stdout.strip(), "uncommitted_library_paths": changed}
    except OSError:
        pass
    return {"python": platform.python_version(), "platform": platform.platform(), "cpus": os.cpu_count(),
            "load_average": list(os.getloadavg()), **versions, **git,
            **({"snapshot_of": SNAPSHOT["origin"]} if SNAPSHOT["origin"] else {})}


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


# -- shared helpers for render / bake ---------------------------------------------------------------
TOOLS = Path(__file__).resolve().parent
REPO = TOOLS.parent


def _median(values):
    values = [v for v in values if v is not None]
    return statistics.median(values) if values else None


def _medians(runs: list[dict], keys) -> dict:
    """Median of each key over the runs (a key may be 'a.b' for a nested value)."""
    out = {}
    for key in keys:
        vals = []
        for r in runs:
            v = r
            for part in key.split("."):
                v = v.get(part) if isinstance(v, dict) else None
            vals.append(v)
        out[key] = _median(vals)
    return out


def _say(*parts):
    print(*parts, file=sys.stderr, flush=True)


SNAPSHOT = {"path": None, "origin": None}  # see snapshot_hairusd


def _clean_env() -> dict:
    """The children's environment: no PYTHONPATH (never the source tree), or the snapshot's."""
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    if SNAPSHOT["path"]:
        env["PYTHONPATH"] = SNAPSHOT["path"]
    return env


def snapshot_hairusd(work: Path) -> None:
    """Copy the installed hairusd package under ``work`` and import it from there in every child.

    Other sessions reinstall hairusd into the shared site-packages while a long benchmark runs: a child
    started mid-install fails to import, and a run could mix two builds. The snapshot pins one build for
    the whole run (removed at exit)."""
    import atexit
    if SNAPSHOT["path"]:
        return
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    probe = ("import os, hairusd, hairusd.cli, hairusd._core, hairusd.render.frame, hairusd.bake.selfshadow, "
             "hairusd.scene.pipeline; print(os.path.dirname(hairusd.__file__))")
    work.mkdir(parents=True, exist_ok=True)
    dst_root = work / "_hairusd_snapshot" / str(os.getpid())
    for _ in range(12):
        proc = subprocess.run([sys.executable, "-c", probe], cwd=work, env=env, capture_output=True, text=True)
        if proc.returncode == 0:
            src = Path(proc.stdout.strip().splitlines()[-1])
            if dst_root.exists():
                shutil.rmtree(dst_root)
            shutil.copytree(src, dst_root / "hairusd", ignore=shutil.ignore_patterns("__pycache__"))
            check = subprocess.run([sys.executable, "-c", probe], cwd=work, env={**env, "PYTHONPATH": str(dst_root)},
                                   capture_output=True, text=True)
            if check.returncode == 0 and \
                    Path(check.stdout.strip().splitlines()[-1]).resolve() == (dst_root / "hairusd").resolve():
                SNAPSHOT.update(path=str(dst_root), origin=str(src))
                atexit.register(shutil.rmtree, dst_root, True)
                _say(f"benchmarking a snapshot of {src} ({dst_root})")
                return
        time.sleep(10)  # someone is reinstalling it
    raise SystemExit("could not import or snapshot the installed hairusd (is it being reinstalled?)")


def _file_digest(path: Path) -> str:
    import hashlib
    return hashlib.sha1(path.read_bytes()).hexdigest()[:16]


def _stamp(digest: str, path: Path) -> str:
    """What a cached file was made from, and the file as written (size, mtime): a file changed since (a bake
    in place, say) no longer matches."""
    st = path.stat()
    return f"{digest} {st.st_size} {st.st_mtime_ns}"


def ensure_sample_bench(work: Path, name: str, hairs: int) -> Path:
    """``bench_<name>_<hairs>.usdc`` from tools/make_sample_stages.py (N hairs x 16 points, skin, camera,
    lights, hairtypes), cached under ``work/stages`` (a folder of its own: other benchmarks bake their
    ``work/bench_furball_N.usdc`` in place); regenerated when make_sample_stages.py or the file changed.
    Generated in a child process (see ensure_stage for why the parent stays small)."""
    out = work / "stages"
    out.mkdir(parents=True, exist_ok=True)
    path = out / f"bench_{name}_{hairs}.usdc"
    stamp = path.with_name(path.name + ".src")
    digest = _file_digest(TOOLS / "make_sample_stages.py")
    if path.is_file() and stamp.is_file() and stamp.read_text().strip() == _stamp(digest, path):
        return path
    _say(f"generating {path.name} ({hairs} hairs x 16 points) ...")
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, str(TOOLS / "make_sample_stages.py"), "--out", str(out), "--only", name,
                           "--hairs", str(hairs), "-q"], cwd=out, env=_clean_env(), capture_output=True, text=True)
    if proc.returncode != 0 or not path.is_file():
        raise SystemExit(f"stage generation failed:\n{proc.stderr.strip()}")
    stamp.write_text(_stamp(digest, path) + "\n")
    _say(f"  written in {time.perf_counter() - t0:.1f} s ({path.stat().st_size / 2**20:.0f} MiB)")
    return path


THIN_STAGE = """
import sys
import numpy as np
import hairusd
from pxr import Usd, UsdGeom, Vt
src, dst, factor = sys.argv[1], sys.argv[2], float(sys.argv[3])
stage = Usd.Stage.Open(src)
for prim in stage.Traverse():
    if prim.IsA(UsdGeom.BasisCurves):
        attr = UsdGeom.BasisCurves(prim).GetWidthsAttr()
        attr.Set(Vt.FloatArray.FromNumpy(np.asarray(attr.Get(), np.float32) * np.float32(factor)))
stage.GetRootLayer().Export(dst)
"""


def ensure_thin_furball(work: Path, hairs: int, width_scale: float) -> Path:
    """The furball benchmark stage with every width scaled: many thin hairs carry the material of fewer
    thick ones, so that the hair material is a fine-grained medium at the reference's resolution."""
    src = ensure_sample_bench(work, "furball", hairs)
    path = src.with_name(f"bench_furball_{hairs}_w{width_scale:g}.usdc")
    stamp = path.with_name(path.name + ".src")
    digest = _file_digest(src.with_name(src.name + ".src"))
    if path.is_file() and stamp.is_file() and stamp.read_text().strip() == _stamp(digest, path):
        return path
    _say(f"writing {path.name} (widths x {width_scale:g}) ...")
    tmp = path.with_name(f".{path.stem}.tmp{os.getpid()}.usdc")
    proc = subprocess.run([sys.executable, "-c", THIN_STAGE, str(src), str(tmp), str(width_scale)], cwd=work,
                          env=_clean_env(), capture_output=True, text=True)
    if proc.returncode != 0:
        raise SystemExit(f"thin stage failed:\n{proc.stderr.strip()}")
    os.replace(tmp, path)
    stamp.write_text(_stamp(digest, path) + "\n")
    return path


def run_cli(argv: list[str], cwd: Path, timeout: float = 900) -> tuple[float, dict]:
    """``hairusd ARGV --json-stats FILE`` in a fresh interpreter: (process wall seconds, the json stats)."""
    stats_path = cwd / f".bench_stats_{os.getpid()}.json"
    if stats_path.exists():
        stats_path.unlink()
    proc, meta = _measured([sys.executable, "-m", "hairusd.cli", *argv, "--json-stats", str(stats_path)], cwd,
                           timeout, _clean_env())
    wall = meta["process_wall_s"]
    if proc.returncode != 0:
        raise RuntimeError(f"hairusd {' '.join(argv)} failed ({proc.returncode}):\n{proc.stderr.strip()}")
    stats = json.loads(stats_path.read_text())
    stats_path.unlink()
    stats["others_cpu"], stats["waited_s"] = meta["others_cpu"], meta["waited_s"]
    return wall, stats


def _fmt(v, spec=".2f", none="–"):
    return none if v is None else format(v, spec)


def _si(v: float) -> str:
    for unit, scale in (("G", 1e9), ("M", 1e6), ("k", 1e3)):
        if abs(v) >= scale:
            return f"{v / scale:.3g}{unit}"
    return f"{v:.3g}"


def _hairs_label(n: int) -> str:
    return f"{n // 1_000_000}M" if n % 1_000_000 == 0 else f"{n // 1000}k" if n % 1000 == 0 else str(n)


# -- render ---------------------------------------------------------------------------------------
RENDER_PHASES = ("read", "tessellate", "meshes", "raster", "write", "total")

RENDER_API = """
import numpy as np
import hairusd
from hairusd.errors import Diagnostics
from hairusd.render.delegate import RenderOptions
from hairusd.render.frame import render_scene
from hairusd.render.view import resolve_view
from hairusd.scene.pipeline import build_scene
cfg = json.loads(sys.argv[2])
_import_rss = _rss_mb()
diag = Diagnostics(echo=False)
t0 = time.perf_counter()
scene = build_scene(sys.argv[1], diagnostics=diag)
scene.hair_prims()
view = resolve_view(scene.cameras(), scene.render_settings(), diag, None, None, tuple(cfg["resolution"]))
t1 = time.perf_counter()
result = render_scene(scene, view, RenderOptions(**cfg["options"]))
_wall = time.perf_counter() - t1
rgba = np.asarray(result.rgba, np.float32)
_extra = {"read_s": t1 - t0, "times": result.stats["times"], "segments": result.stats["segments"],
          "fragments": result.stats["fragments"], "composited": result.stats["composited"],
          "max_depth_complexity": result.stats["max_depth_complexity"],
          "hairs_rendered": result.stats["hairs_rendered"], "finite": bool(np.isfinite(rgba).all()),
          "mean_rgba": float(rgba.mean())}
if cfg.get("save"):
    np.save(cfg["save"], rgba)
if cfg.get("compare"):
    ref = np.load(cfg["compare"])
    diff = np.abs(rgba.astype(np.float64) - ref)
    _extra.update(mae_rgba=float(diff.mean()), max_abs_rgba=float(diff.max()),
                  pixels_differing=float((diff.max(axis=2) > 1e-3).mean()))
"""

# (c): what each optimisation buys against a plain path, same stage, same run
RENDER_VARIANTS = {
    "default (adaptive, binning, early termination)": {},
    "fixed tessellation (8 per span)": {"adaptive": False, "fixed_subdivisions": 8},
    "no binning": {"binning": False},
    "no early termination": {"early_termination": False},
    "plain (all three off)": {"adaptive": False, "fixed_subdivisions": 8, "binning": False,
                              "early_termination": False},
}


def _render_case(work: Path, stage: Path, hairs: int, res: tuple[int, int], repeat: int) -> dict:
    out_dir = work / "render_out"
    out_dir.mkdir(exist_ok=True)
    runs = []
    for i in range(repeat):
        wall, st = run_cli(["render", str(stage), "-o", str(out_dir / f"furball_{hairs}_{res[0]}x{res[1]}.exr"),
                            "--resolution", str(res[0]), str(res[1])], work)
        runs.append({"process_wall_s": wall, "time_s": st["time_s"], "segments": st["segments"],
                     "fragments": st["fragments"], "fragments_composited": st.get("fragments_composited"),
                     "max_depth_complexity": st.get("max_depth_complexity"), "hairs_rendered": st["hairs_rendered"],
                     **{k: st.get(k) for k in ("hairs_total", "hairs_clipped", "hairs_culled", "hairs_lod_dropped")},
                     "peak_rss_mb": st["peak_rss_mb"], "others_cpu": st["others_cpu"]})
        _say(f"  render {_hairs_label(hairs)} hairs {res[0]}x{res[1]}: run {i + 1}/{repeat}: "
             f"{st['time_s']['total']:.2f} s in the CLI ({wall:.2f} s process), {st['fragments']} fragments")
    med = _medians(runs, ["process_wall_s", *(f"time_s.{p}" for p in RENDER_PHASES), "peak_rss_mb", "others_cpu"])
    first = runs[0]
    raster = med["time_s.raster"]
    return {"hairs": hairs, "resolution": list(res), "stage": str(stage), "median": med,
            "segments": first["segments"], "fragments": first["fragments"],
            "fragments_composited": first["fragments_composited"],
            "max_depth_complexity": first["max_depth_complexity"], "hairs_rendered": first["hairs_rendered"],
            "fragments_per_s_raster": first["fragments"] / raster if raster else None,
            "fragments_per_s_total": first["fragments"] / med["time_s.total"] if med["time_s.total"] else None,
            "runs": runs}


def _render_variants(work: Path, stage: Path, res, repeat: int, variants: dict, label: str) -> dict:
    ref = work / f".render_default_{os.getpid()}.npy"
    names = list(variants)
    runs: dict[str, list] = {n: [] for n in names}
    try:
        for i in range(repeat):  # interleaved: every variant once per round
            for name in names:
                cfg = {"resolution": list(res), "options": variants[name]}
                if name == names[0] and i == 0:
                    cfg["save"] = str(ref)
                else:
                    cfg["compare"] = str(ref)
                r = run_child(RENDER_API, stage, work, timeout=900, args=(json.dumps(cfg),))
                runs[name].append(r)
                _say(f"  {label} {name}: run {i + 1}/{repeat}: {r['wall_s']:.3f} s "
                     f"(tessellate {r['times']['tessellate']:.3f}, raster {r['times']['raster']:.3f})")
    finally:
        if ref.exists():
            ref.unlink()
    out = {}
    base = None
    for name in names:
        rs = runs[name]
        med = _medians(rs, ["wall_s", "times.tessellate", "times.raster", "peak_rss_mb", "others_cpu"])
        compared = [r for r in rs if "mae_rgba" in r]
        rec = {"options": variants[name], "median": med, "segments": rs[0]["segments"],
               "fragments": rs[0]["fragments"], "composited": rs[0]["composited"],
               "max_depth_complexity": rs[0]["max_depth_complexity"], "finite": all(r["finite"] for r in rs),
               "mae_rgba": max((r["mae_rgba"] for r in compared), default=None),
               "max_abs_rgba": max((r["max_abs_rgba"] for r in compared), default=None),
               "pixels_differing": max((r["pixels_differing"] for r in compared), default=None),
               "mean_rgba": rs[0]["mean_rgba"], "runs": rs}
        if base is None:
            base = med["wall_s"]
        rec["slowdown_vs_default"] = med["wall_s"] / base if base else None
        out[name] = rec
    return {"stage": str(stage), "hairs": None, "resolution": list(res), "variants": out}


@benchmark("render", help="render the furball benchmark stage: 1M hairs end to end, scaling, optimisations")
def bench_render(args) -> dict:
    work = Path(args.work).resolve()
    work.mkdir(parents=True, exist_ok=True)
    t_start = time.perf_counter()
    hair_counts = [10_000, 100_000, 1_000_000]
    resolutions = [(640, 480), (1920, 1080), (3840, 2160)]
    stages = {n: ensure_sample_bench(work, "furball", n) for n in sorted({*hair_counts, 100_000, args.opt_hairs})}
    cases = []
    for n in hair_counts:  # (a) + (b) hairs at 1920x1080
        cases.append(_render_case(work, stages[n], n, (1920, 1080), args.repeat))
    for res in resolutions:  # (b) resolutions at 100k
        if res != (1920, 1080):
            cases.append(_render_case(work, stages[100_000], 100_000, res, args.repeat))
    opt = _render_variants(work, stages[args.opt_hairs], tuple(args.opt_resolution), args.repeat, RENDER_VARIANTS,
                           f"{_hairs_label(args.opt_hairs)}@{args.opt_resolution[0]}x{args.opt_resolution[1]}")
    opt["hairs"] = args.opt_hairs
    at_scale = None
    if not args.quick:  # early termination where depth complexity is realistic (the plain path is not affordable)
        names = ["default (adaptive, binning, early termination)", "no early termination"]
        at_scale = _render_variants(work, stages[1_000_000], (1920, 1080), args.repeat,
                                    {n: RENDER_VARIANTS[n] for n in names}, "1M@1920x1080")
        at_scale["hairs"] = 1_000_000
    record = {"benchmark": "render", "repeat": args.repeat, "quick": bool(args.quick), "cases": cases,
              "optimisations": opt, "optimisations_at_scale": at_scale, "machine": machine(work),
              "elapsed_s": time.perf_counter() - t_start}
    print("\n" + render_markdown(record))
    return record


def bench_render_args(p):
    p.add_argument("--quick", action="store_true", help="one repetition, no 1M early-termination comparison")
    p.add_argument("--opt-hairs", type=int, default=20_000, help="hairs for the optimisation table (default 20000)")
    p.add_argument("--opt-resolution", type=int, nargs=2, default=[640, 480], metavar=("W", "H"))


bench_render.add_arguments = bench_render_args


def _case(record, hairs, res):
    for c in record["cases"]:
        if c["hairs"] == hairs and tuple(c["resolution"]) == tuple(res):
            return c
    return None


def render_markdown(record: dict, plots: dict | None = None) -> str:
    lines = []
    rep = record["repeat"]
    a = _case(record, 1_000_000, (1920, 1080))
    if a:
        m = a["median"]
        seen = {p for r in a["runs"] for p in r["time_s"]}
        phases = [p for p in RENDER_PHASES[:1] if p in seen] + sorted(p for p in seen if p.startswith("filter")) + \
            [p for p in RENDER_PHASES[1:] if p in seen] + sorted(seen - set(RENDER_PHASES) -
                                                              {p for p in seen if p.startswith("filter")})
        pm = _medians(a["runs"], [f"time_s.{p}" for p in phases])
        lines += [f"### (a) 1M hairs x 16 points at 1920x1080, end to end (`hairusd render`, median of {rep} "
                  "fresh processes)", "",
                  "| phase | median (s) |", "|---|---:|"]
        for p in phases:
            lines.append(f"| {p} | {_fmt(pm.get('time_s.' + p), '.3f')} |")
        lines += [f"| process wall (interpreter start + imports + the above) | {_fmt(m['process_wall_s'], '.3f')} |",
                  "", f"segments {_si(a['segments'])}, fragments {_si(a['fragments'])} "
                  f"(composited {_si(a['fragments_composited'] or 0)}, max depth complexity "
                  f"{a['max_depth_complexity']}), **{_si(a['fragments_per_s_raster'])} fragments/s** in the raster "
                  f"phase ({_si(a['fragments_per_s_total'])}/s end to end), peak RSS "
                  f"{_fmt(m['peak_rss_mb'], '.0f')} MB; hairs rendered {_si(a['hairs_rendered'])} of "
                  f"{_si(a['hairs'])} (the CLI's scene filters: clip, cull, LOD).", ""]
    lines += [f"### (b) scaling (furball benchmark stages, `hairusd render`, median of {rep})", "",
              "| hairs | rendered | resolution | total (s) | min (s) | read | tessellate | raster | write "
              "| process wall (s) "
              "| segments | fragments | composited | max depth | fragments/s (raster) | peak RSS (MB) "
              "| others (CPUs) |",
              "|---:|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for c in sorted(record["cases"], key=lambda c: (c["hairs"], c["resolution"][0])):
        m = c["median"]
        lines.append(f"| {_hairs_label(c['hairs'])} | {_si(c['hairs_rendered'])} "
                     f"| {c['resolution'][0]}x{c['resolution'][1]} "
                     f"| {_fmt(m['time_s.total'], '.3f')} "
                     f"| {_fmt(min(r['time_s']['total'] for r in c['runs']), '.3f')} | {_fmt(m['time_s.read'], '.3f')} "
                     f"| {_fmt(m['time_s.tessellate'], '.3f')} | {_fmt(m['time_s.raster'], '.3f')} "
                     f"| {_fmt(m['time_s.write'], '.3f')} | {_fmt(m['process_wall_s'], '.2f')} | {_si(c['segments'])} "
                     f"| {_si(c['fragments'])} | {_si(c['fragments_composited'] or 0)} | {c['max_depth_complexity']} "
                     f"| {_si(c['fragments_per_s_raster'] or 0)} | {_fmt(m['peak_rss_mb'], '.0f')} "
                     f"| {_fmt(m.get('others_cpu'), '.2f')} |")
    if plots and plots.get("render_scaling"):
        lines += ["", f"![render scaling]({plots['render_scaling']})"]
    lines.append("")
    for key, title in (("optimisations", "(c) what each optimisation buys"),
                       ("optimisations_at_scale", "(c') early termination at realistic depth complexity")):
        o = record.get(key)
        if not o:
            continue
        res = o["resolution"]
        lines += [f"### {title}: {_hairs_label(o['hairs'])} hairs at {res[0]}x{res[1]} (Python API "
                  f"`render_scene` with `RenderOptions`, median of {rep} fresh processes, interleaved)", "",
                  "| variant | render (s) | x default | tessellate (s) | raster (s) | segments | fragments "
                  "| composited | MAE RGBA vs default | max abs diff | pixels differing (>1e-3) | others (CPUs) |",
                  "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
        for name, v in o["variants"].items():
            m = v["median"]
            lines.append(f"| {name} | {_fmt(m['wall_s'], '.3f')} | {_fmt(v['slowdown_vs_default'], '.2f')} "
                         f"| {_fmt(m['times.tessellate'], '.3f')} | {_fmt(m['times.raster'], '.3f')} "
                         f"| {_si(v['segments'])} | {_si(v['fragments'])} | {_si(v['composited'])} "
                         f"| {_fmt(v['mae_rgba'], '.2e')} | {_fmt(v['max_abs_rgba'], '.2e')} "
                         f"| {_fmt(v['pixels_differing'] and 100 * v['pixels_differing'], '.2f')}% "
                         f"| {_fmt(m.get('others_cpu'), '.2f')} |")
        first = next(iter(o["variants"].values()))
        lines += ["", f"Mean RGBA of the default image: {first['mean_rgba']:.4f} (premultiplied linear); the default "
                  "row's MAE compares its later repetitions with its first (determinism). `render_scene` draws "
                  "every hair: the CLI's scene filters (clip, cull, LOD) are not applied on this path.", ""]
    return "\n".join(lines)


# -- bake -----------------------------------------------------------------------------------------
# The brute-force reference (runs in its own process: python tools/bench.py _bake_reference ...).
#
# Hair material: every curve sampled along its actual cubic (``_core.evaluate``, the renderer's curve
# evaluation) at steps of at most half a reference voxel, each sample carrying width x arc length (what
# ``point_weights`` gives a control point), deposited trilinearly into a grid REF_RES voxels on the
# longest axis and smoothed by a [1 2 1]/4 binomial per axis; extinction sigma = pi/4 * area / volume,
# as in the kernel. From each sampled control point, rays along REF_DIRS directions are marched at half a
# voxel per step to the hair's hull (an ellipsoid around all hair) or the grid's edge; a ray that meets
# the skin (the stage's ellipsoid mesh, intersected analytically) does not escape. Reference normal:
# the argmin direction; reference depth: that least optical depth. For the light directions the
# march ignores the skin (hair-only optical depth) and the skin hit is recorded beside it.
REF_VERSION = 2
REF_RES = 512
REF_DIRS = 1024
REF_LIGHTS = {"key light": None, "top (+Y)": (0.0, 1.0, 0.0), "side (+X)": (1.0, 0.0, 0.0),
              "front (+Z)": (0.0, 0.0, 1.0), "below (-Y)": (0.0, -1.0, 0.0)}
_REF_SIGMA = None  # the extinction grid, shared with forked march workers


def _fib_sphere(n: int):
    import numpy as np
    i = np.arange(n) + 0.5
    z = 1.0 - 2.0 * i / n
    phi = i * np.pi * (3.0 - np.sqrt(5.0))
    r = np.sqrt(np.maximum(0.0, 1.0 - z * z))
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=1)


def _ellipsoid_hits(o, d, centre, radii, k=1.0):
    """Roots t1 <= t2 of |(o + t d - centre) / radii| = k; NaN where the ray misses."""
    import numpy as np
    q0 = (o - centre) / radii
    qd = d / radii
    a = np.einsum("ij,ij->i", qd, qd)
    b = 2.0 * np.einsum("ij,ij->i", q0, qd)
    c = np.einsum("ij,ij->i", q0, q0) - k * k
    disc = b * b - 4.0 * a * c
    sq = np.sqrt(np.where(disc >= 0, disc, np.nan))
    return (-b - sq) / (2.0 * a), (-b + sq) / (2.0 * a)


def _skin_blocks(o, d, skin, eps):
    """Whether each ray leaves through the skin ellipsoid (a hit at t > eps)."""
    import numpy as np
    if skin is None:
        return np.zeros(len(o), bool)
    t1, t2 = _ellipsoid_hits(o, d, skin[0], skin[1])
    with np.errstate(invalid="ignore"):
        return (t1 > eps) | (t2 > eps)


def _march_worker(job):
    """Optical depth along rays (already in voxel units, sorted by length, longest first)."""
    import numpy as np
    pos, step, nsteps, dims = job
    nx, ny, _ = dims
    sigma = _REF_SIGMA
    tau = np.zeros(len(pos), np.float32)
    px, py, pz = (np.ascontiguousarray(pos[:, k]) for k in range(3))
    sx, sy, sz = (np.ascontiguousarray(step[:, k]) for k in range(3))
    neg = -nsteps
    ix = np.empty(len(pos), np.int64)
    iy = np.empty(len(pos), np.int64)
    for j in range(int(nsteps.max()) if len(nsteps) else 0):
        n = int(np.searchsorted(neg, -j, side="left"))  # rays with nsteps > j: a prefix
        ixn, iyn = ix[:n], iy[:n]
        np.multiply(pz[:n].astype(np.int64), ny, out=iyn)
        iyn += py[:n].astype(np.int64)
        np.multiply(iyn, nx, out=ixn)
        ixn += px[:n].astype(np.int64)
        tau[:n] += sigma[ixn]
        px[:n] += sx[:n]
        py[:n] += sy[:n]
        pz[:n] += sz[:n]
    return tau


def _march(o, d, t_end, origin, h, dims, ds):
    """Midpoint sums of the (nearest-voxel) extinction at steps ds from o along d for t in [0, t_end]."""
    import multiprocessing as mp

    import numpy as np
    nsteps = np.maximum(np.floor(t_end / ds), 0).astype(np.int64)
    order = np.argsort(-nsteps, kind="stable")
    pos = (((o - origin) / h) + d * (0.5 * ds / h))[order].astype(np.float32)
    step = (d * (ds / h))[order].astype(np.float32)
    ns = nsteps[order]
    jobs = [(pos[k::2], step[k::2], ns[k::2], dims) for k in range(2)]
    with mp.get_context("fork").Pool(2) as pool:
        parts = pool.map(_march_worker, jobs)
    tau = np.empty(len(o), np.float32)
    sorted_tau = np.empty(len(o), np.float32)
    sorted_tau[0::2], sorted_tau[1::2] = parts
    tau[order] = sorted_tau * np.float32(ds)
    return tau


def build_bake_reference(stage: str, out: str, samples: int, res: int = REF_RES, n_dirs: int = REF_DIRS,
                         seed: int = 7) -> dict:
    import numpy as np

    import hairusd  # noqa: F401
    from hairusd import _core
    from hairusd.errors import Diagnostics
    from hairusd.scene.pipeline import build_scene
    global _REF_SIGMA
    t0 = time.perf_counter()
    scene = build_scene(stage, diagnostics=Diagnostics(echo=False))
    hair = [h for h in scene.hair_prims() if h.instance is None and h.prototype_key == h.path]
    world_pts = []
    for h in hair:
        A = h.to_world
        world_pts.append((h.points.astype(np.float64) @ A[:3, :3] + A[3, :3]) if not np.array_equal(A, np.eye(4))
                         else h.points.astype(np.float64))
    ctrl = np.concatenate(world_pts)
    finite = np.isfinite(ctrl).all(axis=1)
    lo0, hi0 = ctrl[finite].min(axis=0), ctrl[finite].max(axis=0)
    h0 = float((hi0 - lo0).max()) / res
    # 1. the hair material along the actual curves
    sp, sm = [], []
    for h, wp in zip(hair, world_pts):
        ty, bs, wr = h.codes
        counts = h.counts.astype(np.int64)
        segs = _core.segment_counts(h.counts, ty, bs, wr).astype(np.int64)
        starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
        d = np.linalg.norm(np.diff(wp, axis=0), axis=1)
        d[(starts[1:] - 1)[starts[1:] - 1 < len(d)]] = 0.0  # no segment between two curves
        d = np.where(np.isfinite(d), d, 0.0)
        cmax = np.maximum.reduceat(np.concatenate([d, [0.0]]), np.minimum(starts, len(d)))
        m = np.clip(np.ceil(1.5 * cmax / h0), 1, 256).astype(np.int64)  # samples per span
        scale = abs(np.linalg.det(h.to_world[:3, :3])) ** (1.0 / 3.0)
        n_curves = len(counts)
        for c0 in range(0, n_curves, 20000):
            c1 = min(n_curves, c0 + 20000)
            per = segs[c0:c1] * m[c0:c1]
            total = int(per.sum())
            if total == 0:
                continue
            curve = np.repeat(np.arange(c0, c1, dtype=np.int32), per)
            local = np.arange(total) - np.repeat(np.cumsum(per) - per, per)
            mm = np.repeat(m[c0:c1], per)
            u = ((local + 0.5) / mm).astype(np.float32)
            P, dP = _core.evaluate(h.points, 3, h.counts, ty, bs, wr, curve, u, True)
            P = np.asarray(P, np.float64).reshape(-1, 3)
            dP = np.asarray(dP, np.float64).reshape(-1, 3)
            if not np.array_equal(h.to_world, np.eye(4)):
                P = P @ h.to_world[:3, :3] + h.to_world[3, :3]
                dP = dP @ h.to_world[:3, :3]
            if h.widths is not None:
                W, _ = _core.evaluate(np.ascontiguousarray(h.widths.values.reshape(-1), np.float32),
                                      h.widths.interp_code, h.counts, ty, bs, wr, curve, u)
                W = np.maximum(np.asarray(W, np.float64).reshape(-1), 0.0) * scale
            else:
                raise SystemExit("reference: hair without widths is not supported")
            mat = W * np.linalg.norm(dP, axis=1) / mm
            ok = np.isfinite(P).all(axis=1) & np.isfinite(mat)
            sp.append(P[ok].astype(np.float32))
            sm.append(mat[ok].astype(np.float32))
    P = np.concatenate(sp)
    mat = np.concatenate(sm).astype(np.float64)
    material_points = float(mat.sum())
    # 2. the grid: trilinear deposit, binomial smoothing, extinction
    lo = np.minimum(lo0, P.min(axis=0))
    hi = np.maximum(hi0, P.max(axis=0))
    h_ref = float((hi - lo).max()) / res
    pad = 4
    origin = lo - pad * h_ref
    dims = (np.ceil((hi - lo) / h_ref).astype(int) + 2 * pad)
    nx, ny, nz = (int(v) for v in dims)
    nvox = nx * ny * nz
    grid = np.zeros(nvox, np.float64)
    chunk = 4_000_000
    for s0 in range(0, len(P), chunk):
        g = (P[s0:s0 + chunk].astype(np.float64) - origin) / h_ref - 0.5
        i0 = np.floor(g).astype(np.int64)
        f = g - i0
        wm = mat[s0:s0 + chunk]
        idx, wts = [], []
        for cx in (0, 1):
            for cy in (0, 1):
                for cz in (0, 1):
                    wts.append(wm * (f[:, 0] if cx else 1 - f[:, 0]) * (f[:, 1] if cy else 1 - f[:, 1])
                               * (f[:, 2] if cz else 1 - f[:, 2]))
                    idx.append(((i0[:, 2] + cz) * ny + (i0[:, 1] + cy)) * nx + (i0[:, 0] + cx))
        grid += np.bincount(np.concatenate(idx), weights=np.concatenate(wts), minlength=nvox)
        del idx, wts
    del P
    g3 = grid.reshape(nz, ny, nx).astype(np.float32)
    del grid
    for axis in range(3):
        a = g3
        smooth = a * np.float32(0.5)
        sl = [slice(None)] * 3
        sl2 = [slice(None)] * 3
        sl[axis], sl2[axis] = slice(1, None), slice(None, -1)
        smooth[tuple(sl)] += np.float32(0.25) * a[tuple(sl2)]
        smooth[tuple(sl2)] += np.float32(0.25) * a[tuple(sl)]
        g3 = smooth
        del a
    g3 *= np.float32(np.pi / 4.0 / h_ref ** 3)
    _REF_SIGMA = g3.reshape(-1)
    t_grid = time.perf_counter() - t0
    # 3. the skin: an ellipsoid (the furball's), checked against the mesh vertices
    meshes = scene.meshes()
    skin = None
    if meshes:
        mp_ = np.concatenate([m.points.astype(np.float64) @ m.to_world[:3, :3] + m.to_world[3, :3] for m in meshes])
        c = 0.5 * (mp_.min(axis=0) + mp_.max(axis=0))
        r = 0.5 * (mp_.max(axis=0) - mp_.min(axis=0))
        q = np.linalg.norm((mp_ - c) / r, axis=1)
        if np.abs(q - 1.0).max() > 2e-3:
            raise SystemExit("reference: the stage's skin is not one ellipsoid (use a furball benchmark stage)")
        skin = (c, r)
    # the hull every ray ends on: an ellipsoid around all hair (skin-shaped where there is skin)
    hc, hr = (skin if skin is not None else (0.5 * (lo + hi), 0.5 * (hi - lo) + h_ref))
    kq = np.linalg.norm((ctrl[finite] - hc) / hr, axis=1).max()
    k_hull = float(kq + (pad + 2) * h_ref / hr.min())
    box_lo = origin + 1.01 * h_ref
    box_hi = origin + (dims - 1.01) * h_ref

    def t_end_of(o, d):
        with np.errstate(divide="ignore", invalid="ignore"):
            inv = 1.0 / np.where(d == 0, 1e-30, d)
            ta, tb = (box_lo - o) * inv, (box_hi - o) * inv
            t_box = np.maximum(ta, tb).min(axis=1)  # the ray starts inside the box
            _, t2 = _ellipsoid_hits(o, d, hc, hr, k_hull)
        return np.maximum(0.0, np.fmin(t_box, np.where(np.isfinite(t2), t2, np.inf)))

    # 4. the sampled control points and their rays
    rng = np.random.default_rng(seed)
    cand = np.flatnonzero(finite)
    pick = np.sort(rng.choice(cand, size=min(samples, len(cand)), replace=False))
    X = ctrl[pick]
    S = len(X)
    dirs = _fib_sphere(n_dirs)
    o = np.repeat(X, n_dirs, axis=0)
    d = np.tile(dirs, (S, 1))
    eps = 1e-4 * float(skin[1].mean()) if skin is not None else 0.0
    blocked = _skin_blocks(o, d, skin, eps)
    free = ~blocked
    ds = 0.5 * h_ref
    t1 = time.perf_counter()
    tau = np.full(S * n_dirs, np.inf, np.float32)
    tau[free] = _march(o[free], d[free], t_end_of(o[free], d[free]), origin, h_ref, (nx, ny, nz), ds)
    tau = tau.reshape(S, n_dirs)
    # light directions (towards the light): hair-only optical depth, skin hit beside it
    light_dirs = []
    key = next((li for li in scene.lights() if li.kind == "distant"), None)
    names = []
    for name, v in REF_LIGHTS.items():
        if v is None:
            if key is None:
                continue
            v = key.to_world[2, :3] / np.linalg.norm(key.to_world[2, :3])
        names.append(name)
        light_dirs.append(np.asarray(v, np.float64) / np.linalg.norm(v))
    light_dirs = np.array(light_dirs)
    L = len(light_dirs)
    lo_ = np.repeat(X, L, axis=0)
    ld = np.tile(light_dirs, (S, 1))
    light_tau = _march(lo_, ld, t_end_of(lo_, ld), origin, h_ref, (nx, ny, nz), ds).reshape(S, L)
    light_blocked = _skin_blocks(lo_, ld, skin, eps).reshape(S, L)
    t_march = time.perf_counter() - t1
    info = {"version": REF_VERSION, "stage": str(stage), "resolution": res, "grid": [nx, ny, nz],
            "voxel_size": h_ref, "step": ds, "directions": n_dirs, "samples": S, "rays": int(free.sum()) + S * L,
            "curve_samples": int(sum(len(a) for a in sm)), "material_area": material_points,
            "skin": None if skin is None else {"centre": skin[0].tolist(), "radii": skin[1].tolist()},
            "hull_k": k_hull, "grid_s": t_grid, "march_s": t_march, "total_s": time.perf_counter() - t0,
            "lights": names}
    tmp = out + f".tmp{os.getpid()}.npz"
    np.savez_compressed(tmp, sample_index=pick.astype(np.int64), sample_pos=X, dirs=dirs, tau=tau,
                        light_dirs=light_dirs, light_tau=light_tau, light_blocked=light_blocked,
                        skin_centre=np.zeros(3) if skin is None else skin[0],
                        skin_radii=np.zeros(3) if skin is None else skin[1], has_skin=skin is not None,
                        info=json.dumps(info))
    Path(out + ".json").write_text(json.dumps(info, indent=1) + "\n")
    os.replace(tmp, out)
    return info


def ensure_bake_reference(work: Path, stage: Path, samples: int, res: int = REF_RES) -> tuple[Path, dict]:
    digest = _file_digest(stage)[:8]
    path = work / f"bakeref_{stage.stem}_{samples}_r{res}_d{REF_DIRS}_v{REF_VERSION}_{digest}.npz"
    if not path.is_file() or not Path(str(path) + ".json").is_file():
        _say(f"building the brute-force reference {path.name} (once; cached) ...")
        proc = subprocess.run([sys.executable, str(Path(__file__).resolve()), "_bake_reference", str(stage), str(path),
                               str(samples), str(res)], cwd=work, env=_clean_env(), capture_output=True, text=True)
        if proc.returncode != 0:
            raise SystemExit(f"reference failed:\n{proc.stderr.strip()}")
    info = json.loads(Path(str(path) + ".json").read_text())
    _say(f"  reference: {info['samples']} control points x {info['directions']} directions, grid "
         f"{'x'.join(map(str, info['grid']))}, built in {info['total_s']:.1f} s")
    return path, info


CONE_REL, CONE_ABS = 0.05, 0.005  # the escape cone: directions within 5% (+0.005) of the least optical depth


def _cone_centroid(tau, dirs):
    """Per row of tau (S, D; inf = blocked): the normalised mean of the directions whose optical depth is
    within CONE_REL (+ CONE_ABS) of the least -- a well-conditioned escape normal where the minimum is
    flat (in a slab tau grows as 1/cos: 5% at 18 degrees, so the bare argmin wanders on noise)."""
    import numpy as np
    t_min = np.min(np.where(np.isfinite(tau), tau, np.inf), axis=1, keepdims=True)
    w = (tau <= t_min * (1 + CONE_REL) + CONE_ABS).astype(np.float64)
    n = w @ dirs
    norm = np.linalg.norm(n, axis=1, keepdims=True)
    best = dirs[np.argmin(np.where(np.isfinite(tau), tau, np.inf), axis=1)]
    return np.where(norm > 1e-6, n / np.maximum(norm, 1e-12), best)


def reference_floor(fine_path: str, coarse_path: str) -> dict:
    """How much two references of the same points (e.g. 512 and 256 voxels) disagree: the floor under which
    the bake's errors cannot be told apart from the reference's own."""
    import numpy as np
    a, b = np.load(fine_path), np.load(coarse_path)
    if not np.array_equal(a["sample_index"], b["sample_index"]):
        raise ValueError("reference_floor: the references sample different points")
    ta, tb, d = a["tau"].astype(np.float64), b["tau"].astype(np.float64), a["dirs"]
    ok = np.isfinite(ta).any(1) & np.isfinite(tb).any(1)
    ia = np.argmin(np.where(np.isfinite(ta), ta, np.inf), 1)
    ib = np.argmin(np.where(np.isfinite(tb), tb, np.inf), 1)
    ang = np.degrees(np.arccos(np.clip((d[ia] * d[ib]).sum(1), -1, 1)))[ok]
    ca, cb = _cone_centroid(ta, d), _cone_centroid(tb, d)
    ang_c = np.degrees(np.arccos(np.clip((ca * cb).sum(1), -1, 1)))[ok]
    r = np.arange(len(ia))
    ma, mb = ta[r, ia], tb[r, ib]
    regret = (ta[r, ib] / np.maximum(ma, 1e-12) - 1)[ok & np.isfinite(ta[r, ib])]
    rel = (np.abs(mb - ma) / np.maximum(ma, 1e-12))[ok]
    fin = np.isfinite(ta) & np.isfinite(tb)
    per_dir = np.abs(ta[fin] - tb[fin]) / np.maximum(ta[fin], 1e-12)
    return {"normal_deg_median": float(np.median(ang)), "normal_deg_p90": float(np.percentile(ang, 90)),
            "normal_cone_deg_median": float(np.median(ang_c)), "normal_cone_deg_p90": float(np.percentile(ang_c, 90)),
            "regret_median": float(np.median(regret)), "depth_rel_median": float(np.median(rel)),
            "depth_rel_p90": float(np.percentile(rel, 90)), "depth_bias_median": float(np.median((mb - ma)[ok])),
            "per_direction_rel_median": float(np.median(per_dir))}


REF_FLOOR = """
sys.path.insert(0, sys.argv[2])
import bench
_import_rss = _rss_mb()
t0 = time.perf_counter()
_extra = bench.reference_floor(sys.argv[1], sys.argv[3])
_wall = time.perf_counter() - t0
"""


def _transmittance_stats(T_m, T_h, T_s) -> dict:
    """Model T_m against the hair-only truth T_h and the truth with skin T_s (0 where skin blocks)."""
    import numpy as np

    def corr(x, y):
        return float(np.corrcoef(x, y)[0, 1]) if x.std() > 0 and y.std() > 0 else None
    return {"corr_hair": corr(T_m, T_h), "mae_hair": float(np.abs(T_m - T_h).mean()),
            "corr_skin": corr(T_m, T_s), "mae_skin": float(np.abs(T_m - T_s).mean()),
            "mae_unshadowed_hair": float(np.abs(1.0 - T_h).mean()),
            "mae_unshadowed_skin": float(np.abs(1.0 - T_s).mean()),
            "mean_ref_hair": float(T_h.mean()), "mean_model": float(T_m.mean())}


def bake_accuracy(result, ref_path: str) -> dict:
    """The bake (a BakeResult) against the reference: normals, depths, sphere-model transmittance."""
    import numpy as np
    ref = np.load(ref_path)
    normals = []
    for p in result.prims:
        A = p.hair.to_world[:3, :3]
        n = p.normal.astype(np.float64)
        if not np.array_equal(A, np.eye(3)):
            n = n @ A
        normals.append(n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-30))
    normals = np.concatenate(normals)
    depth = np.concatenate([p.depth for p in result.prims]).astype(np.float64)
    idx = ref["sample_index"]
    n_b, d_b, X = normals[idx], depth[idx], ref["sample_pos"]
    scale = float(result.scale)
    tau_b = d_b * scale
    tau_r, dirs = ref["tau"].astype(np.float64), ref["dirs"]
    ok = np.isfinite(tau_r).any(axis=1)
    best = np.argmin(np.where(np.isfinite(tau_r), tau_r, np.inf), axis=1)
    n_r, t_r = dirs[best], tau_r[np.arange(len(best)), best]
    ang = np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", n_b, n_r), -1, 1)))[ok]
    n_c = _cone_centroid(tau_r, dirs)
    ang_c = np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", n_b, n_c), -1, 1)))[ok]
    t_ok = t_r[ok]
    rel = np.abs(tau_b[ok] - t_ok) / np.maximum(t_ok, 1e-12)
    dense = t_ok > 0.1
    # regret: the reference's optical depth along the baked normal (inverse-distance mean of the 3 nearest
    # reference directions) over the reference's least
    cos = n_b @ dirs.T
    near = np.argsort(-cos, axis=1)[:, :3]
    tn = np.take_along_axis(tau_r, near, axis=1)
    wn = 1.0 / np.maximum(np.degrees(np.arccos(np.clip(np.take_along_axis(cos, near, axis=1), -1, 1))), 0.5)
    along = (tn * wn).sum(1) / wn.sum(1)
    into = ~np.isfinite(along)
    regret = (along / np.maximum(t_r, 1e-12) - 1.0)[ok & ~into]
    fin = ok & ~into
    along_rel = np.abs(tau_b[fin] - along[fin]) / np.maximum(along[fin], 1e-12)
    skin_hit = np.zeros(len(X), bool)
    if bool(ref["has_skin"]):
        skin = (ref["skin_centre"], ref["skin_radii"])
        skin_hit = _skin_blocks(X, n_b, skin, 1e-4 * float(skin[1].mean()))
    out = {"samples": int(ok.sum()), "scale": scale,
           "normal_deg_median": float(np.median(ang)), "normal_deg_p90": float(np.percentile(ang, 90)),
           "normal_deg_mean": float(ang.mean()),
           "normal_cone_deg_median": float(np.median(ang_c)), "normal_cone_deg_p90": float(np.percentile(ang_c, 90)),
           "depth_along_rel_median": float(np.median(along_rel)) if len(along_rel) else None,
           "depth_rel_median": float(np.median(rel)), "depth_rel_p90": float(np.percentile(rel, 90)),
           "depth_rel_median_tau_gt_0.1": float(np.median(rel[dense])) if dense.any() else None,
           "depth_abs_median": float(np.median(np.abs(tau_b[ok] - t_ok))),
           "depth_bias_median": float(np.median(tau_b[ok] - t_ok)),
           "ref_tau_median": float(np.median(t_ok)), "ref_tau_max": float(t_ok.max()),
           "regret_median": float(np.median(regret)) if len(regret) else None,
           "regret_p90": float(np.percentile(regret, 90)) if len(regret) else None,
           "normal_into_skin": float(skin_hit.mean())}
    # sphere-model transmittance: exp(-scale * t(L)), t(L) = -(1-d)(n.L) + sqrt(1 - (1-d)^2 (1 - (n.L)^2))
    info = json.loads(str(ref["info"]))
    lights = {}
    T_m_all, T_h_all, T_s_all = [], [], []
    for j, name in enumerate(info["lights"]):
        L = ref["light_dirs"][j]
        nl = n_b @ L
        a = 1.0 - d_b
        t = -a * nl + np.sqrt(np.maximum(0.0, 1.0 - a * a * (1.0 - nl * nl)))
        T_m = np.exp(-scale * t)
        T_h = np.exp(-ref["light_tau"][:, j].astype(np.float64))
        T_s = np.where(ref["light_blocked"][:, j], 0.0, T_h)
        lights[name] = {"direction": L.tolist(), **_transmittance_stats(T_m, T_h, T_s),
                        "blocked": float(ref["light_blocked"][:, j].mean())}
        T_m_all.append(T_m), T_h_all.append(T_h), T_s_all.append(T_s)
    out["model_T"] = [np.round(t, 5).tolist() for t in T_m_all]
    if lights:
        lights["all lights"] = {**_transmittance_stats(*(np.concatenate(v) for v in (T_m_all, T_h_all, T_s_all))),
                                "blocked": float(np.mean([v["blocked"] for v in lights.values()]))}
    out["transmittance"] = lights
    return out


SLAB_STAGE = """
import sys
import numpy as np
import hairusd
from pxr import Usd, UsdGeom, Vt
rng = np.random.default_rng(0)
H, P, L, W = 400000, 9, 0.15, 0.0002
c = rng.uniform([0, 0, 0.1], [4, 4, 0.9], (H, 3))
d = rng.normal(size=(H, 3))
d /= np.linalg.norm(d, axis=1, keepdims=True)
s = np.linspace(-0.5, 0.5, P)
pts = (c[:, None, :] + L * s[None, :, None] * d[:, None, :]).reshape(-1, 3).astype(np.float32)
stage = Usd.Stage.CreateNew(sys.argv[1])
cv = UsdGeom.BasisCurves.Define(stage, "/slab")
cv.CreateTypeAttr("linear")
cv.CreateCurveVertexCountsAttr(Vt.IntArray.FromNumpy(np.full(H, P, np.int32)))
cv.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(pts))
cv.CreateWidthsAttr(Vt.FloatArray([W]))
cv.SetWidthsInterpolation("constant")
stage.GetRootLayer().Save()
"""

SLAB_CHECK = """
import numpy as np
_import_rss = _rss_mb()
t0 = time.perf_counter()
r = np.load(sys.argv[1])
X, dirs, tau = r["sample_pos"], r["dirs"], r["tau"]
inner = (X[:, 0] > 0.5) & (X[:, 0] < 3.5) & (X[:, 1] > 0.5) & (X[:, 1] < 3.5) & (X[:, 2] > 0.2) & (X[:, 2] < 0.8)
s0 = np.pi / 4 * 400000 * 0.15 * 0.0002 / (4 * 4 * 0.8)  # pi/4 area / volume of the hair-centre slab
_extra = {"points": int(inner.sum()), "sigma": s0}
for name, k in (("vertical", int(np.argmax(dirs[:, 2]))), ("60 deg", int(np.argmin(np.abs(dirs[:, 2] - 0.5))))):
    q = tau[inner, k] / (s0 * (0.9 - X[inner, 2]) / dirs[k, 2])
    q = q[np.isfinite(q)]
    _extra[name] = {"median": float(np.median(q)), "p10": float(np.percentile(q, 10)),
                    "p90": float(np.percentile(q, 90))}
_wall = time.perf_counter() - t0
"""


def reference_slab_check(work: Path) -> dict:
    """The reference's march against a closed form: 400k random straight hairs (width 2e-4, length 0.15)
    with centres uniform in a 4 x 4 x 0.8 slab; from a point at height z inside it, the optical depth
    towards the top along direction d is sigma (0.9 - z) / d_z (the smearing of the edge by the hair
    length conserves it). Cached under the work folder."""
    path = work / f"bakeref_slab_v{REF_VERSION}.npz"
    if not path.is_file() or not Path(str(path) + ".json").is_file():
        stage = work / ".slab.usdc"
        proc = subprocess.run([sys.executable, "-c", SLAB_STAGE, str(stage)], cwd=work, env=_clean_env(),
                              capture_output=True, text=True)
        if proc.returncode != 0:
            raise SystemExit(f"slab stage failed:\n{proc.stderr.strip()}")
        try:
            proc = subprocess.run([sys.executable, str(Path(__file__).resolve()), "_bake_reference", str(stage),
                                   str(path), "300", "256", "256"], cwd=work, env=_clean_env(), capture_output=True,
                                  text=True)
            if proc.returncode != 0:
                raise SystemExit(f"slab reference failed:\n{proc.stderr.strip()}")
        finally:
            stage.unlink(missing_ok=True)
    r = run_child(SLAB_CHECK, path, work)
    return {k: r[k] for k in ("points", "sigma", "vertical", "60 deg")}


BAKE_API = """
import hairusd
from hairusd.bake.selfshadow import bake_scene
from hairusd.errors import Diagnostics
from hairusd.scene.pipeline import build_scene
cfg = json.loads(sys.argv[2])
_import_rss = _rss_mb()
diag = Diagnostics(echo=False)
t0 = time.perf_counter()
scene = build_scene(sys.argv[1], diagnostics=diag)
scene.hair_prims()
t1 = time.perf_counter()
result = bake_scene(scene, cfg["resolution"], cfg["directions"], diag)
_wall = time.perf_counter() - t1
_extra = {"read_s": t1 - t0, "stats": result.stats}
if cfg.get("reference"):
    sys.path.insert(0, cfg["tools"])
    import bench
    _extra["accuracy"] = bench.bake_accuracy(result, cfg["reference"])
"""


def _bake_cli_case(work: Path, stage: Path, hairs: int, res: int, k: int, repeat: int) -> dict:
    runs = []
    for i in range(repeat):
        copy = work / f".bakecopy_{os.getpid()}.usdc"
        sib = copy.with_name(copy.stem + ".selfshadow.usdc")
        shutil.copyfile(stage, copy)
        try:
            wall, st = run_cli(["bake", str(copy), "--resolution", str(res), "--directions", str(k)], work)
        finally:
            for f in (copy, sib):
                if f.exists():
                    f.unlink()
        runs.append({"process_wall_s": wall, "time_s": st["time_s"], "peak_rss_mb": st["peak_rss_mb"],
                     "grid": st["grid"], "points": st["points"], "skin_voxels": st["skin_voxels"],
                     "scale": st.get("scale"), "voxel_size": st["voxel_size"], "others_cpu": st["others_cpu"]})
        _say(f"  bake {_hairs_label(hairs)} hairs {res}^3 K={k}: run {i + 1}/{repeat}: {st['time_s']['total']:.2f} s "
             f"in the CLI ({wall:.2f} s process), {st['peak_rss_mb']:.0f} MB")
    phases = sorted({p for r in runs for p in r["time_s"]})
    med = _medians(runs, ["process_wall_s", "peak_rss_mb", "others_cpu", *(f"time_s.{p}" for p in phases)])
    return {"hairs": hairs, "resolution": res, "directions": k, "stage": str(stage), "median": med,
            "phases": phases, "grid": runs[0]["grid"], "points": runs[0]["points"], "scale": runs[0]["scale"],
            "runs": runs}


@benchmark("bake", help="bake the furball benchmark stage: 1M hairs end to end, speed vs error, transmittance")
def bench_bake(args) -> dict:
    work = Path(args.work).resolve()
    work.mkdir(parents=True, exist_ok=True)
    t_start = time.perf_counter()
    sizes = [100_000, 1_000_000] if args.quick else [100_000, 300_000, 1_000_000]
    cli = []
    for n in sizes:  # (a) end to end through the CLI, on a copy (the bake adds a sublayer line)
        cli.append(_bake_cli_case(work, ensure_sample_bench(work, "furball", n), n, 128, 64, args.repeat))
    # (b) + (c) speed vs error on a small stage, against the brute-force reference
    small = ensure_thin_furball(work, args.accuracy_hairs, args.accuracy_width_scale)
    samples = args.samples or (1000 if args.quick else 2000)
    ref_path, ref_info = ensure_bake_reference(work, small, samples)
    coarse_path, _ = ensure_bake_reference(work, small, samples, REF_RES // 2)
    slab = reference_slab_check(work)
    floor = run_child(REF_FLOOR, ref_path, work, args=(str(TOOLS), str(coarse_path)))
    for key in ("wall_s", "peak_rss_mb", "vm_hwm_mb", "import_rss_mb"):
        floor.pop(key, None)
    table = []
    for res in (32, 64, 128, 256):
        for k in (16, 64, 256):
            runs = []
            for i in range(args.repeat):
                cfg = {"resolution": res, "directions": k}
                if i == 0:
                    cfg.update(reference=str(ref_path), tools=str(TOOLS))
                runs.append(run_child(BAKE_API, small, work, timeout=900, args=(json.dumps(cfg),)))
                _say(f"  bake {_hairs_label(args.accuracy_hairs)} {res}^3 K={k}: run {i + 1}/{args.repeat}: "
                     f"{runs[-1]['wall_s']:.3f} s (kernel {runs[-1]['stats']['time_s']['kernel']:.3f})")
            acc = runs[0]["accuracy"]
            model_T = acc.pop("model_T", None)
            for r in runs:
                r.pop("accuracy", None)
            row = {"resolution": res, "directions": k, "grid": runs[0]["stats"]["grid"]}
            if (res, k) == (128, 64):
                row["model_T"] = model_T  # for the scatter plot; left out of results.json
            table.append({**row,
                          "median": _medians(runs, ["wall_s", "stats.time_s.gather", "stats.time_s.kernel",
                                                    "peak_rss_mb", "others_cpu"]),
                          "accuracy": acc, "runs": runs})
    record = {"benchmark": "bake", "repeat": args.repeat, "quick": bool(args.quick), "cli": cli,
              "accuracy_stage": str(small), "accuracy_hairs": args.accuracy_hairs, "reference": ref_info,
              "reference_path": str(ref_path), "reference_floor": floor, "reference_floor_resolution": REF_RES // 2,
              "accuracy_width_scale": args.accuracy_width_scale, "reference_slab_check": slab,
              "table": table, "machine": machine(work), "elapsed_s": time.perf_counter() - t_start}
    print("\n" + bake_markdown(record))
    return record


def bench_bake_args(p):
    p.add_argument("--quick", action="store_true", help="one repetition, 100k and 1M only, 1000 reference points")
    p.add_argument("--accuracy-hairs", type=int, default=1_000_000,
                   help="hairs of the furball stage for the speed/error table (default 1000000)")
    p.add_argument("--accuracy-width-scale", type=float, default=0.05,
                   help="width factor of that stage (default 0.05: 1M thin hairs carry the material of 50k)")
    p.add_argument("--samples", type=int, default=None,
                   help="control points in the reference (default 2000; 1000 with --quick)")


bench_bake.add_arguments = bench_bake_args


def bake_markdown(record: dict, plots: dict | None = None) -> str:
    rep = record["repeat"]
    lines = [f"### (a) end to end (`hairusd bake STAGE --resolution 128 --directions 64` on a copy of the furball "
             f"benchmark stage, median of {rep} fresh processes)", "",
             "| hairs | points | grid | read+gather (s) | kernel (s) | write (s) | total in CLI (s) | min (s) "
             "| process wall (s) | s per M points | peak RSS (MB) | others (CPUs) |",
             "|---:|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for c in record["cli"]:
        m = c["median"]
        lines.append(f"| {_hairs_label(c['hairs'])} | {_si(c['points'])} | {'x'.join(map(str, c['grid']))} "
                     f"| {_fmt(m.get('time_s.gather'), '.3f')} | {_fmt(m.get('time_s.kernel'), '.3f')} "
                     f"| {_fmt(m.get('time_s.write'), '.3f')} | {_fmt(m.get('time_s.total'), '.3f')} "
                     f"| {_fmt(min(r['time_s']['total'] for r in c['runs']), '.3f')} "
                     f"| {_fmt(m['process_wall_s'], '.2f')} | {_fmt(m['time_s.total'] / c['points'] * 1e6, '.3f')} "
                     f"| {_fmt(m['peak_rss_mb'], '.0f')} | {_fmt(m.get('others_cpu'), '.2f')} |")
    ri = record["reference"]
    lines += ["", "`total in CLI` is the command's own `time_s.total` (stage open to layer written); `process wall` "
              "adds the interpreter start and imports. `read+gather` is `bake_scene`'s gather phase (scene read, "
              "world points, weights). The phases do not add up to the total: the stage open and scene index, "
              "`bake_scene`'s work after the kernel (depth normalisation) and the layer authoring before the "
              "commit (`write`) are in no phase.", "",
              f"### (b) speed vs error ({_hairs_label(record['accuracy_hairs'])} hairs x 16 points furball with "
              f"widths x {record['accuracy_width_scale']:g}, {ri['samples']} sampled control points; Python API "
              f"`bake_scene`, median of {rep} fresh processes)", "",
              "Thin hairs: the widths are scaled so that 1M hairs carry the material of 50k sample-width hairs. With "
              "50k real hairs (strands ~0.1 apart, wider than the reference's voxel) the per-ray optical depth "
              "through the gaps between strands is so noisy that the least over 1000 directions says more about "
              "that noise than about the escape direction; 1M thin hairs make the material a fine-grained medium "
              "at the reference's resolution, and the table's times are those of a 1M-hair bake.", "",
              f"Reference: the hair's actual cubic curves sampled every <= {ri['voxel_size'] / 1.5:.3g} units "
              f"({_si(ri['curve_samples'])} samples, width x arc length each) into a "
              f"{'x'.join(map(str, ri['grid']))} grid (voxel {ri['voxel_size']:.4f}, {ri['resolution']} on the "
              "longest axis, trilinear deposit + [1 2 1]/4 smoothing), sigma = pi/4 area/volume, ray-marched at "
              f"half-voxel steps along {ri['directions']} directions (Fibonacci, spacing "
              f"~{(4 * 3.14159 / ri['directions']) ** 0.5 * 57.3:.1f} deg) from each sampled control point; rays "
              "into the skin (the analytic ellipsoid) do not escape. Reference depth = the least optical depth; "
              "reference normal = its argmin direction, and (better conditioned) the escape-cone centroid: the "
              f"mean of the directions within {100 * CONE_REL:.0f}% of the least. Built in {ri['total_s']:.0f} s "
              "(cached under the work folder).", "",
              "| resolution | K | grid | time (s) | min (s) | kernel (s) | normal vs argmin: median (deg) | p90 "
              "| normal vs cone centroid: median (deg) | p90 | regret median | depth rel err median | p90 "
              "| depth bias median | depth vs ref along baked normal | normal into skin | scale | others (CPUs) |",
              "|---:|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for row in record["table"]:
        a, m = row["accuracy"], row["median"]
        lines.append(f"| {row['resolution']} | {row['directions']} | {'x'.join(map(str, row['grid']))} "
                     f"| {_fmt(m['wall_s'], '.3f')} | {_fmt(min(r['wall_s'] for r in row['runs']), '.3f')} "
                     f"| {_fmt(m['stats.time_s.kernel'], '.3f')} "
                     f"| {a['normal_deg_median']:.1f} | {a['normal_deg_p90']:.1f} "
                     f"| {a['normal_cone_deg_median']:.1f} | {a['normal_cone_deg_p90']:.1f} "
                     f"| {_fmt(a['regret_median'], '.3f')} | {a['depth_rel_median']:.3f} | {a['depth_rel_p90']:.3f} "
                     f"| {a['depth_bias_median']:+.3f} | {_fmt(a['depth_along_rel_median'], '.3f')} "
                     f"| {100 * a['normal_into_skin']:.2f}% | {a['scale']:.2f} | {_fmt(m.get('others_cpu'), '.2f')} |")
    fl = record.get("reference_floor")
    if fl:
        lines.append(f"| *reference {record['reference_floor_resolution']} vs {ri['resolution']}* | | | | | "
                     f"| *{fl['normal_deg_median']:.1f}* | *{fl['normal_deg_p90']:.1f}* "
                     f"| *{fl['normal_cone_deg_median']:.1f}* | *{fl['normal_cone_deg_p90']:.1f}* "
                     f"| *{fl['regret_median']:.3f}* | *{fl['depth_rel_median']:.3f}* | *{fl['depth_rel_p90']:.3f}* "
                     f"| *{fl['depth_bias_median']:+.3f}* | | | | |")
    a0 = record["table"][0]["accuracy"]
    lines += ["", f"Reference optical depth at the sampled points: median {a0['ref_tau_median']:.3f}, max "
              f"{a0['ref_tau_max']:.2f}. `time` is `bake_scene` (gather + kernel; the stage read before it and the "
              "layer write after it are not included). Depth error compares absolute optical depth (depth x scale "
              "of each bake) with the reference's least; bias = median of (baked - reference). Regret: the "
              "reference's optical depth along the *baked* normal over its least, minus 1. `depth vs ref along "
              "baked normal`: the baked depth against the reference's depth in the baked normal's direction (the "
              "depth error without the normal's). Normal into skin: baked normals whose ray meets the skin. The "
              "italic row is the reference against itself at half its resolution: errors near it are at the "
              "reference's own floor.", ""]
    sc = record.get("reference_slab_check")
    if sc:
        v, o = sc["vertical"], sc["60 deg"]
        lines += [f"Reference check against a closed form (400k random straight hairs in a slab, {sc['points']} "
                  "points inside it; optical depth to the top = sigma (0.9 - z) / d_z): reference / closed form = "
                  f"{v['median']:.3f} vertically (p10-p90 {v['p10']:.2f}-{v['p90']:.2f}: the randomness of the "
                  f"hairs), {o['median']:.3f} at 60 degrees. (Each point also sees its own hair, smoothed over "
                  "a voxel: about pi/4 w / (2 sigma_s sqrt(2 pi)) of optical depth; with 50k sample-width hairs "
                  "that is ~0.07 against a median depth of ~0.3, one more reason for the thin-hair stage, where it "
                  "is < 0.01.)",
                  ""]
    if plots and plots.get("bake_tradeoff"):
        lines += [f"![bake speed vs error]({plots['bake_tradeoff']})", ""]
    show = [r for r in record["table"] if r["directions"] == 64]
    lights = list(show[0]["accuracy"]["transmittance"]) if show else []
    lines += ["### (c) the sphere model's attenuation against ground-truth transmittance", "",
              "Ground truth: exp(-tau_ref(L)) from each sampled control point towards a distant light L, tau_ref "
              "the reference march (hair only; \"with skin\" sets it to 0 where the ray meets the skin). Model: "
              "exp(-scale * t(L)), t(L) = -(1-d)(n.L) + sqrt(1 - (1-d)^2 (1-(n.L)^2)) with the baked n, d and "
              "scale (density 1: the reference's medium). `T=1 MAE` is the error of no self-shadowing at all.", "",
              "| resolution (K=64) | light | corr (hair) | MAE (hair) | T=1 MAE (hair) | corr (with skin) "
              "| MAE (with skin) | T=1 MAE (with skin) | skin-blocked | mean T ref (hair) | mean T model |",
              "|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for row in show:
        for name in lights:
            t = row["accuracy"]["transmittance"][name]
            if name != "all lights" and row["resolution"] != 128:
                continue
            lines.append(f"| {row['resolution']} | {name} | {_fmt(t['corr_hair'], '.3f')} | {t['mae_hair']:.3f} "
                         f"| {t['mae_unshadowed_hair']:.3f} | {_fmt(t['corr_skin'], '.3f')} | {t['mae_skin']:.3f} "
                         f"| {t['mae_unshadowed_skin']:.3f} | {100 * t['blocked']:.0f}% | {t['mean_ref_hair']:.3f} "
                         f"| {t['mean_model']:.3f} |")
    lines.append("")
    return "\n".join(lines)


# -- report -----------------------------------------------------------------------------------------
DOCS = REPO / "docs" / "bench"


def _plain_log_ticks(ax, xs):
    """Log x axis with a few plain labels (matplotlib's minor labels overlap on short ranges)."""
    from matplotlib.ticker import FixedLocator, FuncFormatter, NullFormatter, NullLocator
    import math
    xs = sorted(x for x in xs if x and x > 0)
    if not xs:
        return
    lo, hi = xs[0] / 1.15, xs[-1] * 1.15
    ticks = [m * 10.0 ** e for e in range(math.floor(math.log10(lo)), math.ceil(math.log10(hi)) + 1)
             for m in (1, 2, 5) if lo <= m * 10.0 ** e <= hi]
    if len(ticks) < 2:
        ticks = sorted({float(f"{x:.2g}") for x in xs})
    ax.xaxis.set_major_locator(FixedLocator(ticks))
    ax.xaxis.set_minor_locator(NullLocator())
    ax.xaxis.set_minor_formatter(NullFormatter())
    ax.xaxis.set_major_formatter(FuncFormatter(lambda v, _: _si(v)))


def _plot_render(record: dict, out: Path) -> str | None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    by_hairs = sorted((c for c in record["cases"] if tuple(c["resolution"]) == (1920, 1080)), key=lambda c: c["hairs"])
    by_res = sorted((c for c in record["cases"] if c["hairs"] == 100_000), key=lambda c: c["resolution"][0])
    if len(by_hairs) < 2 and len(by_res) < 2:
        return None
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    for ax, cases, xs, xlabel in (
            (axes[0], by_hairs, [c["hairs"] for c in by_hairs], "hairs (x 16 points), 1920x1080"),
            (axes[1], by_res, [c["resolution"][0] * c["resolution"][1] / 1e6 for c in by_res],
             "megapixels, 100k hairs")):
        for phase, style in (("total", "k-o"), ("tessellate", "C0-s"), ("raster", "C1-^"), ("write", "C2-v"),
                             ("read", "C3-x")):
            ys = [c["median"][f"time_s.{phase}"] for c in cases]
            ax.plot(xs, ys, style, label=phase)
        ax.set_xscale("log")
        ax.set_yscale("log")
        _plain_log_ticks(ax, xs)
        ax.set_xlabel(xlabel)
        ax.set_ylabel("median seconds")
        ax.grid(True, which="both", alpha=0.3)
        for c, x in zip(cases, xs):
            ax.annotate(f"{c['median']['time_s.total']:.2f}s", (x, c["median"]["time_s.total"]),
                        textcoords="offset points", xytext=(4, 6), fontsize=8)
    if by_hairs:
        x0, x1 = by_hairs[0]["hairs"], by_hairs[-1]["hairs"]
        y0 = by_hairs[0]["median"]["time_s.total"]
        axes[0].plot([x0, x1], [y0, y0 * x1 / x0], ":", color="grey", label="linear from 10k")
    axes[0].legend(fontsize=8)
    fig.suptitle("hairusd render: time per phase (furball benchmark stages)")
    fig.tight_layout()
    name = "render_scaling.png"
    fig.savefig(out / name, dpi=110)
    plt.close(fig)
    return name


def _plot_bake(record: dict, out: Path) -> str | None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    table = record["table"]
    if not table:
        return None
    fig, axes = plt.subplots(1, 3, figsize=(14, 4.2))
    metrics = (("normal_deg_median", "normal error, median (deg)"),
               ("depth_rel_median", "depth relative error, median"),
               ("regret_median", "regret (tau along baked normal / least - 1)"))
    for ax, (key, label) in zip(axes, metrics):
        for i, k in enumerate(sorted({r["directions"] for r in table})):
            rows = sorted((r for r in table if r["directions"] == k), key=lambda r: r["resolution"])
            xs = [min(run["wall_s"] for run in r["runs"]) for r in rows]
            ys = [r["accuracy"][key] for r in rows]
            ax.plot(xs, ys, "-o", color=f"C{i}", label=f"K = {k}")
            for r, x, y in zip(rows, xs, ys):
                ax.annotate(str(r["resolution"]), (x, y), textcoords="offset points", xytext=(3, 4), fontsize=8)
        ax.set_xscale("log")
        _plain_log_ticks(ax, [min(run["wall_s"] for run in r["runs"]) for r in table])
        ax.set_xlabel("bake_scene seconds, fastest run (labels: resolution)")
        ax.set_ylabel(label)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle(f"hairusd bake: speed vs error ({_hairs_label(record['accuracy_hairs'])}-hair furball, "
                 "against the brute-force reference)")
    fig.tight_layout()
    name = "bake_speed_vs_error.png"
    fig.savefig(out / name, dpi=110)
    plt.close(fig)
    return name


def _plot_transmittance(record: dict, out: Path) -> str | None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np
    ref = Path(record.get("reference_path", ""))
    row = next((r for r in record["table"] if r["resolution"] == 128 and r["directions"] == 64), None)
    if row is None or not ref.is_file() or "model_T" not in row:
        return None
    data = np.load(ref)
    fig, axes = plt.subplots(1, 2, figsize=(10, 4.4))
    names = json.loads(str(data["info"]))["lights"]
    T_m = np.asarray(row["model_T"])
    for j, name in enumerate(names):
        T_h = np.exp(-data["light_tau"][:, j].astype(float))
        T_s = np.where(data["light_blocked"][:, j], 0.0, T_h)
        for ax, T in ((axes[0], T_h), (axes[1], T_s)):
            ax.scatter(T, T_m[j], s=3, alpha=0.35, label=name)
    for ax, title in ((axes[0], "hair only"), (axes[1], "with skin")):
        ax.plot([0, 1], [0, 1], "k:", lw=1)
        ax.set_xlabel("ground truth exp(-tau_ref(L))")
        ax.set_ylabel("sphere model exp(-scale t(L))")
        ax.set_title(title)
        ax.legend(fontsize=7, markerscale=3)
    fig.suptitle("transmittance at sampled control points, bake 128^3, K = 64")
    fig.tight_layout()
    name = "bake_transmittance.png"
    fig.savefig(out / name, dpi=110)
    plt.close(fig)
    return name


def _machine_line(m: dict) -> str:
    cpu = ""
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    mem = ""
    try:
        for line in open("/proc/meminfo"):
            if line.startswith("MemTotal:"):
                mem = f", {int(line.split()[1]) / 2**20:.0f} GiB RAM"
                break
    except OSError:
        pass
    return (f"{m.get('cpus')} CPUs ({cpu or platform.processor() or 'unknown CPU'}){mem}; {m.get('platform')}; "
            f"Python {m.get('python')}, numpy {m.get('numpy')}, usd-core {m.get('usd')}, hairusd {m.get('hairusd')}")


def read_markdown(record: dict) -> str:
    rows = [f"### read: {_hairs_label(record['hairs'])} hairs x {record['points_per_hair']} points "
            f"(median of {record['repeat']} fresh processes)", "",
            "| reader | median wall (s) | min–max (s) | median peak RSS (MB) | RSS after imports (MB) |",
            "|---|---:|---:|---:|---:|"]
    for name, s in record["results"].items():
        rows.append(f"| {name} | {s['wall_s_median']:.3f} | {s['wall_s_min']:.3f}–{s['wall_s_max']:.3f} "
                    f"| {s['peak_rss_mb_median']:.0f} | {s['import_rss_mb_median']:.0f} |")
    return "\n".join(rows) + "\n"


REPORT_SECTIONS = ("read", "render", "bake", "tolerance", "cull-lod", "selfshadow")


def _run_section(name: str, common: dict, quick: bool) -> dict:
    t0 = time.perf_counter()
    if name == "read":
        rec = bench_read(argparse.Namespace(**common, hairs=1_000_000, points=16))
    elif name == "render":
        rec = bench_render(argparse.Namespace(**common, opt_hairs=20_000, opt_resolution=[640, 480]))
    elif name == "bake":
        rec = bench_bake(argparse.Namespace(**common, accuracy_hairs=1_000_000, accuracy_width_scale=0.05,
                                            samples=None))
    else:
        fn = {"tolerance": bench_tolerance, "cull-lod": bench_cull_lod, "selfshadow": bench_selfshadow}[name]
        rec = fn(argparse.Namespace(**common, stages=list(ACCURACY_STAGES)))
    rec["section_elapsed_s"] = time.perf_counter() - t0
    rec["section_date"] = time.strftime("%Y-%m-%d %H:%M")
    return rec


@benchmark("report", help="run every benchmark section and write docs/bench/README.md with plots")
def bench_report(args) -> dict:
    out = Path(args.out).resolve()
    out.mkdir(parents=True, exist_ok=True)
    if args.from_json:  # re-render the markdown and plots of an earlier run
        rec = json.loads(Path(args.from_json).read_text())
        records = {k: rec[k] for k in REPORT_SECTIONS if k in rec}
        return write_report(records, out, rec["elapsed_s"], rec.get("command", "python tools/bench.py report"),
                            rec.get("wait_quiet_s", QUIET["wait_s"]))
    common = dict(work=args.work, repeat=args.repeat, json=None, quick=args.quick, wait_quiet=args.wait_quiet)
    if args.sections:  # run only these, merged into the report's existing results.json
        names = [n.strip() for n in args.sections.split(",") if n.strip()]
        unknown = [n for n in names if n not in REPORT_SECTIONS]
        if unknown:
            raise SystemExit(f"--sections: unknown {', '.join(unknown)} (known: {', '.join(REPORT_SECTIONS)})")
        prev_path = out / "results.json"
        prev = json.loads(prev_path.read_text()) if prev_path.is_file() else {}
        records = {k: prev[k] for k in REPORT_SECTIONS if k in prev}
        for name in names:
            _say(f"== {name}")
            records[name] = _run_section(name, common, args.quick)
            records[name]["section_command"] = "python tools/bench.py report --sections " + ",".join(names) + \
                (" --quick" if args.quick else "") + (f" --repeat {args.repeat}" if args.repeat != 3 else "")
        return write_report(records, out, prev.get("elapsed_s", 0.0), prev.get("command", "(sections only)"),
                            prev.get("wait_quiet_s", QUIET["wait_s"]))
    t0 = time.perf_counter()
    records = {}
    for name in REPORT_SECTIONS:
        _say(f"== {name}")
        records[name] = _run_section(name, common, args.quick)
    elapsed = time.perf_counter() - t0
    cmd = "python tools/bench.py report" + (" --quick" if args.quick else "") + \
        (f" --repeat {args.repeat}" if args.repeat != 3 else "")
    return write_report(records, out, elapsed, cmd, QUIET["wait_s"])


def write_report(records: dict, out: Path, elapsed: float, cmd: str, wait_s: float) -> dict:
    """docs/bench/README.md, results.json and the plots from the sections' records (each one optional)."""
    plots = {"render_scaling": _plot_render(records["render"], out) if "render" in records else None,
             "bake_tradeoff": _plot_bake(records["bake"], out) if "bake" in records else None,
             "bake_transmittance": _plot_transmittance(records["bake"], out) if "bake" in records else None,
             # (that plot needs the bake's reference rays in --work: without them, the committed plot stays)
             "accuracy_knobs": _plot_accuracy(records, out)}
    if not plots["bake_transmittance"] and "bake" in records and (out / "bake_transmittance.png").is_file():
        plots["bake_transmittance"] = "bake_transmittance.png"
    m = next((records[k]["machine"] for k in REPORT_SECTIONS if k in records), {})
    doc = [
        "# hairusd benchmarks", "",
        f"Generated by `{cmd}` (from the repository root, after `pip install --no-build-isolation "
        f"-Cbuild-dir=build/bench '.[bench]'`: matplotlib for the plots, flip-evaluator for FLIP) in {elapsed / 60:.1f} min. Do not edit by hand; rerun the command.", "",
        f"**Machine:** {_machine_line(m)}.", "",
        f"**Library:** hairusd installed at `{m.get('snapshot_of') or m.get('hairusd_installed')}` (run from a "
        f"snapshot copy), `_core` built {m.get('core_built')}, from "
        f"commit `{m.get('commit')}`" + (f" plus uncommitted changes in {len(m['uncommitted_library_paths'])} "
                                         "library paths (others were working in the tree)"
                                         if m.get("uncommitted_library_paths") else "") + ".", "",
        "Every repetition runs in a fresh interpreter (cwd = the work folder, so the installed hairusd is "
        "imported); tables show medians. Stages are the furball benchmark stages of "
        "`tools/make_sample_stages.py --only furball --hairs N` (N hairs x 16 points, bspline pinned, ellipsoid "
        "skin, two hairtypes, camera, key/fill/rim lights), cached under `bench_out/stages/`. Raw numbers: "
        "[`results.json`](results.json).", "",
        "Subcommands: `python tools/bench.py read|render|bake|tolerance|cull-lod|selfshadow [--repeat R] "
        "[--quick] [--json FILE]`; `python tools/bench.py report --sections a,b` reruns only those sections and "
        "merges them into `results.json` (the others keep their numbers; each section says when it ran).", "",
    ]
    later = [f"`{k}`: {records[k]['section_date']}, {records[k]['section_elapsed_s'] / 60:.1f} min, by "
             f"`{records[k]['section_command']}`" for k in REPORT_SECTIONS
             if k in records and records[k].get("section_command")]
    if later:
        doc += ["Sections rerun since: " + "; ".join(later) + ".", ""]
    if "render" in records:
        doc += ["## Render (issue 4)", "", render_markdown(records["render"], plots), ""]
    if "bake" in records:
        doc += ["## Bake (issue 3)", "", bake_markdown(records["bake"], plots), ""]
    if plots.get("bake_transmittance"):
        doc += [f"![transmittance scatter]({plots['bake_transmittance']})", ""]
    doc += accuracy_markdown(records, plots)
    if "read" in records:
        doc += ["## Read", "", read_markdown(records["read"]), ""]
    loads = {name: _loads(rec) for name, rec in records.items()}
    doc += ["## Machine load", "",
            "Other processes' CPU use while each measured process ran, in CPUs (busy time of the whole machine "
            "from /proc/stat minus the measured process's own CPU time, over its wall time; this machine has "
            f"{os.cpu_count()}). Above ~0.2 something else shared the CPUs and that run's times are inflated. Each "
            f"run first waited up to {wait_s:.0f} s for an idle machine (20x that in all). Even with nothing else "
            "measured on the guest, whole runs of this report on this VM have differed by up to ~40% in places "
            "(the host's contention is invisible from inside): compare numbers within one run, and read the `min` "
            "columns as the less disturbed estimate.", "",
            "| benchmark | runs | median | max | runs above 0.2 |", "|---|---:|---:|---:|---:|"]
    for name, ls in loads.items():
        if ls:
            doc.append(f"| {name} | {len(ls)} | {statistics.median(ls):.2f} | {max(ls):.2f} "
                       f"| {sum(v > 0.2 for v in ls)} |")
    doc.append("")
    (out / "README.md").write_text("\n".join(doc))
    rec = {"benchmark": "report", "command": cmd, "elapsed_s": elapsed, "wait_quiet_s": wait_s, "machine": m,
           "plots": plots, **records}
    text = json.dumps(_strip_runs(rec), indent=1)
    text = re.sub(r"\[\s+([-+0-9.eE,\s]+?)\s+\]", lambda mt: "[" + " ".join(mt.group(1).split()) + "]", text)
    (out / "results.json").write_text(text + "\n")  # numeric lists on one line each
    _say(f"wrote {out / 'README.md'} ({elapsed / 60:.1f} min)")
    return rec


def _loads(obj) -> list[float]:
    """Every measured run's others_cpu in a record (not the cached reference renders': rendered once, maybe
    in another run, and not in the timing columns)."""
    if isinstance(obj, dict):
        own = [obj["others_cpu"]] if isinstance(obj.get("others_cpu"), (int, float)) else []
        return own + [v for k, x in obj.items() if k not in ("others_cpu", "reference") for v in _loads(x)]
    if isinstance(obj, list):
        return [v for x in obj for v in _loads(x)]
    return []


def _strip_runs(obj):
    """The record for results.json (kept: per-run timings; model_T, ~10k numbers, for the scatter plot)."""
    if isinstance(obj, dict):
        return {k: _strip_runs(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_strip_runs(v) for v in obj]
    return obj


def bench_report_args(p):
    p.add_argument("--quick", action="store_true", help="fewer repetitions and cases (see render/bake --quick)")
    p.add_argument("--out", default=str(DOCS), help=f"report folder (default {DOCS.relative_to(REPO)})")
    p.add_argument("--from", dest="from_json", metavar="RESULTS.json",
                   help="re-render the report from an earlier run's results.json (no measuring)")
    p.add_argument("--sections", metavar="A,B",
                   help="run only these sections (" + ",".join(REPORT_SECTIONS) + ") and merge them into the "
                        "existing results.json under --out, then rewrite README.md from it")


bench_report.add_arguments = bench_report_args


# -- preview --------------------------------------------------------------------------------------
PREVIEW_CHILD = """
_t = time.perf_counter()
import hairusd
from hairusd import preview
from hairusd.preview import viewer  # pyvista and VTK's rendering modules
import pyvista.plotting
_import_s = time.perf_counter() - _t
_import_rss = _rss_mb()
t0 = time.perf_counter()
win = preview.open_preview(sys.argv[1], off_screen=True, size=(__W__, __H__))
t1 = time.perf_counter()
img = win.render_image()
t2 = time.perf_counter()
_wall = t2 - t0
caps = win.plotter.ren_win.ReportCapabilities()
_extra = {"import_s": _import_s, "load_s": t1 - t0, "first_frame_s": t2 - t1, "phases_s": win.times,
          "hairs_total": win.hair.hairs_total, "hairs_drawn": win.hair.hairs_shown, "decimation": win.hair.step,
          "segments_drawn": win.hair.segments_shown, "mode": win.mode, "image_mean": float(img.mean()),
          "gl_renderer": next((l.split(":", 1)[1].strip() for l in caps.splitlines() if "renderer string" in l), "")}
"""


def ensure_baked_furball(work: Path, hairs: int) -> Path:
    """bench_furball_N.usdc from tools/make_sample_stages.py, baked by `hairusd bake` (each once, cached)."""
    path = work / f"bench_furball_{hairs}.usdc"
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    if not path.is_file():
        print(f"generating {path} ...", file=sys.stderr, flush=True)
        subprocess.run([sys.executable, str(Path(__file__).resolve().parent / "make_sample_stages.py"), "--only",
                        "furball", "--hairs", str(hairs), "--out", str(work)], check=True, env=env, cwd=work)
    if not path.with_name(path.stem + ".selfshadow.usdc").is_file():
        print(f"baking {path} ...", file=sys.stderr, flush=True)
        subprocess.run([sys.executable, "-c", "import sys; from hairusd.cli import main; sys.exit(main())", "bake",
                        str(path)], check=True, env=env, cwd=work)
    return path


@benchmark("preview", help="hairusd preview: load and first frame of a baked furball stage, offscreen")
def bench_preview(args) -> dict:
    work = Path(args.work).resolve()
    work.mkdir(parents=True, exist_ok=True)
    path = ensure_baked_furball(work, args.hairs)
    w, h = args.size
    body = PREVIEW_CHILD.replace("__W__", str(w)).replace("__H__", str(h))
    runs, cli = [], []
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    for i in range(args.repeat):
        r = run_child(body, path, work)
        runs.append(r)
        out = work / "bench_preview.png"
        t0 = time.perf_counter()
        proc = subprocess.run([sys.executable, "-c", "import sys; from hairusd.cli import main; sys.exit(main())",
                               "preview", str(path), "--screenshot", str(out), "--size", str(w), str(h)],
                              cwd=work, env=env, capture_output=True, text=True)
        cli.append(time.perf_counter() - t0)
        if proc.returncode != 0:
            raise SystemExit(f"hairusd preview failed ({proc.returncode}):\n{proc.stderr.strip()}")
        print(f"  run {i + 1}/{args.repeat}: load {r['load_s']:.2f} s + first frame {r['first_frame_s']:.2f} s "
              f"= {r['wall_s']:.2f} s (imports {r['import_s']:.2f} s); CLI end to end {cli[-1]:.2f} s; "
              f"{r['peak_rss_mb']:.0f} MB", file=sys.stderr, flush=True)

    def med(key):
        return statistics.median(r[key] for r in runs)

    rows = ["| phase | median (s) | min–max (s) |", "|---|---:|---:|"]
    for label, vals in (("imports (hairusd, pyvista, VTK)", [r["import_s"] for r in runs]),
                        ("load: read stage, gather + decimate, window, datasets", [r["load_s"] for r in runs]),
                        ("first frame (render + read back)", [r["first_frame_s"] for r in runs]),
                        ("load + first frame", [r["wall_s"] for r in runs]),
                        ("`hairusd preview --screenshot` end to end (fresh process)", cli)):
        rows.append(f"| {label} | {statistics.median(vals):.2f} | {min(vals):.2f}–{max(vals):.2f} |")
    r0 = runs[0]
    print(f"\npreview: {r0['hairs_total']} hairs ({path.name}), {w}x{h} offscreen, drawing every "
          f"{r0['decimation']} hair(s): {r0['hairs_drawn']} hairs, {r0['segments_drawn']} segments; "
          f"OpenGL: {r0['gl_renderer']}; median of {args.repeat} fresh processes\n")
    print("\n".join(rows))
    print(f"\npeak RSS {med('peak_rss_mb'):.0f} MB (after imports {med('import_rss_mb'):.0f} MB)")
    return {"benchmark": "preview", "stage": str(path), "hairs": args.hairs, "size": [w, h],
            "repeat": args.repeat, "load_s_median": med("load_s"), "first_frame_s_median": med("first_frame_s"),
            "load_plus_first_frame_s_median": med("wall_s"), "import_s_median": med("import_s"),
            "cli_end_to_end_s_median": statistics.median(cli), "cli_end_to_end_s": cli,
            "results": summarise(runs), "machine": machine(work)}


bench_preview.add_arguments = lambda p: (
    p.add_argument("--hairs", type=int, default=1_000_000, help="hairs in the furball stage (default 1000000)"),
    p.add_argument("--size", type=int, nargs=2, default=(1280, 720), metavar=("W", "H"),
                   help="window size (default 1280 720)"),
)


# -- filters ----------------------------------------------------------------------------------------
FILTER_CONFIGS = {  # name: (FilterSettings keyword arguments)
    "full": dict(clip=False, cull=False, lod=False),
    "clip": dict(clip=True, cull=False, lod=False),
    "cull": dict(clip=False, cull=True, lod=False),
    "cull 90-125": dict(clip=False, cull=True, lod=False, cull_angles=(90.0, 125.0)),
    "lod": dict(clip=False, cull=False, lod=True),
    "all": dict(clip=True, cull=True, lod=True),
}
FILTER_VIEWS = {"default": 1.0, "close-up": 0.3, "far": 3.0}  # camera distance to its look-at point, x

FILTERS_CHILD = """
import dataclasses
import numpy as np
import hairusd
from hairusd.errors import Diagnostics
from hairusd.render.delegate import RenderOptions
from hairusd.render.frame import render_scene
from hairusd.render.view import resolve_view
from hairusd.scene.filters import FilterSettings, apply_filters, filter_stats
from hairusd.scene.pipeline import build_scene
cfg = json.loads(sys.argv[2])
_import_rss = _rss_mb()
diag = Diagnostics(echo=False)
base = build_scene(sys.argv[1], diagnostics=diag)
base.hair_prims()
view = resolve_view(base.cameras(), base.render_settings(), diag, None, None,
                    tuple(cfg["resolution"]) if cfg["resolution"] else None)
# dolly along the view axis about the point the camera looks at (its centre of interest: the hair's centre)
lo = np.min([np.nanmin(h.points, axis=0) @ h.to_world[:3, :3] + h.to_world[3, :3] for h in base.hair_prims()], axis=0)
hi = np.max([np.nanmax(h.points, axis=0) @ h.to_world[:3, :3] + h.to_world[3, :3] for h in base.hair_prims()], axis=0)
c2w = np.linalg.inv(view.world_to_camera)
eye, fwd = c2w[3, :3], -c2w[2, :3] / np.linalg.norm(c2w[2, :3])
target = eye + fwd * float(np.dot(0.5 * (lo + hi) - eye, fwd))
c2w[3, :3] = target + cfg["distance"] * (eye - target)
view = dataclasses.replace(view, world_to_camera=np.linalg.inv(c2w))
options = RenderOptions()
out = {}
names = list(cfg["configs"])
for name in [names[0]] + names:  # the first render warms up (texture loads, page cache)
    c0 = time.process_time()
    t0 = time.perf_counter()
    scene = apply_filters(base, diag, view, FilterSettings(**{k: tuple(v) if isinstance(v, list) else v
                                                              for k, v in cfg["configs"][name].items()}), options)
    scene.hair_prims()
    t1 = time.perf_counter()
    result = render_scene(scene, view, options)
    t2 = time.perf_counter()
    cpu = time.process_time() - c0
    fs = filter_stats(scene)
    np.save(cfg["images"] + "." + name.replace(" ", "_") + ".npy", result.rgba)
    times = result.stats["times"]
    out[name] = {"filters_s": t1 - t0, "tessellate_s": times["tessellate"], "raster_s": times["raster"],
                 "total_s": t2 - t0, "cpu_s": cpu, "hairs_total": result.stats["hairs_total"],
                 "hairs_tessellated": result.stats["hairs_rendered"], "segments": result.stats["segments"],
                 "fragments": result.stats["fragments"], "hairs_clipped": fs["hairs_clipped"],
                 "hairs_culled": fs["hairs_culled"], "hairs_lod_dropped": fs["hairs_lod_dropped"],
                 "lod_mean_fraction": fs["lod_mean_fraction"], "filter_time_s": fs["time_s"]}
_wall = sum(v["total_s"] for v in out.values())
_extra = {"configs": out, "resolution": [view.width, view.height]}
"""


def ensure_baked(work: Path, stage: Path) -> Path:
    """``filters_<stem>_baked.usdc``: the stage with its self-shadow bake (hair culling needs it), cached."""
    out = work / f"filters_{stage.stem}_baked.usdc"
    stamp = out.with_name(out.name + ".src")
    digest = _file_digest(stage) + (_file_digest(stage.with_name(stage.stem + "_geo.usdc"))
                                    if stage.with_name(stage.stem + "_geo.usdc").is_file() else "")
    if out.is_file() and stamp.is_file() and stamp.read_text().strip() == digest:
        return out
    _say(f"baking {stage.name} -> {out.name} ...")
    proc = subprocess.run([sys.executable, "-m", "hairusd.cli", "bake", str(stage), "--output", str(out)], cwd=work,
                          env=_clean_env(), capture_output=True, text=True)
    if proc.returncode != 0:
        raise SystemExit(f"bake failed:\n{proc.stderr.strip()}")
    stamp.write_text(digest + "\n")
    return out


@benchmark("filters", help="scene filters (clip, cull, LOD): time and hairs tessellated vs the image error each costs")
def bench_filters(args) -> dict:
    import numpy as np

    work = Path(args.work).resolve()
    work.mkdir(parents=True, exist_ok=True)
    stages = []
    for name in args.stages:
        src = REPO / "sample_stages" / f"{name}.usda"
        if args.hairs and name == "furball":
            src = ensure_sample_bench(work, "furball", args.hairs)
        stages.append((name if not (args.hairs and name == "furball") else f"furball {_hairs_label(args.hairs)}",
                       ensure_baked(work, src)))
    configs = {k: FILTER_CONFIGS[k] for k in FILTER_CONFIGS}
    record = {"benchmark": "filters", "repeat": args.repeat, "resolution": args.resolution, "cases": []}
    for label, path in stages:
        for view_name, distance in FILTER_VIEWS.items():
            images = work / f".filters_{os.getpid()}"
            cfg = {"configs": configs, "distance": distance, "resolution": args.resolution, "images": str(images)}
            runs = []
            for i in range(args.repeat):
                runs.append(run_child(FILTERS_CHILD, path, work, args=(json.dumps(cfg),)))
                _say(f"  {label} {view_name}: run {i + 1}/{args.repeat}: {runs[-1]['wall_s']:.2f} s")
            imgs = {}
            for name in configs:
                f = Path(f"{images}.{name.replace(' ', '_')}.npy")
                imgs[name] = np.load(f)
                f.unlink()
            full = imgs["full"]
            rows = {}
            for name in configs:
                per = [r["configs"][name] for r in runs]
                med = {k: statistics.median(p[k] for p in per) for k in ("filters_s", "tessellate_s", "raster_s",
                                                                           "total_s", "cpu_s")}
                one = per[0]
                diff = np.abs(imgs[name] - full)
                rows[name] = {**{k: one[k] for k in ("hairs_total", "hairs_tessellated", "segments", "fragments",
                                                     "hairs_clipped", "hairs_culled", "hairs_lod_dropped",
                                                     "lod_mean_fraction")},
                              **med, "mae": float(diff.mean()), "mae_rgb": float(diff[..., :3].mean()),
                              "p999_abs_error": float(np.quantile(diff, 0.999)),
                              "alpha_ratio": float(imgs[name][..., 3].sum() / max(full[..., 3].sum(), 1e-30))}
            case = {"stage": label, "path": str(path), "view": view_name, "distance": distance,
                    "resolution": runs[0]["resolution"], "configs": rows,
                    "others_cpu_median": _median([r.get("others_cpu") for r in runs])}
            record["cases"].append(case)
            print("\n" + filters_table(case))
    record["machine"] = machine(work)
    return record


def filters_table(case: dict) -> str:
    full = case["configs"]["full"]
    w, h = case["resolution"]
    lines = [f"{case['stage']}, {case['view']} view (camera {case['distance']:g}x its distance), {w}x{h}; "
             f"median of the runs; error against the full render",
             "", "| filters | hairs tessellated | segments | fragments | filters (s) | tessellate (s) | raster (s) "
             "| total (s) | CPU (s) | speed-up (CPU) | MAE | alpha |",
             "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for name, r in case["configs"].items():
        lines.append(f"| {name} | {r['hairs_tessellated']} | {_si(r['segments'])} | {_si(r['fragments'])} "
                     f"| {r['filters_s']:.3f} | {r['tessellate_s']:.3f} | {r['raster_s']:.3f} | {r['total_s']:.3f} "
                     f"| {r['cpu_s']:.3f} | {full['cpu_s'] / max(r['cpu_s'], 1e-9):.2f}x | {r['mae']:.4f} "
                     f"| {r['alpha_ratio']:.3f} |")
    return "\n".join(lines)


bench_filters.add_arguments = lambda p: (
    p.add_argument("--stages", nargs="+", default=["furball", "longhair"], choices=["furball", "longhair", "hairball"],
                   help="sample stages (default furball longhair); baked once into --work"),
    p.add_argument("--hairs", type=int, help="use the furball benchmark stage with this many hairs instead"),
    p.add_argument("--resolution", type=int, nargs=2, metavar=("W", "H"), help="default: the stage's (640 480)"),
)


# -- accuracy: time against error, the fast path against `hairusd render --reference` -----------------
ACCURACY_STAGES = ("hairball", "furball", "longhair")
ACCURACY_RESOLUTION = (160, 120)
DOLLY = """
def _dolly(base, view, distance):
    # the view moved along its axis about the point it looks at (the hair's centre): distance x as far
    if distance == 1.0:
        return view
    import dataclasses
    lo = np.min([np.nanmin(h.points, axis=0) @ h.to_world[:3, :3] + h.to_world[3, :3] for h in base.hair_prims()],
                axis=0)
    hi = np.max([np.nanmax(h.points, axis=0) @ h.to_world[:3, :3] + h.to_world[3, :3] for h in base.hair_prims()],
                axis=0)
    c2w = np.linalg.inv(view.world_to_camera)
    eye, fwd = c2w[3, :3], -c2w[2, :3] / np.linalg.norm(c2w[2, :3])
    target = eye + fwd * float(np.dot(0.5 * (lo + hi) - eye, fwd))
    c2w[3, :3] = target + distance * (eye - target)
    return dataclasses.replace(view, world_to_camera=np.linalg.inv(c2w))
"""
REFERENCE_VERSION = 1  # bump when the reference's look changes: cached reference images are rebuilt

REFERENCE_CHILD = """
import numpy as np
""" + DOLLY + """
import hairusd
from hairusd.errors import Diagnostics
from hairusd.render.frame import render
from hairusd.render.frame import render_scene
from hairusd.render.reference import REFERENCE_SPP, reference_options, shadow_volume
from hairusd.render.view import resolve_view
from hairusd.scene.pipeline import build_scene
cfg = json.loads(sys.argv[2])
_import_rss = _rss_mb()
t0 = time.perf_counter()
if cfg.get("distance", 1.0) == 1.0:  # what `hairusd render --reference` does
    result, view, scene = render(sys.argv[1], resolution=tuple(cfg["resolution"]), reference=True,
                                 diagnostics=Diagnostics(echo=False))
else:  # the same at a dollied camera
    diag = Diagnostics(echo=False)
    scene = build_scene(sys.argv[1], diagnostics=diag)
    view = _dolly(scene, resolve_view(scene.cameras(), scene.render_settings(), diag, None, None,
                                      tuple(cfg["resolution"])), cfg["distance"])
    result = render_scene(scene, view, reference_options(), spp=REFERENCE_SPP,
                          shadow_volume=shadow_volume(scene.hair_prims(), view, meshes=scene.meshes()))
_wall = time.perf_counter() - t0
np.save(cfg["save"], np.asarray(result.rgba, np.float32))
_extra = {"times": result.stats["times"], "hairs_rendered": result.stats["hairs_rendered"]}
"""


def ensure_reference_image(work: Path, stage: Path, res: tuple[int, int], distance: float = 1.0) -> tuple[Path, dict]:
    """``work/reference/<stage>_<W>x<H>.npy``: the stage's `--reference` render (premultiplied RGBA), built
    once (tens of seconds at 160x120) and cached with what it was made from and how long it took."""
    out = work / "reference"
    out.mkdir(parents=True, exist_ok=True)
    path = out / (f"{stage.stem}_{res[0]}x{res[1]}" + (f"_d{distance:g}" if distance != 1.0 else "") + ".npy")
    meta = path.with_suffix(".json")
    src = stage.with_name(stage.name + ".src")
    digest = f"v{REFERENCE_VERSION} " + _file_digest(stage) + (" " + src.read_text().strip() if src.is_file() else "")
    if path.is_file() and meta.is_file():
        info = json.loads(meta.read_text())
        if info.get("digest") == digest:
            return path, info
    _say(f"rendering the reference of {stage.name} at {res[0]}x{res[1]}"
         + (f", camera at {distance:g}x its distance" if distance != 1.0 else "") + " (once; cached) ...")
    tmp = path.with_name(f".{path.stem}.tmp{os.getpid()}.npy")
    r = run_child(REFERENCE_CHILD, stage, work, timeout=1800,
                  args=(json.dumps({"resolution": list(res), "save": str(tmp), "distance": distance}),))
    os.replace(tmp, path)
    info = {"digest": digest, "wall_s": r["wall_s"], "times": r["times"], "peak_rss_mb": r["peak_rss_mb"],
            "others_cpu": r["others_cpu"], "hairs_rendered": r["hairs_rendered"]}
    meta.write_text(json.dumps(info, indent=1) + "\n")
    _say(f"  reference in {r['wall_s']:.1f} s")
    return path, info


ACCURACY_CHILD = """
import numpy as np
""" + DOLLY + """
import hairusd
from hairusd.errors import Diagnostics
from hairusd.render.delegate import RenderOptions
from hairusd.render.frame import render_scene
from hairusd.render.view import resolve_view
from hairusd.scene.filters import FilterSettings, apply_filters, filter_stats
from hairusd.scene.pipeline import build_scene
cfg = json.loads(sys.argv[2])
_import_rss = _rss_mb()
diag = Diagnostics(echo=False)
base = build_scene(sys.argv[1], diagnostics=diag)
base.hair_prims()
view = _dolly(base, resolve_view(base.cameras(), base.render_settings(), diag, None, None, tuple(cfg["resolution"])),
              cfg.get("distance", 1.0))
out = {}
names = list(cfg["configs"])
for i, name in enumerate([names[0]] + names):  # the first render warms up (texture loads, page cache)
    c = cfg["configs"][name]
    options = RenderOptions(**c.get("options", {}))
    settings = FilterSettings(**{k: tuple(v) if isinstance(v, list) else v for k, v in c.get("filters", {}).items()})
    c0 = time.process_time()
    t0 = time.perf_counter()
    scene = apply_filters(base, diag, view, settings, options)
    scene.hair_prims()
    t1 = time.perf_counter()
    result = render_scene(scene, view, options)
    t2 = time.perf_counter()
    cpu = time.process_time() - c0
    if i == 0:
        continue
    fs = filter_stats(scene)
    np.save(cfg["images"] + "." + str(names.index(name)) + ".npy", np.asarray(result.rgba, np.float32))
    times = result.stats["times"]
    out[name] = {"filters_s": t1 - t0, "tessellate_s": times["tessellate"], "raster_s": times["raster"],
                 "total_s": t2 - t0, "cpu_s": cpu, "hairs_tessellated": result.stats["hairs_rendered"],
                 "segments": result.stats["segments"], "fragments": result.stats["fragments"],
                 "hairs_culled": fs["hairs_culled"], "hairs_lod_dropped": fs["hairs_lod_dropped"],
                 "hairs_clipped": fs["hairs_clipped"], "self_shadow": result.stats.get("self_shadow")}
import dataclasses
_extra = {"configs": out, "resolution": [view.width, view.height], "defaults": dataclasses.asdict(RenderOptions())}
if cfg.get("time_bake"):  # what the bake costs (the voxel method's price, once per stage and frame)
    from hairusd.bake.selfshadow import bake_scene
    t0 = time.perf_counter()
    bake_scene(base)
    _extra["bake_s"] = time.perf_counter() - t0
_wall = sum(v["total_s"] for v in out.values())
"""


def _srgb(rgba):
    """Premultiplied linear RGBA over black as the PNG shows it: sRGB in [0, 1] (FLIP's LDR input)."""
    import numpy as np
    c = np.clip(rgba[..., :3].astype(np.float64), 0.0, 1.0)
    return np.where(c <= 0.0031308, 12.92 * c, 1.055 * c ** (1 / 2.4) - 0.055).astype(np.float32)


def _flip(reference, test) -> float | None:
    """Mean LDR FLIP (NVIDIA's flip-evaluator, default 67 pixels per degree) of the images over black; None
    when the package is not installed."""
    try:
        import flip_evaluator
    except ImportError:
        return None
    import numpy as np
    ref, tst = _srgb(reference), _srgb(test)
    _, mean, _ = flip_evaluator.evaluate(np.ascontiguousarray(ref), np.ascontiguousarray(tst), "LDR",
                                         inputsRGB=True, applyMagma=False)
    return float(mean)


def _errors(img, ref) -> dict:
    import numpy as np
    diff = np.abs(img.astype(np.float64) - ref)
    return {"mae": float(diff.mean()), "flip": _flip(ref, img),
            "light_ratio": float(img[..., :3].sum() / max(float(ref[..., :3].sum()), 1e-30)),
            "alpha_ratio": float(img[..., 3].sum() / max(float(ref[..., 3].sum()), 1e-30))}


def accuracy_case(work: Path, label: str, stage: Path, configs: dict, baseline: str | None, repeat: int,
                  res: tuple[int, int] = ACCURACY_RESOLUTION, time_bake: bool = False, distance: float = 1.0) -> dict:
    """Every config of one stage rendered in fresh processes (interleaved, `repeat` rounds), timed, and
    compared with the stage's reference render (and with the `baseline` config's image, if given)."""
    import numpy as np
    ref_path, ref_info = ensure_reference_image(work, stage, res, distance)
    ref = np.load(ref_path).astype(np.float64)
    images = work / f".accuracy_{os.getpid()}"
    cfg = {"configs": configs, "resolution": list(res), "images": str(images), "time_bake": time_bake,
           "distance": distance}
    runs = []
    for i in range(repeat):
        runs.append(run_child(ACCURACY_CHILD, stage, work, timeout=900, args=(json.dumps(cfg),)))
        _say(f"  {label}: run {i + 1}/{repeat}: {runs[-1]['wall_s']:.2f} s")
    imgs = {}
    for k, name in enumerate(configs):
        f = Path(f"{images}.{k}.npy")
        imgs[name] = np.load(f)
        f.unlink()
    rows = {}
    for name in configs:
        per = [r["configs"][name] for r in runs]
        med = {k: statistics.median(p[k] for p in per) for k in ("filters_s", "tessellate_s", "raster_s",
                                                                   "total_s", "cpu_s")}
        one = per[0]
        rows[name] = {"config": configs[name],
                      **{k: one[k] for k in ("hairs_tessellated", "segments", "fragments", "hairs_culled",
                                             "hairs_lod_dropped", "hairs_clipped", "self_shadow")},
                      **med, "vs_reference": _errors(imgs[name], ref),
                      "vs_baseline": _errors(imgs[name], imgs[baseline].astype(np.float64))
                      if baseline and name != baseline else None}
    case = {"stage": label, "path": str(stage), "resolution": list(res), "distance": distance, "baseline": baseline,
            "configs": rows, "runs": [{"wall_s": r["wall_s"], "others_cpu": r.get("others_cpu")} for r in runs],
            "reference": ref_info, "others_cpu_median": _median([r.get("others_cpu") for r in runs]),
            "render_defaults": runs[0]["defaults"]}
    if time_bake:
        case["bake_s_median"] = statistics.median(r["bake_s"] for r in runs)
    return case


def _accuracy_stages(work: Path, names) -> list[tuple[str, Path]]:
    return [(name, ensure_baked(work, REPO / "sample_stages" / f"{name}.usda")) for name in names]


TOLERANCES = (0.1, 0.25, 0.5, 1.0, 2.0, 4.0)
# at 160x120 the sample stages' spans are a pixel or two long and every setting gives one piece per
# span: a close-up at 320x240 (the camera at 0.4x its distance) is where the knobs act
TOLERANCE_RESOLUTION = (320, 240)
TOLERANCE_DISTANCE = 0.4
MAX_PIECES = (4.0, 8.0, 16.0, 32.0, 0.0)  # 0: off


def tolerance_configs() -> dict:
    d = RENDER_OPTIONS_DEFAULTS
    configs = {"converged (tolerance 0.02, piece 2)": {"options": {"tolerance_px": 0.02, "max_piece_px": 2.0}}}
    for t in TOLERANCES:
        name = f"tolerance {t:g}" + (" (default)" if t == d["tolerance_px"] else "")
        configs[name] = {"options": {"tolerance_px": t}}
    for p in MAX_PIECES:
        if p == d["max_piece_px"]:
            continue  # the default row of the tolerance sweep
        configs[f"max piece {p:g}" if p else "max piece off"] = {"options": {"max_piece_px": p}}
    return configs


RENDER_OPTIONS_DEFAULTS = {"tolerance_px": 0.5, "max_piece_px": 16.0}  # checked against RenderOptions() (bench_tolerance)


@benchmark("tolerance", help="tessellation tolerance and max piece length: time and error against the reference")
def bench_tolerance(args) -> dict:
    work = Path(args.work).resolve()
    work.mkdir(parents=True, exist_ok=True)
    record = {"benchmark": "tolerance", "repeat": args.repeat, "cases": [],
              "note": "scene filters and self-shadowing at their defaults (the stages baked); only the knob varies"}
    for name, path in _accuracy_stages(work, args.stages):
        case = accuracy_case(work, name, path, tolerance_configs(), "converged (tolerance 0.02, piece 2)",
                             args.repeat, res=TOLERANCE_RESOLUTION, distance=TOLERANCE_DISTANCE)
        wrong = {k: (v, case["render_defaults"].get(k)) for k, v in RENDER_OPTIONS_DEFAULTS.items()
                 if case["render_defaults"].get(k) != v}
        if wrong:
            raise SystemExit(f"RenderOptions defaults changed (bench.py's, the library's): {wrong}; "
                             "update RENDER_OPTIONS_DEFAULTS")
        record["cases"].append(case)
        print("\n" + accuracy_table(case, "setting"))
    record["machine"] = machine(work)
    return record


CULL_ANGLES = ((45.0, 90.0), (60.0, 100.0), (90.0, 125.0), (110.0, 150.0), (135.0, 180.0))
LOD_DENSITIES = (2.0, 4.0, 8.0, 16.0, 32.0, 64.0)


def filter_curve_configs() -> dict:
    configs = {"no filters": {"filters": {"clip": False, "cull": False, "lod": False}},
               "clip only": {"filters": {"clip": True, "cull": False, "lod": False}},
               "cull per hairtype (default)": {"filters": {"clip": True, "cull": True, "lod": False}}}
    for lo, hi in CULL_ANGLES:
        configs[f"cull {lo:g}-{hi:g}"] = {"filters": {"clip": True, "cull": True, "lod": False,
                                                      "cull_angles": [lo, hi]}}
    for dens in LOD_DENSITIES:
        configs[f"LOD {dens:g}" + (" (default)" if dens == 16.0 else "")] = {
            "filters": {"clip": True, "cull": False, "lod": True, "lod_hairs_per_pixel": dens}}
    configs["all defaults"] = {"filters": {}}
    return configs


@benchmark("cull-lod", help="culling angles and LOD densities: time and error against the reference and the unfiltered render")
def bench_cull_lod(args) -> dict:
    work = Path(args.work).resolve()
    work.mkdir(parents=True, exist_ok=True)
    record = {"benchmark": "cull-lod", "repeat": args.repeat, "cases": []}
    for name, path in _accuracy_stages(work, args.stages):
        case = accuracy_case(work, name, path, filter_curve_configs(), "no filters", args.repeat)
        record["cases"].append(case)
        print("\n" + accuracy_table(case, "filters"))
    record["machine"] = machine(work)
    return record


SELF_SHADOW_CONFIGS = {
    "none": {"options": {"self_shadow": "none"}, "filters": {"clip": True, "cull": False, "lod": False}},
    "skin normal": {"options": {"self_shadow": "skin"}, "filters": {"clip": True, "cull": False, "lod": False}},
    "voxel bake": {"options": {"self_shadow": "bake"}, "filters": {"clip": True, "cull": False, "lod": False}},
}


@benchmark("selfshadow", help="self-shadow methods (none, skin normal, voxel bake): time and error against the reference")
def bench_selfshadow(args) -> dict:
    work = Path(args.work).resolve()
    work.mkdir(parents=True, exist_ok=True)
    record = {"benchmark": "selfshadow", "repeat": args.repeat, "cases": [],
              "note": "clipping on, culling and LOD off in every row (culling needs the bake): only the "
                      "self-shadow method differs"}
    for name, path in _accuracy_stages(work, args.stages):
        case = accuracy_case(work, name, path, SELF_SHADOW_CONFIGS, None, args.repeat, time_bake=True)
        record["cases"].append(case)
        print("\n" + accuracy_table(case, "self-shadow method"))
    record["machine"] = machine(work)
    return record


def _accuracy_args(p):
    p.add_argument("--stages", nargs="+", default=list(ACCURACY_STAGES), choices=list(ACCURACY_STAGES),
                   help="sample stages (default: all three), baked once into --work")


for _fn in (bench_tolerance, bench_cull_lod, bench_selfshadow):
    _fn.add_arguments = _accuracy_args


def _e(err: dict | None, key: str, spec: str) -> str:
    return "–" if not err or err.get(key) is None else format(err[key], spec)


def accuracy_table(case: dict, what: str) -> str:
    w, h = case["resolution"]
    base = case.get("baseline")
    ref = case["reference"]
    first = next(iter(case["configs"].values()))
    d = case.get("distance", 1.0)
    lines = [f"**{case['stage']}**, {w}x{h}" + (f", close-up (camera at {d:g}x its distance)" if d != 1.0 else "")
             + f"; reference render {ref['wall_s']:.1f} s; medians of the runs"
             + (f"; `vs {base}`: error against that row's image" if base else ""), "",
             f"| {what} | hairs | segments | fragments | render (s) | tessellate (s) | CPU (s) | speed-up (CPU) "
             "| MAE | FLIP | light | alpha |" + (" MAE vs baseline | FLIP vs baseline |" if base else ""),
             "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|" + ("---:|---:|" if base else "")]
    ref_cpu = case["configs"][base]["cpu_s"] if base else first["cpu_s"]
    for name, r in case["configs"].items():
        v = r["vs_reference"]
        lines.append(f"| {name} | {_si(r['hairs_tessellated'])} | {_si(r['segments'])} | {_si(r['fragments'])} "
                     f"| {r['total_s']:.3f} | {r['tessellate_s']:.3f} | {r['cpu_s']:.3f} "
                     f"| {ref_cpu / max(r['cpu_s'], 1e-9):.2f}x | {_e(v, 'mae', '.4f')} | {_e(v, 'flip', '.4f')} "
                     f"| {_e(v, 'light_ratio', '.3f')} | {_e(v, 'alpha_ratio', '.3f')} |"
                     + (f" {_e(r['vs_baseline'], 'mae', '.4f')} | {_e(r['vs_baseline'], 'flip', '.4f')} |"
                        if base else ""))
    if "bake_s_median" in case:
        lines += ["", f"The voxel bake itself (`bake_scene`, default resolution, K = 64): "
                      f"{case['bake_s_median']:.2f} s, once per stage (and frame) and not in the render times."]
    return "\n".join(lines)


def _plot_accuracy(records: dict, out: Path) -> str | None:
    """MAE against the reference over render CPU time: tolerance, max piece, cull angles, LOD density."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    panels = []
    tol, cl, ss = records.get("tolerance"), records.get("cull-lod"), records.get("selfshadow")
    vs_base = (("vs_reference", "mae", "MAE vs the reference"), ("vs_baseline", "mae", "MAE vs the baseline row"))
    if tol:
        panels.append(("tessellation tolerance (px)", tol, lambda n: n.startswith("tolerance"),
                       lambda n, c: f"{c['config']['options']['tolerance_px']:g}", vs_base, "converged tessellation"))
        panels.append(("max piece length (px)", tol, lambda n: n.startswith("max piece") or "(default)" in n,
                       lambda n, c: "off" if c["config"]["options"].get("max_piece_px", 16.0) == 0 else
                       f"{c['config']['options'].get('max_piece_px', 16.0):g}", vs_base, "converged tessellation"))
    if cl:
        panels.append(("cull angles (fade-cull, deg)", cl, lambda n: n.startswith("cull") or n == "clip only",
                       lambda n, c: "off" if n == "clip only" else "hairtype" if "hairtype" in n else n[5:],
                       vs_base, "no filters"))
        panels.append(("LOD density (hairs per pixel)", cl, lambda n: n.startswith("LOD") or n == "clip only",
                       lambda n, c: "off" if n == "clip only" else f"{c['config']['filters']['lod_hairs_per_pixel']:g}",
                       vs_base, "no filters"))
    if ss:
        panels.append(("self-shadow method", ss, lambda n: True, lambda n, c: n.split()[0],
                       (("vs_reference", "mae", "MAE vs the reference"), ("vs_reference", "flip", "FLIP vs the reference")),
                       None))
    if not panels:
        return None
    fig, axes = plt.subplots(2, len(panels), figsize=(4.4 * len(panels), 7.6), squeeze=False)
    for col, (title, rec, pick, label, rows_spec, base_name) in enumerate(panels):
        for row, (key, metric, ylabel) in enumerate(rows_spec):
            ax = axes[row][col]
            all_xs = []
            for i, case in enumerate(rec["cases"]):
                rows = [(n, c) for n, c in case["configs"].items() if pick(n) and c.get(key)
                        and c[key].get(metric) is not None]
                xs = [c["cpu_s"] for _, c in rows]
                all_xs += xs
                ys = [c[key][metric] for _, c in rows]
                ax.plot(xs, ys, "o", color=f"C{i}", label=case["stage"])
                for (n, c), x, y in zip(rows, xs, ys):
                    ax.annotate(label(n, c), (x, y), textcoords="offset points", xytext=(3, 3), fontsize=7,
                                color=f"C{i}")
            ax.set_xscale("log")
            if all_xs:
                ax.set_xlim(min(all_xs) / 1.15, max(all_xs) * 1.15)  # the ticks' range: the data's, padded
            _plain_log_ticks(ax, all_xs)
            ax.set_xlabel("render CPU seconds (median)")
            ax.set_ylabel(ylabel + (" (premult. RGBA)" if metric == "mae" else " (mean, LDR)"))
            ax.set_title(title + (": baseline " + base_name if key == "vs_baseline" else ""), fontsize=9)
            ax.grid(True, which="both", alpha=0.3)
            ax.legend(fontsize=7)
    fig.suptitle("hairusd render: time against error for each knob (sample stages baked; tessellation: 320x240 "
                 "close-up, filters and self-shadow: 160x120)")
    fig.tight_layout()
    name = "accuracy_knobs.png"
    fig.savefig(out / name, dpi=110)
    plt.close(fig)
    return name


def accuracy_markdown(records: dict, plots: dict) -> list[str]:
    """The report's accuracy sections (each only when its record is there)."""
    doc = []
    if not any(records.get(k) for k in ("tolerance", "cull-lod", "selfshadow")):
        return doc
    doc += ["## Speed against error (issue 7)", "",
            "Each knob on its own (the rest as each section says), on the sample stages baked (`hairusd bake`, "
            "cached in the work folder), at 160x120 (the tessellation sweep: a 320x240 close-up). Error: mean absolute error (MAE) of premultiplied linear RGBA against "
            "the stage's `hairusd render --reference` image at the same camera and resolution (every hair, "
            "uniform fine tessellation, exact compositing, 16 spp, self-shadowing counted through the actual "
            "strands; cached in `bench_out/reference/`), and mean FLIP (NVIDIA's `flip-evaluator`, LDR, 67 "
            "pixels per degree) of the two images over black in sRGB, as the PNGs show them. `light` and "
            "`alpha`: the image's sum of RGB and of alpha over the reference's. Times: the render (filters + "
            "tessellation + raster) in a warm process, median of the fresh-process runs; at this size they are "
            "tens of milliseconds and noisy, the segment and fragment counts are exact. Commands: `python "
            "tools/bench.py tolerance|cull-lod|selfshadow`, or `python tools/bench.py report --sections "
            "tolerance,cull-lod,selfshadow` to merge them into this report.", ""]
    if plots.get("accuracy_knobs"):
        doc += [f"![time against error per knob]({plots['accuracy_knobs']})", ""]
    tol = records.get("tolerance")
    if tol:
        doc += ["### Tessellation: `tolerance_px` and `max_piece_px`", "",
                "Adaptive tessellation splits each segment until its projected control polygon is within "
                "`tolerance_px` of the chord, and no piece is longer than `max_piece_px` on screen (shading is "
                "per vertex). At 160x120 the sample stages' spans are a pixel or two long and every setting gives "
                "the same pieces, so this sweep is a close-up: 320x240 with the camera at 0.4x its distance "
                "(reference at the same view). `vs baseline`: against the same fast path with a converged tessellation "
                "(tolerance 0.02 px, pieces <= 2 px), which isolates the knob from the other approximations "
                "(self-shadow model, culling, LOD), whose error is the floor of the MAE column.", ""]
        for case in tol["cases"]:
            doc += [accuracy_table(case, "setting"), ""]
    cl = records.get("cull-lod")
    if cl:
        doc += ["### Culling angles and LOD density", "",
                "Hair culling by the baked self-shadow normal (fade from the first angle to the second, between "
                "the normal and the view; `per hairtype` is each hairtype's `cullFadeAngle`/`cullAngle`) with LOD "
                "off, and LOD at several densities (hairs kept per pixel where denser) with culling off; clipping "
                "on in both. `vs baseline`: against the unfiltered render (`no filters`), i.e. what the filter "
                "alone changes; MAE: against the reference, where the self-shadow model's error is the floor. "
                "The same filters at 640x480 and other camera distances: `python tools/bench.py filters`.", ""]
        for case in cl["cases"]:
            doc += [accuracy_table(case, "filters"), ""]
    ss = records.get("selfshadow")
    if ss:
        doc += ["### Self-shadow method: none, skin normal, voxel bake", "",
                "`--self-shadow none|skin|bake`. Skin normal: the sphere model with the normal of the skin "
                "vertex nearest each root (the stage's meshes; the first segment's direction where there is "
                "none) and as depth the share of the hair's width x length above the point's height over the skin, "
                "scaled by the hair layer's optical depth ((pi/4) x hair area per skin area, the density from the "
                "roots near each root, the area thinned by (R / (R + height))^2 with the skin mesh's curvature 1/R "
                "under the root): no bake, computed at render "
                "time (in the tessellate time). Voxel bake: the stage's `hairusd bake` data. Clipping on, culling "
                "and LOD off in every row, so that only the self-shadowing differs. The plot's last column: "
                "these rows, MAE and FLIP against CPU time.", ""]
        for case in ss["cases"]:
            doc += [accuracy_table(case, "self-shadow method"), ""]
    return doc


# -- command line ---------------------------------------------------------------------------------
def build_parser() -> argparse.ArgumentParser:
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--work", default="bench_out", help="folder for generated stages (default bench_out/)")
    common.add_argument("--repeat", type=int, default=None,
                        help="fresh-process repetitions (default 5 for read, 3 for render/bake/report, 1 with --quick)")
    common.add_argument("--json", metavar="FILE", help="write the results as JSON")
    common.add_argument("--wait-quiet", type=float, default=30.0, metavar="S",
                        help="wait up to S s before each run for an idle machine, 20 S in all (default 30; 0: no)")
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
    if argv[:1] == ["_bake_reference"]:  # internal: the bake's brute-force reference (see build_bake_reference)
        extra = {"n_dirs": int(argv[5])} if len(argv) > 5 else {}
        print(json.dumps(build_bake_reference(argv[1], argv[2], int(argv[3]), int(argv[4]), **extra)))
        return 0
    args = build_parser().parse_args(argv)
    if args.repeat is None:
        args.repeat = 1 if getattr(args, "quick", False) else 5 if args.command == "read" else 3
    QUIET["wait_s"] = max(0.0, args.wait_quiet)
    QUIET["budget_s"] = 20.0 * QUIET["wait_s"]
    if args.command in ("read", "render", "bake", "report", "tolerance", "cull-lod", "selfshadow") and \
            not getattr(args, "from_json", None):
        snapshot_hairusd(Path(args.work).resolve())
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
