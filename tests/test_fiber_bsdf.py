"""The physically based fibre model (src/shading/fiber_*, issue 15): Chiang et al. 2016's far-field
BSDF integrated over the offset h, from per-hairtype tables. Pins the white furnace, the symmetries
the model has, finite output, the tables against direct integration over h (and that integration
against an independent numpy transcription of the per-h BSDF), and melanin/colour -> sigma_a.

S is returned without a cosine: the integral of S over the sphere of light directions is the
fibre's albedo (1 for a clear fibre)."""
from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hairusd import _core

X = np.array([1.0, 0.0, 0.0], np.float32)
EUMELANIN = (0.506, 0.841, 1.653)  # Cycles' bsdf_principled_hair_sigma_from_concentration
PHEOMELANIN = (0.343, 0.733, 1.924)
CLEAR = dict(absorption=_core.FiberAbsorption.SIGMA_A, sigma_a=(0.0, 0.0, 0.0))
# the tables' bound against direct integration over h, as a share of the largest S over the
# directions (measured 1.5e-3 for the default, 2.9e-3 the worst of the hairtypes below)
TABLE_BOUND = 4e-3
# the same for per-entry absorption through the tables' absorption axis (measured 5.2e-3 over 1500
# random colours, the worst with the eye 3 degrees from the tangent)
PER_ENTRY_BOUND = 6e-3


def direction(theta, phi):
    """Unit vector at longitudinal angle theta from the plane normal to X, azimuth phi about X."""
    return np.array([np.sin(theta), np.cos(theta) * np.cos(phi), np.cos(theta) * np.sin(phi)])


def random_units(rng, n):
    v = rng.normal(size=(n, 3))
    return (v / np.linalg.norm(v, axis=1, keepdims=True)).astype(np.float32)


def rotation(rng):
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    return q


def furnace(model, eye, lobes=15, n_theta=384, n_phi=256):
    """The integral of S over light directions: Gauss-Legendre in theta, uniform in phi."""
    x, w = np.polynomial.legendre.leggauss(n_theta)
    theta, phi = x * (np.pi / 2), (np.arange(n_phi) + 0.5) * (2 * np.pi / n_phi)
    th, ph = np.meshgrid(theta, phi, indexing="ij")
    lights = np.stack([np.sin(th), np.cos(th) * np.cos(ph), np.cos(th) * np.sin(ph)], -1).reshape(-1, 3)
    weight = (w[:, None] * (np.pi / 2) * np.cos(th) * (2 * np.pi / n_phi)).reshape(-1)
    s = model.evaluate(X, lights.astype(np.float32), np.asarray(eye, np.float32), lobes=lobes)
    return (s * weight[:, None]).sum(0)


# --- an independent transcription of the per-h BSDF (Chiang 2016 / pbrt-v4 HairBxDF), float64 ---

def v_of(beta_m):
    return (0.726 * beta_m + 0.812 * beta_m**2 + 3.7 * beta_m**20) ** 2


def s_of(beta_n):
    return math.sqrt(math.pi / 8) * (0.265 * beta_n + 1.194 * beta_n**2 + 5.372 * beta_n**22)


def mp_numpy(sin_i, cos_i, sin_o, cos_o, v):
    log_i0 = np.log(np.i0(cos_i * cos_o / v))
    return np.exp(log_i0 - sin_i * sin_o / v - 1 / v - np.log(v) - np.log1p(-np.exp(-2 / v)))


def fresnel_numpy(cos_i, eta):
    cos_t = np.sqrt(1 - (1 - cos_i**2) / eta**2)
    rp = (eta * cos_i - cos_t) / (eta * cos_i + cos_t)
    rs = (cos_i - eta * cos_t) / (cos_i + eta * cos_t)
    return 0.5 * (rp**2 + rs**2)


