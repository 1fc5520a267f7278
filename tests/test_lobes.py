"""The artist controls over the fibre model (hairusd/lobes.py, HairLobesAPI; render/lobe_maps.py): their fallbacks are the
physical model's, each one moves exactly the term it names (the rest unchanged: bound 0), they are read
from HairType prims and from the shaders' per-lobe tints, and a colour map is looked up at the root uv.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from pxr import Gf, Sdf, Usd

import hairusd  # noqa: F401  (registers the schema first)
from hairusd import tokens
from hairusd.errors import Diagnostics
from hairusd.info import collect_info, format_info
from hairusd.lobes import ArtistControls, glint_azimuth, lobe_terms, read_artist_controls
from hairusd.render.lobe_maps import lobe_colors
from hairusd.scene.pipeline import build_scene

from helpers import REPO

ALPHA, ETA = 2.0, 1.55
FIELDS = ("weight", "variance_scale", "eye_tilt_deg", "glint_intensity", "glint_width_rad", "glint_azimuth_rad",
          "glint_variation")


def terms(controls: ArtistControls) -> dict:
    t = lobe_terms(controls, ALPHA, ETA)
    return {f: np.asarray(getattr(t, f), np.float64) for f in FIELDS}


def test_fallbacks_are_the_generated_schema_and_the_physical_model():
    layer = Sdf.Layer.FindOrOpen(str(REPO / "schemas" / "generatedSchema.usda"))
    spec = layer.GetPrimAtPath(f"/{tokens.HAIR_LOBES_API}")
    c = ArtistControls()
    for name, lobe in c.lobes.items():
        assert lobe.color == tuple(spec.attributes[tokens.lobe_attribute(name, "color")].default)
        for f in ("intensity", "shift", "width"):
            assert getattr(lobe, f) == spec.attributes[tokens.lobe_attribute(name, f)].default
    assert c.glint_intensity == spec.attributes[tokens.GLINT_INTENSITY].default == 0
    t = terms(c)
    np.testing.assert_array_equal(t["weight"], np.ones((3, 3)))
    np.testing.assert_array_equal(t["variance_scale"], np.ones(3))
    np.testing.assert_array_equal(t["eye_tilt_deg"], np.array([2.0, -1.0, -4.0]) * ALPHA)  # the core's tilts
    assert t["glint_intensity"] == 0 and c.is_physical() and c.changed() == []


# (control, value, the lobe term it must move and how)
MOVES = [("color", (0.5, 1.0, 0.25), "weight", lambda base, i: base[i] * np.array([0.5, 1.0, 0.25])),
         ("intensity", 2.0, "weight", lambda base, i: base[i] * 2.0),
         ("shift", 3.0, "eye_tilt_deg", lambda base, i: base[i] + 6.0),
         ("width", 1.5, "variance_scale", lambda base, i: base[i] * 2.25)]


@pytest.mark.parametrize("lobe", tokens.LOBES)
@pytest.mark.parametrize("control, value, term, expect", MOVES, ids=[m[0] for m in MOVES])
def test_each_lobe_control_moves_only_what_it_names(lobe, control, value, term, expect):
    base = terms(ArtistControls())
    moved = ArtistControls()
    setattr(moved.lobes[lobe], control, value)
    got = terms(moved)
    i = tokens.LOBES.index(lobe)
    np.testing.assert_allclose(got[term][i], expect(base[term], i), rtol=1e-12)
    for name in FIELDS:  # everything else exactly as before (the other lobes, the other terms)
        if name == term:
            others = [k for k in range(3) if k != i]
            np.testing.assert_array_equal(got[name][others], base[name][others])
        else:
            np.testing.assert_array_equal(got[name], base[name])
    assert moved.changed() and not moved.is_physical()


@pytest.mark.parametrize("control, value, term", [("glint_intensity", 0.8, "glint_intensity"),
                                                  ("glint_width", 20.0, "glint_width_rad"),
                                                  ("glint_variation", 0.1, "glint_variation")])
def test_each_glint_control_moves_only_what_it_names(control, value, term):
    base = terms(ArtistControls())
    got = terms(dataclasses.replace(ArtistControls(), **{control: value}))
    want = math.radians(value) if term == "glint_width_rad" else value
    assert got[term] == pytest.approx(want)
    for name in FIELDS:
        if name != term:
            np.testing.assert_array_equal(got[name], base[name])


def test_glint_azimuth_is_the_trt_caustic():
    """The stationary point of phi(h) = 4 asin(h / eta) - 2 asin(h) + 2 pi, found by brute force."""
    for eta in (1.3, 1.55, 1.8):
        h = np.linspace(0.0, 0.999999, 2_000_001)
        phi = 4 * np.arcsin(h / eta) - 2 * np.arcsin(h)
        k = int(np.argmin(np.abs(np.gradient(phi, h))))
        want = abs(math.remainder(float(phi[k]) + 2 * math.pi, 2 * math.pi))
        assert glint_azimuth(eta) == pytest.approx(want, abs=1e-5)
    assert glint_azimuth(2.0) == 0.0 and glint_azimuth(2.5) == 0.0


def _hairtype_stage(path, **authored):
    stage = Usd.Stage.CreateNew(str(path))
    ht = stage.DefinePrim("/HairTypes/Blond", "HairType")
    ht.ApplyAPI(tokens.HAIR_LOBES_API)
    for name, (type_name, value) in authored.items():
        ht.CreateAttribute(name, type_name).Set(value)
    stage.GetRootLayer().Save()
    return stage, ht


def test_read_from_a_hairtype_authored_and_fallback(tmp_path):
    stage, ht = _hairtype_stage(tmp_path / "ht.usda", **{
        tokens.lobe_attribute("TRT", "width"): (Sdf.ValueTypeNames.Float, 1.8),
        tokens.lobe_attribute("R", "color"): (Sdf.ValueTypeNames.Color3f, Gf.Vec3f(0.9, 0.8, 0.7)),
        tokens.GLINT_INTENSITY: (Sdf.ValueTypeNames.Float, 0.5)})
    assert ht.HasAPI(tokens.HAIR_LOBES_API)
    c = read_artist_controls(ht, Usd.TimeCode.Default())
    assert c.lobes["TRT"].width == pytest.approx(1.8) and c.lobes["R"].color == pytest.approx((0.9, 0.8, 0.7))
    assert c.glint_intensity == 0.5
    base = ArtistControls()
    assert c.lobes["TT"] == base.lobes["TT"] and c.lobes["R"].shift == base.lobes["R"].shift
    assert sorted(c.changed()) == ["R color (0.9, 0.8, 0.7)", "TRT width 1.8", "glint intensity 0.5"]
    # the schema's fallback through USD: the API applied, nothing authored
    assert ht.GetAttribute(tokens.lobe_attribute("TT", "intensity")).Get() == 1.0


def test_a_missing_colour_map_keeps_the_constant_with_a_warning(tmp_path):
    stage, ht = _hairtype_stage(tmp_path / "ht.usda", **{
        tokens.lobe_attribute("R", "colorMap"): (Sdf.ValueTypeNames.Asset, Sdf.AssetPath("nowhere.png"))})
    diag = Diagnostics(echo=False)
    c = read_artist_controls(ht, Usd.TimeCode.Default(), diag)
    assert c.lobes["R"].color_map == ""
    assert len(diag.lines) == 1 and "nowhere.png" in diag.lines[0] and "/HairTypes/Blond" in diag.lines[0]


def test_a_lobe_colour_map_is_looked_up_at_the_root_uv(tmp_path):
    import OpenImageIO as oiio

    png = tmp_path / "teal.png"
    out = oiio.ImageOutput.create(str(png))
    out.open(str(png), oiio.ImageSpec(2, 2, 3, oiio.UINT8))
    out.write_image(np.full((2, 2, 3), (0, 128, 128), np.uint8))
    out.close()
    c = ArtistControls()
    c.lobes["TT"].color_map = str(png)
    uv = np.random.default_rng(1).uniform(0, 1, (50, 2)).astype(np.float32)
    colors = lobe_colors(c, uv)
    assert colors["R"].shape == (1, 3) and colors["TRT"].shape == (1, 3)
    assert colors["TT"].shape == (50, 3)
    texel = 128 / 255  # the texel's value, as the hairtype's colour maps read it
    np.testing.assert_allclose(colors["TT"], np.broadcast_to([0.0, texel, texel], (50, 3)), atol=1e-6)


def test_the_reader_gives_every_hairtype_its_controls_and_info_says_what_moved(tmp_path):
    sample = REPO / "sample_stages" / "furball.usda"
    for hair in build_scene(str(sample), diagnostics=Diagnostics(echo=False)).hair_prims():
        assert all(ht.controls.is_physical() for ht in hair.hair_types if ht)
    path = tmp_path / "furball_controls.usda"
    stage = Usd.Stage.CreateNew(str(path))
    stage.GetRootLayer().subLayerPaths.append(str(sample))
    body = stage.OverridePrim("/furball/HairTypes/Body")
    body.CreateAttribute(tokens.lobe_attribute("R", "shift"), Sdf.ValueTypeNames.Float).Set(-2.0)
    stage.GetRootLayer().Save()
    info = collect_info(str(path), diagnostics=Diagnostics(echo=False))
    moved = {p: c for h in info["hair"] for p, c in h["hairtype_controls"].items()}
    assert moved == {"/furball/HairTypes/Body": ["R shift -2"]}
    assert "hairtype /furball/HairTypes/Body: artist controls R shift -2" in format_info(info)


def test_shader_tints_are_the_lobe_colours():
    """MaterialX tint_TT and Arnold specular2_tint as the TT and TRT lobes' colours."""
    from test_materials import AUTHORED, hair_of

    m = hair_of("mtlx_chiang_melanin")["Left"].material
    assert m.lobes.lobes["TT"].color == pytest.approx(AUTHORED.CHIANG_TINT_TT)
    assert m.lobes.changed() == ["TT color (0.9, 0.7, 0.5)"]
    m = hair_of("arnold_standard_hair")["Left"].material
    assert m.lobes.lobes["TRT"].color == pytest.approx(AUTHORED.HAIR["specular2_tint"])
    assert m.lobes.lobes["R"] == ArtistControls().lobes["R"]
