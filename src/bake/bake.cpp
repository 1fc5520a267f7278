// Self-shadow bake: voxel extinction grid, skin blocking, one semi-Lagrangian
// sweep per direction, a soft-minimum escape normal per voxel, interpolation to
// the points. See bake.hpp for the model and the public contract.
//
// The sweep. For a direction d with dominant axis a (|d_a| largest), a ray from
// a voxel centre reaches the next plane perpendicular to a after a path of
// L = h / |d_a|, at a point offset by d_b/|d_a| and d_c/|d_a| voxels (both in
// [-1, 1]) in the two other axes. So, visiting planes from the exit side,
//   T(v) = sigma(v) L + bilinear(T, previous plane, v + d L)
// gives every voxel the optical depth to the grid exit at once (O(voxels) per
// direction; the bilinear weights are the same for the whole sweep). The value
// reported for v counts its own voxel as half a step: tau = sigma(v) L/2 + T_up.
// Planes perpendicular to a are made contiguous by a permuted copy of the grid.
//
// Skin is a second channel: B(v) = max(blocked(v), bilinear(B, upstream)) is the
// fraction of the (numerically diffused) beam that hits skin or the inside of
// closed skin; a direction escapes when B_up < 0.5. Tracking blocking as a
// fraction rather than as an infinite tau keeps the skin's shadow edge where
// the ray is (the scheme's diffusion blurs it symmetrically) instead of letting
// it grow by a voxel per plane. Through a closed surface B stays exactly 1: the
// stencil's paths are 26-connected and a conservative (triangle-box overlap)
// voxelisation is 26-separating. The own voxel's skin is left out of the test
// (B_up, not B(v)), so a skin voxel's value is "escape from its centre, own
// skin ignored": that is what hair roots sitting in skin voxels use.
//
// Storage: only voxels that are interpolation corners of some point ("active")
// keep results, 16 bits per direction (bfloat16 tau + blocked flag); the
// estimator then turns each active voxel's K values into a normal and depth.
//
// Threads: directions are independent, so workers take whole directions (each
// writes its own rows of codes); a plane of a 128^3 grid is ~16 us of work, too
// little to hand to threads plane by plane. Deposit uses per-worker partial
// grids, skin voxelisation per-worker z-slabs, the rest splits voxels or points.
// HAIRUSD_BAKE_TIMING=1 prints per-phase wall and CPU times on stderr.
#include "bake/bake.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <ctime>
#include <limits>
#include <stdexcept>
#include <string>

#include "common/huge_pages.hpp"
#include "common/parallel.hpp"