def s_numpy(sigma_a, beta_m, beta_n, alpha_deg, eta, sin_i, sin_o, phi, lobes=15, n=1024):
    """S(theta_i, theta_o, phi) by Gauss-Legendre over gamma_o; tilt of the eye's angle: R +2a, TT -a, TRT -4a."""
    sigma_a = np.asarray(sigma_a, float)
    cos_i, cos_o = math.sqrt(1 - sin_i**2), math.sqrt(1 - sin_o**2)
    x, w = np.polynomial.legendre.leggauss(n)
    gamma_o = x * (np.pi / 2)
    dh_half = w * (np.pi / 2) * np.cos(gamma_o) / 2
    h = np.sin(gamma_o)
    sin_gt = h * cos_o / math.sqrt(eta**2 - sin_o**2)
    gamma_t = np.arcsin(sin_gt)
    cos_tt = math.sqrt(1 - (sin_o / eta) ** 2)
    trans = np.exp(-sigma_a[None, :] * (2 * np.cos(gamma_t) / cos_tt)[:, None])
    f = fresnel_numpy(cos_o * np.cos(gamma_o), eta)[:, None]
    a = [np.broadcast_to(f, trans.shape), (1 - f) ** 2 * trans]
    a.append(a[1] * trans * f)
    a.append(a[2] * trans * f / (1 - trans * f))
    s = s_of(beta_n)
    norm = 1 / (1 + math.exp(-math.pi / s)) - 1 / (1 + math.exp(math.pi / s))
    v = v_of(beta_m)
    out = np.zeros(3)
    al = math.radians(alpha_deg)
    for p, (tilt, vp) in enumerate([(2 * al, v), (-al, v / 4), (-4 * al, 4 * v)]):
        if not lobes & (1 << p):
            continue
        theta_p = math.asin(sin_o) + tilt
        m = mp_numpy(sin_i, cos_i, math.sin(theta_p), abs(math.cos(theta_p)), vp)
        big_phi = 2 * p * gamma_t - 2 * gamma_o + p * np.pi
        d = np.mod(phi - big_phi + np.pi, 2 * np.pi) - np.pi
        e = np.exp(-np.abs(d) / s)
        n_p = e / (s * (1 + e) ** 2) / norm
        out += m * (dh_half[:, None] * a[p] * n_p[:, None]).sum(0)
    if lobes & 8:
        out += mp_numpy(sin_i, cos_i, sin_o, cos_o, 4 * v) * (dh_half[:, None] * a[3]).sum(0) / (2 * np.pi)
    return out


# --- parameters and absorption ---

def test_params_defaults_and_ranges():
    p = _core.FiberParams()
    assert p.absorption == _core.FiberAbsorption.MELANIN
    assert (p.melanin, p.melanin_redness, p.roughness, p.radial_roughness) == pytest.approx((0.8, 1.0, 0.3, 0.3))
    assert (p.alpha, p.eta) == pytest.approx((2.0, 1.55))
    q = _core.FiberParams(absorption=_core.FiberAbsorption.COLOR, color=(0.5, 0.3, 0.1), roughness=0.4,
                          radial_roughness=0.6, alpha=-3.0, eta=1.4)
    assert q.color == pytest.approx((0.5, 0.3, 0.1)) and q.alpha == pytest.approx(-3.0)
    assert q.resolved_sigma_a() == pytest.approx(_core.fiber_sigma_a_from_color((0.5, 0.3, 0.1), 0.6))
    for bad in (dict(roughness=0.0), dict(radial_roughness=1.5), dict(alpha=30.0), dict(eta=1.0),
                dict(melanin=1.2), dict(melanin_redness=-0.1), dict(tint=(1.0, 2.0, 1.0))):
        with pytest.raises(ValueError, match=next(iter(bad))):
            _core.FiberParams(**bad)
    p.roughness = 0.0  # a field set out of range afterwards: the model refuses it
    with pytest.raises(ValueError, match="roughness"):
        _core.FiberModel(p)


def test_lobe_constants_follow_chiang():
    m = _core.FiberModel(_core.FiberParams(roughness=0.45, radial_roughness=0.55))
    v = v_of(0.45)
    assert m.v == pytest.approx((v, v / 4, 4 * v, 4 * v), rel=1e-5)
    assert m.s == pytest.approx(s_of(0.55), rel=1e-5)


