"""Image output (hairusd.io.images): the EXR's channels and windows, the PNG's sRGB encoding."""
from __future__ import annotations

import os

import numpy as np
import OpenImageIO as oiio
import pytest

from hairusd import _core
from hairusd.errors import InputError
from hairusd.io.images import srgb_encode, write_exr, write_exr_and_png, write_png


def _premultiplied(h=30, w=40, seed=0):
    rng = np.random.default_rng(seed)
    rgba = rng.uniform(0, 1, (h, w, 4)).astype(np.float32)
    rgba[..., 3] = np.where(rng.uniform(size=(h, w)) < 0.2, 0.0, rgba[..., 3])  # some empty pixels
    rgba[..., :3] *= rgba[..., 3:4]
    return rgba


def test_png_is_straight_alpha_srgb_of_the_premultiplied_frame(tmp_path):
    rgba = _premultiplied()
    write_png(str(tmp_path / "f.png"), rgba)
    spec = oiio.ImageSpec()
    spec.attribute("oiio:UnassociatedAlpha", 1)  # read the bytes as stored
    got = oiio.ImageInput.open(str(tmp_path / "f.png"), spec).read_image(oiio.UINT8).astype(int)
    alpha = rgba[..., 3:4]
    straight = np.where(alpha > 0, rgba[..., :3] / np.maximum(alpha, 1e-12), 0.0)
    expected = np.round(np.concatenate([srgb_encode(straight), alpha], axis=2) * 255.0).astype(int)
    assert np.abs(got - expected).max() <= 1  # float32 (core) against float64 (numpy) rounding
    assert (got[alpha[..., 0] == 0] == 0).all()


def test_srgb8_codes_match_the_transfer_function_on_a_dense_ramp():
    # the core counts precomputed code thresholds instead of calling pow: every linear value of a
    # dense ramp over [0, 1] (and beyond it, and NaN) gets round(srgb_encode(x) * 255), the float64
    # transfer function's code, within the one step that float32 rounding allows at a code boundary,
    # and never out of order
    x = np.concatenate([np.linspace(0.0, 1.0, 2_000_001), [-1.0, 1.5, np.inf, np.nan]]).astype(np.float32)
    rgba = np.ones((x.size, 1, 4), np.float32)
    rgba[:, 0, :3] = x[:, None]
    got = _core.srgb8(rgba)[:, 0, 0].astype(int)
    expected = np.round(srgb_encode(np.nan_to_num(x.astype(np.float64), nan=0.0)) * 255.0).astype(int)
    assert np.abs(got - expected).max() <= 1
    assert (np.abs(got - expected) == 1).mean() < 1e-4
    assert (np.diff(got[:2_000_001]) >= 0).all() and got[0] == 0 and got[2_000_000] == 255
    assert list(got[-4:]) == [0, 255, 255, 0]


def test_exr_and_png_written_together_equal_the_separate_writers(tmp_path):
    rgba = _premultiplied(12, 16)
    depth = np.full((12, 16), 3.0, np.float32)
    ids = np.arange(12 * 16, dtype=np.int32).reshape(12, 16)
    trans = np.full((12, 16), 0.5, np.float32)
    write_exr(str(tmp_path / "a.exr"), rgba, depth, ids, trans)
    write_png(str(tmp_path / "a.png"), rgba)
    assert write_exr_and_png(str(tmp_path / "b.exr"), rgba, depth, ids, trans) == str(tmp_path / "b.png")
    umask = os.umask(0o022)
    os.umask(umask)
    for ext in ("exr", "png"):
        assert (tmp_path / f"a.{ext}").read_bytes() == (tmp_path / f"b.{ext}").read_bytes()
        # a new file's permissions (the temporary file it was written as is owner-only)
        assert (tmp_path / f"b.{ext}").stat().st_mode & 0o777 == 0o666 & ~umask
    # the PNG's failure is raised, after the EXR is written
    (tmp_path / "c.png").mkdir()
    with pytest.raises(InputError):
        write_exr_and_png(str(tmp_path / "c.exr"), rgba, depth, ids, trans)
    assert (tmp_path / "c.exr").is_file()