namespace hairusd {
namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr float kMaxTau = 1e37f;     // tau codes stay finite bfloat16 values
constexpr double kMaxSigma = 1e30;   // keeps sums of sigma * L finite
// Skin corners (used only by points sitting in skin, i.e. roots) weigh this
// much of their trilinear weight.
constexpr double kSkinCornerWeight = 0.5;
// Interpolated normals shorter than this (corner normals spread by more than
// ~90 degrees: opposite choices in a symmetric escape set, e.g. a ring under
// an overhang, whose mean would point through the overhang) take the nearest
// corner's normal instead, and count as fallback points.
constexpr double kMinInterpolatedLength = 0.7;
// Mean-shift steps of the estimator (more change the test scenes' normals by
// well under a degree) and the move below which it stops early.
constexpr int kMeanShiftSteps = 2;
constexpr float kMoveEps = 1e-3f;
constexpr double kMemoryLimit = 6.0 * (1ull << 30);  // bytes the grid may use

struct Grid {
    int64_t n[3] = {0, 0, 0};
    double origin[3] = {0, 0, 0};
    double h = 0, inv_h = 0;
    int64_t voxels() const { return n[0] * n[1] * n[2]; }
    int64_t index(int64_t x, int64_t y, int64_t z) const { return x + n[0] * (y + n[1] * z); }
};

inline bool finite3(const float* p) {
    return std::isfinite(p[0]) && std::isfinite(p[1]) && std::isfinite(p[2]);
}

// floor() without a libm call (baseline x86-64 has no roundsd); |x| < 2^62.
inline double fast_floor(double x) {
    const double t = double(int64_t(x));
    return t > x ? t - 1.0 : t;
}

inline float clean_weight(float w) { return (std::isfinite(w) && w > 0.f) ? w : 0.f; }

// Permuted layout for sweeps along axis a: planes perpendicular to a are
// contiguous. (tb, tc) are the other two axes in increasing order.
struct Layout {
    int a;
    int64_t n0, n1, n2;  // fast transverse, slow transverse, planes
};

Layout layout_for(const Grid& g, int a) {
    if (a == 0) return {0, g.n[1], g.n[2], g.n[0]};
    if (a == 1) return {1, g.n[0], g.n[2], g.n[1]};
    return {2, g.n[0], g.n[1], g.n[2]};
}

inline int64_t canonical(const Grid& g, int a, int64_t tb, int64_t tc, int64_t k) {
    if (a == 0) return g.index(k, tb, tc);
    if (a == 1) return g.index(tb, k, tc);
    return g.index(tb, tc, k);
}

template <class T>
void permute(const Grid& g, const Layout& L, const T* src, T* dst) {
    parallel_for(size_t(L.n2), [&](size_t b, size_t e, unsigned) {
        for (int64_t k = int64_t(b); k < int64_t(e); ++k)
            for (int64_t tc = 0; tc < L.n1; ++tc) {
                T* out = dst + (k * L.n1 + tc) * L.n0;
                for (int64_t tb = 0; tb < L.n0; ++tb) out[tb] = src[canonical(g, L.a, tb, tc, k)];
            }
    }, 1);
}

struct SweepDir {
    double ob, oc;  // transverse offsets (voxels) per plane step, in [-1, 1]
    double step;    // path length per plane step
    int sign;       // +1: upstream is plane k+1
    int32_t id;     // direction index
};

// Active voxels of a permuted layout, row by row (row = (plane k, tc)).
struct ActiveRows {
    std::vector<int64_t> start;  // rows + 1
    std::vector<int32_t> tb;     // position in the row
    std::vector<int32_t> ai;     // active index
};

// A voxel's result for one direction in 16 bits: tau as a bfloat16 (upper 16
// bits of the float, rounded; tau >= 0 so its sign bit is free) and, in the
// sign bit, "blocked": the ray does not escape (its tau still counts for the
// enclosed fallback, the least tau ignoring skin).
constexpr uint16_t kBlockedBit = 0x8000;
inline uint16_t tau_code(float tau) {
    uint32_t u;
    std::memcpy(&u, &tau, sizeof u);
    return uint16_t((u + 0x7FFFu + ((u >> 16) & 1u)) >> 16);
}
inline float code_tau(uint16_t c) {
    uint32_t u = uint32_t(c) << 16;
    float f;
    std::memcpy(&f, &u, sizeof f);
    return f;
}

// One row of a plane: propagate T and B from the upstream plane and keep the
// reported tau and upstream blocked fraction of the row.
void sweep_row(const float* t0, const float* t1, const float* b0, const float* b1, float* ot, float* obk,
               float* rt, float* rb, const float* sg, const float* bl, int64_t n, float w00, float w10,
               float w01, float w11, float Lf, float halfL) {
#pragma GCC ivdep
    for (int64_t t = 0; t < n; ++t) {
        const float upT = w00 * t0[t] + w10 * t0[t + 1] + w01 * t1[t] + w11 * t1[t + 1];
        const float upB = w00 * b0[t] + w10 * b0[t + 1] + w01 * b1[t] + w11 * b1[t + 1];
        const float sv = sg[t];
        ot[t] = sv * Lf + upT;
        obk[t] = std::max(bl[t], upB);
        rt[t] = std::min(halfL * sv + upT, kMaxTau);
        rb[t] = upB;
    }
}

// One direction over the whole grid (permuted layout). Writes the direction's
// code row for the active voxels. work: 4 padded planes and 2 rows.
void sweep(const float* __restrict sig, const float* __restrict blk, const Layout& L, const SweepDir& sd,
           const ActiveRows& rows, uint16_t* __restrict codes, float* work) {
    const int64_t S = L.n0 + 2, plane = S * (L.n1 + 2);
    std::fill(work, work + 4 * plane, 0.f);
    float* pT = work;
    float* pB = work + plane;
    float* cT = work + 2 * plane;
    float* cB = work + 3 * plane;
    float* __restrict rt = work + 4 * plane;       // reported tau of the row
    float* __restrict rb = work + 4 * plane + S;   // upstream blocked fraction of the row

    int fb = int(std::floor(sd.ob)), fc = int(std::floor(sd.oc));
    double fx = sd.ob - fb, fy = sd.oc - fc;
    if (fb >= 1) { fb = 0; fx = 1.0; }
    if (fc >= 1) { fc = 0; fy = 1.0; }
    const float w00 = float((1 - fx) * (1 - fy)), w10 = float(fx * (1 - fy));
    const float w01 = float((1 - fx) * fy), w11 = float(fx * fy);
    const float Lf = float(sd.step), halfL = 0.5f * Lf;

    for (int64_t s = 0; s < L.n2; ++s) {
        const int64_t k = sd.sign > 0 ? L.n2 - 1 - s : s;
        for (int64_t tc = 0; tc < L.n1; ++tc) {
            const float* __restrict t0 = pT + (tc + 1 + fc) * S + 1 + fb;
            const float* __restrict t1 = t0 + S;
            const float* __restrict b0 = pB + (tc + 1 + fc) * S + 1 + fb;
            const float* __restrict b1 = b0 + S;
            float* __restrict ot = cT + (tc + 1) * S + 1;
            float* __restrict obk = cB + (tc + 1) * S + 1;
            const int64_t row = k * L.n1 + tc;
            const float* __restrict sg = sig + row * L.n0;
            const float* __restrict bl = blk + row * L.n0;
            sweep_row(t0, t1, b0, b1, ot, obk, rt, rb, sg, bl, L.n0, w00, w10, w01, w11, Lf, halfL);
            for (int64_t e = rows.start[size_t(row)], e1 = rows.start[size_t(row) + 1]; e < e1; ++e) {
                const int32_t t = rows.tb[size_t(e)], ai = rows.ai[size_t(e)];
                codes[ai] = uint16_t(tau_code(rt[t]) | (rb[t] < 0.5f ? 0u : kBlockedBit));
            }
        }
        std::swap(pT, cT);
        std::swap(pB, cB);
    }
}

// exp(-x) for x >= 0 (negative x counts as 0, x is clamped at 80), ~1e-4
// relative error. Written without FP selects so that loops over it vectorise
// under the default -ftrapping-math.
inline float exp_neg(float x) {
    uint32_t xb;
    std::memcpy(&xb, &x, sizeof xb);
    xb = int32_t(xb) < 0 ? 0u : xb;             // negative -> 0
    xb = xb < 0x42A00000u ? xb : 0x42A00000u;   // at most 80 (bit order = value order)
    std::memcpy(&x, &xb, sizeof x);
    const float t = -x * 1.44269504f;            // log2(e); t in [-115.5, 0]
    const int32_t ti = int32_t(t + 128.f) - 128;  // floor(t): truncation of a positive value
    const float f = t - float(ti);               // [0, 1)
    const float p = 1.f + f * (0.69314718f + f * (0.24022651f + f * (0.05550411f + f * (0.00961813f + f * 0.00133336f))));
    const uint32_t bits = uint32_t(ti + 127) << 23;  // 2^ti (ti >= -116: a normal float)
    float s;
    std::memcpy(&s, &bits, sizeof s);
    return p * s;
}

constexpr int kLanes = 8;  // direction arrays are padded to a multiple of this

// 4-wide float vectors (GCC/Clang vector extensions): the estimator's
// reductions, which -O3 without -ffast-math leaves scalar.
typedef float v4f __attribute__((vector_size(16)));
inline v4f load4(const float* p) {
    v4f v;
    std::memcpy(&v, p, sizeof v);
    return v;
}
inline float hsum(v4f v) { return (v[0] + v[1]) + (v[2] + v[3]); }

// The sampled directions (padded to a multiple of kLanes with zero vectors)
// with, for each, its neighbours within ~2 sample spacings and a linear falloff
// weight (for the anchor's smoothed score).
struct DirTable {
    int K = 0, Kp = 0;
    std::vector<float> x, y, z;
    std::vector<int32_t> nb_start, nb_idx;
    std::vector<float> nb_w;
    float cos_cone = 0, cos_near = 0;
    double soft_abs = kBakeSoftAbs, soft_rel = kBakeSoftRel;

    explicit DirTable(const std::vector<double>& dirs) : K(int(dirs.size() / 3)) {
        Kp = (K + kLanes - 1) / kLanes * kLanes;
        x.assign(size_t(Kp), 0.f);
        y.assign(size_t(Kp), 0.f);
        z.assign(size_t(Kp), 0.f);
        for (int j = 0; j < K; ++j) {
            x[size_t(j)] = float(dirs[3 * size_t(j)]);
            y[size_t(j)] = float(dirs[3 * size_t(j) + 1]);
            z[size_t(j)] = float(dirs[3 * size_t(j) + 2]);
        }
        const double spacing = std::sqrt(4.0 * kPi / K);
        const double cn = std::cos(std::min(kPi / 3, 2.0 * spacing));
        nb_start.push_back(0);
        for (int j = 0; j < K; ++j) {
            for (int i = 0; i < K; ++i) {
                if (i == j) continue;
                const double d = double(x[i]) * x[j] + double(y[i]) * y[j] + double(z[i]) * z[j];
                if (d <= cn) continue;
                nb_idx.push_back(i);
                nb_w.push_back(float((d - cn) / (1.0 - cn)));
            }
            nb_start.push_back(int32_t(nb_idx.size()));
        }
        cos_cone = float(std::cos(kBakeConeDeg * kPi / 180.0));
        cos_near = float(std::cos(std::min(kPi, 1.5 * spacing)));
    }
};

// The soft-minimum escape normal of one voxel from its K codes (see bake.hpp).
// Returns false when no direction escapes.
struct Estimator {
    const DirTable& D;
    std::vector<float> tau, w, ok, dot;

