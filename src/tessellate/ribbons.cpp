// Adaptive ribbon tessellation with per-vertex Kajiya-Kay shading (see ribbons.hpp).
#include "tessellate/ribbons.hpp"

#include <algorithm>
#include <cmath>

#include "common/fastmath.hpp"
#include "common/parallel.hpp"

namespace hairusd {
namespace {

struct CamPoint {
    double x, y, z;
};

inline CamPoint to_cam(const double* M, const float* p) {
    return {p[0] * M[0] + p[1] * M[4] + p[2] * M[8] + M[12], p[0] * M[1] + p[1] * M[5] + p[2] * M[9] + M[13],
            p[0] * M[2] + p[1] * M[6] + p[2] * M[10] + M[14]};
}
inline Vec3 to_cam_dir(const double* M, const float* v) {
    return {float(v[0] * M[0] + v[1] * M[4] + v[2] * M[8]), float(v[0] * M[1] + v[1] * M[5] + v[2] * M[9]),
            float(v[0] * M[2] + v[1] * M[6] + v[2] * M[10])};
}

// Projects to pixels; returns false behind the near plane or beyond the far plane.
inline bool project(const ViewParams& v, const CamPoint& p, double& px, double& py, double& depth, double& scale) {
    depth = -p.z;
    if (!std::isfinite(depth)) return false;
    if (v.ortho) {
        scale = 1.0;
    } else {
        if (depth < v.near_clip) return false;
        scale = 1.0 / depth;
    }
    if (depth > v.far_clip) return false;
    px = v.cx + v.sx * p.x * scale;
    py = v.cy - v.sy * p.y * scale;
    return std::isfinite(px) && std::isfinite(py);
}

// True when the occluder is nearer than `zmin` everywhere a ribbon could draw whose centre line lies
// within screen bounds [x0, x1] x [y0, y1]: the bounds grown by its largest half-width (`wmax` world
// units at `scale` pixels per unit over sx) or half the minimum width, and the joints' reach. The one
// padding both occlusion tests use (the exact one must never hide less than the early one assumes).
bool ribbon_hidden(const MeshLayer& occluder, const ViewParams& view, double x0, double y0, double x1, double y1,
                   double zmin, double wmax, double scale, float min_width_px) {
    const double pad = std::max(0.5 * wmax * view.sx * scale, 0.5 * double(min_width_px)) + 2.0;
    return occluder.hides(float(x0 - pad), float(y0 - pad), float(x1 + pad), float(y1 + pad), float(zmin));
}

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

// Merged runs (mergeable_run below) stay within about 10 degrees of the first segment's direction in camera space:
// Kajiya-Kay shading follows the tangent, and a run bending towards the viewer looks straight on
// screen (furball 100k at 1920x1080, MAE against 32 uniform pieces per segment: 0.0026 without
// this, 0.0020 with it, for 23% more segments).
constexpr double kMergeMinCos = 0.985;
// ... and the self-shadow attenuation exp(-tau), shaded per vertex and interpolated linearly
// between, stays within 0.02 of itself along them (radial fur on a sphere at 64x64, key-light
// transmittance against the reference's 0.517: 0.648 without this limit, 0.540 with it, as
// without merging)
constexpr double kMergeMaxShadowError = 0.02;

// The segment index e > s up to which segments s .. e-1 (each fine as one piece, all projected)
// can be drawn as a single piece: every Bezier control point of them lies within `tol` pixels
// of the chord from the start of s to the end of e-1 (the curve lies in their hulls), and the
// chord is at most max_len long (0: no limit). `screen` holds 8 doubles per segment (x0 y0 ..
// x3 y3), `dir` the unit camera-space chord of each (3 floats), and no segment of the run turns
// further than acos(min_cos) from the first; with `tau` (null: none), the self-shadow optical depth
// at each segment boundary, the attenuation exp(-tau) interpolated linearly over the run stays
// within max_shadow_error of itself.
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

// Catmull-Rom through S equidistant samples (K components) from root (0) to tip (1),
// end samples repeated: the seed's "spline-interpolated" hairtype attributes.
inline void strand_sample(const float* v, int S, int K, float s, float* out) {
    if (S <= 1) {
        std::copy(v, v + K, out);
        return;
    }
    const float x = std::clamp(std::isfinite(s) ? s : 0.f, 0.f, 1.f) * float(S - 1);
    const int i = std::min(int(x), S - 2);
    const float t = x - float(i), t2 = t * t, t3 = t2 * t;
    const int i0 = std::max(0, i - 1), i3 = std::min(S - 1, i + 2);
    for (int k = 0; k < K; ++k) {
        const float p0 = v[i0 * K + k], p1 = v[i * K + k], p2 = v[(i + 1) * K + k], p3 = v[i3 * K + k];
        out[k] = 0.5f * (2 * p1 + (p2 - p0) * t + (2 * p0 - 5 * p1 + 4 * p2 - p3) * t2 + (3 * p1 - p0 - 3 * p2 + p3) * t3);
    }
}

// the unit vector from a to b (zero when they coincide)
inline void unit_chord(const float* a, const float* b, float* out) {
    const float d[3] = {b[0] - a[0], b[1] - a[1], b[2] - a[2]};
    const float l = std::sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
    const float k = l > 0.f ? 1.f / l : 0.f;
    out[0] = d[0] * k, out[1] = d[1] * k, out[2] = d[2] * k;
}

// One evaluated sample of a curve: parameter, camera-space position and d/du, world width, and the
// self-shadow normal (camera space, not unit) and depth.
struct Sample {
    float u;
    float p[3], d[3];
    float width;
    float shadow[4];
};

// component k of the cubic with weights w over the 4 rows (K floats apart) from q
inline float blend(const float* w, const float* q, int K, int k) {
    return w[0] * q[k] + w[1] * q[K + k] + w[2] * q[2 * K + k] + w[3] * q[3 * K + k];
}

// vertices shaded together (vertex_shading.hpp): enough to fill the vector lanes many times, few
// enough to stay in the cache
constexpr size_t kShadeBatch = 2048;

}  // namespace

void tessellate_and_shade(const HairInput& in, const ViewParams& view, const std::vector<LightParams>& lights,
                          Ribbons& out, TessellateStats& stats) {
    const Topology topo = in.topo;
    const Offsets vertex_offset = prefix_offsets(in.counts, in.curves);
    const size_t total_points = size_t(vertex_offset[in.curves]);
    const PrimvarSampler W(topo, in.counts, in.curves, in.widths);
    const PrimvarSampler Col(topo, in.counts, in.curves, in.color);
    const PrimvarSampler Op(topo, in.counts, in.curves, in.opacity);
    const PrimvarSampler Nrm(topo, in.counts, in.curves, in.normals);
    const bool baked = in.ss_normal && in.ss_depth;
    // Vertex data that the tessellator evaluates with the curve's basis, one row per control point:
    // the camera-space position, the width where it is vertex data, and the self-shadow normal (camera
    // space) and depth. One set of basis weights per sample serves them all.
    const bool vertex_widths = W.valid() && in.widths.interp == Interp::Vertex && in.widths.value_count == total_points;
    const int kWidth = vertex_widths ? 3 : -1;
    const int kShadow = baked ? (vertex_widths ? 4 : 3) : -1;  // normal xyz, then depth
    const int K = 3 + (vertex_widths ? 1 : 0) + (baked ? 4 : 0);
    const double* M = in.to_camera;
    // reference mode: skip the shading point's own strand (one voxel of the splat), and the
    // directions the dome's occlusion is averaged over
    const float skip = in.shadow_volume ? 1.5f * in.shadow_volume->voxel_size() : 0.f;
    std::vector<Vec3> dome_dirs;
    if (in.shadow_volume) {
        const int ND = 8;  // the dome's occlusion is smooth: a few directions do
        for (int k = 0; k < ND; ++k) {  // Fibonacci sphere
            const float z = 1.f - 2.f * (k + 0.5f) / ND, r = std::sqrt(std::max(0.f, 1.f - z * z));
            const float phi = 2.39996323f * k;
            dome_dirs.push_back({r * std::cos(phi), r * std::sin(phi), z});
        }
    }
    VertexBatch::Context shade_ctx;
    shade_ctx.lights = &lights;
    shade_ctx.ortho = view.ortho;
    shade_ctx.baked = baked;
    shade_ctx.volume = in.shadow_volume;
    shade_ctx.volume_skip = skip;
    shade_ctx.dome_dirs = &dome_dirs;
    const bool cubic = topo.type == CurveType::Cubic;
    // the basis weights (and their derivatives) at a segment's ends, where most samples fall (merged
    // runs start at t = 0)
    float w_start[4] = {0, 0, 0, 0}, w_end[4] = {0, 0, 0, 0}, dw_start[4] = {0, 0, 0, 0}, dw_end[4] = {0, 0, 0, 0};
    if (cubic) {
        basis_weights(topo.basis, 0.f, w_start, dw_start);
        basis_weights(topo.basis, 1.f, w_end, dw_end);
    }

    // curves in chunks that the workers take in turn; each chunk writes its own part
    const size_t wanted = std::max<size_t>(1, std::min<size_t>(in.curves / 512, size_t(worker_count()) * 16));
    const size_t per_chunk = std::max<size_t>(1, (in.curves + wanted - 1) / wanted);
    const size_t chunks = std::max<size_t>(1, (in.curves + per_chunk - 1) / per_chunk);
    std::vector<RibbonPart> part(chunks);
    std::vector<TessellateStats> pstats(chunks);
    const double points_per_curve = in.curves ? double(total_points) / double(in.curves) : 0.0;
    parallel_for_dynamic(in.curves, per_chunk, [&](size_t b, size_t e, unsigned) {
        const size_t chunk = b / per_chunk;
        // built in locals and moved out at the end: neighbouring chunks' headers and counters share cache
        // lines, and two workers writing them per vertex kept those lines bouncing between the cores
        RibbonPart R;
        TessellateStats S;
        R.strip_start.assign(1, 0);
        // reserve once: growing the vertex array by doubling costs more in page faults than the shading
        R.reserve(size_t(1.25 * points_per_curve * double(e - b)) + 16, e - b + 1);
        VertexBatch batch;  // the vertices at the end of R.v not shaded yet, in the same order
        auto shade_batch = [&]() {
            if (batch.size() == 0) return;
            batch.shade(shade_ctx);
            RibbonVertex* V = R.v.data() + (R.v.size() - batch.size());
            const float *r = batch.r(), *g = batch.g(), *bl = batch.b(), *key = batch.key_transmittance();
            for (size_t i = 0; i < batch.size(); ++i) {
                V[i].rgb[0] = r[i], V[i].rgb[1] = g[i], V[i].rgb[2] = bl[i];
                V[i].transmittance = key[i];
            }
            batch.clear();
        };
        std::vector<float> rows;
        std::vector<Sample> samples;
        std::vector<double> seg_screen;
        std::vector<int> seg_nsub;
        std::vector<char> seg_ok;
        std::vector<float> seg_dir, seg_tau;
        float tmp[3];
        for (size_t ci = b; ci < e; ++ci) {
            const int32_t c = int32_t(ci);
            const int nseg = segment_count(topo, in.counts[c]);
            if (nseg <= 0) continue;
            // scene filters (clip, cull, LOD) weight whole hairs: 0 drops the hair before any work
            const float curve_weight = in.curve_weight ? in.curve_weight[c] : 1.f;
            if (!(curve_weight > 0.f)) continue;
            // per-curve shading (hairtype) or the prim's
            KajiyaKay kk = in.shading.kk;
            Vec3 spec_col = in.shading.specular_color;
            float density = in.shading.shadow_density, wscale = in.width_scale;
            // the curve's hairtype attributes: its own rows where given, else its hairtype's
            const size_t trow = in.hairtype_row ? size_t(in.hairtype_row[c]) : 0;
            const float* cs = in.curve_shading ? in.curve_shading + size_t(c) * 8
                              : in.hairtype_shading ? in.hairtype_shading + trow * 8 : nullptr;
            const float* strand_color = in.strand_color ? in.strand_color + size_t(c) * in.color_samples * 3
                                        : in.hairtype_color ? in.hairtype_color + trow * in.color_samples * 3 : nullptr;
            const float* strand_opacity = in.strand_opacity ? in.strand_opacity + size_t(c) * in.opacity_samples
                                          : in.hairtype_opacity ? in.hairtype_opacity + trow * in.opacity_samples : nullptr;
            if (cs) {
                kk = {cs[0], cs[1], cs[2]};
                spec_col = {cs[3], cs[4], cs[5]};
                density = cs[6];
                wscale *= cs[7];
            }
            wscale *= in.curve_width_scale ? in.curve_width_scale[c] : 1.f;
            const VertexMaterial material{kk.diffuse, kk.specular, kk.exponent, spec_col,
                                          in.shading.self_shadow_scale * density, density};
            // 0. the curve's rows (control points in camera space, double-precision transform), laid
            // out so that segment s blends the rows from s * vstep on (complete_segment_rows)
            const int n = in.counts[c];
            const size_t off = size_t(vertex_offset[c]);
            const int lead = segment_rows_lead(topo);
            rows.resize(size_t(n + segment_rows_extra(topo)) * K);
            for (int i = 0; i < n; ++i) {
                float* row = rows.data() + size_t(lead + i) * K;
                const CamPoint q = to_cam(M, in.points + (off + i) * 3);
                row[0] = float(q.x), row[1] = float(q.y), row[2] = float(q.z);
                if (kWidth >= 0) row[kWidth] = in.widths.values[off + i];
                if (kShadow >= 0) {
                    const Vec3 nc = to_cam_dir(M, in.ss_normal + (off + i) * 3);
                    row[kShadow] = nc.x, row[kShadow + 1] = nc.y, row[kShadow + 2] = nc.z;
                    row[kShadow + 3] = in.ss_depth[off + i];
                }
            }
            complete_segment_rows(topo, rows.data(), n, K);
            // 0b. early occlusion culling, before any sample: every Bezier control point of the curve
            // lies in the rows' camera-space box (grown by a sixth of its extent for Catmull-Rom's
            // inner points), so the box's screen bounds and nearest depth bound the hull's that the
            // exact test (1b) takes; a hair behind the mesh everywhere there costs no more than its rows
            // (widths per vertex are in the rows; constant and uniform ones are one value per curve)
            float curve_width = in.fallback_width;
            const bool width_known = kWidth >= 0 || !W.valid() || W.interp() == Interp::Constant ||
                                     W.interp() == Interp::Uniform;
            if (in.occluder && width_known && kWidth < 0 && W.valid()) W.eval(c, 0.f, &curve_width);
            if (in.occluder && width_known &&
                box_occluded(rows.data(), n + segment_rows_extra(topo), K, kWidth,
                             topo.type == CurveType::Cubic && topo.basis == Basis::CatmullRom, wscale, curve_width,
                             in.min_width_px, view, *in.occluder)) {
                ++S.curves_occluded;
                ++S.curves_occluded_early;
                continue;
            }
            const int vstep = topo.vstep();
            auto seg_rows = [&](int s) { return rows.data() + size_t(s) * vstep * K; };
            // a sample at (segment, t): every row value with one set of basis weights
            auto eval_at = [&](int s, float t, Sample& out) {
                out.u = float(s) + t;
                if (cubic) {
                    const float* q = seg_rows(s);
                    float wt[4], dwt[4];
                    const float *w = w_start, *dw = dw_start;
                    if (t == 1.f) {
                        w = w_end, dw = dw_end;
                    } else if (t != 0.f) {
                        basis_weights(topo.basis, t, wt, dwt);
                        w = wt, dw = dwt;
                    }
                    for (int k = 0; k < 3; ++k) {
                        out.p[k] = blend(w, q, K, k);
                        out.d[k] = blend(dw, q, K, k);
                    }
                    if (kWidth >= 0) out.width = blend(w, q, K, kWidth);
                    if (kShadow >= 0) for (int k = 0; k < 4; ++k) out.shadow[k] = blend(w, q, K, kShadow + k);
                } else {
                    const float* a = rows.data() + size_t(s) * K;
                    const float* z = a + K;
                    for (int k = 0; k < 3; ++k) {
                        out.p[k] = a[k] + t * (z[k] - a[k]);
                        out.d[k] = z[k] - a[k];
                    }
                    if (kWidth >= 0) out.width = a[kWidth] + t * (z[kWidth] - a[kWidth]);
                    if (kShadow >= 0) for (int k = 0; k < 4; ++k) out.shadow[k] = a[kShadow + k] + t * (z[kShadow + k] - a[kShadow + k]);
                }
                if (kWidth < 0) {
                    out.width = in.fallback_width;
                    if (W.valid()) W.eval(c, out.u, &out.width);
                }
                if (kShadow < 0) out.shadow[0] = out.shadow[1] = out.shadow[2] = out.shadow[3] = 0.f;
            };
            auto eval_at_u = [&](float u, Sample& out) {
                u = u > 0.f ? std::min(u, float(nseg)) : 0.f;  // also maps NaN to 0
                const int s = std::min(int(u), nseg - 1);
                eval_at(s, u - float(s), out);
                out.u = u;
            };
            // 1. parameter samples, adaptive to projected curvature: split a segment until its
            // Bezier control polygon is within the tolerance of its chord on screen.
            samples.clear();
            auto emit = [&](int s, float t) {
                samples.emplace_back();
                eval_at(s, t, samples.back());
            };
            // the curve's screen bounds and nearest depth, from the hull of its (Bezier) control
            // points, for occlusion culling; `hull_ok` is false once a point fails to project
            bool hull_ok = in.occluder != nullptr;
            double hull_x0 = 1e300, hull_y0 = 1e300, hull_x1 = -1e300, hull_y1 = -1e300, hull_z = 1e300;
            auto hull_add = [&](double x, double y, double d) {
                hull_x0 = std::min(hull_x0, x); hull_x1 = std::max(hull_x1, x);
                hull_y0 = std::min(hull_y0, y); hull_y1 = std::max(hull_y1, y);
                hull_z = std::min(hull_z, d);
            };
            // per segment: its pieces (adaptive: from its own curvature and length) and its Bezier
            // control points on screen (seg_ok: all four projected), kept for the merging below
            seg_nsub.assign(size_t(nseg), 1);
            seg_ok.assign(size_t(nseg), 0);
            seg_screen.resize(size_t(nseg) * 8);
            seg_dir.assign(size_t(nseg) * 3, 0.f);
            // the self-shadow optical depth at the segment boundaries (baked or skin depths), which
            // limits how far merged pieces reach: the attenuation is shaded per vertex
            const bool tau_limit = in.adaptive && baked;
            if (tau_limit) {
                seg_tau.resize(size_t(nseg) + 1);
                for (int s = 0; s <= nseg; ++s) {
                    float d;
                    if (cubic) {
                        const int sq = std::min(s, nseg - 1);
                        const float* w = s < nseg ? w_start : w_end;
                        d = blend(w, seg_rows(sq), K, kShadow + 3);
                    } else {
                        d = rows[size_t(s) * K + kShadow + 3];
                    }
                    seg_tau[size_t(s)] = material.optical * std::clamp(std::isfinite(d) ? d : 0.f, 0.f, 1.f);
                }
            }
            // a segment's first Bezier point is the one before's last (the same rows, the same
            // arithmetic, for every basis): projected once
            bool have_end = false;
            for (int s = 0; s < nseg; ++s) {
                int nsub = in.adaptive ? 1 : std::max(1, in.fixed_subdivisions);
                double* sp = seg_screen.data() + size_t(s) * 8;  // x0 y0 .. x3 y3
                bool ok = in.adaptive || hull_ok;
                if (cubic) {
                    if (ok) {
                        const float* q = seg_rows(s);
                        float qp[12], bz[12];
                        for (int j = 0; j < 4; ++j)
                            for (int k = 0; k < 3; ++k) qp[3 * j + k] = q[size_t(j) * K + k];
                        to_bezier(topo.basis, qp, 3, bz);
                        unit_chord(bz, bz + 9, seg_dir.data() + size_t(s) * 3);
                        int k = 0;
                        if (have_end) {
                            sp[0] = sp[-2], sp[1] = sp[-1];
                            k = 1;
                        }
                        for (; k < 4 && ok; ++k) {
                            double d, sc;
                            ok = project(view, CamPoint{bz[k * 3], bz[k * 3 + 1], bz[k * 3 + 2]}, sp[2 * k], sp[2 * k + 1], d, sc);
                            if (ok) hull_add(sp[2 * k], sp[2 * k + 1], d);
                        }
                    }
                    have_end = ok;
                } else if (ok) {
                    const float* pa = rows.data() + size_t(s) * K;
                    const float* pz = pa + K;
                    double da, dz, sc;
                    unit_chord(pa, pz, seg_dir.data() + size_t(s) * 3);
                    ok = project(view, CamPoint{pa[0], pa[1], pa[2]}, sp[0], sp[1], da, sc) &&
                         project(view, CamPoint{pz[0], pz[1], pz[2]}, sp[6], sp[7], dz, sc);
                    if (ok) {
                        for (int k = 0; k < 2; ++k) {  // the straight piece's inner "control points"
                            sp[2 + 2 * k] = sp[0] + (sp[6] - sp[0]) * (k + 1) / 3.0;
                            sp[3 + 2 * k] = sp[1] + (sp[7] - sp[1]) * (k + 1) / 3.0;
                        }
                        hull_add(sp[0], sp[1], da);
                        hull_add(sp[6], sp[7], dz);
                    }
                }
                if (!ok) hull_ok = false;
                if (in.adaptive) {
                    if (ok) {
                        // a cubic stays within 3/4 of its control polygon's distance from the chord,
                        // and that deviation falls as 1/n^2 with n pieces
                        const double cx = sp[6] - sp[0], cy = sp[7] - sp[1];  // finite: projected
                        const double chord = std::sqrt(cx * cx + cy * cy);
                        double dev = 0.0;
                        if (cubic) {
                            if (chord > 1e-6) {  // the inner points' distances from the chord's line
                                const double d1 = std::fabs((sp[2] - sp[0]) * cy - (sp[3] - sp[1]) * cx);
                                const double d2 = std::fabs((sp[4] - sp[0]) * cy - (sp[5] - sp[1]) * cx);
                                dev = 0.75 * std::max(d1, d2) / chord;
                            } else {  // from its (one) point
                                dev = 0.75 * std::max(std::hypot(sp[2] - sp[0], sp[3] - sp[1]),
                                                      std::hypot(sp[4] - sp[0], sp[5] - sp[1]));
                            }
                        }
                        // (most segments need one piece by both rules: no square root or rounding for them)
                        const double tol = std::max(1e-3f, in.tolerance_px);
                        nsub = dev <= tol ? 1 : ceil_int(std::sqrt(dev / tol));
                        if (in.max_piece_px > 0.f && chord > in.max_piece_px)  // and no piece longer than max_piece_px (shading)
                            nsub = std::max(nsub, ceil_int(chord / in.max_piece_px));
                    } else {
                        nsub = cubic ? 4 : 1;  // partly behind the camera: a modest fixed split
                    }
                    nsub = std::clamp(nsub, 1, std::max(1, in.max_subdivisions));
                }
                seg_nsub[size_t(s)] = nsub;
                seg_ok[size_t(s)] = ok;
            }
            // samples: a segment that needs pieces gets them; runs of segments that need none are
            // merged into one piece while the merged stretch stays within the tolerance of its
            // chord and no longer than max_piece_px (short hairs made of many control points would
            // otherwise cost a vertex per control point, however small they are on screen)
            for (int s = 0; s < nseg;) {
                const int nsub = seg_nsub[size_t(s)];
                if (!in.adaptive || nsub > 1 || !seg_ok[size_t(s)]) {
                    for (int k = 0; k < nsub; ++k) emit(s, float(k) / float(nsub));
                    ++s;
                    continue;
                }
                const int end = mergeable_run(seg_screen.data(), seg_dir.data(), tau_limit ? seg_tau.data() : nullptr,
                                              seg_nsub.data(), seg_ok.data(), s, nseg, in.tolerance_px, in.max_piece_px,
                                              kMergeMinCos, kMergeMaxShadowError);
                emit(s, 0.f);
                s = end;
            }
            emit(nseg - 1, 1.f);  // the curve's end
            // 1b. occlusion culling: the ribbon lies within the hull's screen bounds widened by its
            // largest half-width (at the hull's nearest depth) and the joints' reach; if the mesh is
            // nearer everywhere there, no fragment of the hair could show
            if (hull_ok && hull_z > 0.0) {
                float wmax = in.fallback_width;
                if (W.valid()) {
                    wmax = 0.f;
                    for (const Sample& smp : samples) wmax = std::max(wmax, std::isfinite(smp.width) ? smp.width : 0.f);
                }
                wmax *= wscale;
                if (ribbon_hidden(*in.occluder, view, hull_x0, hull_y0, hull_x1, hull_y1, hull_z, wmax,
                                  view.ortho ? 1.0 : 1.0 / hull_z, in.min_width_px)) {
                    ++S.curves_occluded;
                    continue;
                }
            }
            // 2. project each sample and gather what its shading needs; invalid samples split the strip
            bool drew = false;
            Vec3 prev_t{0, 1, 0};
            auto close_strip = [&]() {
                const int64_t start = R.strip_start.back();
                const int64_t cnt = int64_t(R.v.size()) - start;
                if (cnt >= 2) {
                    set_joint_directions(R.v.data() + start, size_t(cnt));
                    R.v[size_t(start)].flags |= 1u;
                    R.v.back().flags |= 2u;
                    R.strip_start.push_back(int64_t(R.v.size()));
                    R.segments += size_t(cnt - 1);
                    S.segments += cnt - 1;
                    drew = true;
                } else if (cnt == 1) {  // a lone vertex draws nothing
                    R.v.pop_back();
                    batch.pop();
                }
            };
            // one sample at (u, camera-space position, d/du, width, self-shadow row values); an
            // invalid one ends the strip
            auto add_vertex = [&](const Sample& smp) {
                const CamPoint pc{smp.p[0], smp.p[1], smp.p[2]};
                double px, py, depth, scale;
                const float width = smp.width * wscale;
                if (!project(view, pc, px, py, depth, scale) || !std::isfinite(width) || width < 0.f) {
                    ++S.clipped_samples;
                    close_strip();
                    return;
                }
                float radius = float(0.5 * width * view.sx * scale);
                const float u = smp.u;
                const float along = u / float(nseg);  // 0 at the root, 1 at the tip
                float alpha = 1.f;
                if (strand_opacity) strand_sample(strand_opacity, in.opacity_samples, 1, along, &alpha);
                else if (Op.valid()) Op.eval(c, u, &alpha);
                alpha = std::clamp(std::isfinite(alpha) ? alpha : 1.f, 0.f, 1.f) * std::min(curve_weight, 1.f);
                if (in.min_width_px > 0.f && 2.f * radius < in.min_width_px) {
                    alpha *= 2.f * radius / in.min_width_px;  // keep the visible thickness
                    radius = 0.5f * in.min_width_px;
                }
                Vec3 color{0.5f, 0.5f, 0.5f};
                if (strand_color) {
                    strand_sample(strand_color, in.color_samples, 3, along, tmp);
                    color = {tmp[0], tmp[1], tmp[2]};
                } else if (Col.valid()) {
                    Col.eval(c, u, tmp);
                    color = {tmp[0], tmp[1], tmp[2]};
                }
                const Vec3 T = normalize_or(Vec3{smp.d[0], smp.d[1], smp.d[2]}, prev_t);
                prev_t = T;
                const Vec3 pf{float(pc.x), float(pc.y), float(pc.z)};
                // the direction to the eye: for authored normals, and where the self-shadow normal is degenerate
                auto eye = [&]() { return view.ortho ? Vec3{0, 0, 1} : normalize_or(pf * -1.f, Vec3{0, 0, 1}); };
                if (Nrm.valid()) {  // authored normals orient the ribbon: width axis = T x N
                    Nrm.eval(c, u, tmp);
                    const Vec3 E = eye();
                    const Vec3 axis = normalize_or(cross(T, normalize_or(to_cam_dir(M, tmp), E)), Vec3{0, 0, 0});
                    const float ae = dot(axis, E);
                    if (length(axis) > 0.f) radius *= std::sqrt(std::max(0.f, 1.f - ae * ae));
                }
                Vec3 ssn{0, 0, 1};
                if (baked) {
                    const Vec3 n{smp.shadow[0], smp.shadow[1], smp.shadow[2]};
                    const float l = length(n);
                    ssn = (l > 1e-20f && std::isfinite(l)) ? n * (1.f / l) : eye();  // normalize_or(n, E)
                }
                R.v.push_back(RibbonVertex{float(px), float(py), float(depth), radius, {0.f, 0.f, 0.f}, alpha, 1.f, 1.f,
                                           0.f, in.id_base + c, 0u});
                batch.push(pf, T, ssn, smp.shadow[3], color, material);
            };
            const Sample* prev = nullptr;
            Sample mid;
            for (const Sample& smp : samples) {
                ++S.samples;
                // a segment crossing the near plane is cut on it, not dropped
                if (prev && !view.ortho && std::isfinite(smp.p[2]) && std::isfinite(prev->p[2])) {
                    const float zn = -float(view.near_clip) * (1.f + 1e-5f);
                    const bool behind = smp.p[2] > zn, prev_behind = prev->p[2] > zn;
                    if (behind != prev_behind) {
                        const float t = (zn - prev->p[2]) / (smp.p[2] - prev->p[2]);
                        eval_at_u(prev->u + t * (smp.u - prev->u), mid);  // the width and shadow values there
                        for (int k = 0; k < 3; ++k) {
                            mid.p[k] = prev->p[k] + t * (smp.p[k] - prev->p[k]);
                            mid.d[k] = behind ? prev->d[k] : smp.d[k];
                        }
                        mid.p[2] = zn;
                        add_vertex(mid);
                    }
                }
                add_vertex(smp);
                prev = &smp;
            }
            close_strip();
            if (drew) ++S.curves_drawn;
            if (batch.size() >= kShadeBatch) shade_batch();
        }
        shade_batch();
        part[chunk] = std::move(R);
        pstats[chunk] = S;
    });
    // the parts in chunk (input) order: the result does not depend on the workers. (Strips in screen
    // order, for the raster's cache, were tried: the gather cost what the raster gained.)
    out.add_parts(std::move(part));
    for (size_t w = 0; w < chunks; ++w) {
        stats.curves_drawn += pstats[w].curves_drawn;
        stats.samples += pstats[w].samples;
        stats.segments += pstats[w].segments;
        stats.clipped_samples += pstats[w].clipped_samples;
        stats.curves_occluded += pstats[w].curves_occluded;
        stats.curves_occluded_early += pstats[w].curves_occluded_early;
    }
}

}  // namespace hairusd
