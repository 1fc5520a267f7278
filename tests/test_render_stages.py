"""Rendering whole stages: reference images of the sample stages, the hard cases, every test file, the CLI."""
from __future__ import annotations

import json
import subprocess

import numpy as np
import OpenImageIO as oiio
import pytest

from hairusd.errors import Diagnostics
from hairusd.render.frame import render

from helpers import REPO, TESTDATA_STAGES

SAMPLES = REPO / "sample_stages"
REFERENCE = REPO / "tests" / "reference"
RESOLUTION = (160, 120)  # as tools/make_reference_images.py


def _read(path):
    buf = oiio.ImageBuf(str(path))
    return buf.get_pixels(oiio.FLOAT), buf.spec()


@pytest.mark.parametrize("name", ["hairball", "furball", "longhair", "hardcases"])
def test_sample_stage_matches_its_reference_image(name):
    result, _, _ = render(str(SAMPLES / f"{name}.usda"), resolution=RESOLUTION, diagnostics=Diagnostics(echo=False))
    ref, _ = _read(REFERENCE / f"{name}.exr")
    img = result.rgba
    assert img.shape == ref.shape and np.isfinite(img).all()
    assert (ref[..., 3] > 0.05).mean() > 0.02, "the reference shows hair"
    diff = np.abs(img - ref)
    # half-float storage of the reference rounds at ~1e-3; a changed look moves far more than this
    assert diff.mean() < 4e-3, f"mean abs difference {diff.mean():.5f}"
    assert np.quantile(diff, 0.995) < 0.05, f"99.5th percentile {np.quantile(diff, 0.995):.4f}"


def test_hard_cases_render_finite_with_warnings_naming_the_bad_prims():
    diag = Diagnostics(echo=False)
    result, _, scene = render(str(SAMPLES / "hardcases.usda"), resolution=(200, 150), diagnostics=diag)
    for arr in (result.rgba, result.transmittance):
        assert np.isfinite(arr).all()
    assert not np.isnan(result.depth).any()
    text = "\n".join(diag.lines)
    for bad in ("WidthsSizeMismatch", "CountsSumMismatch", "PrimvarSizeMismatch", "PointsNaN", "WidthsNaN"):
        assert f"/hardcases/Bad/{bad}" in text, bad
    paths = {h.path for h in scene.hair_prims()}
    assert not any("Invisible" in p for p in paths)
    assert "/hardcases/TangentParallelToView" in paths
    assert (result.hair_id >= 0).any()


@pytest.mark.parametrize("stage", TESTDATA_STAGES, ids=lambda p: f"{p.parent.name}/{p.name}")
def test_every_test_file_renders(stage):
    result, view, _ = render(str(stage), resolution=(64, 48), diagnostics=Diagnostics(echo=False))
    assert result.rgba.shape == (48, 64, 4)
    assert np.isfinite(result.rgba).all()


def test_resolution_one_by_one_and_too_large():
    result, _, _ = render(str(SAMPLES / "hairball.usda"), resolution=(1, 1), diagnostics=Diagnostics(echo=False))
    assert result.rgba.shape == (1, 1, 4) and np.isfinite(result.rgba).all()
    from hairusd.errors import InputError
    with pytest.raises(InputError, match="would not fit in memory"):
        render(str(SAMPLES / "hairball.usda"), resolution=(100000, 100000), diagnostics=Diagnostics(echo=False))