@pytest.mark.parametrize("melanin, redness", [(0.0, 0.0), (0.3, 0.0), (0.8, 1.0), (0.5, 0.25), (0.95, 0.6)])
def test_sigma_a_from_melanin_matches_published_coefficients(melanin, redness):
    c = -math.log(1 - melanin)
    expect = [c * ((1 - redness) * e + redness * p) for e, p in zip(EUMELANIN, PHEOMELANIN)]
    assert _core.fiber_sigma_a_from_melanin(melanin, redness) == pytest.approx(expect, rel=1e-5, abs=1e-7)


def test_unit_concentration_is_the_pigment_coefficients():
    m = 1 - math.exp(-1)  # concentration 1
    assert _core.fiber_sigma_a_from_melanin(m, 0.0) == pytest.approx(EUMELANIN, rel=1e-5)
    assert _core.fiber_sigma_a_from_melanin(m, 1.0) == pytest.approx(PHEOMELANIN, rel=1e-5)
    # the model's default (melanin 0.8, redness 1, white tint) is pure pheomelanin at -ln(0.2)
    got = _core.FiberModel().sigma_a
    assert got == pytest.approx([-math.log(0.2) * p for p in PHEOMELANIN], rel=1e-5)


@given(st.tuples(*[st.floats(0.01, 1.0)] * 3), st.floats(0.02, 1.0))
def test_sigma_a_from_color_inverts_chiang(color, b):
    d = 5.969 - 0.215 * b + 2.532 * b**2 - 10.73 * b**3 + 5.574 * b**4 + 0.245 * b**5
    got = np.array(_core.fiber_sigma_a_from_color(color, b))
    assert got == pytest.approx([(math.log(c) / d) ** 2 for c in color], rel=1e-4, abs=1e-7)
    assert np.exp(-d * np.sqrt(got)) == pytest.approx(color, rel=1e-4)  # Chiang's forward map


# --- energy ---

@settings(max_examples=20, deadline=None)
@given(st.floats(0.2, 1.0), st.floats(0.2, 1.0), st.floats(-10, 10), st.floats(1.2, 2.0),
       st.floats(-1.55, 1.55), st.floats(0, 2 * math.pi))
def test_white_furnace(beta_m, beta_n, alpha, eta, theta_o, phi_o):
    """A clear fibre returns all the light it receives, to the quadrature's and the tables' accuracy."""
    m = _core.FiberModel(_core.FiberParams(roughness=beta_m, radial_roughness=beta_n, alpha=alpha, eta=eta, **CLEAR))
    albedo = furnace(m, direction(theta_o, phi_o))
    assert np.all(albedo <= 1 + 1e-3)
    assert albedo == pytest.approx(1.0, abs=1e-3)


@settings(max_examples=10, deadline=None)
@given(st.floats(0.05, 0.99), st.floats(0.0, 1.0), st.floats(-1.5, 1.5))
def test_dark_fibre_returns_less(melanin, redness, theta_o):
    eye = direction(theta_o, 0.3)
    white = furnace(_core.FiberModel(_core.FiberParams(**CLEAR)), eye)
    dark = furnace(_core.FiberModel(_core.FiberParams(melanin=melanin, melanin_redness=redness)), eye)
    assert np.all(dark < white - 1e-3)
    assert np.all(dark > 0)


def test_furnace_lobes_are_the_attenuations():
    """Per lobe, the furnace is the h-averaged attenuation Abar_p: R alone is the Fresnel average."""
    m = _core.FiberModel(_core.FiberParams(**CLEAR, alpha=0.0))
    eye = direction(0.0, 0.0)
    r = furnace(m, eye, lobes=1)
    h = np.linspace(-1, 1, 200001)
    fresnel_avg = np.trapezoid(fresnel_numpy(np.sqrt(1 - h**2), 1.55), h) / 2
    assert r == pytest.approx(fresnel_avg, rel=2e-3)
    parts = sum(furnace(m, eye, lobes=b) for b in (1, 2, 4, 8))
    assert parts == pytest.approx(furnace(m, eye), rel=1e-5)


# --- symmetries ---

@settings(max_examples=30, deadline=None)
@given(st.floats(-1.5, 1.5), st.floats(0, 2 * math.pi), st.floats(0, 2 * math.pi), st.booleans(),
       st.integers(0, 2**32 - 1), st.sampled_from([1, 2, 4, 8, 15]))
