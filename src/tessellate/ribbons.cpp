// Adaptive ribbon tessellation with per-vertex Kajiya-Kay shading (see ribbons.hpp).
#include "tessellate/ribbons.hpp"

#include <algorithm>
#include <cmath>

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

double chord_distance(double ax, double ay, double bx, double by, double px, double py) {
    const double dx = bx - ax, dy = by - ay, l2 = dx * dx + dy * dy;
    if (!(l2 > 1e-12)) return std::hypot(px - ax, py - ay);
    return std::fabs((px - ax) * dy - (py - ay) * dx) / std::sqrt(l2);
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
// within max_shadow_error of itself. Incremental: the admissible chord directions form
// a wedge that each point narrows.
int mergeable_run(const double* screen, const float* dir, const float* tau, const int* nsub, const char* ok, int s,
                  int nseg, double tol, double max_len, double min_cos, double max_shadow_error) {
    const double ax = screen[size_t(s) * 8], ay = screen[size_t(s) * 8 + 1];
    bool have_wedge = false;
    double rx = 0, ry = 0, lx = 0, ly = 0;  // the wedge's right and left bounding directions
    double reach = 0;  // the farthest control point from the start
    int best = s + 1;
    double tau_lo = tau ? double(tau[s]) : 0.0, tau_hi = tau_lo;
    for (int e = s; e < nseg; ++e) {
        if (e > s && (nsub[e] != 1 || !ok[e])) break;
        if (tau) {  // linear interpolation of exp(-tau) over [lo, hi] errs by up to exp(-lo) (hi - lo)^2 / 8
            tau_lo = std::min(tau_lo, double(tau[e + 1]));
            tau_hi = std::max(tau_hi, double(tau[e + 1]));
            const double step = tau_hi - tau_lo;
            if (e > s && std::exp(-tau_lo) * step * step * 0.125 > max_shadow_error) break;
        }
        if (e > s && dir[3 * e] * dir[3 * s] + dir[3 * e + 1] * dir[3 * s + 1] + dir[3 * e + 2] * dir[3 * s + 2] < min_cos) break;
        const double* sp = screen + size_t(e) * 8;
        for (int k = 1; k < 4; ++k) {
            const double vx = sp[2 * k] - ax, vy = sp[2 * k + 1] - ay, d = std::sqrt(vx * vx + vy * vy);
            reach = std::max(reach, d);
            if (d <= tol) continue;  // any chord passes within tol
            // directions within asin(tol / d) of v keep this point within tol of the chord's line
            const double sn = tol / d, cs = std::sqrt(1.0 - sn * sn);
            const double ux = vx / d, uy = vy / d;
            const double nrx = ux * cs + uy * sn, nry = uy * cs - ux * sn;  // v turned clockwise
            const double nlx = ux * cs - uy * sn, nly = uy * cs + ux * sn;  // and anticlockwise
            if (!have_wedge) {
                rx = nrx; ry = nry; lx = nlx; ly = nly;
                have_wedge = true;
                continue;
            }
            if ((rx + lx) * ux + (ry + ly) * uy <= 0.0) return best;  // the curve turns back
            if (rx * nry - ry * nrx > 0.0) { rx = nrx; ry = nry; }  // the narrower of the two bounds
            if (nlx * ly - nly * lx > 0.0) { lx = nlx; ly = nly; }
            if (rx * ly - ry * lx < 0.0) return best;  // empty: no chord fits every point
        }
        // the chord to the end of segment e must lie in the wedge, reach past every point, and be short
        const double cx = sp[6] - ax, cy = sp[7] - ay, chord = std::sqrt(cx * cx + cy * cy);
        if (max_len > 0.0 && chord > max_len) break;
        if (reach > chord + tol) continue;  // the curve overshoots this end: perhaps a later one
        if (have_wedge && (rx * cy - ry * cx < 0.0 || cx * ly - cy * lx < 0.0)) continue;
        best = e + 1;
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

}  // namespace

void set_joint_directions(RibbonVertex* V, size_t n) {
    float px = 0.f, py = 0.f;  // the unit direction of the segment before vertex i (0 at the start)
    for (size_t i = 0; i < n; ++i) {
        float nx = 0.f, ny = 0.f;  // the segment after it
        if (i + 1 < n) {
            const float ex = V[i + 1].x - V[i].x, ey = V[i + 1].y - V[i].y, l = std::sqrt(ex * ex + ey * ey);
            if (l > 1e-6f) { nx = ex / l; ny = ey / l; }
        }
        const float dx = px + nx, dy = py + ny, l = std::sqrt(dx * dx + dy * dy);
        V[i].mx = l > 1e-6f ? dx / l : 1.f;
        V[i].my = l > 1e-6f ? dy / l : 0.f;
        px = nx;
        py = ny;
    }
}

void Ribbons::reserve(size_t vertices, size_t strips) {
    v.reserve(vertices);
    strip_start.reserve(strips);
}

void Ribbons::append(const Ribbons& o) {
    const int64_t base = int64_t(v.size());
    v.insert(v.end(), o.v.begin(), o.v.end());
    if (strip_start.empty()) strip_start.push_back(0);
    for (size_t k = 1; k < o.strip_start.size(); ++k) strip_start.push_back(base + o.strip_start[k]);
    segments += o.segments;
}

void tessellate_and_shade(const HairInput& in, const ViewParams& view, const std::vector<LightParams>& lights,
                          Ribbons& out, TessellateStats& stats) {
    const Topology topo = in.topo;
    PrimvarView pts{in.points, 0, 3, Interp::Vertex};
    for (size_t c = 0; c < in.curves; ++c) pts.value_count += size_t(std::max(0, in.counts[c]));
    const std::vector<int64_t> vertex_offset = prefix_offsets(in.counts, in.curves);
    const PrimvarSampler W(topo, in.counts, in.curves, in.widths);
    const PrimvarSampler Col(topo, in.counts, in.curves, in.color);
    const PrimvarSampler Op(topo, in.counts, in.curves, in.opacity);
    const PrimvarSampler Nrm(topo, in.counts, in.curves, in.normals);
    PrimvarView ssn{in.ss_normal, pts.value_count, 3, Interp::Vertex};
    PrimvarView ssd{in.ss_depth, pts.value_count, 1, Interp::Vertex};
    const PrimvarSampler SSN(topo, in.counts, in.curves, ssn), SSD(topo, in.counts, in.curves, ssd);
    const bool baked = in.ss_normal && in.ss_depth;
    const double* M = in.to_camera;
    // reference mode: skip the shading point's own strand (one voxel of the splat), and the
    // directions the dome's occlusion is averaged over
    const float skip = in.shadow_volume ? 1.5f * in.shadow_volume->voxel_size() : 0.f;
    std::vector<Vec3> dome_dirs;
    if (in.shadow_volume) {
        const int K = 8;  // the dome's occlusion is smooth: a few directions do
        for (int k = 0; k < K; ++k) {  // Fibonacci sphere
            const float z = 1.f - 2.f * (k + 0.5f) / K, r = std::sqrt(std::max(0.f, 1.f - z * z));
            const float phi = 2.39996323f * k;
            dome_dirs.push_back({r * std::cos(phi), r * std::sin(phi), z});
        }
    }
    int key_light = -1;
    for (size_t l = 0; l < lights.size(); ++l)
        if (lights[l].kind != LightKind::Dome) { key_light = int(l); break; }

    // curves in chunks that the workers take in turn; each chunk writes its own part
    const size_t wanted = std::max<size_t>(1, std::min<size_t>(in.curves / 512, size_t(worker_count()) * 16));
    const size_t per_chunk = std::max<size_t>(1, (in.curves + wanted - 1) / wanted);
    const size_t chunks = std::max<size_t>(1, (in.curves + per_chunk - 1) / per_chunk);
    std::vector<Ribbons> part(chunks);
    std::vector<TessellateStats> pstats(chunks);
    const double points_per_curve = in.curves ? double(vertex_offset[in.curves]) / double(in.curves) : 0.0;
    parallel_for_dynamic(in.curves, per_chunk, [&](size_t b, size_t e, unsigned) {
        const size_t chunk = b / per_chunk;
        Ribbons& R = part[chunk];
        TessellateStats& S = pstats[chunk];
        R.strip_start.assign(1, 0);
        // reserve once: growing ten arrays by doubling costs more in page faults than the shading
        R.reserve(size_t(1.25 * points_per_curve * double(e - b)) + 16, e - b + 1);
        std::vector<float> us, cam, spos, seg_q;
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
            if (in.curve_shading) {
                const float* cs = in.curve_shading + size_t(c) * 8;
                kk = {cs[0], cs[1], cs[2]};
                spec_col = {cs[3], cs[4], cs[5]};
                density = cs[6];
                wscale *= cs[7];
            }
            // 0. the curve's control points in camera space, once (double-precision transform)
            const int n = in.counts[c];
            cam.resize(size_t(n) * 3);
            const float* P0 = in.points + vertex_offset[c] * 3;
            for (int i = 0; i < n; ++i) {
                const CamPoint q = to_cam(M, P0 + size_t(i) * 3);
                cam[size_t(i) * 3] = float(q.x);
                cam[size_t(i) * 3 + 1] = float(q.y);
                cam[size_t(i) * 3 + 2] = float(q.z);
            }
            // 1. parameter samples, adaptive to projected curvature: split a segment until its
            // Bezier control polygon is within the tolerance of its chord on screen. Positions and
            // tangents come from the same segment control points (fetched once per segment).
            us.clear();
            spos.clear();
            const bool cubic = topo.type == CurveType::Cubic;
            float bz[12], w4[4], dw4[4];
            auto emit = [&](int s, float t) {
                us.push_back(float(s) + t);
                float p3[3], d3[3];
                if (cubic) {
                    const float* q = seg_q.data() + size_t(s) * 12;  // the segment's control points
                    basis_weights(topo.basis, t, w4, dw4);
                    for (int k = 0; k < 3; ++k) {
                        p3[k] = w4[0] * q[k] + w4[1] * q[3 + k] + w4[2] * q[6 + k] + w4[3] * q[9 + k];
                        d3[k] = dw4[0] * q[k] + dw4[1] * q[3 + k] + dw4[2] * q[6 + k] + dw4[3] * q[9 + k];
                    }
                } else {
                    const float* a = cam.data() + size_t(s) * 3;
                    const float* z = cam.data() + size_t((s + 1) % n) * 3;
                    for (int k = 0; k < 3; ++k) {
                        p3[k] = a[k] + t * (z[k] - a[k]);
                        d3[k] = z[k] - a[k];
                    }
                }
                spos.insert(spos.end(), {p3[0], p3[1], p3[2], d3[0], d3[1], d3[2]});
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
            seg_q.resize(cubic ? size_t(nseg) * 12 : 0);
            seg_dir.assign(size_t(nseg) * 3, 0.f);
            // the self-shadow optical depth at the segment boundaries (baked or skin depths), which
            // limits how far merged pieces reach: the attenuation is shaded per vertex
            const bool tau_limit = in.adaptive && baked;
            if (tau_limit) {
                seg_tau.resize(size_t(nseg) + 1);
                const float optical = in.shading.self_shadow_scale * density;
                for (int s = 0; s <= nseg; ++s) {
                    float d = 0.f;
                    SSD.eval(c, float(s), &d);
                    seg_tau[size_t(s)] = optical * std::clamp(std::isfinite(d) ? d : 0.f, 0.f, 1.f);
                }
            }
            for (int s = 0; s < nseg; ++s) {
                int nsub = in.adaptive ? 1 : std::max(1, in.fixed_subdivisions);
                double* sp = seg_screen.data() + size_t(s) * 8;  // x0 y0 .. x3 y3
                bool ok = in.adaptive || hull_ok;
                if (cubic) {
                    float* q = seg_q.data() + size_t(s) * 12;
                    segment_points(topo, cam.data(), n, 3, s, q);
                    if (ok) {
                        to_bezier(topo.basis, q, 3, bz);
                        unit_chord(bz, bz + 9, seg_dir.data() + size_t(s) * 3);
                        for (int k = 0; k < 4 && ok; ++k) {
                            double d, sc;
                            ok = project(view, CamPoint{bz[k * 3], bz[k * 3 + 1], bz[k * 3 + 2]}, sp[2 * k], sp[2 * k + 1], d, sc);
                            if (ok) hull_add(sp[2 * k], sp[2 * k + 1], d);
                        }
                    }
                } else if (ok) {
                    const float* pa = cam.data() + size_t(s) * 3;
                    const float* pz = cam.data() + size_t((s + 1) % n) * 3;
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
                        const double dev = cubic ? 0.75 * std::max(chord_distance(sp[0], sp[1], sp[6], sp[7], sp[2], sp[3]),
                                                                   chord_distance(sp[0], sp[1], sp[6], sp[7], sp[4], sp[5]))
                                                 : 0.0;
                        nsub = int(std::ceil(std::sqrt(std::max(0.0, dev) / std::max(1e-3f, in.tolerance_px))));
                        if (in.max_piece_px > 0.f)  // and no piece longer than max_piece_px (shading)
                            nsub = std::max(nsub, int(std::ceil(std::hypot(sp[6] - sp[0], sp[7] - sp[1]) / in.max_piece_px)));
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
                    for (const float u : us) {
                        float w = 0.f;
                        W.eval(c, u, &w);
                        wmax = std::max(wmax, std::isfinite(w) ? w : 0.f);
                    }
                }
                wmax *= wscale * (in.curve_width_scale ? in.curve_width_scale[c] : 1.f);
                const double scale = view.ortho ? 1.0 : 1.0 / hull_z;
                const double pad = std::max(0.5 * wmax * view.sx * scale, 0.5 * double(in.min_width_px)) + 2.0;
                if (in.occluder->hides(float(hull_x0 - pad), float(hull_y0 - pad), float(hull_x1 + pad),
                                       float(hull_y1 + pad), float(hull_z))) {
                    ++S.curves_occluded;
                    continue;
                }
            }
            // 2. evaluate, project and shade each sample; invalid samples split the strip
            bool drew = false;
            Vec3 prev_t{0, 1, 0};
            auto close_strip = [&]() {
                const int64_t start = R.strip_start.back();
                const int64_t n = int64_t(R.v.size()) - start;
                if (n >= 2) {
                    set_joint_directions(R.v.data() + start, size_t(n));
                    R.v[size_t(start)].flags |= 1u;
                    R.v.back().flags |= 2u;
                    R.strip_start.push_back(int64_t(R.v.size()));
                    R.segments += size_t(n - 1);
                    S.segments += n - 1;
                    drew = true;
                } else if (n == 1) {  // a lone vertex draws nothing
                    R.v.pop_back();
                }
            };
            // shades one sample at (u, camera-space pos, d/du); an invalid one ends the strip
            auto shade_sample = [&](float u, const float* pos, const float* der) {
                const CamPoint pc{pos[0], pos[1], pos[2]};
                double px, py, depth, scale;
                float width = in.fallback_width;
                if (W.valid()) W.eval(c, u, &width);
                width *= wscale * (in.curve_width_scale ? in.curve_width_scale[c] : 1.f);
                if (!project(view, pc, px, py, depth, scale) || !std::isfinite(width) || width < 0.f) {
                    ++S.clipped_samples;
                    close_strip();
                    return;
                }
                float radius = float(0.5 * width * view.sx * scale);
                const float along = float(u) / float(nseg);  // 0 at the root, 1 at the tip
                float alpha = 1.f;
                if (in.strand_opacity) strand_sample(in.strand_opacity + size_t(c) * in.opacity_samples, in.opacity_samples, 1, along, &alpha);
                else if (Op.valid()) Op.eval(c, u, &alpha);
                alpha = std::clamp(std::isfinite(alpha) ? alpha : 1.f, 0.f, 1.f) * std::min(curve_weight, 1.f);
                if (in.min_width_px > 0.f && 2.f * radius < in.min_width_px) {
                    alpha *= 2.f * radius / in.min_width_px;  // keep the visible thickness
                    radius = 0.5f * in.min_width_px;
                }
                Vec3 color{0.5f, 0.5f, 0.5f};
                if (in.strand_color) {
                    strand_sample(in.strand_color + size_t(c) * in.color_samples * 3, in.color_samples, 3, along, tmp);
                    color = {tmp[0], tmp[1], tmp[2]};
                } else if (Col.valid()) {
                    Col.eval(c, u, tmp);
                    color = {tmp[0], tmp[1], tmp[2]};
                }
                Vec3 T = normalize_or(Vec3{der[0], der[1], der[2]}, prev_t);
                prev_t = T;
                const Vec3 pf{float(pc.x), float(pc.y), float(pc.z)};
                const Vec3 E = view.ortho ? Vec3{0, 0, 1} : normalize_or(pf * -1.f, Vec3{0, 0, 1});
                if (Nrm.valid()) {  // authored normals orient the ribbon: width axis = T x N
                    Nrm.eval(c, u, tmp);
                    const Vec3 axis = normalize_or(cross(T, normalize_or(to_cam_dir(M, tmp), E)), Vec3{0, 0, 0});
                    const float ae = dot(axis, E);
                    if (length(axis) > 0.f) radius *= std::sqrt(std::max(0.f, 1.f - ae * ae));
                }
                Vec3 ssn_c{0, 0, 1};
                float ssd_v = 0.f;
                if (baked) {
                    SSN.eval(c, u, tmp);
                    ssn_c = normalize_or(to_cam_dir(M, tmp), E);
                    SSD.eval(c, u, &ssd_v);
                }
                const float optical = in.shading.self_shadow_scale * density;
                Vec3 rad{0, 0, 0};
                float key_trans = 1.f;
                for (size_t l = 0; l < lights.size(); ++l) {
                    const LightParams& Lp = lights[l];
                    if (Lp.kind == LightKind::Dome) {
                        float occ = baked ? std::exp(-optical * std::clamp(ssd_v, 0.f, 1.f)) : 1.f;
                        if (in.shadow_volume) {  // reference: the mean transmittance over the sphere
                            occ = 0.f;
                            for (const Vec3& dir : dome_dirs)
                                occ += std::exp(-density * in.shadow_volume->optical_depth(pf, dir, skip));
                            occ /= float(dome_dirs.size());
                        }
                        rad = rad + Vec3{Lp.radiance.x * color.x, Lp.radiance.y * color.y, Lp.radiance.z * color.z} *
                                        (kk.diffuse * occ);
                        continue;
                    }
                    Vec3 L;
                    float falloff = 1.f;
                    if (Lp.kind == LightKind::Distant) {
                        L = Lp.direction;
                    } else {
                        const Vec3 toL = Lp.position - pf;
                        const float d2 = std::max(dot(toL, toL), 1e-12f);
                        L = normalize_or(toL, Vec3{0, 0, 1});
                        falloff = Lp.area / d2;
                        if (Lp.kind == LightKind::Rect || Lp.kind == LightKind::Disk)
                            falloff *= std::max(0.f, -dot(L, Lp.direction));
                    }
                    float att = 1.f;
                    if (in.shadow_volume) att = std::exp(-density * in.shadow_volume->optical_depth(pf, L, skip));
                    else if (baked) att = std::exp(-optical * sphere_penetration(ssn_c, L, ssd_v));
                    if (int(l) == key_light) key_trans = att;
                    float diff, spec;
                    kajiya_kay(T, L, E, kk.exponent, diff, spec);
                    const float kd = kk.diffuse * diff * falloff * att, ks = kk.specular * spec * falloff * att;
                    rad = rad + Vec3{Lp.radiance.x * (kd * color.x + ks * spec_col.x),
                                     Lp.radiance.y * (kd * color.y + ks * spec_col.y),
                                     Lp.radiance.z * (kd * color.z + ks * spec_col.z)};
                }
                R.v.push_back(RibbonVertex{float(px), float(py), float(depth), radius, {rad.x, rad.y, rad.z},
                                           alpha, key_trans, 1.f, 0.f, in.id_base + c, 0u});
            };
            bool have_prev = false;
            float prev_u = 0.f, prev_pos[3] = {0, 0, 0}, prev_der[3] = {0, 0, 0};
            for (size_t si = 0; si < us.size(); ++si) {
                const float u = us[si];
                const float* pos = spos.data() + si * 6;
                const float* der = pos + 3;
                ++S.samples;
                // a segment crossing the near plane is cut on it, not dropped
                if (have_prev && !view.ortho && std::isfinite(pos[2]) && std::isfinite(prev_pos[2])) {
                    const float zn = -float(view.near_clip) * (1.f + 1e-5f);
                    const bool behind = pos[2] > zn, prev_behind = prev_pos[2] > zn;
                    if (behind != prev_behind) {
                        const float t = (zn - prev_pos[2]) / (pos[2] - prev_pos[2]);
                        float mid[3];
                        for (int k = 0; k < 3; ++k) mid[k] = prev_pos[k] + t * (pos[k] - prev_pos[k]);
                        mid[2] = zn;
                        shade_sample(prev_u + t * (u - prev_u), mid, behind ? prev_der : der);
                    }
                }
                shade_sample(u, pos, der);
                have_prev = true;
                prev_u = u;
                std::copy(pos, pos + 3, prev_pos);
                std::copy(der, der + 3, prev_der);
            }
            close_strip();
            if (drew) ++S.curves_drawn;
        }
    });
    // join the parts in chunk (input) order: the result does not depend on the workers. (Strips in
    // screen order, for the raster's cache, were tried: the gather cost what the raster gained.)
    size_t total_v = out.vertex_count(), total_s = out.strip_start.size();
    for (const Ribbons& p : part) {
        total_v += p.vertex_count();
        total_s += p.strip_start.size();
    }
    out.reserve(total_v, total_s);
    for (size_t w = 0; w < chunks; ++w) {
        if (!part[w].strip_start.empty()) out.append(part[w]);
        stats.curves_drawn += pstats[w].curves_drawn;
        stats.samples += pstats[w].samples;
        stats.segments += pstats[w].segments;
        stats.clipped_samples += pstats[w].clipped_samples;
        stats.curves_occluded += pstats[w].curves_occluded;
    }
}

}  // namespace hairusd
