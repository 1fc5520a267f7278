// The far-field fibre BSDF of Chiang et al. 2016 (as pbrt-v4's HairBxDF and Cycles' Principled
// Hair, Chiang model) for one offset h across the fibre, and its direct numerical integration over
// h: the reference that the per-hairtype tables (shading/fiber_table.hpp) are measured against.
//
// Angles: theta is the longitudinal angle of a direction from the fibre's normal plane, sin theta =
// dot(direction, T) with T the unit tangent; phi is the azimuth between the light's and the eye's
// projections on the normal plane. Both directions point away from the fibre. The BSDF is
//   f(h) = sum_{p<3} M_p(theta_i, theta_o') A_p(theta_o, h) N_p(phi; theta_o, h)
//          + M_3(theta_i, theta_o) A_3(theta_o, h) / (2 pi)
// without pbrt's 1 / |cos theta_i| (which only cancels the renderer's cosine): radiance leaving a
// fibre of coverage 1 is the integral of S L_i dw_i, S the average of f over h in [-1, 1].
// theta_o' is the eye's angle shifted by the cuticle tilt (pbrt-v4 shifts the eye's angle, so that
// M_p integrates to 1 over incoming directions for every eye direction: the white furnace is exact).
#pragma once
#include <cmath>

#include "common/fastmath.hpp"
#include "shading/fiber_params.hpp"

