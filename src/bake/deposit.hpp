// Bake stage 2, the extinction grid: every finite point's weight (the hair area it stands for) is
// added to the voxel it lies in, sigma = (pi/4) * sum(weights) / voxel volume, and the octants of
// each voxel that hold a point are recorded (they say which voxels the points interpolate from).
#pragma once
#include <cstddef>
#include <cstdint>
#include <vector>

#include "bake/grid.hpp"

namespace hairusd {

struct Extinction {
    std::vector<float> sigma;  // per voxel (canonical layout), at most kBakeMaxSigma
    // per voxel: bit x + 2y + 4z set when a point lies in that octant (1 = upper half on the axis)
    std::vector<uint8_t> occupancy;
};

// Keeps sums of sigma * path length finite in the sweep.
constexpr double kBakeMaxSigma = 1e30;

// Points outside the grid go to its nearest edge voxel; non-finite points are left out. Threaded
// over partial grids, summed in double in a fixed order (the result does not depend on timing).
Extinction deposit_extinction(const BakeGrid& g, const float* points, const float* weights, size_t n);

}  // namespace hairusd