def test_reciprocity_on_equal_longitudinal_angles(theta, phi_i, phi_o, mirror, seed, lobes):
    """Every lobe is reciprocal where |theta_i| = |theta_o| (the specular cone included) and alpha = 0:
    M_p is symmetric and A_p, N_p depend on theta_o only through cos theta_o. Elsewhere the model is not
    (Chiang 2016, pbrt and Cycles evaluate A_p and N_p at the eye's angle; the tilt shifts the eye's)."""
    m = _core.FiberModel(_core.FiberParams(alpha=0.0, melanin=0.4, roughness=0.35, radial_roughness=0.4))
    rot = rotation(np.random.default_rng(seed))
    t = (rot @ X).astype(np.float32)
    light = (rot @ direction(theta, phi_i)).astype(np.float32)
    eye = (rot @ direction(-theta if mirror else theta, phi_o)).astype(np.float32)
    a = m.evaluate(t, light, eye, lobes=lobes)
    b = m.evaluate(t, eye, light, lobes=lobes)
    assert a == pytest.approx(b, rel=2e-3, abs=1e-6)


@settings(max_examples=20, deadline=None)
@given(st.integers(0, 2**32 - 1), st.floats(-15, 15))
def test_tangent_flip(seed, alpha):
    """T -> -T is the same fibre with the cuticle scales the other way: S(-T; alpha) = S(T; -alpha), and
    S(-T) = S(T) without tilt."""
    rng = np.random.default_rng(seed)
    t, light, eye = random_units(rng, 64), random_units(rng, 64), random_units(rng, 64)
    base = dict(melanin=0.5, roughness=0.3, radial_roughness=0.35)
    fwd = _core.FiberModel(_core.FiberParams(alpha=alpha, **base))
    back = _core.FiberModel(_core.FiberParams(alpha=-alpha, **base))
    np.testing.assert_allclose(fwd.evaluate(-t, light, eye), back.evaluate(t, light, eye), rtol=1e-6, atol=1e-9)
    flat = _core.FiberModel(_core.FiberParams(alpha=0.0, **base))
    np.testing.assert_allclose(flat.evaluate(-t, light, eye), flat.evaluate(t, light, eye), rtol=1e-6, atol=1e-9)


def test_tilt_moves_the_primary_highlight_towards_the_root():
    """The R lobe peaks at theta_i = -theta_o - 2 alpha for a root-to-tip tangent (Cycles' orientation)."""
    alpha = 5.0
    m = _core.FiberModel(_core.FiberParams(alpha=alpha, roughness=0.2, **CLEAR))
    theta_o = 0.3
    theta_i = np.linspace(-1.2, 0.6, 3601)
    lights = np.stack([direction(t, 0.0) for t in theta_i]).astype(np.float32)
    r = m.evaluate(X, lights, direction(theta_o, 0.0).astype(np.float32), lobes=1)[:, 0]
    assert theta_i[np.argmax(r)] == pytest.approx(-theta_o - 2 * math.radians(alpha), abs=0.02)


# --- robustness ---

special = st.sampled_from(["random", "tangent", "minus_tangent", "near_tangent", "other", "zero"])


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32 - 1), special, special, st.floats(-20, 20), st.floats(0.01, 1.0),
       st.floats(0.02, 1.0))
def test_finite_for_every_direction(seed, light_kind, eye_kind, alpha, beta_m, beta_n):
    rng = np.random.default_rng(seed)
    t = random_units(rng, 1)[0]
    other = random_units(rng, 1)[0]

    def pick(kind):
        return {"random": random_units(rng, 1)[0], "tangent": t, "minus_tangent": -t,
                "near_tangent": (t + 1e-7 * other) / np.linalg.norm(t + 1e-7 * other), "other": other,
                "zero": np.zeros(3, np.float32)}[kind].astype(np.float32)

    m = _core.FiberModel(_core.FiberParams(alpha=alpha, roughness=beta_m, radial_roughness=beta_n, melanin=0.3),
                         n_theta=32, n_phi=64)
    s = m.evaluate(t, pick(light_kind), pick(eye_kind))
    assert s.shape == (1, 3) and np.all(np.isfinite(s)) and np.all(s >= 0)
    clear = _core.FiberModel(_core.FiberParams(alpha=alpha, **CLEAR), n_theta=32, n_phi=64)
    s = clear.evaluate(t, pick(light_kind), pick(eye_kind))
    assert np.all(np.isfinite(s)) and np.all(s >= 0)


