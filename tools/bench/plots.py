"""The report's plots (matplotlib, from ``pip install '.[bench]'``): each takes the sections' records,
writes one PNG into the report folder and returns its name, or None when the records lack its data."""
from __future__ import annotations

import json
from pathlib import Path

from bench.fmt import hairs_label, si


def _pyplot():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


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
    ax.xaxis.set_major_formatter(FuncFormatter(lambda v, _: si(v)))


def render_scaling(record: dict, out: Path) -> str | None:
    plt = _pyplot()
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


def bake_speed_vs_error(record: dict, out: Path) -> str | None:
    plt = _pyplot()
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
    fig.suptitle(f"hairusd bake: speed vs error ({hairs_label(record['accuracy_hairs'])}-hair furball, "
                 "against the brute-force reference)")
    fig.tight_layout()
    name = "bake_speed_vs_error.png"
    fig.savefig(out / name, dpi=110)
    plt.close(fig)
    return name


def bake_transmittance(record: dict, out: Path) -> str | None:
    plt = _pyplot()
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


def accuracy_knobs(records: dict, out: Path) -> str | None:
    """MAE against the reference over render CPU time: tolerance, max piece, cull angles, LOD density."""
    plt = _pyplot()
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
                       (("vs_reference", "mae", "MAE vs the reference"),
                        ("vs_reference", "flip", "FLIP vs the reference")),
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
