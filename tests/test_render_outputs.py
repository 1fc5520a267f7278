"""What `hairusd render` writes and says: -o OUT.exr or OUT.png, every file named, spp recorded,
a wrong --camera or --settings prim described, and the EXR and PNG of a frame both or neither."""
from __future__ import annotations

import json
import os
import shutil

import numpy as np
import OpenEXR
import pytest

from hairusd.io import images
from hairusd.errors import WriteError

from helpers import REPO, run_here

SIZE = ["--resolution", "48", "36"]


@pytest.fixture
def hairball(tmp_path):
    for f in ("hairball.usda", "hairball_geo.usdc"):
        shutil.copy(REPO / "sample_stages" / f, tmp_path / f)
    return tmp_path / "hairball.usda"


def _names(folder):
    return sorted(p.name for p in folder.iterdir())


def test_png_output_is_the_png_alone_and_every_file_written_is_named(hairball, capsys):
    folder = hairball.parent
    rc, _, err = run_here(["render", hairball, "-o", folder / "out.png", *SIZE], capsys)
    assert rc == 0, err
    assert (folder / "out.png").is_file() and not (folder / "out.exr").exists()
    assert f"wrote {folder / 'out.png'} (" in err
    rc, _, err = run_here(["render", hairball, "-o", folder / "both.exr", *SIZE], capsys)
    assert rc == 0, err
    assert f"wrote {folder / 'both.exr'} and {folder / 'both.png'} (" in err
    assert (folder / "both.exr").is_file() and (folder / "both.png").is_file()
    assert not [n for n in _names(folder) if n.startswith(".")]


def test_an_output_of_another_type_is_refused_before_the_render(hairball, capsys):
    rc, _, err = run_here(["render", hairball, "-o", hairball.parent / "out.tif", *SIZE], capsys)
    assert rc == 2 and "out.tif" in err and ".exr" in err and len(err.strip().splitlines()) == 1
    assert not list(hairball.parent.glob("out*"))


def test_spp_is_recorded_in_the_stats_and_the_exr_header(hairball, capsys):
    folder = hairball.parent
    for spp in (None, 4):
        extra = ["--spp", str(spp)] if spp else []
        rc, _, err = run_here(["render", hairball, "-o", folder / "o.exr", "--json-stats", folder / "s.json", *SIZE,
                               *extra], capsys)
        assert rc == 0, err
        stats = json.loads((folder / "s.json").read_text())
        assert stats["spp"] == (spp or 1)
        assert stats["outputs"] == [str(folder / "o.exr"), str(folder / "o.png")]
        with OpenEXR.File(str(folder / "o.exr")) as exr:
            assert exr.header()["hairusd:spp"] == (spp or 1)


def test_a_camera_or_settings_prim_of_another_type_says_what_it_is(hairball, capsys):
    for args, words in ((["--camera", "/hairball"], "--camera /hairball: is a prim of type Xform, not a Camera"),
                        (["--camera", "/nothing"], "--camera /nothing: no such prim"),
                        (["--settings", "/hairball"], "--settings /hairball: is a prim of type Xform, not a "
                                                       "RenderSettings"),
                        (["--camera", "cam"], "--camera cam: not an absolute prim path")):
        rc, _, err = run_here(["render", hairball, "-o", hairball.parent / "x.exr", *SIZE, *args], capsys)
        assert rc == 2 and words in err, err
        assert len(err.strip().splitlines()) == 1, err
    assert not list(hairball.parent.glob("x.*"))


def _frame(h=24, w=32):
    rng = np.random.default_rng(1)
    rgba = rng.random((h, w, 4), dtype=np.float32)
    return rgba, np.ones((h, w), np.float32), np.full((h, w), -1, np.int32), np.ones((h, w), np.float32)


def test_a_failed_exr_leaves_neither_file(tmp_path, monkeypatch):
    # the PNG used to be renamed into place on its own: a failed (or killed) EXR left out.png alone
    exr, png = str(tmp_path / "out.exr"), str(tmp_path / "out.png")

    def full_disk(tmp, path, header, channels):
        with open(tmp, "wb") as f:
            f.write(b"partial")
        raise WriteError(f"{path}: cannot write: No space left on device")

    monkeypatch.setattr(images, "_write_exr_to", full_disk)
    with pytest.raises(WriteError, match="out.exr"):
        images.write_images(exr, png, *_frame())
    assert os.listdir(tmp_path) == []


def test_the_exr_and_png_are_renamed_together(tmp_path, monkeypatch):
    # both files are complete temporaries before either takes its name
    seen = []
    real = images.atomic.commit

    def commit(pairs):
        seen.append([(os.path.getsize(t) > 0, os.path.basename(p)) for t, p in pairs])
        assert not os.path.exists(tmp_path / "out.exr") and not os.path.exists(tmp_path / "out.png")
        real(pairs)

    monkeypatch.setattr(images.atomic, "commit", commit)
    written = images.write_images(str(tmp_path / "out.exr"), str(tmp_path / "out.png"), *_frame())
    assert seen == [[(True, "out.exr"), (True, "out.png")]]
    assert written == [str(tmp_path / "out.exr"), str(tmp_path / "out.png")]
    assert sorted(os.listdir(tmp_path)) == ["out.exr", "out.png"]
