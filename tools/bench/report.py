"""The report: runs the sections (or some of them, merged into the earlier results) and writes
docs/bench/README.md, results.json and the plots. ``--from RESULTS.json`` re-renders an earlier run
without measuring."""
from __future__ import annotations

import argparse
import json
import os
import platform
import re
import statistics
import time
from pathlib import Path

from bench import accuracy, bake, plots, read, render
from bench.harness import QUIET, REPO, say

HELP = "run every benchmark section and write docs/bench/README.md with plots"
DOCS = REPO / "docs" / "bench"
SECTIONS = ("read", "render", "bake", "tolerance", "cull-lod", "selfshadow")


def add_arguments(p):
    p.add_argument("--quick", action="store_true", help="fewer repetitions and cases (see render/bake --quick)")
    p.add_argument("--out", default=str(DOCS), help=f"report folder (default {DOCS.relative_to(REPO)})")
    p.add_argument("--from", dest="from_json", metavar="RESULTS.json",
                   help="re-render the report from an earlier run's results.json (no measuring)")
    p.add_argument("--sections", metavar="A,B",
                   help="run only these sections (" + ",".join(SECTIONS) + ") and merge them into the "
                        "existing results.json under --out, then rewrite README.md from it")


def _run_section(name: str, common: dict) -> dict:
    t0 = time.perf_counter()
    if name == "read":
        rec = read.run(argparse.Namespace(**common, hairs=1_000_000, points=16))
    elif name == "render":
        rec = render.run(argparse.Namespace(**common, opt_hairs=20_000, opt_resolution=[640, 480]))
    elif name == "bake":
        rec = bake.run(argparse.Namespace(**common, accuracy_hairs=1_000_000, accuracy_width_scale=0.05,
                                          samples=None))
    else:
        fn = {"tolerance": accuracy.run_tolerance, "cull-lod": accuracy.run_cull_lod,
              "selfshadow": accuracy.run_selfshadow}[name]
        rec = fn(argparse.Namespace(**common, stages=list(accuracy.STAGES)))
    rec["section_elapsed_s"] = time.perf_counter() - t0
    rec["section_date"] = time.strftime("%Y-%m-%d %H:%M")
    return rec


def _command(args, sections: list[str] | None = None) -> str:
    return "python tools/bench.py report" + (" --sections " + ",".join(sections) if sections else "") + \
        (" --quick" if args.quick else "") + (f" --repeat {args.repeat}" if args.repeat != 3 else "")


def run(args) -> dict:
    out = Path(args.out).resolve()
    out.mkdir(parents=True, exist_ok=True)
    if args.from_json:  # re-render the markdown and plots of an earlier run
        rec = json.loads(Path(args.from_json).read_text())
        records = {k: rec[k] for k in SECTIONS if k in rec}
        return write_report(records, out, rec["elapsed_s"], rec.get("command", "python tools/bench.py report"),
                            rec.get("wait_quiet_s", QUIET["wait_s"]))
    common = dict(work=args.work, repeat=args.repeat, json=None, quick=args.quick, wait_quiet=args.wait_quiet)
    if args.sections:  # run only these, merged into the report's existing results.json
        names = [n.strip() for n in args.sections.split(",") if n.strip()]
        unknown = [n for n in names if n not in SECTIONS]
        if unknown:
            raise SystemExit(f"--sections: unknown {', '.join(unknown)} (known: {', '.join(SECTIONS)})")
        prev_path = out / "results.json"
        prev = json.loads(prev_path.read_text()) if prev_path.is_file() else {}
        records = {k: prev[k] for k in SECTIONS if k in prev}
        for name in names:
            say(f"== {name}")
            records[name] = _run_section(name, common)
            records[name]["section_command"] = _command(args, names)
        return write_report(records, out, prev.get("elapsed_s", 0.0), prev.get("command", "(sections only)"),
                            prev.get("wait_quiet_s", QUIET["wait_s"]))
    t0 = time.perf_counter()
    records = {}
    for name in SECTIONS:
        say(f"== {name}")
        records[name] = _run_section(name, common)
    return write_report(records, out, time.perf_counter() - t0, _command(args), QUIET["wait_s"])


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


