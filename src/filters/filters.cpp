// Clipping, hair culling and LOD per curve (see filters.hpp).
#include "filters/filters.hpp"

#include <algorithm>
#include <cmath>
#include <vector>

#include "common/parallel.hpp"
#include "shading/kajiya_kay.hpp"

namespace hairusd {
namespace {

constexpr double kDeg = 180.0 / 3.14159265358979323846;

struct P3 {
    double x, y, z;
};

inline P3 to_cam(const double* M, const float* p) {
    return {p[0] * M[0] + p[1] * M[4] + p[2] * M[8] + M[12], p[0] * M[1] + p[1] * M[5] + p[2] * M[9] + M[13],
            p[0] * M[2] + p[1] * M[6] + p[2] * M[10] + M[14]};
}

// One curve's control points in camera space (float after the double-precision transform: camera-space
// coordinates are small where precision matters, near the eye).
inline void curve_to_cam(const FilterCurves& in, const Offsets& voff, int32_t c, std::vector<float>& cam) {
    const int n = std::max(0, in.counts[c]);
    cam.resize(size_t(n) * 3);
    const float* P = in.points + voff[size_t(c)] * 3;
    for (int i = 0; i < n; ++i) {
        const P3 q = to_cam(in.to_camera, P + size_t(i) * 3);
        cam[size_t(i) * 3] = float(q.x);
        cam[size_t(i) * 3 + 1] = float(q.y);
        cam[size_t(i) * 3 + 2] = float(q.z);
    }
}

// Per-curve reach of the authored widths: a bound on the largest width the tessellator can draw for a
// curve (vertex widths go through the curve's basis: Catmull-Rom overshoot and pinned phantoms are
// allowed for) and the mean of its values. Negative, NaN and inf widths are not drawn and count as
// nothing.
class CurveWidths {
public:
    CurveWidths(const FilterCurves& in, const Offsets& voff) : in_(in), voff_(voff) {
        const PrimvarView& w = in.widths;
        if (!w.values || w.value_count == 0) return;
        has_ = true;
        if (w.interp == Interp::Varying) {
            yoff_.assign(in.curves + 1, 0);
            for (size_t c = 0; c < in.curves; ++c) yoff_[c + 1] = yoff_[c] + varying_count(in.topo, in.counts[c]);
            if (size_t(yoff_.back()) != w.value_count && in.topo.pinned()) {  // the n - 2 reading
                for (size_t c = 0; c < in.curves; ++c) yoff_[c + 1] = yoff_[c] + std::max(0, in.counts[c] - 2);
            }
            if (size_t(yoff_.back()) != w.value_count) yoff_.clear();  // unknown layout: global figures
        } else if (w.interp == Interp::Vertex && w.value_count != in.point_count) {
            bad_vertex_ = true;
        }
        const bool global = (w.interp == Interp::Varying && yoff_.empty()) || bad_vertex_;
        for (size_t i = 0; global && i < w.value_count; ++i) {
            const float v = w.values[i];
            if (v > gmax_ && std::isfinite(v)) gmax_ = v;
            if (v >= 0.f && std::isfinite(v)) { gsum_ += v; ++gn_; }
        }
    }
    bool present() const { return has_; }
    bool per_point() const { return has_ && in_.widths.interp == Interp::Vertex && !bad_vertex_; }
    const float* curve_values(int32_t c) const { return in_.widths.values + voff_[size_t(c)]; }

