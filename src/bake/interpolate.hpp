// Bake stage 7, the interpolation back to the control points: each point mixes the records of the
// 8 voxel centres around it (trilinear weights) that are free and escape; a point sitting in a
// skin voxel (a root) also mixes the skin voxels around it that escape from their centre, at
// reduced weight. No such corner: the point is enclosed (normal = its own voxel's least-tau
// direction ignoring skin, depth = the grid's largest escape depth).
#pragma once
#include <cstddef>
#include <cstdint>

#include "bake/estimator.hpp"
#include "bake/grid.hpp"

namespace hairusd {

struct PointCounts {
    int64_t enclosed = 0;  // no usable corner
    int64_t fallback = 0;  // corner normals cancelled: the heaviest corner's normal
    int64_t skin = 0;      // in a skin voxel
    int64_t invalid = 0;   // non-finite coordinates: normal (0, 0, 1), depth 0
};

// rec: the grid's V voxel records (estimate_voxels); points: n x 3. Writes normals (n x 3, unit)
// and depth (n), always finite. Threaded over points.
PointCounts interpolate_points(const BakeGrid& g, const VoxelRec* rec, float max_depth, const float* points,
                               size_t n, float* normals, float* depth);

}  // namespace hairusd