def test_shapes_and_broadcast():
    rng = np.random.default_rng(3)
    m = _core.FiberModel()
    t, light, eye = random_units(rng, 10), random_units(rng, 10), random_units(rng, 10)
    full = m.evaluate(t, np.repeat(light[:1], 10, 0), eye)
    np.testing.assert_array_equal(m.evaluate(t, light[0], eye), full)
    np.testing.assert_array_equal(m.evaluate(t, light[:1], eye), full)
    assert m.evaluate(t[0], light[0], eye[0]).shape == (1, 3)
    with pytest.raises(ValueError, match="lights"):
        m.evaluate(t, light[:, :2].copy(), eye)
    with pytest.raises(ValueError, match="eyes has 9 rows"):
        m.evaluate(t, light, eye[:9].copy())
    with pytest.raises(ValueError, match="lobes"):
        m.evaluate(t, light, eye, lobes=16)
    with pytest.raises(ValueError, match="samples"):
        m.evaluate_integrated(t, light, eye, samples=0)


# --- the tables against direct integration over h ---

HAIRTYPES = {
    "brown (defaults)": dict(),
    "blond": dict(melanin=0.2, melanin_redness=0.3),
    "black": dict(melanin=0.98, melanin_redness=0.1),
    "clear": CLEAR,
    "smooth": dict(melanin=0.3, roughness=0.15, radial_roughness=0.15),
    "sharp azimuth": dict(melanin=0.3, radial_roughness=0.1),
    "rough, tilted": dict(melanin=0.5, roughness=0.8, radial_roughness=0.8, alpha=8.0),
    "from colour": dict(absorption=_core.FiberAbsorption.COLOR, color=(0.6, 0.45, 0.3), eta=1.45),
}


@pytest.mark.parametrize("name", list(HAIRTYPES))
def test_table_against_direct_integration(name):
    rng = np.random.default_rng(11)
    m = _core.FiberModel(_core.FiberParams(**HAIRTYPES[name]))
    t, light, eye = random_units(rng, 400), random_units(rng, 400), random_units(rng, 400)
    ref = m.evaluate_integrated(t, light, eye, samples=4096)
    err = np.abs(m.evaluate(t, light, eye) - ref)
    assert err.max() <= TABLE_BOUND * ref.max()
    assert np.median(err / np.maximum(ref, 1e-3 * ref.max())) < 2e-3


@pytest.mark.parametrize("params", [
    dict(sigma_a=(0.3, 0.8, 1.9), beta_m=0.3, beta_n=0.3, alpha=2.0, eta=1.55),
    dict(sigma_a=(0.0, 0.05, 0.2), beta_m=0.25, beta_n=0.5, alpha=-4.0, eta=1.3),
])
def test_direct_integration_against_numpy_transcription(params):
    """The C++ per-h BSDF (Fresnel, attenuation, exit azimuths, tilts, M_p) against numpy, independently."""
    m = _core.FiberModel(_core.FiberParams(absorption=_core.FiberAbsorption.SIGMA_A, sigma_a=params["sigma_a"],
                                           roughness=params["beta_m"], radial_roughness=params["beta_n"],
                                           alpha=params["alpha"], eta=params["eta"]))
    rng = np.random.default_rng(5)
    light, eye = random_units(rng, 8).astype(np.float64), random_units(rng, 8).astype(np.float64)
    scale = m.evaluate_integrated(X, light.astype(np.float32), eye.astype(np.float32), samples=2048).max()
    for k in range(8):
        si, so = float(np.float32(light[k, 0])), float(np.float32(eye[k, 0]))
        lp, ep = light[k, 1:], eye[k, 1:]
        phi = math.acos(np.clip(lp @ ep / (np.linalg.norm(lp) * np.linalg.norm(ep)), -1, 1))
        for lobes in (1, 2, 4, 8):
            want = s_numpy(params["sigma_a"], params["beta_m"], params["beta_n"], params["alpha"], params["eta"],
                           si, so, phi, lobes=lobes)
            one = m.evaluate_integrated(X, light[k].astype(np.float32), eye[k].astype(np.float32), samples=2048,
                                        lobes=lobes)[0]
            assert one == pytest.approx(want, rel=2e-3, abs=1e-5 * max(1.0, scale))