def _header(records: dict, m: dict, elapsed: float, cmd: str) -> list[str]:
    doc = [
        "# hairusd benchmarks", "",
        f"Generated by `{cmd}` (from the repository root, after `pip install --no-build-isolation "
        f"-Cbuild-dir=build/bench '.[bench]'`: matplotlib for the plots, flip-evaluator for FLIP) in "
        f"{elapsed / 60:.1f} min. Do not edit by hand; rerun the command.", "",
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
        "merges them into `results.json` (the others keep their numbers; each section says when it ran). The "
        "benchmark's code is the package `tools/bench/` (harness, child programs, ground truth, metrics, plots, "
        "this report).", "",
    ]
    later = [f"`{k}`: {records[k]['section_date']}, {records[k]['section_elapsed_s'] / 60:.1f} min, by "
             f"`{records[k]['section_command']}`" for k in SECTIONS
             if k in records and records[k].get("section_command")]
    if later:
        doc += ["Sections rerun since: " + "; ".join(later) + ".", ""]
    return doc


def _load_table(records: dict, wait_s: float) -> list[str]:
    doc = ["## Machine load", "",
           "Other processes' CPU use while each measured process ran, in CPUs (busy time of the whole machine "
           "from /proc/stat minus the measured process's own CPU time, over its wall time; this machine has "
           f"{os.cpu_count()}). Above ~0.2 something else shared the CPUs and that run's times are inflated. Each "
           f"run first waited up to {wait_s:.0f} s for an idle machine (20x that in all). Even with nothing else "
           "measured on the guest, whole runs of this report on this VM have differed by up to ~40% in places "
           "(the host's contention is invisible from inside): compare numbers within one run, and read the `min` "
           "columns as the less disturbed estimate.", "",
           "| benchmark | runs | median | max | runs above 0.2 |", "|---|---:|---:|---:|---:|"]
    for name, rec in records.items():
        ls = _loads(rec)
        if ls:
            doc.append(f"| {name} | {len(ls)} | {statistics.median(ls):.2f} | {max(ls):.2f} "
                       f"| {sum(v > 0.2 for v in ls)} |")
    doc.append("")
    return doc


def write_report(records: dict, out: Path, elapsed: float, cmd: str, wait_s: float) -> dict:
    """docs/bench/README.md, results.json and the plots from the sections' records (each one optional)."""
    figures = {"render_scaling": plots.render_scaling(records["render"], out) if "render" in records else None,
               "bake_tradeoff": plots.bake_speed_vs_error(records["bake"], out) if "bake" in records else None,
               "bake_transmittance": plots.bake_transmittance(records["bake"], out) if "bake" in records else None,
               # (that plot needs the bake's reference rays in --work: without them, the committed plot stays)
               "accuracy_knobs": plots.accuracy_knobs(records, out)}
    if not figures["bake_transmittance"] and "bake" in records and (out / "bake_transmittance.png").is_file():
        figures["bake_transmittance"] = "bake_transmittance.png"
    m = next((records[k]["machine"] for k in SECTIONS if k in records), {})
    doc = _header(records, m, elapsed, cmd)
    if "render" in records:
        doc += ["## Render (issue 4)", "", render.markdown(records["render"], figures), ""]
    if "bake" in records:
        doc += ["## Bake (issue 3)", "", bake.markdown(records["bake"], figures), ""]
    if figures.get("bake_transmittance"):
        doc += [f"![transmittance scatter]({figures['bake_transmittance']})", ""]
    doc += accuracy.markdown(records, figures)
    if "read" in records:
        doc += ["## Read", "", read.markdown(records["read"]), ""]
    doc += _load_table(records, wait_s)
    (out / "README.md").write_text("\n".join(doc))
    rec = {"benchmark": "report", "command": cmd, "elapsed_s": elapsed, "wait_quiet_s": wait_s, "machine": m,
           "plots": figures, **records}
    text = json.dumps(rec, indent=1)
    text = re.sub(r"\[\s+([-+0-9.eE,\s]+?)\s+\]", lambda mt: "[" + " ".join(mt.group(1).split()) + "]", text)
    (out / "results.json").write_text(text + "\n")  # numeric lists on one line each
    say(f"wrote {out / 'README.md'} ({elapsed / 60:.1f} min)")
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
