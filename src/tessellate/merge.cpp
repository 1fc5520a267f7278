// Tessellation stage 3b, merged runs and the samples (see merge.hpp).
#include "tessellate/merge.hpp"

#include <algorithm>
#include <cmath>

#include "common/fastmath.hpp"

namespace hairusd {
namespace {

// Merged runs stay within about 10 degrees of the first segment's direction in camera space:
// Kajiya-Kay shading follows the tangent, and a run bending towards the viewer looks straight on
// screen (furball 100k at 1920x1080, MAE against 32 uniform pieces per segment: 0.0026 without
// this, 0.0020 with it, for 23% more segments).
constexpr double kMergeMinCos = 0.985;
// ... and the self-shadow attenuation exp(-tau), shaded per vertex and interpolated linearly
// between, stays within 0.02 of itself along them (radial fur on a sphere at 64x64, key-light
// transmittance against the reference's 0.517: 0.648 without this limit, 0.540 with it, as
// without merging)
constexpr double kMergeMaxShadowError = 0.02;

}  // namespace

// Every Bezier control point of the run lies within `tol` pixels of the chord from the start of s to
// the end of e-1 (the curve lies in their hulls), and the chord is at most max_len long (0: no
// limit). `screen` holds 8 doubles per segment (x0 y0 .. x3 y3), `dir` the unit camera-space chord
// of each (3 floats), and no segment of the run turns further than acos(min_cos) from the first;
// with `tau` (null: none), the self-shadow optical depth at each segment boundary, the attenuation
// exp(-tau) interpolated linearly over the run stays within max_shadow_error of itself.
//
// A point v (from the start) farther than tol from it is within tol of the chord c's ray when
// |c x v| <= tol |c| and v . c >= 0 (the angle between them is at most asin(tol / |v|)), and the
// chord must reach past every point (|v| <= |c| + tol). Each candidate end tests every point
// before it with products only (no square root or division per point: it was a quarter of the
// tessellation as an incremental wedge of directions, which decides the same).
int mergeable_run(const double* screen, const float* dir, const float* tau, const int* nsub, const char* ok, int s,
                  int nseg, double tol, double max_len, double min_cos, double max_shadow_error) {
    const double ax = screen[size_t(s) * 8], ay = screen[size_t(s) * 8 + 1];
    const double tol2 = tol * tol;
    double reach2 = 0;  // the farthest control point from the start, squared
    int best = s + 1;
    double tau_lo = tau ? double(tau[s]) : 0.0, tau_hi = tau_lo;
    for (int e = s; e < nseg; ++e) {
        if (e > s && (nsub[e] != 1 || !ok[e])) break;
        if (tau) {  // linear interpolation of exp(-tau) over [lo, hi] errs by up to exp(-lo) (hi - lo)^2 / 8
            tau_lo = std::min(tau_lo, double(tau[e + 1]));
            tau_hi = std::max(tau_hi, double(tau[e + 1]));
            const double step = tau_hi - tau_lo;
            const double bound = step * step * 0.125;  // exp(-lo) <= 1: the exp only where the bound alone fails
            if (e > s && bound > max_shadow_error && double(fast_exp(float(-tau_lo))) * bound > max_shadow_error) break;
        }
        if (e > s && dir[3 * e] * dir[3 * s] + dir[3 * e + 1] * dir[3 * s + 1] + dir[3 * e + 2] * dir[3 * s + 2] < min_cos) break;
        const double* sp = screen + size_t(e) * 8;
        for (int k = 1; k < 4; ++k) {
            const double vx = sp[2 * k] - ax, vy = sp[2 * k + 1] - ay;
            reach2 = std::max(reach2, vx * vx + vy * vy);
        }
        // the chord to the end of segment e: short, reaching past every point, and near all of them
        const double cx = sp[6] - ax, cy = sp[7] - ay, c2 = cx * cx + cy * cy, chord = std::sqrt(c2);
        if (max_len > 0.0 && chord > max_len) break;
        if (reach2 > (chord + tol) * (chord + tol)) continue;  // the curve overshoots this end: perhaps a later one
        const double limit = tol2 * c2;
        bool fits = true;
        for (int f = s; f <= e && fits; ++f) {
            const double* fp = screen + size_t(f) * 8;
            for (int k = 1; k < 4; ++k) {
                const double vx = fp[2 * k] - ax, vy = fp[2 * k + 1] - ay;
                if (vx * vx + vy * vy <= tol2) continue;  // any chord passes within tol
                const double cross = cx * vy - cy * vx;
                if (cross * cross > limit || cx * vx + cy * vy < 0.0) {
                    fits = false;
                    break;
                }
            }
        }
        if (fits) best = e + 1;
    }
    return best;
}

void plan_samples(const TessellateOptions& opt, const CurveRows& rows, const SegmentPlan& plan,
                  std::vector<Sample>& samples) {
    const int nseg = rows.segments();
    samples.clear();
    auto emit = [&](int s, float t) {
        samples.emplace_back();
        rows.eval_at(s, t, samples.back());
    };
    const float* tau = plan.tau.empty() ? nullptr : plan.tau.data();
    for (int s = 0; s < nseg;) {
        const int nsub = plan.nsub[size_t(s)];
        if (!opt.adaptive || nsub > 1 || !plan.ok[size_t(s)]) {
            for (int k = 0; k < nsub; ++k) emit(s, float(k) / float(nsub));
            ++s;
            continue;
        }
        const int end = mergeable_run(plan.screen.data(), plan.dir.data(), tau, plan.nsub.data(), plan.ok.data(), s,
                                      nseg, opt.tolerance_px, opt.max_piece_px, kMergeMinCos, kMergeMaxShadowError);
        emit(s, 0.f);
        s = end;
    }
    emit(nseg - 1, 1.f);  // the curve's end
}

}  // namespace hairusd
