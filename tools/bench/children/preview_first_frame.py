"""preview: ``hairusd preview`` offscreen, its load and first frame (imports timed apart). argv: STAGE W H."""
import sys
import time

_t = time.perf_counter()
import hairusd  # noqa: E402,F401
import pyvista.plotting  # noqa: E402,F401
from hairusd import preview  # noqa: E402
from hairusd.preview import viewer  # noqa: E402,F401  (pyvista and VTK's rendering modules)

from bench.children.measure import emit, rss_mb  # noqa: E402

IMPORT_S = time.perf_counter() - _t


def main(stage: str, width: str, height: str) -> None:
    import_rss = rss_mb()
    t0 = time.perf_counter()
    win = preview.open_preview(stage, off_screen=True, size=(int(width), int(height)))
    t1 = time.perf_counter()
    img = win.render_image()
    t2 = time.perf_counter()
    caps = win.plotter.ren_win.ReportCapabilities()
    renderer = next((line.split(":", 1)[1].strip() for line in caps.splitlines() if "renderer string" in line), "")
    emit(t2 - t0, import_rss, {
        "import_s": IMPORT_S, "load_s": t1 - t0, "first_frame_s": t2 - t1, "phases_s": win.times,
        "hairs_total": win.hair.hairs_total, "hairs_drawn": win.hair.hairs_shown, "decimation": win.hair.step,
        "segments_drawn": win.hair.segments_shown, "mode": win.mode, "image_mean": float(img.mean()),
        "gl_renderer": renderer})


if __name__ == "__main__":
    main(*sys.argv[1:])
