// Bake stage 1, the grid: the valid points' bounding box, the voxel size and the grid's dimensions
// and origin, checked against the memory the bake may use. Every later stage works on this grid.
#pragma once
#include <cmath>
#include <cstddef>
#include <cstdint>

#include "bake/bake.hpp"

namespace hairusd {

// Voxel grid: voxel (x, y, z) is the cube origin + h * [x, x+1) x [y, y+1) x [z, z+1); arrays over
// it are laid out canonically, index x + nx * (y + ny * z).
struct BakeGrid {
    int64_t n[3] = {0, 0, 0};
    double origin[3] = {0, 0, 0};
    double h = 0, inv_h = 0;  // voxel size and its inverse (1.0 / h)
    int64_t voxels() const { return n[0] * n[1] * n[2]; }
    int64_t index(int64_t x, int64_t y, int64_t z) const { return x + n[0] * (y + n[1] * z); }
};

// Bytes the whole bake may use for its grids; larger grids are refused.
constexpr double kBakeMemoryLimit = 6.0 * (1ull << 30);

inline bool finite3(const float* p) {
    return std::isfinite(p[0]) && std::isfinite(p[1]) && std::isfinite(p[2]);
}

// floor() without a libm call (baseline x86-64 has no roundsd); |x| < 2^62.
inline double fast_floor(double x) {
    const double t = double(int64_t(x));
    return t > x ? t - 1.0 : t;
}

// A point's weight as the bake counts it: non-finite or negative weights count as 0.
inline float clean_weight(float w) { return (std::isfinite(w) && w > 0.f) ? w : 0.f; }

// What the grid is sized from: the finite points' box, their largest coordinate magnitude and
// largest (clean) weight, and how many points are finite.
struct PointBounds {
    double lo[3], hi[3];
    double max_abs = 0, max_weight = 0;
    int64_t valid = 0;
};

// One threaded pass over the points (n x 3) and weights (n).
PointBounds point_bounds(const float* points, const float* weights, size_t n);

// The grid of params.resolution voxels along the box's longest axis (at least one voxel per axis),
// params.padding empty voxels on every side, centred on the box. A box of (nearly) zero size gets a
// voxel size from the coordinates' magnitude or the hair's own scale. Needs bounds.valid > 0.
// Throws std::invalid_argument when the grid would need more than kBakeMemoryLimit.
BakeGrid bake_grid(const PointBounds& bounds, const BakeParams& params);

}  // namespace hairusd
