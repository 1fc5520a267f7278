// Bake stage 6, the estimator (see estimator.hpp and, for the method, bake.hpp): the direction
// table with each direction's neighbours, the per-voxel soft minimum, and the threaded pass over
// the active voxels in blocks (their codes transposed so that one voxel's K codes are contiguous).
#include "bake/estimator.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>

#include "bake/sweep.hpp"
#include "common/parallel.hpp"

namespace hairusd {
namespace {

constexpr double kPi = 3.14159265358979323846;
// Mean-shift steps of the estimator (more change the test scenes' normals by
// well under a degree) and the move below which it stops early.
constexpr int kMeanShiftSteps = 2;
constexpr float kMoveEps = 1e-3f;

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

}  // namespace

HugeVector<VoxelRec> estimate_voxels(size_t V, const uint16_t* codes, const std::vector<uint32_t>& avox,
                                     const uint8_t* blk, const std::vector<double>& dirs) {
    const int K = int(dirs.size() / 3);
    const size_t A = avox.size();
    HugeVector<VoxelRec> rec(V, VoxelRec{{0.f, 0.f, 1.f}, kRecInside});
    DirTable table(dirs);
    constexpr size_t kBlock = 64;
    const size_t blocks = (A + kBlock - 1) / kBlock;
    parallel_for_dynamic(blocks, 64, [&](size_t b, size_t e, unsigned) {
        Estimator est(table);
        std::vector<uint16_t> local(kBlock * size_t(K));
        for (size_t bi = b; bi < e; ++bi) {
            const size_t a0 = bi * kBlock, a1 = std::min(A, a0 + kBlock);
            for (size_t j = 0; j < size_t(K); ++j) {
                const uint16_t* src = codes + j * A;
                for (size_t i = a0; i < a1; ++i) local[(i - a0) * size_t(K) + j] = src[i];
            }
            for (size_t i = a0; i < a1; ++i) {
                const size_t v = avox[i];
                VoxelRec& r = rec[v];
                float dep = 0.f;
                const bool escaped = est.run(&local[(i - a0) * size_t(K)], r.n, &dep);
                r.d = voxel_record_d(escaped, dep, blk[v]);
            }
        }
    });
    return rec;
}

float max_escape_depth(const HugeVector<VoxelRec>& rec, const std::vector<uint32_t>& avox) {
    float m = 0.f;
    for (uint32_t v : avox) m = std::max(m, voxel_record_depth(rec[v]));
    return m;
}

void estimator_debug(const uint16_t* codes, int K, const std::vector<uint32_t>& avox,
                     const HugeVector<VoxelRec>& rec, BakeDebug& out) {
    const size_t A = avox.size();
    out.voxels.assign(avox.begin(), avox.end());
    out.tau.resize(A * size_t(K));
    out.normal.resize(A * 3);
    out.depth.resize(A);
    for (size_t i = 0; i < A; ++i) {
        for (size_t j = 0; j < size_t(K); ++j) {
            const uint16_t c = codes[j * A + i];
            out.tau[i * size_t(K) + j] = c >= kBlockedBit ? std::numeric_limits<float>::infinity() : code_tau(c);
        }
        const VoxelRec& r = rec[avox[i]];
        for (int a = 0; a < 3; ++a) out.normal[3 * i + size_t(a)] = r.n[a];
        out.depth[i] = voxel_record_depth(r);
    }
}

}  // namespace hairusd