def test_cli_writes_exr_with_aovs_png_and_stats(tmp_path):
    r = subprocess.run(["hairusd", "render", str(SAMPLES / "furball.usda"), "--resolution", "96", "72",
                        "--json-stats", "s.json"], cwd=tmp_path, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    exr = tmp_path / "furball.exr"  # the RenderProduct's productName
    assert exr.is_file() and (tmp_path / "furball.png").is_file()
    pixels, spec = _read(exr)
    assert spec.channelnames == ("R", "G", "B", "A", "Z", "hairId", "selfShadow")
    assert spec.channelformats[0] == oiio.TypeDesc("half")
    assert spec.getattribute("hairusd:camera") == "/furball/Camera"
    assert json.loads(spec.getattribute("hairusd:time_s"))["raster"] >= 0
    stats = json.loads((tmp_path / "s.json").read_text())
    for key in ("hairs_total", "hairs_clipped", "hairs_culled", "hairs_lod_dropped", "hairs_rendered",
                "segments", "fragments", "time_s", "peak_rss_mb"):
        assert key in stats
    assert stats["hairs_total"] == 30000  # the scene filters' drops (LOD at 96x72) are what is not rendered
    assert stats["hairs_occluded"] > 0  # the fur behind the skin is never shaded
    assert stats["hairs_rendered"] == 30000 - stats["hairs_clipped"] - stats["hairs_culled"] - stats["hairs_lod_dropped"] \
        - stats["hairs_occluded"]
    png = oiio.ImageBuf(str(tmp_path / "furball.png"))
    assert png.spec().nchannels == 4 and png.spec().format == oiio.TypeDesc("uint8")
    r = subprocess.run(["hairusd", "render", str(SAMPLES / "hairball.usda"), "-o", "f.exr", "--float",
                        "--resolution", "32", "24", "--frames", "1:3"], cwd=tmp_path, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    for frame in (1, 2, 3):
        path = tmp_path / f"f.{frame:04d}.exr"
        assert path.is_file()
    assert oiio.ImageBuf(str(tmp_path / "f.0001.exr")).spec().channelformats[0] == oiio.TypeDesc("float")


def test_cli_render_errors_are_one_line(tmp_path):
    r = subprocess.run(["hairusd", "render", "missing.usda"], cwd=tmp_path, capture_output=True, text=True)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and "missing.usda" in r.stderr
    r = subprocess.run(["hairusd", "render", str(SAMPLES / "furball.usda"), "--camera", "/nope"],
                       cwd=tmp_path, capture_output=True, text=True)
    assert r.returncode == 2 and "/nope" in r.stderr


def test_render_without_a_stage_draws_the_bundled_sample(tmp_path):
    r = subprocess.run(["hairusd", "render", "-o", "default.exr", "--resolution", "48", "36"], cwd=tmp_path,
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    pixels, spec = _read(tmp_path / "default.exr")
    assert "furball.usda" in spec.getattribute("hairusd:stage")
    assert pixels[..., 3].max() > 0.5


def test_analytic_coverage_agrees_with_supersampling():
    # 16 samples per pixel of the same ribbons: the analytic box-filter coverage is its limit
    diag = Diagnostics(echo=False)
    one, _, _ = render(str(SAMPLES / "hairball.usda"), resolution=(160, 120), diagnostics=diag)
    many, _, _ = render(str(SAMPLES / "hairball.usda"), resolution=(160, 120), diagnostics=diag, spp=16)
    assert many.stats["spp"] == 16 and many.rgba.shape == one.rgba.shape
    assert many.rgba[..., 3].sum() == pytest.approx(one.rgba[..., 3].sum(), rel=0.01)
    assert np.abs(many.rgba - one.rgba).mean() < 0.01


def test_cli_and_the_api_render_the_same_frame(tmp_path, capsys):
    # one render path (render.frame.render_frame): the CLI's image and counts are render()'s
    from helpers import run_here

    stage = SAMPLES / "furball.usda"
    rc, _, err = run_here(["render", stage, "-o", tmp_path / "f.exr", "--float", "--resolution", "96", "72",
                           "--json-stats", tmp_path / "s.json"], capsys)
    assert rc == 0, err
    result, view, _ = render(str(stage), resolution=(96, 72), diagnostics=Diagnostics(echo=False))
    pixels, spec = _read(tmp_path / "f.exr")
    channels = list(spec.channelnames)
    rgba = pixels[..., [channels.index(c) for c in "RGBA"]]
    assert rgba.shape == result.rgba.shape and rgba.tobytes() == result.rgba.tobytes()
    stats = json.loads((tmp_path / "s.json").read_text())
    for key in ("hairs_total", "hairs_clipped", "hairs_culled", "hairs_lod_dropped", "hairs_rendered",
                "hairs_occluded", "segments", "fragments"):
        assert stats[key] == result.stats[key], key
    assert stats["hairs_lod_dropped"] > 0  # the filters ran in both
    assert {"read", "filter_clip", "filter_lod", "tessellate", "raster"} <= set(result.stats["times"])


def test_once_per_run_messages_are_given_once_across_frames():
    # the unculled-unbaked note and the --self-shadow bake warning, at the first frame only
    from hairusd.render.delegate import RenderOptions
    from hairusd.render.frame import RunMessages, render_frame
    from hairusd.scene.filters import FilterSettings

    diag, messages = Diagnostics(echo=False), RunMessages(echo=False)
    for frame in (1.0, 2.0):
        done = render_frame(str(SAMPLES / "hairball.usda"), frame, resolution=(32, 24), diagnostics=diag,
                            options=RenderOptions(self_shadow="bake"), messages=messages,
                            filters=FilterSettings(cull=True))
        assert done.result.rgba.shape == (24, 32, 4)
    assert len(messages.notes) == 1 and "rendered unculled" in messages.notes[0]
    assert sum("--self-shadow bake" in line for line in diag.lines) == 1
    # render() says it too, once
    diag = Diagnostics(echo=False)
    render(str(SAMPLES / "hairball.usda"), resolution=(32, 24), diagnostics=diag,
           options=RenderOptions(self_shadow="bake"))
    assert sum("--self-shadow bake" in line for line in diag.lines) == 1
