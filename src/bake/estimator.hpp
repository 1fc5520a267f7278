// Bake stage 6, the estimator: each active voxel's K sweep codes become one escape normal and
// depth (the soft minimum described in bake.hpp), stored as the record the interpolation reads.
#pragma once
#include <cstdint>
#include <vector>

#include "bake/bake.hpp"
#include "bake/skin.hpp"
#include "common/huge_pages.hpp"

namespace hairusd {

// What the points read of a voxel: normal and depth, the class encoded in d.
//   d >= 0: free voxel with an escape; d <= -4: skin voxel with an escape
//   (depth -d - 4); d = -1 / -2 / -3: free / skin / inside voxel without an
//   escape, n = least tau direction ignoring skin (the enclosed fallback).
struct VoxelRec {
    float n[3];
    float d;
};
constexpr float kRecFreeBlocked = -1.f, kRecSkinBlocked = -2.f, kRecInside = -3.f, kRecSkinBase = -4.f;

// The d of a voxel of class cls (kVoxelFree, kVoxelSkin, kVoxelInside) whose estimate escaped
// with `depth`, or did not escape.
inline float voxel_record_d(bool escaped, float depth, uint8_t cls) {
    if (escaped) return cls == kVoxelFree ? depth : kRecSkinBase - depth;
    return cls == kVoxelFree ? kRecFreeBlocked : (cls == kVoxelSkin ? kRecSkinBlocked : kRecInside);
}

// A record's depth: -1 for a voxel without an escape.
inline float voxel_record_depth(const VoxelRec& r) {
    return r.d >= 0.f ? r.d : (r.d <= kRecSkinBase ? kRecSkinBase - r.d : -1.f);
}

// codes: [direction][active index] (sweep_directions), dirs the K directions they were swept along
// (bake_directions(K): the estimator's neighbourhoods assume its even spacing), active_voxel: the
// voxel of each active index, cls: per voxel of the V. Returns V records; voxels that are not active
// stay {(0, 0, 1), kRecInside}.
HugeVector<VoxelRec> estimate_voxels(size_t V, const uint16_t* codes, const std::vector<uint32_t>& active_voxel,
                                     const uint8_t* cls, const std::vector<double>& dirs);

// The largest escape depth over the active voxels (0 without one): the enclosed points' depth.
float max_escape_depth(const HugeVector<VoxelRec>& rec, const std::vector<uint32_t>& active_voxel);

// The debug arrays (see BakeDebug): per active voxel its index, its tau per direction (inf where
// blocked) and its record's normal and depth.
void estimator_debug(const uint16_t* codes, int K, const std::vector<uint32_t>& active_voxel,
                     const HugeVector<VoxelRec>& rec, BakeDebug& out);

}  // namespace hairusd