def test_exr_channels_types_and_windows(tmp_path):
    rgba = _premultiplied(8, 10)
    depth = np.full((8, 10), np.inf, np.float32)
    depth[2, 3] = 4.5
    ids = np.full((8, 10), -1, np.int32)
    ids[2, 3] = 41
    trans = np.linspace(0, 1, 80, dtype=np.float32).reshape(8, 10)
    path = tmp_path / "f.exr"
    write_exr(str(path), rgba, depth, ids, trans, attributes={"hairusd:camera": "/cam", "hairusd:spp": 4},
              display=(20, 16), origin=(5, 6))
    inp = oiio.ImageInput.open(str(path))
    spec = inp.spec()
    assert spec.channelnames == ("R", "G", "B", "A", "Z", "hairId", "selfShadow")
    assert [str(f) for f in spec.channelformats] == ["half"] * 4 + ["float", "uint", "half"]
    assert (spec.x, spec.y, spec.width, spec.height) == (5, 6, 10, 8)
    assert (spec.full_width, spec.full_height) == (20, 16)
    assert spec.getattribute("hairusd:camera") == "/cam" and spec.getattribute("hairusd:spp") == 4
    px = inp.read_image(oiio.FLOAT)
    assert np.allclose(px[..., :4], rgba, atol=1e-3)
    assert px[2, 3, 4] == 4.5 and px[0, 0, 4] == np.finfo(np.float32).max
    hair = inp.read_image(0, 0, 5, 6, oiio.UINT)[..., 0]  # the stored integers (as FLOAT: normalised)
    assert hair[2, 3] == 42 and hair[0, 0] == 0 and hair.max() == 42  # id + 1, 0 where no hair
    write_exr(str(path), rgba, depth, ids, trans, half=False)
    assert str(oiio.ImageInput.open(str(path)).spec().channelformats[0]) == "float"


def test_half_rounding_matches_numpy_on_a_dense_sample_of_floats():
    # the EXR's float -> half (round to nearest even; overflow to inf, subnormals, signed zeros) against
    # numpy's astype(float16), on every 409th float32 bit pattern and the boundaries around each regime
    bits = np.arange(0, 1 << 32, 409, dtype=np.uint64).astype(np.uint32)
    edges = np.array([0x00000000, 0x80000000, 0x33000000, 0x33000001, 0x387fffff, 0x38800000, 0x38800001,
                      0x477fe000, 0x477fefff, 0x477ff000, 0x477fffff, 0x47800000, 0x7f7fffff, 0x7f800000,
                      0xff800000, 0x7fc00000, 0x7f800001], np.uint32)
    f = np.concatenate([bits, edges, edges | np.uint32(0x80000000)]).view(np.float32)
    with np.errstate(over="ignore"):
        ref = f.astype(np.float16)
    got = _core.to_half(f).view(np.float16)
    nan = np.isnan(f)
    assert np.array_equal(got[~nan].view(np.uint16), ref[~nan].view(np.uint16))
    assert np.isnan(got[nan]).all()


def test_exr_channels_are_the_frame_in_the_files_types():
    rng = np.random.default_rng(2)
    h, w = 37, 53
    rgba = rng.uniform(-0.1, 70000, (h, w, 4)).astype(np.float32)
    depth = rng.uniform(1, 100, (h, w)).astype(np.float32)
    depth.flat[[0, 5, 9]] = [np.inf, np.nan, -np.inf]
    hair_id = rng.integers(-1, 2**31 - 1, (h, w)).astype(np.int32)
    tr = rng.uniform(0, 1, (h, w)).astype(np.float32)
    for half in (True, False):
        ch = _core.exr_channels(rgba, depth, hair_id, tr, half=half)
        kind = np.float16 if half else np.float32
        with np.errstate(over="ignore"):
            assert np.array_equal(ch["rgba_planes"].view(kind), rgba.transpose(2, 0, 1).astype(kind))
            assert np.array_equal(ch["transmittance"].view(kind), tr.astype(kind))
        big = np.finfo(np.float32).max
        assert np.array_equal(ch["depth"], np.nan_to_num(depth, nan=big, posinf=big, neginf=big))
        assert np.array_equal(ch["hair_id"], hair_id.view(np.uint32) + np.uint32(1))