def test_big_batch_split_over_workers_matches_small_batches():
    """The binding splits batches over the core's workers in chunks of 16384: the same values as slices."""
    rng = np.random.default_rng(8)
    m = _core.FiberModel(_core.FiberParams(melanin=0.4))
    t, light, eye = random_units(rng, 40000), random_units(rng, 40000), random_units(rng, 40000)
    whole = m.evaluate(t, light, eye)
    parts = np.concatenate([m.evaluate(t[i:i + 1000], light[i:i + 1000], eye[i:i + 1000]) for i in range(0, 40000, 1000)])
    np.testing.assert_array_equal(whole, parts)


def bits(a):
    return np.asarray(a, np.float32).view(np.uint32)


@pytest.mark.parametrize("controls", [None, dict(lobe=(0.9, 0.6, 0.3), intensity=1.4, glint=0.6)])
def test_eye_terms_give_the_same_values(controls):
    """The shading computes the eye's half of an evaluation once per vertex (FiberModel::eye_terms) and
    shares it between the lights: evaluate, albedo and scatter_fractions from it are the direct calls' values,
    bit for bit, for unnormalised, zero and degenerate directions, per-entry and the hairtype's absorption,
    one light for all (a dome face) and the artist controls."""
    rng = np.random.default_rng(21)
    n = 3000
    m = _core.FiberModel(_core.FiberParams(melanin=0.4, alpha=3.0))
    if controls:
        lobe = _core.FiberLobeControls(controls["lobe"], controls["intensity"], 0.1, 1.2)
        m = m.with_controls(_core.FiberControls(TRT=lobe, glint_intensity=controls["glint"]))
    t = random_units(rng, n) * rng.uniform(0.1, 3.0, size=(n, 1)).astype(np.float32)
    light, eye = random_units(rng, n) * 2.5, random_units(rng, n) * 0.2
    t[:10] = 0.0
    eye[10:20] = t[10:20]  # the eye along the tangent
    light[20:30] = -t[20:30]
    light[30:35] = np.nan
    sigma = rng.uniform(0.0, 4.0, size=(n, 3)).astype(np.float32)
    sigma[35:40] = [-1.0, np.nan, 30.0]
    face = np.array([0.2, -0.9, 0.4], np.float32)
    for s in (None, sigma):
        for lights in (light, face):
            assert np.array_equal(bits(m.evaluate(t, lights, eye, sigma_a=s, strand_random=0.3)),
                                  bits(m.evaluate(t, lights, eye, sigma_a=s, strand_random=0.3, via_eye_terms=True)))
        assert np.array_equal(bits(m.albedo(t, eye, sigma_a=s)), bits(m.albedo(t, eye, sigma_a=s, via_eye_terms=True)))
        direct = m.scatter_fractions(t, light, sigma_a=s)
        shared = m.scatter_fractions(t, light, sigma_a=s, eyes=eye)
        for a, b in zip(direct, shared):
            assert np.array_equal(bits(a), bits(b))


SIMD_CHILD = """
import sys
import numpy as np
from hairusd import _core
d = np.load(sys.argv[1])
m = _core.FiberModel(_core.FiberParams(melanin=0.4, alpha=3.0))
c = m.with_controls(_core.FiberControls(R=_core.FiberLobeControls((0.9, 0.6, 0.3), 1.4, 0.1, 1.2),
                                        glint_intensity=0.6))
out = [m.evaluate(d["t"], d["l"], d["e"]), m.evaluate(d["t"], d["l"], d["e"], sigma_a=d["s"]),
       m.evaluate(d["t"], d["l"][0], d["e"], sigma_a=d["s"], via_eye_terms=True),
       c.evaluate(d["t"], d["l"], d["e"], sigma_a=d["s"], strand_random=0.2)]
np.save(sys.argv[2], np.stack(out))
"""