    void range(int32_t c, float& maxw, float& meanw) const {
        maxw = 0.f;
        meanw = 0.f;
        if (!has_) return;
        const PrimvarView& w = in_.widths;
        const float* v = nullptr;
        size_t n = 0;
        switch (w.interp) {
            case Interp::Constant: v = w.values; n = 1; break;
            case Interp::Uniform:
                if (size_t(c) < w.value_count) { v = w.values + c; n = 1; }
                break;
            case Interp::Varying:
                if (!yoff_.empty()) {
                    v = w.values + yoff_[size_t(c)];
                    n = size_t(yoff_[size_t(c) + 1] - yoff_[size_t(c)]);
                }
                break;
            case Interp::Vertex:
                if (!bad_vertex_) { v = curve_values(c); n = size_t(std::max(0, in_.counts[c])); }
                break;
        }
        if (!v) {
            maxw = gmax_;
            meanw = gn_ ? float(gsum_ / double(gn_)) : 0.f;
            return;
        }
        double sum = 0.0;
        size_t k = 0;
        for (size_t i = 0; i < n; ++i) {
            if (v[i] > maxw && std::isfinite(v[i])) maxw = v[i];
            if (v[i] >= 0.f && std::isfinite(v[i])) { sum += v[i]; ++k; }
        }
        meanw = k ? float(sum / double(k)) : 0.f;
        if (w.interp == Interp::Vertex && in_.topo.type == CurveType::Cubic && in_.topo.basis != Basis::Bezier &&
            n >= 2) {
            // vertex widths go through the curve's basis: Catmull-Rom overshoots by at most a sixth of the
            // range per side (its inner Bezier points), pinned phantoms (2 w0 - w1) reach a range further
            float minw = maxw;
            for (size_t i = 0; i < n; ++i)
                if (v[i] < minw && std::isfinite(v[i])) minw = v[i];
            const float range = std::max(0.f, maxw - std::max(0.f, minw));
            maxw += range * ((in_.topo.basis == Basis::CatmullRom ? 1.f / 3.f : 0.f) + (in_.topo.pinned() ? 1.f : 0.f));
        }
    }

private:
    const FilterCurves& in_;
    const Offsets& voff_;
    bool has_ = false, bad_vertex_ = false;
    float gmax_ = 0.f;
    double gsum_ = 0.0;
    size_t gn_ = 0;
    std::vector<int64_t> yoff_;
};

inline float scale_of(const FilterCurves& in, int32_t c) {
    const float s = in.width_scale ? in.width_scale[c] : 1.f;
    return std::isfinite(s) && s > 0.f ? s : 0.f;
}

struct Plane {
    double a, b, c, d;  // a X + b Y + c Z + d >= 0 inside; (a, b, c) unit
};

Plane plane(double a, double b, double c, double d) {
    const double l = std::sqrt(a * a + b * b + c * c);
    return {a / l, b / l, c / l, d / l};
}

// The view frustum in camera space, grown by `m` pixels on each side.
std::vector<Plane> frustum(const ViewParams& v, double m) {
    const double xl = (-m - v.cx) / v.sx, xh = (v.width + m - v.cx) / v.sx;
    const double yl = (v.cy - v.height - m) / v.sy, yh = (v.cy + m) / v.sy;
    std::vector<Plane> out;
    out.reserve(6);
    if (v.ortho) {  // X in [xl, xh], Y in [yl, yh]; the tessellator clips ortho at the far plane only
        out.push_back(plane(1, 0, 0, -xl));
        out.push_back(plane(-1, 0, 0, xh));
        out.push_back(plane(0, 1, 0, -yl));
        out.push_back(plane(0, -1, 0, yh));
    } else {  // X / D in [xl, xh], Y / D in [yl, yh], D = -Z in [near, far]
        out.push_back(plane(1, 0, xl, 0));
        out.push_back(plane(-1, 0, -xh, 0));
        out.push_back(plane(0, 1, yl, 0));
        out.push_back(plane(0, -1, -yh, 0));
        out.push_back(plane(0, 0, -1, -v.near_clip));
    }
    if (std::isfinite(v.far_clip)) out.push_back(plane(0, 0, 1, v.far_clip));
    return out;
}

// Projection as the tessellator does it; false behind the near plane, beyond the far one, or non-finite.
inline bool project(const ViewParams& v, const float* p, double& px, double& py, double& inv_depth) {
    const double depth = -double(p[2]);
    if (!std::isfinite(depth) || depth > v.far_clip) return false;
    if (v.ortho) {
        inv_depth = 1.0;
    } else {
        if (depth < v.near_clip) return false;
        inv_depth = 1.0 / depth;
    }
    px = v.cx + v.sx * double(p[0]) * inv_depth;
    py = v.cy - v.sy * double(p[1]) * inv_depth;
    return std::isfinite(px) && std::isfinite(py);
}

inline uint64_t splitmix64(uint64_t x) {
    x += 0x9E3779B97F4A7C15ull;
    x = (x ^ (x >> 30)) * 0xBF58476D1CE4E5B9ull;
    x = (x ^ (x >> 27)) * 0x94D049BB133111EBull;
    return x ^ (x >> 31);
}

void merge(std::vector<FilterStats>& part, FilterStats& out) {
    for (const FilterStats& s : part) out += s;
}

}  // namespace

// -- clipping -----------------------------------------------------------------------------------

namespace {
// Point i (in camera space, rounded to float as the hull's box is) strictly inside every plane.
bool point_inside(const FilterCurves& in, int64_t i, const std::vector<Plane>& planes) {
    const P3 q = to_cam(in.to_camera, in.points + size_t(i) * 3);
    const double x = float(q.x), y = float(q.y), z = float(q.z);
    const double eps = 1e-6 * (1.0 + std::fabs(x) + std::fabs(y) + std::fabs(z));
    for (const Plane& pl : planes)
        if (!(pl.a * x + pl.b * y + pl.c * z + pl.d > eps)) return false;  // NaN: not inside
    return true;
}
}  // namespace

void clip_curves(const FilterCurves& in, const ViewParams& view, const ClipParams& p, float* weight,
                 FilterStats& stats) {
    const Offsets voff = prefix_offsets(in.counts, in.curves);
    const CurveWidths W(in, voff);
    const std::vector<Plane> planes = frustum(view, std::max(0.0, p.margin_px));
    std::vector<FilterStats> part(worker_count());
    parallel_for(in.curves, [&](size_t b, size_t e, unsigned w) {
        FilterStats S;  // local: the workers' entries share a cache line
        std::vector<float> cam;
        float q[12];
        for (size_t ci = b; ci < e; ++ci) {
            const int32_t c = int32_t(ci);
            if (!(weight[c] > 0.f)) continue;
            const int n = in.counts[c], nseg = segment_count(in.topo, n);
            if (nseg <= 0) continue;  // draws nothing anyway
            ++S.judged;
            // a control point inside every plane is inside the hull's box, which then cannot lie
            // outside any plane: the root decides most visible hairs alone, before any other point is
            // transformed (a margin of a few ulps for the box's own rounding)
            if (point_inside(in, voff[size_t(c)], planes)) continue;
            curve_to_cam(in, voff, c, cam);
            // camera-space box of a hull of the curve: its control points hold every bezier, bspline and
            // linear segment (convex hulls), plus pinned phantoms; Catmull-Rom adds each segment's inner
            // Bezier points. NaN is skipped here and keeps the hair (below).
            double lo[3] = {HUGE_VAL, HUGE_VAL, HUGE_VAL}, hi[3] = {-HUGE_VAL, -HUGE_VAL, -HUGE_VAL};
            bool nonfinite = false;
            auto add = [&](const float* p) {
                for (int k = 0; k < 3; ++k) {
                    const double x = p[k];
                    if (!std::isfinite(x)) { nonfinite = true; continue; }
                    lo[k] = std::min(lo[k], x);
                    hi[k] = std::max(hi[k], x);
                }
            };
            for (int i = 0; i < n; ++i) add(&cam[size_t(i) * 3]);
            if (in.topo.type == CurveType::Cubic && in.topo.basis == Basis::CatmullRom) {
                for (int s = 0; s < nseg; ++s) {
                    segment_points(in.topo, cam.data(), n, 3, s, q);
                    float b1[3], b2[3];
                    for (int k = 0; k < 3; ++k) {
                        b1[k] = q[3 + k] + (q[6 + k] - q[k]) / 6.f;
                        b2[k] = q[6 + k] - (q[9 + k] - q[3 + k]) / 6.f;
                    }
                    add(b1);
                    add(b2);
                }
            } else if (in.topo.pinned() && n >= 2) {  // pinned bspline: the phantoms 2 P0 - P1, 2 Pn-1 - Pn-2
                const float* P = cam.data();
                const float* L = P + size_t(n - 1) * 3;
                const float ph0[3] = {2 * P[0] - P[3], 2 * P[1] - P[4], 2 * P[2] - P[5]};
                const float ph1[3] = {2 * L[0] - L[-3], 2 * L[1] - L[-2], 2 * L[2] - L[-1]};
                add(ph0);
                add(ph1);
            }
            if (nonfinite || !(lo[0] <= hi[0])) continue;  // the tessellator decides what of it draws
            float maxw, meanw;
            W.range(c, maxw, meanw);
            const double r = 0.5 * double(maxw) * double(scale_of(in, c));
            bool outside = false;
            for (const Plane& pl : planes) {  // the box corner furthest inside each plane
                const double d = pl.a * (pl.a > 0 ? hi[0] : lo[0]) + pl.b * (pl.b > 0 ? hi[1] : lo[1]) +
                                 pl.c * (pl.c > 0 ? hi[2] : lo[2]) + pl.d;
                if (d < -r) { outside = true; break; }
            }
            if (outside) {
                weight[c] = 0.f;
                ++S.dropped;
            }
        }
        part[w] += S;
    }, 1024);
    merge(part, stats);
}

// -- hair culling -------------------------------------------------------------------------------

float cull_factor(float angle, float fade, float cull) {
    if (!std::isfinite(angle)) return 1.f;
    fade = std::clamp(fade, 0.f, 180.f);
    cull = std::clamp(cull, 0.f, 180.f);
    if (!(cull > fade)) return angle > cull ? 0.f : 1.f;  // equal angles: a hard cut
    return std::clamp((cull - angle) / (cull - fade), 0.f, 1.f);
}

namespace {

// The hair's visibility towards the eye (camera-space unit direction E from the hair) under the baked
// sphere model: the mean over its points of exp(-optical t(n, E, depth)), n the point's escape normal
// taken to camera space by to_cam (false: no usable normal, the point is skipped); 1 without any.
template <class ToCam>
float eye_visibility(const float* ss_normal, const float* depth, int64_t first, int n, float optical,
                     const double E[3], ToCam to_cam) {
    double sum = 0.0;
    int used = 0;
    const Vec3 eye{float(E[0]), float(E[1]), float(E[2])};
    for (int i = 0; i < n; ++i) {
        const float* nn = ss_normal + (first + i) * 3;
        const double nd[3] = {nn[0], nn[1], nn[2]};
        double nc[3];
        if (!to_cam(nd, nc)) continue;
        const float t = sphere_penetration({float(nc[0]), float(nc[1]), float(nc[2])}, eye, depth[first + i]);
        sum += std::exp(-double(optical) * t);
        ++used;
    }
    return used ? float(sum / used) : 1.f;
}

}  // namespace

void cull_curves(const FilterCurves& in, const float* ss_normal, const ViewParams& view, const CullParams& p,
                 float* weight, FilterStats& stats) {
    const Offsets voff = prefix_offsets(in.counts, in.curves);
    // normals go object -> camera through the inverse transpose: n_cam[j] = sum_i n[i] inv(M3)[j][i]
    const double* M = in.to_camera;
    const double a = M[0], b = M[1], c3 = M[2], d = M[4], e = M[5], f = M[6], g = M[8], h = M[9], k = M[10];
    const double det = a * (e * k - f * h) - b * (d * k - f * g) + c3 * (d * h - e * g);
    double N[9];  // N[i * 3 + j]: contribution of object component i to camera component j
    if (std::fabs(det) > 1e-300 && std::isfinite(det)) {
        const double inv[9] = {(e * k - f * h) / det, (c3 * h - b * k) / det, (b * f - c3 * e) / det,
                               (f * g - d * k) / det, (a * k - c3 * g) / det, (c3 * d - a * f) / det,
                               (d * h - e * g) / det, (b * g - a * h) / det, (a * e - b * d) / det};
        for (int i = 0; i < 3; ++i)
            for (int j = 0; j < 3; ++j) N[i * 3 + j] = inv[j * 3 + i];
    } else {
        for (int i = 0; i < 3; ++i)
            for (int j = 0; j < 3; ++j) N[i * 3 + j] = M[i * 4 + j];
    }
    std::vector<FilterStats> part(worker_count());
    parallel_for(in.curves, [&](size_t bgn, size_t end, unsigned w) {
        FilterStats S;  // local: the workers' entries share a cache line
        for (size_t ci = bgn; ci < end; ++ci) {
            const int32_t c = int32_t(ci);
            if (!(weight[c] > 0.f)) continue;
            const int n = in.counts[c];
            if (segment_count(in.topo, n) <= 0) continue;
            ++S.judged;
            const int64_t o = voff[size_t(c)];
            auto cam_dir = [&](const double* v, double* out) {
                for (int j = 0; j < 3; ++j) out[j] = v[0] * N[j] + v[1] * N[3 + j] + v[2] * N[6 + j];
                const double l = std::sqrt(out[0] * out[0] + out[1] * out[1] + out[2] * out[2]);
                if (!(l > 1e-12) || !std::isfinite(l)) return false;
                for (int j = 0; j < 3; ++j) out[j] /= l;
                return true;
            };
            // the centre of the hair's points in object space, transformed once (the transform is
            // affine: the centre of the transformed points, for one transform instead of n)
            double nsum[3] = {0, 0, 0}, osum[3] = {0, 0, 0}, ncam[3];
            int valid = 0;
            for (int i = 0; i < n; ++i) {
                const float* q = in.points + (o + i) * 3;
                if (std::isfinite(q[0]) && std::isfinite(q[1]) && std::isfinite(q[2])) {
                    osum[0] += q[0]; osum[1] += q[1]; osum[2] += q[2];
                    ++valid;
                }
                if (p.mean_normal || i == 0) {
                    const float* nn = ss_normal + (o + i) * 3;
                    if (std::isfinite(nn[0]) && std::isfinite(nn[1]) && std::isfinite(nn[2]))
                        for (int j = 0; j < 3; ++j) nsum[j] += nn[j];
                }
            }
            bool ok = cam_dir(nsum, ncam);
            if (!ok && p.mean_normal) {  // the hair's normals cancel: fall back to the root's
                const float* nn = ss_normal + o * 3;
                const double root[3] = {nn[0], nn[1], nn[2]};
                ok = cam_dir(root, ncam);
            }
            if (!ok || valid == 0) {
                ++S.no_data;
                continue;
            }
            double E[3] = {0, 0, 1};
            if (!view.ortho) {
                const double inv_n = 1.0 / valid, mean[3] = {osum[0] * inv_n, osum[1] * inv_n, osum[2] * inv_n};
                const double centre[3] = {mean[0] * M[0] + mean[1] * M[4] + mean[2] * M[8] + M[12],
                                          mean[0] * M[1] + mean[1] * M[5] + mean[2] * M[9] + M[13],
                                          mean[0] * M[2] + mean[1] * M[6] + mean[2] * M[10] + M[14]};
                const double l = std::sqrt(centre[0] * centre[0] + centre[1] * centre[1] + centre[2] * centre[2]);
                if (l > 0.0) for (int j = 0; j < 3; ++j) E[j] = -centre[j] / l;
            }
            const double cosang = std::clamp(ncam[0] * E[0] + ncam[1] * E[1] + ncam[2] * E[2], -1.0, 1.0);
            const float angle = float(std::acos(cosang) * kDeg);
            const float fade = p.fade_deg ? p.fade_deg[c] : p.fade_const;
            const float cull = p.cull_deg ? p.cull_deg[c] : p.cull_const;
            float fac = cull_factor(angle, fade, cull);
            if (fac < 1.f && p.depth) {  // only as far as the hair in front hides it
                const float optical = p.optical ? p.optical[c] : p.optical_const;
                const float V = eye_visibility(ss_normal, p.depth, o, n, optical, E, cam_dir);
                const float hidden = std::clamp(2.f * (1.f - V / p.max_visibility), 0.f, 1.f);
                fac = 1.f - (1.f - fac) * hidden;
            }
            weight[c] *= fac;
            if (fac <= 0.f) ++S.dropped;
            else if (fac < 1.f) ++S.faded;
        }
        part[w] += S;
    }, 1024);
    merge(part, stats);
}

// -- level of detail ----------------------------------------------------------------------------

float lod_rank(uint64_t curve, uint64_t seed) {
    return float(splitmix64(curve ^ splitmix64(seed)) >> 40) * (1.f / 16777216.f);
}

namespace {
inline float lod_band(float band) { return std::clamp(std::isfinite(band) ? band : 0.5f, 1e-3f, 0.95f); }
}  // namespace

// s(f) = f / (1 - band/2) + c f^2 with c such that s(1) = 1 / (1 - band), where every rank in [0, 1) is
// at full weight. Smooth and increasing, d ln s / d ln f <= 2: a hair's weight moves by at most
// 2 (ratio - 1) / band when f moves by a ratio (no popping anywhere, f = 1 included). For small f the
// expected weight E(s) = s (1 - band/2) is f itself.
float lod_threshold(float f, float band) {
    band = lod_band(band);
    f = std::clamp(std::isfinite(f) ? f : 1.f, 0.f, 1.f);
    const double a = 1.0 / (1.0 - 0.5 * band), c = 1.0 / (1.0 - band) - a;
    return float(a * f + c * double(f) * f);
}

// Mean of lod_weight over ranks uniform in [0, 1).
float lod_expected(float s, float band) {
    band = lod_band(band);
    if (!(s > 0.f)) return 0.f;
    const double sd = s, bd = band, b1 = 1.0 - bd;
    if (sd <= 1.0) return float(sd * (1.0 - 0.5 * bd));  // the whole band inside the ranks
    if (sd * b1 >= 1.0) return 1.f;                      // every rank at full weight
    return float(std::min(1.0, sd * b1 + ((bd * sd) * (bd * sd) - (sd - 1.0) * (sd - 1.0)) / (2.0 * bd * sd)));
}

float lod_weight(float rank, float s, float band) {
    if (!(s > 0.f)) return 0.f;
    band = lod_band(band);
    return std::clamp((s - rank) / (band * s), 0.f, 1.f);
}

namespace {

// The LOD's coarse screen grid of hair length per pixel, a border cell on each side taking the
// bilinear spill.
struct LodGrid {
    int cell, gw, gh;
    double inv_cell;
    LodGrid(const ViewParams& view, int cell_px)
        : cell(std::max(1, cell_px)), gw((view.width + cell - 1) / cell + 2), gh((view.height + cell - 1) / cell + 2),
          inv_cell(1.0 / double(cell)) {}
    // grid coordinates of a pixel position (+1: the border)
    bool bilinear(double x, double y, int& i0, int& j0, float& fx, float& fy) const {
        const double gx = x * inv_cell + 0.5, gy = y * inv_cell + 0.5;
        if (!(gx >= 0.0 && gy >= 0.0 && gx < double(gw - 1) && gy < double(gh - 1))) return false;
        i0 = int(gx), j0 = int(gy);
        fx = float(gx - i0), fy = float(gy - j0);
        return true;
    }
};

// Hair c's length into the grid G: its projected control polygon resampled at about one cell of arc
// length (each hair touches about one pixel per pixel of its length), weighted by what clipping and
// culling left of the hair (`weight`); and its mean projected width into w_px.
void splat_hair(const FilterCurves& in, const CurveWidths& W, const Offsets& voff, const ViewParams& view,
                const LodGrid& grid, int32_t c, float weight, float* G, float& w_px) {
    const int gw = grid.gw;
    // at most 10 points (below), so 9 pieces: on the stack
    float px[10 * 3], seg[9 * 5];
    const int nc = in.counts[c];
    // at most 9 of the control points, ends included: enough for a density and a mean width
    const int stride = std::max(1, (nc - 1 + 7) / 8), n = (nc - 1) / stride + 1 + ((nc - 1) % stride ? 1 : 0);
    const float* P = in.points + voff[size_t(c)] * 3;
    const bool per_point = W.per_point();
    const float* wv = per_point ? W.curve_values(c) : nullptr;
    double wsum = 0.0;
    int wn = 0;
    for (int j = 0; j < n; ++j) {
        const int i = std::min(j * stride, nc - 1);
        const P3 q = to_cam(in.to_camera, P + size_t(i) * 3);
        const float qf[3] = {float(q.x), float(q.y), float(q.z)};
        double x, y, inv_d;
        float* o = &px[size_t(j) * 3];
        o[2] = 0.f;
        if (!project(view, qf, x, y, inv_d)) continue;
        o[0] = float(x), o[1] = float(y), o[2] = 1.f;
        const float wi = per_point ? wv[i] : 1.f;
        if (std::isfinite(wi) && wi >= 0.f) {
            wsum += double(wi) * inv_d;
            ++wn;
        }
    }
    if (!W.present()) {
        w_px = in.fallback_width_px;
    } else if (wn) {
        float maxw = 1.f, meanw = 1.f;
        if (!per_point) W.range(c, maxw, meanw);
        w_px = float(wsum / wn * view.sx) * (per_point ? 1.f : meanw) * scale_of(in, c);
    }
    // the drawable pieces of the polygon and their total length
    size_t nseg5 = 0;
    double total = 0.0;
    for (int i = 0; i + 1 < n; ++i) {
        const float* a = &px[size_t(i) * 3];
        const float* q = &px[size_t(i + 1) * 3];
        if (a[2] == 0.f || q[2] == 0.f) continue;
        const float dx = q[0] - a[0], dy = q[1] - a[1], l = std::sqrt(dx * dx + dy * dy);
        if (!(l > 0.f) || !std::isfinite(l)) continue;
        float* o = &seg[nseg5];
        nseg5 += 5;
        o[0] = a[0], o[1] = a[1], o[2] = dx, o[3] = dy, o[4] = l;
        total += l;
    }
    if (!(total > 0.0)) return;
    const int ns = std::max(1, int(std::ceil(total * grid.inv_cell)));
    const double step = total / ns;
    const float mass = float(step) * weight;
    double next = 0.5 * step, start = 0.0;  // arc position of the next sample, of the piece
    for (size_t k = 0; k < nseg5; k += 5) {
        const double l = seg[k + 4];
        while (next < start + l) {
            const double t = (next - start) / l;
            int i0, j0;
            float fx, fy;
            if (grid.bilinear(seg[k] + t * seg[k + 2], seg[k + 1] + t * seg[k + 3], i0, j0, fx, fy)) {
                float* g = &G[size_t(j0) * gw + i0];
                g[0] += mass * (1 - fx) * (1 - fy);
                g[1] += mass * fx * (1 - fy);
                g[gw] += mass * (1 - fx) * fy;
                g[gw + 1] += mass * fx * fy;
            }
            next += step;
        }
        start += l;
    }
}

// Hair c's density: the hairs-per-pixel field D's mean at five points along it (it is smooth on the
// scale of a cell).
double hair_density(const FilterCurves& in, const Offsets& voff, const ViewParams& view, const LodGrid& grid,
                    const std::vector<float>& D, int32_t c) {
    const int gw = grid.gw, n = in.counts[c];
    double dsum = 0.0;
    int dn = 0;
    const float* P = in.points + voff[size_t(c)] * 3;
    for (int k = 0; k < 5; ++k) {
        const int i = (k * (n - 1) + 2) / 4;  // lround(k (n - 1) / 4): non-negative, halves up
        const P3 q = to_cam(in.to_camera, P + size_t(i) * 3);
        const float qf[3] = {float(q.x), float(q.y), float(q.z)};
        double x, y, inv_d;
        int i0, j0;
        float fx, fy;
        if (!project(view, qf, x, y, inv_d)) continue;
        ++dn;
        if (!grid.bilinear(x, y, i0, j0, fx, fy)) continue;
        const float* g = &D[size_t(j0) * gw + i0];
        dsum += (1 - fx) * (1 - fy) * g[0] + fx * (1 - fy) * g[1] + (1 - fx) * fy * g[gw] + fx * fy * g[gw + 1];
    }
    return dn ? dsum / dn : 0.0;
}

}  // namespace

void lod_curves(const FilterCurves& in, const ViewParams& view, const LodParams& p, float* weight,
                float* width_scale_out, float* fraction_out, FilterStats& stats) {
    const Offsets voff = prefix_offsets(in.counts, in.curves);
    const CurveWidths W(in, voff);
    const LodGrid grid(view, p.cell_px);
    const int cell = grid.cell, gw = grid.gw, gh = grid.gh;
    const unsigned workers = worker_count();
    std::vector<std::vector<float>> grids(workers);
    std::vector<float> w_px(in.curves, 0.f);

    // 1. hair length per cell, and each hair's mean projected width
    parallel_for(in.curves, [&](size_t b, size_t e, unsigned w) {
        std::vector<float>& G = grids[w];
        G.assign(size_t(gw) * gh, 0.f);
        for (size_t ci = b; ci < e; ++ci) {
            const int32_t c = int32_t(ci);
            if (!(weight[c] > 0.f) || segment_count(in.topo, in.counts[c]) <= 0) continue;
            splat_hair(in, W, voff, view, grid, c, weight[c], G.data(), w_px[size_t(c)]);
        }
    }, 1024);
    // hairs per pixel: the workers' grids summed in a fixed order (deterministic for a worker count)
    std::vector<float> D(size_t(gw) * gh, 0.f);
    for (unsigned w = 0; w < workers; ++w) {
        if (grids[w].empty()) continue;
        for (size_t i = 0; i < D.size(); ++i) D[i] += grids[w][i];
        std::vector<float>().swap(grids[w]);
    }
    const float norm = 1.f / float(cell * cell);
    for (float& v : D) v *= norm;

    // 2. each hair's density (the field's mean at five points along it: it is smooth on the scale of a
    //    cell), its keep fraction, rank, fade and boost
    std::vector<FilterStats> part(workers);
    const float dt = std::max(1e-6f, p.hairs_per_pixel), wmax = std::max(1e-6f, p.max_width_px);
    const float fmin = std::clamp(p.min_fraction, 1e-4f, 1.f);
    parallel_for(in.curves, [&](size_t b, size_t e, unsigned w) {
        FilterStats S;  // local: the workers' entries share a cache line
        for (size_t ci = b; ci < e; ++ci) {
            const int32_t c = int32_t(ci);
            width_scale_out[c] = 1.f;
            if (fraction_out) fraction_out[c] = 1.f;
            const int n = in.counts[c];
            if (!(weight[c] > 0.f) || segment_count(in.topo, n) <= 0) continue;
            ++S.judged;
            const double dens = hair_density(in, voff, view, grid, D, c);
            float f = 1.f;
            if (dens > 0.0) f = std::max(float(dt / dens), w_px[size_t(c)] / wmax);
            f = std::clamp(std::isfinite(f) ? f : 1.f, fmin, 1.f);
            const float s = lod_threshold(f, p.band), kept = lod_expected(s, p.band);
            S.fraction_sum += kept;
            if (fraction_out) fraction_out[c] = kept;
            if (kept >= 1.f) continue;
            const float lw = lod_weight(lod_rank(uint64_t(c), p.seed), s, p.band);
            weight[c] *= lw;
            if (lw <= 0.f) {
                ++S.dropped;
            } else {
                width_scale_out[c] = 1.f / kept;  // the expected area (weight x width) stays the hair's
                if (lw < 1.f) ++S.faded;
            }
        }
        part[w] += S;
    }, 1024);
    merge(part, stats);
}

}  // namespace hairusd