namespace hairusd::fiber {

constexpr double kPi = 3.14159265358979323846;

// Unpolarised Fresnel reflectance of a dielectric of index eta entered from outside at cos_i.
inline double fresnel_dielectric(double cos_i, double eta) {
    cos_i = std::fmin(std::fmax(cos_i, 0.0), 1.0);
    const double sin2_t = (1.0 - cos_i * cos_i) / (eta * eta);
    if (sin2_t >= 1.0) return 1.0;
    const double cos_t = std::sqrt(1.0 - sin2_t);
    const double r_par = (eta * cos_i - cos_t) / (eta * cos_i + cos_t);
    const double r_perp = (cos_i - eta * cos_t) / (cos_i + eta * cos_t);
    return 0.5 * (r_par * r_par + r_perp * r_perp);
}

// ln I0(x) for x >= 0, to double precision: the power series below 30, the asymptotic series above.
inline double log_bessel_i0(double x) {
    if (x < 30.0) {
        double term = 1.0, sum = 1.0;
        const double q = 0.25 * x * x;
        for (int k = 1; k < 200 && term > 1e-17 * sum; ++k) {
            term *= q / (double(k) * double(k));
            sum += term;
        }
        return std::log(sum);
    }
    const double r = 1.0 / (8.0 * x);
    const double series = 1.0 + r * (1.0 + r * (9.0 / 2.0 + r * (225.0 / 6.0 + r * (11025.0 / 24.0))));
    return x - 0.5 * std::log(2.0 * kPi * x) + std::log(series);
}

// d'Eon et al. 2011's normalised longitudinal lobe: integrates to 1 against cos theta_i d theta_i.
inline double longitudinal(double sin_i, double cos_i, double sin_o, double cos_o, double v) {
    const double inv_v = 1.0 / v;
    const double a = cos_i * cos_o * inv_v;
    // csch(1/v) / (2v) = 1 / (v e^{1/v} (1 - e^{-2/v})): in logs, so that small v does not overflow
    const double log_norm = -std::log(v) - std::log1p(-std::exp(-2.0 * inv_v));
    return std::exp(log_bessel_i0(a) - sin_i * sin_o * inv_v - inv_v + log_norm);
}

// The eye's angle shifted for lobe p (< 3) by the tilt of FiberLobes.
inline void tilt_eye(const FiberLobes& l, int p, double sin_o, double cos_o, double& sin_p, double& cos_p) {
    sin_p = sin_o * l.cos_tilt[p] + cos_o * l.sin_tilt[p];
    cos_p = std::fabs(cos_o * l.cos_tilt[p] - sin_o * l.sin_tilt[p]);
}

// What a ray entering at offset h = sin(gamma_o) meets, seen from an eye at (sin_o, cos_o): the
// Fresnel reflectance f at entry, the length of one crossing of the fibre per unit radius
// (2 cos gamma_t / cos theta_t: the transmittance of a crossing is exp(-sigma_a length)) and the
// exit azimuths Phi_0..Phi_2.
struct FiberGeometry {
    double f, length;
    double phi[3];
};

inline FiberGeometry fiber_geometry(double eta, double sin_o, double cos_o, double gamma_o) {
    const double h = std::sin(gamma_o), cos_gamma_o = std::cos(gamma_o);
    const double sin_t = sin_o / eta, cos_t = std::sqrt(std::fmax(0.0, 1.0 - sin_t * sin_t));
    // h / eta' with eta' = sqrt(eta^2 - sin_o^2) / cos_o: finite at cos_o = 0 (eye along the fibre)
    const double sin_gamma_t = h * cos_o / std::sqrt(eta * eta - sin_o * sin_o);
    const double cos_gamma_t = std::sqrt(std::fmax(0.0, 1.0 - sin_gamma_t * sin_gamma_t));
    const double gamma_t = std::asin(sin_gamma_t);
    FiberGeometry g;
    g.f = fresnel_dielectric(cos_o * cos_gamma_o, eta);
    g.length = 2.0 * cos_gamma_t / cos_t;
    for (int p = 0; p < 3; ++p) g.phi[p] = 2.0 * p * gamma_t - 2.0 * gamma_o + p * kPi;
    return g;
}

// The attenuations A_0..A_3 for Fresnel reflectance f and the transmittance t of one crossing.
inline void fiber_attenuation(double f, double t, double a[4]) {
    a[0] = f;
    a[1] = (1.0 - f) * (1.0 - f) * t;
    a[2] = a[1] * t * f;
    // the geometric series of p >= 3; 0 / 0 at grazing incidence on a clear fibre (f = t = 1),
    // where A_2 = 0 and the series is 0
    const double rest = 1.0 - t * f;
    a[3] = rest > 0.0 ? a[2] * t * f / rest : 0.0;
}

// The logistic of scale s trimmed to [-pi, pi], at x in [-pi, pi].
inline double trimmed_logistic(double x, double s) {
    const double e = std::exp(-std::fabs(x) / s);
    const double norm = 1.0 / (1.0 + std::exp(-kPi / s)) - 1.0 / (1.0 + std::exp(kPi / s));
    return e / (s * (1.0 + e) * (1.0 + e)) / norm;
}

// x wrapped to [-pi, pi].
inline double wrap_pi(double x) { return x - 2.0 * kPi * std::floor((x + kPi) / (2.0 * kPi)); }

// acos on [-1, 1] (Abramowitz & Stegun 4.4.46, |error| <= 2e-8 rad), branch-free.
inline float fast_acos(float x) {
    const float ax = std::fabs(x);
    float p = -0.0012624911f;
    p = p * ax + 0.0066700901f;
    p = p * ax - 0.0170881256f;
    p = p * ax + 0.0308918810f;
    p = p * ax - 0.0501743046f;
    p = p * ax + 0.0889789874f;
    p = p * ax - 0.2145988016f;
    p = p * ax + 1.5707963050f;
    // a comparison, not std::fmax (which does not vectorise without -ffinite-math-only): the same
    // value, NaN included (0)
    const float rest = 1.f - ax;
    const float r = std::sqrt(rest > 0.f ? rest : 0.f) * p;
    return x < 0.f ? float(kPi) - r : r;
}

// Which lobes an evaluation sums: a bit mask.
enum : int { kLobeR = 1, kLobeTT = 2, kLobeTRT = 4, kLobeResidual = 8, kLobesAll = 15 };

// S for one (theta_i, theta_o, phi) and absorption sigma_a (RGB), RGB into out: f averaged over h
// by the midpoint rule over gamma_o in (-pi/2, pi/2) with `samples` points (dh = cos gamma_o
// d gamma_o), in double.
void fiber_integrated(const FiberLobes& l, const float sigma_a[3], double sin_i, double sin_o, double phi,
                      int samples, int lobes, double out[3]);

}  // namespace hairusd::fiber
