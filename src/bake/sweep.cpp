// Bake stage 5, the sweep (see sweep.hpp): the permuted layouts, the active voxels row by row in
// each, one direction's sweep plane by plane, and the directions grouped by dominant axis.
#include "bake/sweep.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

#include "common/parallel.hpp"

namespace hairusd {
namespace {

// Permuted layout for sweeps along axis a: planes perpendicular to a are
// contiguous. (tb, tc) are the other two axes in increasing order.
struct Layout {
    int a;
    int64_t n0, n1, n2;  // fast transverse, slow transverse, planes
};

Layout layout_for(const BakeGrid& g, int a) {
    if (a == 0) return {0, g.n[1], g.n[2], g.n[0]};
    if (a == 1) return {1, g.n[0], g.n[2], g.n[1]};
    return {2, g.n[0], g.n[1], g.n[2]};
}

inline int64_t canonical(const BakeGrid& g, int a, int64_t tb, int64_t tc, int64_t k) {
    if (a == 0) return g.index(k, tb, tc);
    if (a == 1) return g.index(tb, k, tc);
    return g.index(tb, tc, k);
}

template <class T>
void permute(const BakeGrid& g, const Layout& L, const T* src, T* dst) {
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

// The upstream plane's two rows of T and B that a row reads, and the four rows it writes: the next
// plane's T and blocked fraction, and the reported tau and upstream blocked fraction.
struct UpstreamRows {
    const float *t0, *t1, *b0, *b1;
};
struct SweptRows {
    float *ot, *obk, *rt, *rb;
};
struct RowWeights {
    float w00, w10, w01, w11;
};

// One row of a plane: propagate T and B from the upstream plane and keep the
// reported tau and upstream blocked fraction of the row.
void sweep_row(const UpstreamRows& up, const SweptRows& out, const float* sg, const float* bl, int64_t n,
               const RowWeights& w, float Lf, float halfL) {
    const float *t0 = up.t0, *t1 = up.t1, *b0 = up.b0, *b1 = up.b1;
    float *ot = out.ot, *obk = out.obk, *rt = out.rt, *rb = out.rb;
    const float w00 = w.w00, w10 = w.w10, w01 = w.w01, w11 = w.w11;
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
            sweep_row({t0, t1, b0, b1}, {ot, obk, rt, rb}, sg, bl, L.n0, {w00, w10, w01, w11}, Lf, halfL);
            for (int64_t e = rows.start[size_t(row)], e1 = rows.start[size_t(row) + 1]; e < e1; ++e) {
                const int32_t t = rows.tb[size_t(e)], ai = rows.ai[size_t(e)];
                codes[ai] = uint16_t(tau_code(rt[t]) | (rb[t] < 0.5f ? 0u : kBlockedBit));
            }
        }
        std::swap(pT, cT);
        std::swap(pB, cB);
    }
}

// The active voxels of layout L row by row.
ActiveRows active_rows(const BakeGrid& g, const Layout& L, const ActiveVoxels& act) {
    const int a = L.a;
    const int32_t* amap = act.map.data();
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
    rows.tb.resize(size_t(act.count()));
    rows.ai.resize(size_t(act.count()));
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
    return rows;
}

// The directions whose dominant axis is a, as plane steps along a.
std::vector<SweepDir> axis_group(const BakeGrid& g, const std::vector<double>& dirs, int a) {
    std::vector<SweepDir> group;
    const int K = int(dirs.size() / 3);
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
    return group;
}

}  // namespace

void check_sweep_memory(int64_t A, int K, bool debug) {
    // codes (2 bytes a direction), active rows and index; debug copies as floats
    const double bytes = double(A) * (2.0 * K + 12.0 + (debug ? 4.0 * K + 24.0 : 0.0));
    if (bytes > kBakeMemoryLimit)
        throw std::invalid_argument("bake: " + std::to_string(A) + " voxels next to hair x " +
                                    std::to_string(K) + " directions need about " +
                                    std::to_string((long long)(bytes / double(1 << 20))) +
                                    " MiB; lower the resolution or the directions");
}

std::vector<uint16_t> sweep_directions(const BakeGrid& g, const float* sigma, const float* blocked,
                                       const ActiveVoxels& act, const std::vector<double>& dirs) {
    const int64_t V = g.voxels(), A = act.count();
    const size_t K = dirs.size() / 3;
    std::vector<uint16_t> codes(size_t(A) * K, kBlockedBit);  // [direction][active voxel]
    for (int a = 0; a < 3; ++a) {
        const std::vector<SweepDir> group = axis_group(g, dirs, a);
        if (group.empty()) continue;
        const Layout L = layout_for(g, a);
        std::vector<float> psig, pblk;
        const float* sg = sigma;
        const float* bl = blocked;
        if (a != 2) {
            psig.resize(size_t(V));
            pblk.resize(size_t(V));
            permute(g, L, sigma, psig.data());
            permute(g, L, blocked, pblk.data());
            sg = psig.data();
            bl = pblk.data();
        }
        const ActiveRows rows = active_rows(g, L, act);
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
    return codes;
}

}  // namespace hairusd
