"""The preview benchmark: ``hairusd preview`` on a baked furball stage, offscreen: imports, load and first
frame in a fresh process (bench.children.preview_first_frame), and ``hairusd preview --screenshot`` end to
end."""
from __future__ import annotations

import statistics
import subprocess
import sys
import time
from pathlib import Path

from bench.harness import child_env, machine, run_child, summarise
from bench.stages import ensure_baked_furball

HELP = "hairusd preview: load and first frame of a baked furball stage, offscreen"


def add_arguments(p):
    p.add_argument("--hairs", type=int, default=1_000_000, help="hairs in the furball stage (default 1000000)")
    p.add_argument("--size", type=int, nargs=2, default=(1280, 720), metavar=("W", "H"),
                   help="window size (default 1280 720)")


def _screenshot(path: Path, work: Path, w: int, h: int) -> float:
    """`hairusd preview --screenshot` in a fresh process: its wall seconds."""
    out = work / "bench_preview.png"
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", "hairusd.cli", "preview", str(path), "--screenshot", str(out),
                           "--size", str(w), str(h)], cwd=work, env=child_env(), capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise SystemExit(f"hairusd preview failed ({proc.returncode}):\n{proc.stderr.strip()}")
    return wall


def run(args) -> dict:
    work = Path(args.work).resolve()
    work.mkdir(parents=True, exist_ok=True)
    path = ensure_baked_furball(work, args.hairs)
    w, h = args.size
    runs, cli = [], []
    for i in range(args.repeat):
        r = run_child("preview_first_frame", path, work, args=(w, h))
        runs.append(r)
        cli.append(_screenshot(path, work, w, h))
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
