// Bake stage 3, the skin voxels: the voxels the skin triangles touch (a conservative triangle-box
// overlap test, so that a closed surface's voxels are 26-separating) and the inside of closed skin
// (the non-skin voxels a 6-connected flood fill from the grid's boundary does not reach). Both
// block escape; the sweep reads them as its second channel.
#pragma once
#include <cstddef>
#include <cstdint>
#include <vector>

#include "bake/grid.hpp"

namespace hairusd {

// Voxel classes (the values of SkinVoxels::cls).
constexpr uint8_t kVoxelFree = 0, kVoxelSkin = 1, kVoxelInside = 2;

struct SkinVoxels {
    std::vector<uint8_t> cls;     // per voxel: kVoxelFree, kVoxelSkin or kVoxelInside
    std::vector<float> blocked;   // per voxel: 1 for skin and inside, else 0 (the sweep's input)
    int64_t skin = 0, inside = 0;  // voxel counts of the two blocking classes
};

// tris: t x 3 x 3 floats (world space); triangles with a non-finite vertex are ignored.
SkinVoxels skin_voxels(const BakeGrid& g, const float* tris, size_t t);

}  // namespace hairusd