def test_the_wide_instruction_copy_gives_the_same_values(tmp_path):
    """On x86 evaluate runs an AVX2 copy of its loops where the CPU has AVX2 (shading/fiber_table.cpp);
    HAIRUSD_SIMD=sse2 keeps the default build's. Both give the same values bit for bit (on a CPU without
    AVX2 both runs take the default: the test still holds)."""
    import os
    import subprocess
    import sys
    rng = np.random.default_rng(31)
    n = 5000
    t = random_units(rng, n) * rng.uniform(0.1, 3.0, size=(n, 1)).astype(np.float32)
    light, eye = random_units(rng, n) * 2.5, random_units(rng, n) * 0.2
    t[:10] = 0.0
    eye[10:20] = t[10:20]
    light[20:30] = -t[20:30]
    light[30:35] = np.nan
    sigma = rng.uniform(0.0, 4.0, size=(n, 3)).astype(np.float32)
    sigma[35:40] = [-1.0, np.nan, 30.0]
    np.savez(tmp_path / "in.npz", t=t, l=light.astype(np.float32), e=eye.astype(np.float32), s=sigma)
    runs = {}
    for simd in ("sse2", "auto"):
        env = {**os.environ, "HAIRUSD_SIMD": simd}
        subprocess.run([sys.executable, "-c", SIMD_CHILD, str(tmp_path / "in.npz"), str(tmp_path / f"{simd}.npy")],
                       env=env, check=True, cwd=tmp_path)
        runs[simd] = np.load(tmp_path / f"{simd}.npy")
    assert np.isfinite(runs["auto"]).all()
    assert np.array_equal(bits(runs["sse2"]), bits(runs["auto"]))


@pytest.mark.parametrize("name", ["brown (defaults)", "blond", "clear", "rough, tilted"])
def test_albedo_is_the_furnace(name):
    """FiberModel.albedo (the lobes' h-averaged attenuations) is the integral of S over light directions."""
    m = _core.FiberModel(_core.FiberParams(**HAIRTYPES[name]))
    for theta_o in (0.0, 0.7, 1.4):
        eye = direction(theta_o, 0.4).astype(np.float32)
        for lobes in (15, 2, 8):
            assert m.albedo(X, eye, lobes=lobes)[0] == pytest.approx(furnace(m, eye, lobes=lobes), rel=2e-3, abs=1e-6)


@pytest.mark.parametrize("name", ["brown (defaults)", "smooth", "rough, tilted"])
def test_per_entry_absorption_against_direct_integration(name):
    """Each entry's own sigma_a (a colour ramp's colours) through the absorption axis of the hairtype's tables."""
    rng = np.random.default_rng(12)
    m = _core.FiberModel(_core.FiberParams(**HAIRTYPES[name]))
    n = 400
    t, light, eye = random_units(rng, n), random_units(rng, n), random_units(rng, n)
    colours = rng.uniform(0.02, 1.0, size=(n, 3))
    sigma = np.array([_core.fiber_sigma_a_from_color(tuple(c), m.params.radial_roughness) for c in colours], np.float32)
    sigma[:20] = 0.0  # clear
    sigma[20:40] = 25.0  # beyond any colour: R only
    ref = m.evaluate_integrated(t, light, eye, samples=4096, sigma_a=sigma)
    err = np.abs(m.evaluate(t, light, eye, sigma_a=sigma) - ref)
    assert err.max() <= PER_ENTRY_BOUND * ref.max()
    own = np.array(m.sigma_a, np.float32)
    np.testing.assert_allclose(m.evaluate(t, light, eye, sigma_a=own), m.evaluate(t, light, eye),
                               rtol=0, atol=PER_ENTRY_BOUND * ref.max())
    np.testing.assert_allclose(m.albedo(t, eye, sigma_a=sigma)[:20], np.ones((20, 3)), atol=2e-3)
    with pytest.raises(ValueError, match="sigma_a"):
        m.evaluate(t, light, eye, sigma_a=sigma[:10].copy())