    explicit Estimator(const DirTable& table)
        : D(table), tau(size_t(table.Kp), 0.f), w(size_t(table.Kp), 0.f), ok(size_t(table.Kp), 0.f),
          dot(size_t(table.Kp), 0.f) {}

    void dots(const float c[3]) {
        const float *X = D.x.data(), *Y = D.y.data(), *Z = D.z.data();
        float* __restrict o = dot.data();
        for (int j = 0; j < D.Kp; ++j) o[j] = X[j] * c[0] + Y[j] * c[1] + Z[j] * c[2];
    }

    // The sampled directions nearest to c all escape (c lies inside the
    // escape set, not across its edge).
    bool escapes_near(const float c[3]) {
        dots(c);
        float best[3] = {-3.f, -3.f, -3.f};
        int bi[3] = {-1, -1, -1};
        for (int j = 0; j < D.K; ++j) {
            const float d = dot[j];
            if (d <= best[2]) continue;
            int at = 2;
            while (at > 0 && d > best[at - 1]) {
                best[at] = best[at - 1];
                bi[at] = bi[at - 1];
                --at;
            }
            best[at] = d;
            bi[at] = j;
        }
        for (int q = 0; q < 3; ++q)
            if (bi[q] >= 0 && ok[bi[q]] == 0.f) return false;
        return bi[0] >= 0;
    }

    // c := normalised mean of w d over the directions within the cone around c.
    bool cone_mean(float c[3], float cos_min) {
        dots(c);
        v4f ax = {0, 0, 0, 0}, ay = ax, az = ax, aw = ax;
        const v4f cm = {cos_min, cos_min, cos_min, cos_min}, zero = {0, 0, 0, 0};
        for (int j = 0; j < D.Kp; j += 4) {
            const v4f wj = load4(&dot[size_t(j)]) >= cm ? load4(&w[size_t(j)]) : zero;
            ax += wj * load4(&D.x[size_t(j)]);
            ay += wj * load4(&D.y[size_t(j)]);
            az += wj * load4(&D.z[size_t(j)]);
            aw += wj;
        }
        const float sx = hsum(ax), sy = hsum(ay), sz = hsum(az), sw = hsum(aw);
        const float len = std::sqrt(sx * sx + sy * sy + sz * sz);
        if (!(sw > 0.f) || !(len > 1e-6f * sw)) return false;
        c[0] = sx / len, c[1] = sy / len, c[2] = sz / len;
        return true;
    }

    // Without an escape: normal = the least tau direction ignoring skin, false.
    bool run(const uint16_t* codes, float normal[3], float* depth_out) {
        const int K = D.K, Kp = D.Kp;
        float tmin = std::numeric_limits<float>::infinity(), tall = tmin;
        int j0 = -1, jall = 0;
        for (int j = 0; j < K; ++j) {
            const bool o = codes[j] < kBlockedBit;
            ok[j] = o ? 1.f : 0.f;
            tau[j] = code_tau(uint16_t(codes[j] & ~kBlockedBit));
            if (o && tau[j] < tmin) tmin = tau[j], j0 = j;
            if (tau[j] < tall) tall = tau[j], jall = j;
        }
        if (j0 < 0) {
            normal[0] = D.x[jall], normal[1] = D.y[jall], normal[2] = D.z[jall];
            return false;
        }
        const float inv_t = float(1.0 / (D.soft_abs + D.soft_rel * double(tmin)));
        {
            float* __restrict W = w.data();
            const float *T = tau.data(), *O = ok.data();
            for (int j = 0; j < Kp; ++j) W[j] = O[j] * exp_neg((T[j] - tmin) * inv_t);
        }
        // anchor: the escape direction whose neighbourhood escapes best (blocked
        // neighbours count zero, so the anchor keeps away from the escape set's edge)
        int ja = j0;
        float sbest = -1.f;
        for (int j = 0; j < K; ++j) {
            if (ok[j] == 0.f) continue;
            float sc = w[j];
            for (int32_t e = D.nb_start[j]; e < D.nb_start[j + 1]; ++e) sc += D.nb_w[e] * w[D.nb_idx[e]];
            if (sc > sbest) sbest = sc, ja = j;
        }
        // mean shift from the anchor, each step kept only while it stays inside
        // the escape set
        float c[3] = {D.x[ja], D.y[ja], D.z[ja]};
        for (int it = 0; it < kMeanShiftSteps; ++it) {
            float t[3] = {c[0], c[1], c[2]};
            if (!cone_mean(t, D.cos_cone) || !escapes_near(t)) break;
            const float moved = std::fabs(t[0] - c[0]) + std::fabs(t[1] - c[1]) + std::fabs(t[2] - c[2]);
            c[0] = t[0], c[1] = t[1], c[2] = t[2];
            if (moved < kMoveEps) break;
        }
        normal[0] = c[0], normal[1] = c[1], normal[2] = c[2];
        // depth: tau along the normal, interpolated from the escape directions
        // within ~1.5 sample spacings of it (at least the least tau)
        dots(c);
        float at[kLanes] = {}, aw[kLanes] = {};
        for (int jb = 0; jb < Kp; jb += kLanes)
            for (int l = 0; l < kLanes; ++l) {
                const int j = jb + l;
                const float d = dot[j] - D.cos_near;
                const float wj = (d > 0.f ? d : 0.f) * ok[j];
                at[l] += wj * tau[j];
                aw[l] += wj;
            }
        float st = 0, sw = 0;
        for (int l = 0; l < kLanes; ++l) st += at[l], sw += aw[l];
        const float depth = sw > 0.f ? st / sw : tmin;
        *depth_out = std::max(tmin, depth);
        return true;
    }
};

// What the points read of a voxel: normal and depth, the class encoded in d.
//   d >= 0: free voxel with an escape; d <= -4: skin voxel with an escape
//   (depth -d - 4); d = -1 / -2 / -3: free / skin / inside voxel without an
//   escape, n = least tau direction ignoring skin (the enclosed fallback).
struct VoxelRec {
    float n[3];
    float d;
};
constexpr float kRecFreeBlocked = -1.f, kRecSkinBlocked = -2.f, kRecInside = -3.f, kRecSkinBase = -4.f;

struct PointCounts {
    int64_t enclosed = 0, fallback = 0, skin = 0, invalid = 0;
};

}  // namespace

