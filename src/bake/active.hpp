// Bake stage 4, the active voxels: the voxel centres some point interpolates from (the 8 around
// it). Only these keep the sweep's results, which is what keeps the bake's memory at
// 2 bytes x directions per voxel next to hair rather than per voxel of the grid.
#pragma once
#include <cstdint>
#include <vector>

#include "bake/grid.hpp"

namespace hairusd {

struct ActiveVoxels {
    std::vector<int32_t> map;      // per voxel (canonical): its active index, or -1
    std::vector<uint32_t> voxels;  // per active index, in canonical order: the voxel
    int64_t count() const { return int64_t(voxels.size()); }
};

// occupancy: the deposit's per-voxel octant bits (Extinction::occupancy).
ActiveVoxels active_voxels(const BakeGrid& g, const uint8_t* occupancy);

}  // namespace hairusd
