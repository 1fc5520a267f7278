// Bake stage 7, the interpolation back to the control points (see interpolate.hpp).
//
// Hairs come in any order, so the corner records of successive points are far apart: each point's
// cell is found kAhead points early (kept in a small ring) and its corners are prefetched then.
// The sums' divisions and square roots, a long dependent chain per point, are finished kPending
// points at a time, so that the points' chains overlap (the arithmetic is the same).
#include "bake/interpolate.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

#include "common/parallel.hpp"

namespace hairusd {
namespace {

// Skin corners (used only by points sitting in skin, i.e. roots) weigh this
// much of their trilinear weight.
constexpr double kSkinCornerWeight = 0.5;
// Interpolated normals shorter than this (corner normals spread by more than
// ~90 degrees: opposite choices in a symmetric escape set, e.g. a ring under
// an overhang, whose mean would point through the overhang) take the nearest
// corner's normal instead, and count as fallback points.
constexpr double kMinInterpolatedLength = 0.7;

constexpr size_t kAhead = 8, kRing = 16;  // kRing > kAhead, a power of 2
constexpr size_t kPending = 16;

typedef double v2d __attribute__((vector_size(16)));

// A point's interpolation cell.
struct Cell {
    int64_t i0[3];  // lower interpolation corner
    double f[3];    // position within the cell, [0, 1)
    int own;        // the corner nearest the point: its own voxel
    bool finite;
};

[[gnu::always_inline]] inline void locate(const BakeGrid& g, const float* p, Cell& c) {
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
}

[[gnu::always_inline]] inline bool interior(const BakeGrid& g, const Cell& c) {
    return c.i0[0] >= 0 && c.i0[1] >= 0 && c.i0[2] >= 0 && c.i0[0] + 1 < g.n[0] && c.i0[1] + 1 < g.n[1] &&
           c.i0[2] + 1 < g.n[2];
}

// A point whose weighted sums are done, waiting for its divisions and square root.
struct Pending {
    v2d s01, s2t;  // weighted sums: n0 n1 | n2 tau
    double tw;
    float best_n[3];  // the heaviest corner's normal: the fallback
    size_t i;
};

// The weighted sums of one point over its usable corners.
struct Blend {
    double nv[3] = {0, 0, 0}, tau = 0, tw = 0, raw = 0, best_w = -1;
    int best = -1;
};

// The 8 corner records of a cell (corners outside the grid read as inside voxels). Returns whether
// all 8 are in the grid, free and escaping (most points).
[[gnu::always_inline]] inline bool corner_records(const BakeGrid& g, const VoxelRec* rec, const Cell& cell,
                                                  const int64_t corner_offset[8], VoxelRec cr[8]) {
    const int64_t* i0 = cell.i0;
    bool all_free = false;
    if (interior(g, cell)) {
        const VoxelRec* r0 = rec + g.index(i0[0], i0[1], i0[2]);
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
    return all_free;
}

// The general blend below with every corner taken at weight cw: the same sums in the same order,
// two lanes at a time (n0 n1 | n2 d), without its tests.
[[gnu::always_inline]] inline void blend_all_free(const VoxelRec cr[8], const double cw[8], Blend& s) {
    v2d s01 = {0, 0}, s2d = {0, 0};
    for (int c = 0; c < 8; ++c) {
        const double wc = cw[c];
        const v2d wv = {wc, wc};
        const v2d r01 = {double(cr[c].n[0]), double(cr[c].n[1])};
        const v2d r2d = {double(cr[c].n[2]), double(cr[c].d)};
        s01 += wv * r01;
        s2d += wv * r2d;
        s.raw += wc;
        if (wc > s.best_w) s.best_w = wc, s.best = c;
    }
    s.nv[0] = s01[0], s.nv[1] = s01[1], s.nv[2] = s2d[0], s.tau = s2d[1], s.tw = s.raw;
}

// Free voxels with an escape. A point sitting in skin (a root) also uses the skin voxels around it,
// at reduced weight: their escape from the centre ignores their own skin, and without them a root
// only sees voxels further out and gets too little depth.
[[gnu::always_inline]] inline void blend_usable(const VoxelRec cr[8], const double cw[8], bool in_skin, Blend& s) {
    for (int pass = 0; pass < 2; ++pass) {
        // pass 1 only when the raw weights of the usable corners vanish
        // (the point sits on a blocked voxel's centre): equal small weights
        const double floor_w = pass == 0 ? 0.0 : 1e-4;
        for (int c = 0; c < 8; ++c) {
            const float d = cr[c].d;
            const bool skin = d <= kRecSkinBase;
            if (!(d >= 0.f || (in_skin && skin))) continue;
            const double wc = (cw[c] + floor_w) * (skin ? kSkinCornerWeight : 1.0);
            s.raw += cw[c];
            s.nv[0] += wc * cr[c].n[0];
            s.nv[1] += wc * cr[c].n[1];
            s.nv[2] += wc * cr[c].n[2];
            s.tau += wc * (skin ? kRecSkinBase - d : d);
            s.tw += wc;
            if (wc > s.best_w) s.best_w = wc, s.best = c;
        }
        if (s.best < 0 || s.raw > 1e-6) break;
        s.nv[0] = s.nv[1] = s.nv[2] = s.tau = s.tw = s.raw = 0;
        s.best_w = -1;
        s.best = -1;
    }
}

// Normalises the pending points' sums into their outputs.
[[gnu::always_inline]] inline void finish(const Pending* pending, size_t np, float* normals, float* depth,
                                          PointCounts& pc) {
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
}

// Points [b, e).
PointCounts interpolate_range(const BakeGrid& g, const VoxelRec* rec, float max_depth, const float* points,
                              size_t b, size_t e, float* normals, float* depth) {
    const int64_t sy = g.n[0], sz = g.n[0] * g.n[1];
    const int64_t corner_offset[8] = {0, 1, sy, sy + 1, sz, sz + 1, sy + sz, sy + sz + 1};
    PointCounts pc;
    Cell ring[kRing];
    auto ahead = [&](size_t j) {
        Cell& c = ring[j % kRing];
        locate(g, points + 3 * j, c);
        if (!c.finite || !interior(g, c)) return;
        const VoxelRec* r = rec + g.index(c.i0[0], c.i0[1], c.i0[2]);
        for (const VoxelRec* q : {r, r + sy, r + sz, r + sy + sz}) {
            __builtin_prefetch(q);
            __builtin_prefetch(q + 1);
        }
    };
    Pending pending[kPending];
    size_t np = 0;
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
        const double* f = cell.f;
        const int own = cell.own;
        VoxelRec cr[8];
        double cw[8];
        const double g0[2] = {1 - f[0], f[0]}, g1[2] = {1 - f[1], f[1]}, g2[2] = {1 - f[2], f[2]};
        for (int c = 0; c < 8; ++c) cw[c] = g0[c & 1] * g1[(c >> 1) & 1] * g2[c >> 2];
        const bool all_free = corner_records(g, rec, cell, corner_offset, cr);
        const bool in_skin = cr[own].d <= kRecSkinBase || cr[own].d == kRecSkinBlocked;
        pc.skin += in_skin;
        Blend s;
        if (all_free)
            blend_all_free(cr, cw, s);  // the eight trilinear weights sum to 1: no fallback pass
        else
            blend_usable(cr, cw, in_skin, s);
        if (s.best < 0) {
            // enclosed: least tau ignoring skin from the own voxel, the grid's deepest tau
            out[0] = cr[own].n[0], out[1] = cr[own].n[1], out[2] = cr[own].n[2];
            depth[i] = max_depth;
            ++pc.enclosed;
            continue;
        }
        Pending& q = pending[np++];
        q.s01 = v2d{s.nv[0], s.nv[1]}, q.s2t = v2d{s.nv[2], s.tau}, q.tw = s.tw;
        q.best_n[0] = cr[s.best].n[0], q.best_n[1] = cr[s.best].n[1], q.best_n[2] = cr[s.best].n[2];
        q.i = i;
        if (np == kPending) finish(pending, np, normals, depth, pc), np = 0;
    }
    finish(pending, np, normals, depth, pc);
    return pc;
}

}  // namespace

PointCounts interpolate_points(const BakeGrid& g, const VoxelRec* rec, float max_depth, const float* points,
                               size_t n, float* normals, float* depth) {
    std::vector<PointCounts> counts(worker_count());
    parallel_for_dynamic(n, size_t(1) << 16, [&](size_t b, size_t e, unsigned w) {
        const PointCounts pc = interpolate_range(g, rec, max_depth, points, b, e, normals, depth);
        counts[w].enclosed += pc.enclosed;
        counts[w].fallback += pc.fallback;
        counts[w].skin += pc.skin;
        counts[w].invalid += pc.invalid;
    });
    PointCounts total;
    for (const PointCounts& pc : counts) {
        total.enclosed += pc.enclosed;
        total.fallback += pc.fallback;
        total.skin += pc.skin;
        total.invalid += pc.invalid;
    }
    return total;
}

}  // namespace hairusd