std::vector<double> bake_directions(int k) {
    if (k < 1) return {};
    std::vector<double> d(size_t(k) * 3);
    const double golden = kPi * (3.0 - std::sqrt(5.0));
    for (int i = 0; i < k; ++i) {
        double z = 1.0 - (2.0 * i + 1.0) / k;
        double r = std::sqrt(std::max(0.0, 1.0 - z * z));
        double phi = golden * i;
        d[3 * i] = r * std::cos(phi);
        d[3 * i + 1] = r * std::sin(phi);
        d[3 * i + 2] = z;
    }
    return d;
}

BakeResult bake_self_shadow(const float* points, const float* weights, size_t n, const float* tris,
                            size_t t, const BakeParams& params, float* normals, float* depth) {
    if (params.resolution < 1 || params.resolution > kMaxBakeResolution)
        throw std::invalid_argument("bake: resolution must be in 1.." + std::to_string(kMaxBakeResolution));
    if (params.directions < 1 || params.directions > kMaxBakeDirections)
        throw std::invalid_argument("bake: directions must be in 1.." + std::to_string(kMaxBakeDirections));
    if (params.padding < 0 || params.padding > 1024)
        throw std::invalid_argument("bake: padding must be in 0..1024");

    static const bool timing = std::getenv("HAIRUSD_BAKE_TIMING") != nullptr;
    auto t_last = std::chrono::steady_clock::now();
    std::clock_t c_last = std::clock();
    auto lap = [&](const char* what) {
        if (!timing) return;
        auto now = std::chrono::steady_clock::now();
        std::clock_t c = std::clock();
        std::fprintf(stderr, "bake %-10s wall %7.3f s  cpu %7.3f s\n", what,
                     std::chrono::duration<double>(now - t_last).count(), double(c - c_last) / CLOCKS_PER_SEC);
        t_last = now;
        c_last = c;
    };
    BakeResult res;
    const int K = params.directions;
    res.directions = K;
    const unsigned workers = worker_count();

    // ---- 1. valid points, bounding box -------------------------------------------------
    std::vector<double> wmin(size_t(workers) * 3, std::numeric_limits<double>::infinity());
    std::vector<double> wmax(size_t(workers) * 3, -std::numeric_limits<double>::infinity());
    std::vector<double> wabs(workers, 0.0), wwt(workers, 0.0);
    std::vector<int64_t> wvalid(workers, 0);
    parallel_for(n, [&](size_t b, size_t e, unsigned w) {
        double lo[3] = {wmin[3 * w], wmin[3 * w + 1], wmin[3 * w + 2]};
        double hi[3] = {wmax[3 * w], wmax[3 * w + 1], wmax[3 * w + 2]};
        double mabs = 0, mw = 0;
        int64_t cnt = 0;
        for (size_t i = b; i < e; ++i) {
            const float* p = points + 3 * i;
            if (!finite3(p)) continue;
            ++cnt;
            for (int a = 0; a < 3; ++a) {
                lo[a] = std::min(lo[a], double(p[a]));
                hi[a] = std::max(hi[a], double(p[a]));
                mabs = std::max(mabs, std::fabs(double(p[a])));
            }
            mw = std::max(mw, double(clean_weight(weights[i])));
        }
        for (int a = 0; a < 3; ++a) { wmin[3 * w + a] = lo[a]; wmax[3 * w + a] = hi[a]; }
        wabs[w] = mabs;
        wwt[w] = mw;
        wvalid[w] = cnt;
    });
    double lo[3], hi[3], maxabs = 0, maxw = 0;
    int64_t valid = 0;
    for (int a = 0; a < 3; ++a) {
        lo[a] = std::numeric_limits<double>::infinity();
        hi[a] = -lo[a];
    }
    for (unsigned w = 0; w < workers; ++w) {
        for (int a = 0; a < 3; ++a) {
            lo[a] = std::min(lo[a], wmin[3 * w + a]);
            hi[a] = std::max(hi[a], wmax[3 * w + a]);
        }
        maxabs = std::max(maxabs, wabs[w]);
        maxw = std::max(maxw, wwt[w]);
        valid += wvalid[w];
    }
    res.invalid_points = int64_t(n) - valid;
    if (valid == 0) {
        for (size_t i = 0; i < n; ++i) {
            normals[3 * i] = 0.f;
            normals[3 * i + 1] = 0.f;
            normals[3 * i + 2] = 1.f;
            depth[i] = 0.f;
        }
        return res;
    }

    lap("bbox");
    // ---- 2. the grid ---------------------------------------------------------------------
    Grid g;
    double ext = std::max({hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]});
    // A box of (nearly) zero size, all points in one spot or within a few float
    // ulps, still needs a voxel size: a thousandth of the coordinates'
    // magnitude or the hair's own scale (sqrt of the largest area), else 1e-3.
    if (!(ext > 1e-6 * maxabs) || !(ext > 0)) {
        double min_ext = std::max(1e-3 * maxabs, std::sqrt(maxw));
        if (!(min_ext > 0) || !std::isfinite(min_ext)) min_ext = 1e-3;
        ext = std::max(ext, min_ext);
    }
    g.h = ext / params.resolution;
    g.inv_h = 1.0 / g.h;
    for (int a = 0; a < 3; ++a) {
        double cells = std::ceil((hi[a] - lo[a]) * g.inv_h - 1e-6);
        int64_t na = std::clamp<int64_t>(int64_t(cells), 1, params.resolution);
        g.n[a] = na + 2 * int64_t(params.padding);
        g.origin[a] = 0.5 * (lo[a] + hi[a]) - 0.5 * double(g.n[a]) * g.h;
    }
    const int64_t V = g.voxels();
    {
        // sigma, blocked, flags, occupancy, active map, flood queue, one permuted
        // copy, records; deposit partials (9 bytes a worker) before the sweep.
        double bytes = double(V) * (4 + 4 + 1 + 1 + 4 + 4 + 8 + 16 + 9.0 * std::min<unsigned>(workers, 4));
        if (bytes > kMemoryLimit || V > (int64_t(1) << 31))
            throw std::invalid_argument(
                "bake: a " + std::to_string(g.n[0]) + "x" + std::to_string(g.n[1]) + "x" +
                std::to_string(g.n[2]) + " voxel grid needs about " +
                std::to_string((long long)(bytes / double(1 << 20))) + " MiB; lower the resolution");
    }
    for (int a = 0; a < 3; ++a) {
        res.grid[a] = g.n[a];
        res.origin[a] = g.origin[a];
    }
    res.voxel_size = g.h;

    // ---- 3. extinction: sigma = pi/4 * sum(weights) / voxel volume -----------------------
    std::vector<float> sigma(size_t(V), 0.f);
    // occ: which octants of each voxel hold a point (bit x + 2y + 4z, 1 = upper
    // half); a point's 8 interpolation corners follow from its voxel and octant.
    std::vector<uint8_t> occ(size_t(V), 0);
    {
        const size_t cap = std::max<size_t>(1, size_t((256u << 20) / (9 * double(V))));
        const size_t P = std::max<size_t>(1, std::min<size_t>({size_t(workers), cap, n / 65536 + 1}));
        std::vector<std::vector<double>> part(P);
        std::vector<std::vector<uint8_t>> pocc(P);
        parallel_for(P, [&](size_t b, size_t e, unsigned) {
            for (size_t p = b; p < e; ++p) {
                part[p].assign(size_t(V), 0.0);
                pocc[p].assign(size_t(V), 0);
                double* acc = part[p].data();
                uint8_t* oc = pocc[p].data();
                const size_t i0 = n * p / P, i1 = n * (p + 1) / P;
                for (size_t i = i0; i < i1; ++i) {
                    const float* q = points + 3 * i;
                    if (!finite3(q)) continue;
                    int64_t ijk[3];
                    int octant = 0;
                    for (int a = 0; a < 3; ++a) {
                        const double gc = (double(q[a]) - g.origin[a]) * g.inv_h;
                        const double c = std::clamp(fast_floor(gc), 0.0, double(g.n[a] - 1));
                        ijk[a] = int64_t(c);
                        octant |= (gc - c >= 0.5) << a;
                    }
                    const int64_t v = g.index(ijk[0], ijk[1], ijk[2]);
                    acc[v] += clean_weight(weights[i]);
                    oc[v] |= uint8_t(1u << octant);
                }
            }
        }, 1);
        const double scale = 0.25 * kPi / (g.h * g.h * g.h);
        parallel_for(size_t(V), [&](size_t b, size_t e, unsigned) {
            for (size_t v = b; v < e; ++v) {
                double s = 0;
                uint8_t o = 0;
                for (size_t p = 0; p < P; ++p) s += part[p][v], o |= pocc[p][v];
                sigma[v] = float(std::min(kMaxSigma, s * scale));
                occ[v] = o;
            }
        });
    }

    lap("deposit");
    // ---- 4. skin voxels: triangle-box overlap (separating axes) -------------------------
    // blk: 0 free, 1 skin, 2 inside (set by the flood fill)
    std::vector<uint8_t> blk(size_t(V), 0);
    if (t > 0) {
        std::vector<double> tv(t * 9);
        std::vector<int32_t> tb(t * 6);
        parallel_for(t, [&](size_t b, size_t e, unsigned) {
            for (size_t i = b; i < e; ++i) {
                const float* src = tris + 9 * i;
                bool ok = true;
                double lo3[3] = {1e300, 1e300, 1e300}, hi3[3] = {-1e300, -1e300, -1e300};
                for (int v = 0; v < 3; ++v)
                    for (int a = 0; a < 3; ++a) {
                        double c = (double(src[3 * v + a]) - g.origin[a]) * g.inv_h;
                        if (!std::isfinite(c)) ok = false;
                        tv[9 * i + 3 * v + a] = c;
                        lo3[a] = std::min(lo3[a], c);
                        hi3[a] = std::max(hi3[a], c);
                    }
                for (int a = 0; a < 3 && ok; ++a) {
                    double l = std::floor(lo3[a] - 1e-3), h = std::floor(hi3[a] + 1e-3);
                    if (h < 0 || l > double(g.n[a] - 1)) ok = false;
                    tb[6 * i + a] = int32_t(std::max(0.0, l));
                    tb[6 * i + 3 + a] = int32_t(std::min(double(g.n[a] - 1), h));
                }
                if (!ok) tb[6 * i] = 1, tb[6 * i + 3] = 0;  // empty range
            }
        });
        // Workers own z-slabs of the grid, so writes never race.
        parallel_for(size_t(g.n[2]), [&](size_t zb, size_t ze, unsigned) {
            for (size_t i = 0; i < t; ++i) {
                const int32_t* bb = &tb[6 * i];
                if (bb[0] > bb[3]) continue;
                const int64_t z0 = std::max<int64_t>(bb[2], int64_t(zb));
                const int64_t z1 = std::min<int64_t>(bb[5], int64_t(ze) - 1);
                if (z0 > z1) continue;
                double P[3][3];
                for (int v = 0; v < 3; ++v)
                    for (int a = 0; a < 3; ++a) P[v][a] = tv[9 * i + 3 * v + a];
                double E[3][3];
                for (int a = 0; a < 3; ++a) {
                    E[0][a] = P[1][a] - P[0][a];
                    E[1][a] = P[2][a] - P[1][a];
                    E[2][a] = P[0][a] - P[2][a];
                }
                const double nrm[3] = {E[0][1] * E[1][2] - E[0][2] * E[1][1],
                                       E[0][2] * E[1][0] - E[0][0] * E[1][2],
                                       E[0][0] * E[1][1] - E[0][1] * E[1][0]};
                const double hs = 0.5 + 1e-4;  // a hair conservative
                for (int64_t z = z0; z <= z1; ++z)
                    for (int64_t y = bb[1]; y <= bb[4]; ++y)
                        for (int64_t x = bb[0]; x <= bb[3]; ++x) {
                            const int64_t vi = g.index(x, y, z);
                            if (blk[vi]) continue;
                            const double c[3] = {x + 0.5, y + 0.5, z + 0.5};
                            double Q[3][3];
                            for (int v = 0; v < 3; ++v)
                                for (int a = 0; a < 3; ++a) Q[v][a] = P[v][a] - c[a];
                            bool sep = false;
                            // box face normals
                            for (int a = 0; a < 3 && !sep; ++a) {
                                double mn = std::min({Q[0][a], Q[1][a], Q[2][a]});
                                double mx = std::max({Q[0][a], Q[1][a], Q[2][a]});
                                sep = mn > hs || mx < -hs;
                            }
                            // triangle plane
                            if (!sep) {
                                double d = nrm[0] * Q[0][0] + nrm[1] * Q[0][1] + nrm[2] * Q[0][2];
                                double r = hs * (std::fabs(nrm[0]) + std::fabs(nrm[1]) + std::fabs(nrm[2]));
                                sep = std::fabs(d) > r;
                            }
                            // edge x box axis
                            for (int ei = 0; ei < 3 && !sep; ++ei)
                                for (int a = 0; a < 3 && !sep; ++a) {
                                    // axis = unit_a x E[ei]
                                    double ax[3] = {0, 0, 0};
                                    const int a1 = (a + 1) % 3, a2 = (a + 2) % 3;
                                    ax[a1] = -E[ei][a2];
                                    ax[a2] = E[ei][a1];
                                    double p0 = ax[a1] * Q[0][a1] + ax[a2] * Q[0][a2];
                                    double p1 = ax[a1] * Q[1][a1] + ax[a2] * Q[1][a2];
                                    double p2 = ax[a1] * Q[2][a1] + ax[a2] * Q[2][a2];
                                    double r = hs * (std::fabs(ax[a1]) + std::fabs(ax[a2]));
                                    sep = std::min({p0, p1, p2}) > r || std::max({p0, p1, p2}) < -r;
                                }
                            if (!sep) blk[vi] = 1;
                        }
            }
        }, 1);
    }

    lap("skin");
    // ---- 5. inside of closed skin: flood fill from the boundary over non-skin ------------
    {
        std::vector<uint32_t> queue;
        queue.reserve(size_t(std::min<int64_t>(V, 1 << 22)));
        auto seed = [&](int64_t vi) {
            if (blk[vi] == 0) {
                blk[vi] = 3;
                queue.push_back(uint32_t(vi));
            }
        };
        const int64_t nx = g.n[0], ny = g.n[1], nz = g.n[2];
        for (int64_t z = 0; z < nz; ++z)
            for (int64_t y = 0; y < ny; ++y) {
                if (z == 0 || z == nz - 1 || y == 0 || y == ny - 1) {
                    for (int64_t x = 0; x < nx; ++x) seed(g.index(x, y, z));
                } else {
                    seed(g.index(0, y, z));
                    seed(g.index(nx - 1, y, z));
                }
            }
        for (size_t qi = 0; qi < queue.size(); ++qi) {
            const int64_t vi = queue[qi];
            const int64_t x = vi % nx, y = (vi / nx) % ny, z = vi / (nx * ny);
            if (x > 0) seed(vi - 1);
            if (x < nx - 1) seed(vi + 1);
            if (y > 0) seed(vi - nx);
            if (y < ny - 1) seed(vi + nx);
            if (z > 0) seed(vi - nx * ny);
            if (z < nz - 1) seed(vi + nx * ny);
        }
    }
    lap("flood");
    std::vector<float> blocked(static_cast<size_t>(V));
    {
        std::vector<int64_t> cs(workers, 0), ci(workers, 0);
        parallel_for(size_t(V), [&](size_t b, size_t e, unsigned w) {
            int64_t s = 0, in = 0;
            for (size_t v = b; v < e; ++v) {
                uint8_t c = blk[v];
                c = c == 1 ? 1 : (c == 3 ? 0 : 2);
                s += c == 1;
                in += c == 2;
                blk[v] = c;
                blocked[v] = c ? 1.f : 0.f;
            }
            cs[w] = s;
            ci[w] = in;
        });
        for (unsigned w = 0; w < workers; ++w) {
            res.skin_voxels += cs[w];
            res.inside_voxels += ci[w];
        }
    }

    lap("classify");
    // ---- 6. active voxels: the 8 voxel centres around each point --------------------------
    std::vector<int32_t> amap(size_t(V), -1);
    int64_t A = 0;
    {
        // voxel u is a corner of a point in neighbour v = u - d (d in {-1,0,1}^3)
        // when, on every axis, d = +1 needs the upper half, d = -1 the lower.
        uint8_t mask[27];
        for (int m = 0; m < 27; ++m) {
            const int d[3] = {m % 3 - 1, (m / 3) % 3 - 1, m / 9 - 1};
            uint8_t bits = 0;
            for (int o = 0; o < 8; ++o) {
                bool fits = true;
                for (int a = 0; a < 3; ++a) {
                    const int upper = (o >> a) & 1;
                    if ((d[a] == 1 && !upper) || (d[a] == -1 && upper)) fits = false;
                }
                if (fits) bits |= uint8_t(1u << o);
            }
            mask[m] = bits;
        }
        std::vector<uint8_t> act(size_t(V), 0);
        parallel_for(size_t(g.n[2]), [&](size_t zb, size_t ze, unsigned) {
            for (int64_t z = int64_t(zb); z < int64_t(ze); ++z)
                for (int64_t y = 0; y < g.n[1]; ++y)
                    for (int64_t x = 0; x < g.n[0]; ++x) {
                        uint8_t hit = 0;
                        for (int m = 0; m < 27 && !hit; ++m) {
                            const int64_t vx = x - (m % 3 - 1), vy = y - ((m / 3) % 3 - 1), vz = z - (m / 9 - 1);
                            if (vx < 0 || vy < 0 || vz < 0 || vx >= g.n[0] || vy >= g.n[1] || vz >= g.n[2]) continue;
                            hit = occ[size_t(g.index(vx, vy, vz))] & mask[m];
                        }
                        act[size_t(g.index(x, y, z))] = hit ? 1 : 0;
                    }
        }, 1);
        for (int64_t v = 0; v < V; ++v)
            if (act[size_t(v)]) amap[size_t(v)] = int32_t(A++);
    }
    occ = std::vector<uint8_t>();
    std::vector<uint32_t> avox(static_cast<size_t>(A));  // active index -> canonical voxel
    for (int64_t v = 0; v < V; ++v)
        if (amap[size_t(v)] >= 0) avox[size_t(amap[size_t(v)])] = uint32_t(v);
    res.active_voxels = A;
    {
        // codes (2 bytes a direction), active rows and index; debug copies as floats
        const double bytes = double(A) * (2.0 * K + 12.0 + (params.debug ? 4.0 * K + 24.0 : 0.0));
        if (bytes > kMemoryLimit)
            throw std::invalid_argument("bake: " + std::to_string(A) + " voxels next to hair x " +
                                        std::to_string(K) + " directions need about " +
                                        std::to_string((long long)(bytes / double(1 << 20))) +
                                        " MiB; lower the resolution or the directions");
    }
    lap("active");

    // ---- 7. directions and sweeps --------------------------------------------------------
    const std::vector<double> dirs = bake_directions(K);
    std::vector<uint16_t> codes(size_t(A) * size_t(K), kBlockedBit);  // [direction][active voxel]
    for (int a = 0; a < 3; ++a) {
        std::vector<SweepDir> group;
        for (int i = 0; i < K; ++i) {
            const double* d = &dirs[3 * i];
            int dom = 0;
            for (int c = 1; c < 3; ++c)
                if (std::fabs(d[c]) > std::fabs(d[dom])) dom = c;
            if (dom != a) continue;
            const int b = a == 0 ? 1 : 0, c = a == 2 ? 1 : 2;
            const double da = std::fabs(d[a]);
            group.push_back({d[b] / da, d[c] / da, g.h / da, d[a] > 0 ? 1 : -1, int32_t(i)});
        }
        if (group.empty()) continue;
        const Layout L = layout_for(g, a);
        std::vector<float> psig, pblk;
        const float* sg = sigma.data();
        const float* bl = blocked.data();
        if (a != 2) {
            psig.resize(size_t(V));
            pblk.resize(size_t(V));
            permute(g, L, sigma.data(), psig.data());
            permute(g, L, blocked.data(), pblk.data());
            sg = psig.data();
            bl = pblk.data();
        }
        // active voxels row by row in this layout
        ActiveRows rows;
        const int64_t R = L.n1 * L.n2;
        rows.start.assign(size_t(R) + 1, 0);
        parallel_for(size_t(L.n2), [&](size_t b, size_t e, unsigned) {
            for (int64_t k = int64_t(b); k < int64_t(e); ++k)
                for (int64_t tc = 0; tc < L.n1; ++tc) {
                    int64_t cnt = 0;
                    for (int64_t tbi = 0; tbi < L.n0; ++tbi)
                        cnt += amap[size_t(canonical(g, a, tbi, tc, k))] >= 0;
                    rows.start[size_t(k * L.n1 + tc) + 1] = cnt;
                }
        }, 1);
        for (int64_t r = 0; r < R; ++r) rows.start[size_t(r) + 1] += rows.start[size_t(r)];
        rows.tb.resize(size_t(A));
        rows.ai.resize(size_t(A));
        parallel_for(size_t(L.n2), [&](size_t b, size_t e, unsigned) {
            for (int64_t k = int64_t(b); k < int64_t(e); ++k)
                for (int64_t tc = 0; tc < L.n1; ++tc) {
                    int64_t o = rows.start[size_t(k * L.n1 + tc)];
                    for (int64_t tbi = 0; tbi < L.n0; ++tbi) {
                        const int32_t ai = amap[size_t(canonical(g, a, tbi, tc, k))];
                        if (ai < 0) continue;
                        rows.tb[size_t(o)] = int32_t(tbi);
                        rows.ai[size_t(o)] = ai;
                        ++o;
                    }
                }
        }, 1);
        // workers take directions as they go (each writes its own rows of codes)
        const size_t work_floats = size_t(4 * (L.n0 + 2) * (L.n1 + 2) + 2 * (L.n0 + 2));
        // one scratch buffer per worker (sweep clears it), not one per direction
        std::vector<std::vector<float>> work(worker_count());
        parallel_for_dynamic(group.size(), 1, [&](size_t b, size_t e, unsigned w) {
            std::vector<float>& scratch = work[w];
            scratch.resize(work_floats);
            for (size_t j = b; j < e; ++j)
                sweep(sg, bl, L, group[j], rows, codes.data() + size_t(group[j].id) * size_t(A), scratch.data());
        });
    }
    sigma = std::vector<float>();
    blocked = std::vector<float>();
    lap("sweeps");

    // ---- 8. escape normal and depth per active voxel -----------------------------------
    HugeVector<VoxelRec> rec(size_t(V), VoxelRec{{0.f, 0.f, 1.f}, kRecInside});
    {
        DirTable table(dirs);
        constexpr size_t kBlock = 64;
        const size_t blocks = (size_t(A) + kBlock - 1) / kBlock;
        parallel_for_dynamic(blocks, 64, [&](size_t b, size_t e, unsigned) {
            Estimator est(table);
            std::vector<uint16_t> local(kBlock * size_t(K));
            for (size_t bi = b; bi < e; ++bi) {
                const size_t a0 = bi * kBlock, a1 = std::min(size_t(A), a0 + kBlock);
                for (size_t j = 0; j < size_t(K); ++j) {
                    const uint16_t* src = codes.data() + j * size_t(A);
                    for (size_t i = a0; i < a1; ++i) local[(i - a0) * size_t(K) + j] = src[i];
                }
                for (size_t i = a0; i < a1; ++i) {
                    const size_t v = avox[i];
                    VoxelRec& r = rec[v];
                    float dep = 0.f;
                    if (est.run(&local[(i - a0) * size_t(K)], r.n, &dep))
                        r.d = blk[v] == 0 ? dep : kRecSkinBase - dep;
                    else
                        r.d = blk[v] == 0 ? kRecFreeBlocked : (blk[v] == 1 ? kRecSkinBlocked : kRecInside);
                }
            }
        });
    }
    auto rec_depth = [](const VoxelRec& r) { return r.d >= 0.f ? r.d : (r.d <= kRecSkinBase ? kRecSkinBase - r.d : -1.f); };
    if (params.debug) {
        res.debug_voxels.assign(avox.begin(), avox.end());
        res.debug_tau.resize(size_t(A) * size_t(K));
        res.debug_normal.resize(size_t(A) * 3);
        res.debug_depth.resize(size_t(A));
        for (size_t i = 0; i < size_t(A); ++i) {
            for (size_t j = 0; j < size_t(K); ++j) {
                const uint16_t c = codes[j * size_t(A) + i];
                res.debug_tau[i * size_t(K) + j] =
                    c >= kBlockedBit ? std::numeric_limits<float>::infinity() : code_tau(c);
            }
            const VoxelRec& r = rec[avox[i]];
            for (int a = 0; a < 3; ++a) res.debug_normal[3 * i + size_t(a)] = r.n[a];
            res.debug_depth[i] = rec_depth(r);
        }
    }
    codes = std::vector<uint16_t>();
    {
        float m = 0.f;
        for (uint32_t v : avox) m = std::max(m, rec_depth(rec[v]));
        res.max_depth = m;
    }
    const float max_depth = float(res.max_depth);
    amap = std::vector<int32_t>();
    avox = std::vector<uint32_t>();
    lap("estimate");

    // ---- 9. interpolation to the points -------------------------------------------------
    std::vector<PointCounts> counts(workers);
    // Hairs come in any order, so the corner records of successive points are
    // far apart: each point's cell is found kAhead points early (kept in a
    // small ring) and its corners are fetched then.
    struct Cell {
        int64_t i0[3];  // lower interpolation corner
        double f[3];    // position within the cell, [0, 1)
        int own;        // the corner nearest the point: its own voxel
        bool finite;
    };
    auto locate = [&](const float* p, Cell& c) {
        c.finite = finite3(p);
        if (!c.finite) return;
        c.own = 0;
        for (int a = 0; a < 3; ++a) {
            const double gc = (double(p[a]) - g.origin[a]) * g.inv_h - 0.5;
            const double fl = fast_floor(gc);
            c.i0[a] = int64_t(fl);
            c.f[a] = gc - fl;
            if (c.f[a] >= 0.5) c.own |= 1 << a;
        }
    };
    auto interior = [&](const Cell& c) {
        return c.i0[0] >= 0 && c.i0[1] >= 0 && c.i0[2] >= 0 && c.i0[0] + 1 < g.n[0] && c.i0[1] + 1 < g.n[1] &&
               c.i0[2] + 1 < g.n[2];
    };
    const int64_t sy = g.n[0], sz = g.n[0] * g.n[1];
    const int64_t corner_offset[8] = {0, 1, sy, sy + 1, sz, sz + 1, sy + sz, sy + sz + 1};
    constexpr size_t kAhead = 8, kRing = 16;  // kRing > kAhead, a power of 2
    typedef double v2d __attribute__((vector_size(16)));
    auto interpolate = [&](size_t b, size_t e, unsigned w) {
        PointCounts pc;
        Cell ring[kRing];
        auto ahead = [&](size_t j) {
            Cell& c = ring[j % kRing];
            locate(points + 3 * j, c);
            if (!c.finite || !interior(c)) return;
            const VoxelRec* r = rec.data() + g.index(c.i0[0], c.i0[1], c.i0[2]);
            for (const VoxelRec* q : {r, r + sy, r + sz, r + sy + sz}) {
                __builtin_prefetch(q);
                __builtin_prefetch(q + 1);
            }
        };
        // The sums' divisions and square roots, a long dependent chain per point, run
        // kPending points at a time, so that the points' chains overlap (same arithmetic).
        struct Pending {
            v2d s01, s2t;  // weighted sums: n0 n1 | n2 tau
            double tw;
            float best_n[3];  // the heaviest corner's normal: the fallback
            size_t i;
        };
        constexpr size_t kPending = 16;
        Pending pending[kPending];
        size_t np = 0;
        auto finish = [&] {
            for (size_t k = 0; k < np; ++k) {
                const Pending& q = pending[k];
                const v2d tw2 = {q.tw, q.tw};
                v2d n01 = q.s01 / tw2, n2t = q.s2t / tw2;
                double len = std::sqrt(n01[0] * n01[0] + n01[1] * n01[1] + n2t[0] * n2t[0]);
                if (!(len >= kMinInterpolatedLength)) {
                    n01 = v2d{double(q.best_n[0]), double(q.best_n[1])};
                    n2t[0] = q.best_n[2];
                    len = std::sqrt(n01[0] * n01[0] + n01[1] * n01[1] + n2t[0] * n2t[0]);
                    ++pc.fallback;
                }
                const v2d len2 = {len, len};
                const v2d o01 = n01 / len2;
                float* out = normals + 3 * q.i;
                out[0] = float(o01[0]), out[1] = float(o01[1]), out[2] = float(n2t[0] / len);
                depth[q.i] = float(std::min(n2t[1], double(std::numeric_limits<float>::max())));
            }
            np = 0;
        };
        for (size_t j = b; j < std::min(e, b + kAhead); ++j) ahead(j);
        for (size_t i = b; i < e; ++i) {
            if (i + kAhead < e) ahead(i + kAhead);
            const Cell& cell = ring[i % kRing];
            float* out = normals + 3 * i;
            if (!cell.finite) {
                out[0] = 0.f, out[1] = 0.f, out[2] = 1.f;
                depth[i] = 0.f;
                ++pc.invalid;
                continue;
            }
            const int64_t* i0 = cell.i0;
            const double* f = cell.f;
            const int own = cell.own;
            VoxelRec cr[8];
            double cw[8];
            const double g0[2] = {1 - f[0], f[0]}, g1[2] = {1 - f[1], f[1]}, g2[2] = {1 - f[2], f[2]};
            for (int c = 0; c < 8; ++c) cw[c] = g0[c & 1] * g1[(c >> 1) & 1] * g2[c >> 2];
            bool all_free = false;  // all 8 corners in the grid, free and escaping (most points)
            if (interior(cell)) {
                const VoxelRec* r0 = rec.data() + g.index(i0[0], i0[1], i0[2]);
                all_free = true;
                for (int c = 0; c < 8; ++c) {
                    cr[c] = r0[corner_offset[c]];
                    all_free &= cr[c].d >= 0.f;
                }
            } else {
                for (int c = 0; c < 8; ++c) {
                    const int64_t x = i0[0] + (c & 1), y = i0[1] + ((c >> 1) & 1), z = i0[2] + (c >> 2);
                    if (x < 0 || y < 0 || z < 0 || x >= g.n[0] || y >= g.n[1] || z >= g.n[2])
                        cr[c] = VoxelRec{{0.f, 0.f, 1.f}, kRecInside};
                    else
                        cr[c] = rec[size_t(g.index(x, y, z))];
                }
            }
            // Free voxels with an escape. A point sitting in skin (a root) also
            // uses the skin voxels around it, at reduced weight: their escape from
            // the centre ignores their own skin, and without them a root only sees
            // voxels further out and gets too little depth.
            const bool in_skin = cr[own].d <= kRecSkinBase || cr[own].d == kRecSkinBlocked;
            pc.skin += in_skin;
            double nv[3] = {0, 0, 0}, tau = 0, tw = 0, raw = 0, best_w = -1;
            int best = -1;
            int pass = 0;
            if (all_free) {
                // the general loop below with every corner taken at weight cw: the same
                // sums in the same order, two lanes at a time (n0 n1 | n2 d), without its tests
                v2d s01 = {0, 0}, s2d = {0, 0};
                for (int c = 0; c < 8; ++c) {
                    const double wc = cw[c];
                    const v2d wv = {wc, wc};
                    const v2d r01 = {double(cr[c].n[0]), double(cr[c].n[1])};
                    const v2d r2d = {double(cr[c].n[2]), double(cr[c].d)};
                    s01 += wv * r01;
                    s2d += wv * r2d;
                    raw += wc;
                    if (wc > best_w) best_w = wc, best = c;
                }
                nv[0] = s01[0], nv[1] = s01[1], nv[2] = s2d[0], tau = s2d[1], tw = raw;
                pass = 2;  // done: the eight trilinear weights sum to 1, so the fallback pass never applies
            }
            for (; pass < 2; ++pass) {
                // pass 1 only when the raw weights of the usable corners vanish
                // (the point sits on a blocked voxel's centre): equal small weights
                const double floor_w = pass == 0 ? 0.0 : 1e-4;
                for (int c = 0; c < 8; ++c) {
                    const float d = cr[c].d;
                    const bool skin = d <= kRecSkinBase;
                    if (!(d >= 0.f || (in_skin && skin))) continue;
                    const double wc = (cw[c] + floor_w) * (skin ? kSkinCornerWeight : 1.0);
                    raw += cw[c];
                    nv[0] += wc * cr[c].n[0];
                    nv[1] += wc * cr[c].n[1];
                    nv[2] += wc * cr[c].n[2];
                    tau += wc * (skin ? kRecSkinBase - d : d);
                    tw += wc;
                    if (wc > best_w) best_w = wc, best = c;
                }
                if (best < 0 || raw > 1e-6) break;
                nv[0] = nv[1] = nv[2] = tau = tw = raw = 0;
                best_w = -1;
                best = -1;
            }
            if (best < 0) {
                // enclosed: least tau ignoring skin from the own voxel, the grid's deepest tau
                out[0] = cr[own].n[0], out[1] = cr[own].n[1], out[2] = cr[own].n[2];
                depth[i] = max_depth;
                ++pc.enclosed;
                continue;
            }
            Pending& q = pending[np++];
            q.s01 = v2d{nv[0], nv[1]}, q.s2t = v2d{nv[2], tau}, q.tw = tw;
            q.best_n[0] = cr[best].n[0], q.best_n[1] = cr[best].n[1], q.best_n[2] = cr[best].n[2];
            q.i = i;
            if (np == kPending) finish();
        }
        finish();
        counts[w].enclosed += pc.enclosed;
        counts[w].fallback += pc.fallback;
        counts[w].skin += pc.skin;
        counts[w].invalid += pc.invalid;
    };
    parallel_for_dynamic(n, size_t(1) << 16, interpolate);
    for (const PointCounts& pc : counts) {
        res.enclosed_points += pc.enclosed;
        res.fallback_points += pc.fallback;
        res.skin_points += pc.skin;
    }
    lap("points");
    return res;
}

}  // namespace hairusd
