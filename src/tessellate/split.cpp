// Tessellation stage 3a, the adaptive split (see split.hpp).
#include "tessellate/split.hpp"

#include <algorithm>
#include <cmath>

#include "common/fastmath.hpp"
#include "tessellate/projection.hpp"

namespace hairusd {
namespace {

// the unit vector from a to b (zero when they coincide)
inline void unit_chord(const float* a, const float* b, float* out) {
    const float d[3] = {b[0] - a[0], b[1] - a[1], b[2] - a[2]};
    const float l = std::sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
    const float k = l > 0.f ? 1.f / l : 0.f;
    out[0] = d[0] * k, out[1] = d[1] * k, out[2] = d[2] * k;
}

// the self-shadow optical depth at the segment boundaries (baked or skin depths), which limits how
// far merged pieces reach: the attenuation is shaded per vertex
void boundary_tau(const CurveRows& rows, float optical, std::vector<float>& tau) {
    const RowLayout& L = rows.layout();
    const int nseg = rows.segments(), K = L.K, kShadow = L.kShadow;
    tau.resize(size_t(nseg) + 1);
    for (int s = 0; s <= nseg; ++s) {
        float d;
        if (L.cubic) {
            const int sq = std::min(s, nseg - 1);
            const float* w = s < nseg ? L.w_start : L.w_end;
            d = blend(w, rows.segment(sq), K, kShadow + 3);
        } else {
            d = rows.data()[size_t(s) * K + kShadow + 3];
        }
        tau[size_t(s)] = optical * std::clamp(std::isfinite(d) ? d : 0.f, 0.f, 1.f);
    }
}

// Projects segment s's Bezier control points into sp (x0 y0 .. x3 y3) and its chord direction into
// dir; false when one fails to project. `have_end`: sp[-2], sp[-1] hold the segment before's last
// point, which is this one's first (the same rows, the same arithmetic, for every basis): projected once.
bool project_cubic(const CurveRows& rows, int s, bool have_end, const ViewParams& view, double* sp, float* dir,
                   ScreenHull& hull) {
    const RowLayout& L = rows.layout();
    const float* q = rows.segment(s);
    float qp[12], bz[12];
    for (int j = 0; j < 4; ++j)
        for (int k = 0; k < 3; ++k) qp[3 * j + k] = q[size_t(j) * L.K + k];
    to_bezier(L.topo.basis, qp, 3, bz);
    unit_chord(bz, bz + 9, dir);
    bool ok = true;
    int k = 0;
    if (have_end) {
        sp[0] = sp[-2], sp[1] = sp[-1];
        k = 1;
    }
    for (; k < 4 && ok; ++k) {
        double d, sc;
        ok = project(view, CamPoint{bz[k * 3], bz[k * 3 + 1], bz[k * 3 + 2]}, sp[2 * k], sp[2 * k + 1], d, sc);
        if (ok) hull.add(sp[2 * k], sp[2 * k + 1], d);
    }
    return ok;
}

// A linear segment: its ends projected, the straight piece's inner "control points" between them.
bool project_linear(const CurveRows& rows, int s, const ViewParams& view, double* sp, float* dir, ScreenHull& hull) {
    const int K = rows.layout().K;
    const float* pa = rows.data() + size_t(s) * K;
    const float* pz = pa + K;
    double da, dz, sc;
    unit_chord(pa, pz, dir);
    const bool ok = project(view, CamPoint{pa[0], pa[1], pa[2]}, sp[0], sp[1], da, sc) &&
                    project(view, CamPoint{pz[0], pz[1], pz[2]}, sp[6], sp[7], dz, sc);
    if (ok) {
        for (int k = 0; k < 2; ++k) {
            sp[2 + 2 * k] = sp[0] + (sp[6] - sp[0]) * (k + 1) / 3.0;
            sp[3 + 2 * k] = sp[1] + (sp[7] - sp[1]) * (k + 1) / 3.0;
        }
        hull.add(sp[0], sp[1], da);
        hull.add(sp[6], sp[7], dz);
    }
    return ok;
}

// The adaptive pieces of a projected segment (sp: its screen control points).
int adaptive_pieces(const TessellateOptions& opt, bool cubic, const double* sp) {
    const double cx = sp[6] - sp[0], cy = sp[7] - sp[1];  // finite: projected
    const double chord = std::sqrt(cx * cx + cy * cy);
    double dev = 0.0;
    if (cubic) {
        if (chord > 1e-6) {  // the inner points' distances from the chord's line
            const double d1 = std::fabs((sp[2] - sp[0]) * cy - (sp[3] - sp[1]) * cx);
            const double d2 = std::fabs((sp[4] - sp[0]) * cy - (sp[5] - sp[1]) * cx);
            dev = 0.75 * std::max(d1, d2) / chord;
        } else {  // from its (one) point
            dev = 0.75 * std::max(std::hypot(sp[2] - sp[0], sp[3] - sp[1]), std::hypot(sp[4] - sp[0], sp[5] - sp[1]));
        }
    }
    // (most segments need one piece by both rules: no square root or rounding for them)
    const double tol = std::max(1e-3f, opt.tolerance_px);
    int nsub = dev <= tol ? 1 : ceil_int(std::sqrt(dev / tol));
    if (opt.max_piece_px > 0.f && chord > opt.max_piece_px)  // and no piece longer than max_piece_px (shading)
        nsub = std::max(nsub, ceil_int(chord / opt.max_piece_px));
    return nsub;
}

}  // namespace

void plan_segments(const HairInput& in, const TessellateOptions& opt, const CurveRows& rows, float optical,
                   const ViewParams& view, SegmentPlan& plan) {
    const int nseg = rows.segments();
    const bool cubic = rows.layout().cubic;
    plan.hull.reset(in.occluder != nullptr);
    plan.nsub.assign(size_t(nseg), 1);
    plan.ok.assign(size_t(nseg), 0);
    plan.screen.resize(size_t(nseg) * 8);
    plan.dir.assign(size_t(nseg) * 3, 0.f);
    if (opt.adaptive && in.baked()) boundary_tau(rows, optical, plan.tau);
    else plan.tau.clear();
    bool have_end = false;
    for (int s = 0; s < nseg; ++s) {
        int nsub = opt.adaptive ? 1 : std::max(1, opt.fixed_subdivisions);
        double* sp = plan.screen.data() + size_t(s) * 8;
        float* dir = plan.dir.data() + size_t(s) * 3;
        bool ok = opt.adaptive || plan.hull.ok;
        if (cubic) {
            if (ok) ok = project_cubic(rows, s, have_end, view, sp, dir, plan.hull);
            have_end = ok;
        } else if (ok) {
            ok = project_linear(rows, s, view, sp, dir, plan.hull);
        }
        if (!ok) plan.hull.ok = false;
        if (opt.adaptive) {
            nsub = ok ? adaptive_pieces(opt, cubic, sp) : cubic ? 4 : 1;  // partly behind the camera: a modest fixed split
            nsub = std::clamp(nsub, 1, std::max(1, opt.max_subdivisions));
        }
        plan.nsub[size_t(s)] = nsub;
        plan.ok[size_t(s)] = ok;
    }
}

}  // namespace hairusd
