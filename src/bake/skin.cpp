// Bake stage 3, the skin voxels (see skin.hpp): triangle-box overlap by separating axes, threaded
// over z-slabs; the flood fill from the boundary; the final classes and counts.
#include "bake/skin.hpp"

#include <algorithm>

#include "common/parallel.hpp"

namespace hairusd {
namespace {

// Flood fill's mark for "reached from the boundary" (a free voxel outside any closed skin).
constexpr uint8_t kReached = 3;

// Whether the triangle P (grid coordinates, edges E, normal nrm) overlaps the box of half-size hs
// around c: no separating axis among the box's faces, the triangle's plane and the 9 edge x box
// axis cross products (Akenine-Moller).
inline bool triangle_overlaps_box(const double P[3][3], const double E[3][3], const double nrm[3],
                                  const double c[3], double hs) {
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
    return !sep;
}

// Sets blk to kVoxelSkin on every voxel a triangle touches.
void voxelise_triangles(const BakeGrid& g, const float* tris, size_t t, uint8_t* blk) {
    // each triangle in grid coordinates and its voxel range (empty when non-finite or outside)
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
                        if (triangle_overlaps_box(P, E, nrm, c, hs)) blk[vi] = kVoxelSkin;
                    }
        }
    }, 1);
}

// Marks kReached on every non-skin voxel 6-connected to the grid's boundary through non-skin.
void flood_from_boundary(const BakeGrid& g, uint8_t* blk) {
    const int64_t V = g.voxels();
    std::vector<uint32_t> queue;
    queue.reserve(size_t(std::min<int64_t>(V, 1 << 22)));
    auto seed = [&](int64_t vi) {
        if (blk[vi] == 0) {
            blk[vi] = kReached;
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

}  // namespace

SkinVoxels skin_voxels(const BakeGrid& g, const float* tris, size_t t) {
    const int64_t V = g.voxels();
    SkinVoxels sk;
    sk.cls.assign(size_t(V), kVoxelFree);
    uint8_t* blk = sk.cls.data();
    if (t > 0) voxelise_triangles(g, tris, t, blk);
    flood_from_boundary(g, blk);
    // reached -> free, skin stays skin, free but unreached -> inside
    sk.blocked.resize(size_t(V));
    float* blocked = sk.blocked.data();
    const unsigned workers = worker_count();
    std::vector<int64_t> cs(workers, 0), ci(workers, 0);
    parallel_for(size_t(V), [&](size_t b, size_t e, unsigned w) {
        int64_t s = 0, in = 0;
        for (size_t v = b; v < e; ++v) {
            uint8_t c = blk[v];
            c = c == kVoxelSkin ? kVoxelSkin : (c == kReached ? kVoxelFree : kVoxelInside);
            s += c == kVoxelSkin;
            in += c == kVoxelInside;
            blk[v] = c;
            blocked[v] = c ? 1.f : 0.f;
        }
        cs[w] = s;
        ci[w] = in;
    });
    for (unsigned w = 0; w < workers; ++w) {
        sk.skin += cs[w];
        sk.inside += ci[w];
    }
    return sk;
}

}  // namespace hairusd
