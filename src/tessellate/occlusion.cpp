// Tessellation stage 2, occlusion culling (see occlusion.hpp).
#include "tessellate/occlusion.hpp"

#include <algorithm>
#include <cmath>

namespace hairusd {
namespace {

// True when the camera-space box of `count` rows (K floats each: x, y, z first, the width at kWidth;
// `width` for the whole curve when kWidth < 0), grown by a sixth of its extent on every side when
// `grow` (Catmull-Rom's inner Bezier points), projects wholly behind the occluder: its screen
// bounds, padded as the exact hull test pads them (ribbon_hidden), and its nearest depth. False whenever the box is
// not wholly in front of the camera or anything is not finite: the exact test decides then.
bool box_occluded(const float* rows, int count, int K, int kWidth, bool grow, float wscale, float width,
                  float min_width_px, const ViewParams& view, const MeshLayer& occluder) {
    float lo[4] = {HUGE_VALF, HUGE_VALF, HUGE_VALF, HUGE_VALF}, hi[4] = {-HUGE_VALF, -HUGE_VALF, -HUGE_VALF, -HUGE_VALF};
    const int dims = kWidth >= 0 ? 4 : 3;
    for (int i = 0; i < count; ++i) {
        const float* r = rows + size_t(i) * K;
        for (int k = 0; k < dims; ++k) {
            const float v = r[k < 3 ? k : kWidth];
            lo[k] = std::min(lo[k], v);  // NaN leaves lo/hi as they were: caught below, per value
            hi[k] = std::max(hi[k], v);
            if (!std::isfinite(v)) return false;
        }
    }
    if (count <= 0) return false;
    if (grow) {
        for (int k = 0; k < dims; ++k) {
            const float g = (hi[k] - lo[k]) * (1.f / 6.f);
            lo[k] -= g, hi[k] += g;
        }
    }
    const double wmax = double(kWidth >= 0 ? std::max(0.f, hi[3]) : std::max(0.f, width)) * wscale;
    const double dmin = -double(hi[2]) * (1.0 - 1e-6), dmax = -double(lo[2]);  // depth = -z
    if (!(dmin > 0.0) || !(dmax <= view.far_clip) || !std::isfinite(wmax)) return false;
    double x0, x1, y0, y1, scale;
    if (view.ortho) {
        scale = 1.0;
        x0 = view.cx + view.sx * lo[0], x1 = view.cx + view.sx * hi[0];
        y0 = view.cy - view.sy * hi[1], y1 = view.cy - view.sy * lo[1];
    } else {
        if (dmin < view.near_clip) return false;
        scale = 1.0 / dmin;
        const double n = 1.0 / dmin, f = 1.0 / dmax;  // X / D is extreme at the box's corners
        x0 = view.cx + view.sx * std::min(lo[0] * n, lo[0] * f), x1 = view.cx + view.sx * std::max(hi[0] * n, hi[0] * f);
        y0 = view.cy - view.sy * std::max(hi[1] * n, hi[1] * f), y1 = view.cy - view.sy * std::min(lo[1] * n, lo[1] * f);
    }
    return ribbon_hidden(occluder, view, x0, y0, x1, y1, dmin, wmax, scale, min_width_px);
}

}  // namespace

bool ribbon_hidden(const MeshLayer& occluder, const ViewParams& view, double x0, double y0, double x1, double y1,
                   double zmin, double wmax, double scale, float min_width_px) {
    const double pad = std::max(0.5 * wmax * view.sx * scale, 0.5 * double(min_width_px)) + 2.0;
    return occluder.hides(float(x0 - pad), float(y0 - pad), float(x1 + pad), float(y1 + pad), float(zmin));
}

bool early_occluded(const HairInput& in, const CurveRows& rows, const PrimvarSampler& W, float wscale,
                    float min_width_px, const ViewParams& view) {
    // widths per vertex are in the rows; constant and uniform ones are one value per curve
    const RowLayout& L = rows.layout();
    float curve_width = in.fallback_width;
    const bool width_known = L.kWidth >= 0 || !W.valid() || W.interp() == Interp::Constant ||
                             W.interp() == Interp::Uniform;
    if (!in.occluder || !width_known) return false;
    if (L.kWidth < 0 && W.valid()) W.eval(rows.curve(), 0.f, &curve_width);
    return box_occluded(rows.data(), rows.row_count(), L.K, L.kWidth,
                        L.topo.type == CurveType::Cubic && L.topo.basis == Basis::CatmullRom, wscale, curve_width,
                        min_width_px, view, *in.occluder);
}

bool hull_occluded(const HairInput& in, const ScreenHull& hull, const PrimvarSampler& W,
                   const std::vector<Sample>& samples, float wscale, float min_width_px, const ViewParams& view) {
    // the ribbon lies within the hull's screen bounds widened by its largest half-width (at the
    // hull's nearest depth) and the joints' reach; if the mesh is nearer everywhere there, no
    // fragment of the hair could show
    if (!hull.ok || !(hull.z > 0.0)) return false;
    float wmax = in.fallback_width;
    if (W.valid()) {
        wmax = 0.f;
        for (const Sample& smp : samples) wmax = std::max(wmax, std::isfinite(smp.width) ? smp.width : 0.f);
    }
    wmax *= wscale;
    return ribbon_hidden(*in.occluder, view, hull.x0, hull.y0, hull.x1, hull.y1, hull.z, wmax,
                         view.ortho ? 1.0 : 1.0 / hull.z, min_width_px);
}

}  // namespace hairusd
