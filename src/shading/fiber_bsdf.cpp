// Direct numerical integration of the fibre BSDF over the offset h (see fiber_bsdf.hpp): the
// reference for the tables' error, never called by the per-vertex shading.
#include "shading/fiber_bsdf.hpp"

#include <algorithm>

namespace hairusd::fiber {

void fiber_integrated(const FiberLobes& l, const float sigma_a[3], double sin_i, double sin_o, double phi,
                      int samples, int lobes, double out[3]) {
    sin_i = std::fmin(std::fmax(sin_i, -1.0), 1.0);
    sin_o = std::fmin(std::fmax(sin_o, -1.0), 1.0);
    const double cos_i = std::sqrt(1.0 - sin_i * sin_i), cos_o = std::sqrt(1.0 - sin_o * sin_o);
    double m[4];
    for (int p = 0; p < 3; ++p) {
        double sp, cp;
        tilt_eye(l, p, sin_o, cos_o, sp, cp);
        m[p] = longitudinal(sin_i, cos_i, sp, cp, l.v[p]);
    }
    m[3] = longitudinal(sin_i, cos_i, sin_o, cos_o, l.v[3]);
    samples = std::max(samples, 1);
    const double step = kPi / samples;
    double acc[3] = {0, 0, 0};
    for (int k = 0; k < samples; ++k) {
        const double gamma_o = -0.5 * kPi + (k + 0.5) * step;
        const double w = 0.5 * std::cos(gamma_o) * step;  // dh / 2
        const FiberGeometry g = fiber_geometry(l.eta, sin_o, cos_o, gamma_o);
        double a[3][4];
        for (int c = 0; c < 3; ++c) fiber_attenuation(g.f, std::exp(-double(sigma_a[c]) * g.length), a[c]);
        for (int p = 0; p < 3; ++p) {
            if (!(lobes & (1 << p))) continue;
            const double n = trimmed_logistic(wrap_pi(phi - g.phi[p]), l.s);
            for (int c = 0; c < 3; ++c) acc[c] += w * m[p] * a[c][p] * n;
        }
        if (lobes & kLobeResidual)
            for (int c = 0; c < 3; ++c) acc[c] += w * m[3] * a[c][3] / (2.0 * kPi);
    }
    std::copy(acc, acc + 3, out);
}

}  // namespace hairusd::fiber
