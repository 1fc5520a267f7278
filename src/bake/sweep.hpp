// Bake stage 5, the sweep: for each direction, the optical depth from every voxel centre to the
// grid's exit and whether the beam escapes the skin, kept for the active voxels as 16-bit codes.
//
// For a direction d with dominant axis a (|d_a| largest), a ray from a voxel centre reaches the
// next plane perpendicular to a after a path of L = h / |d_a|, at a point offset by d_b/|d_a| and
// d_c/|d_a| voxels (both in [-1, 1]) in the two other axes. So, visiting planes from the exit side,
//   T(v) = sigma(v) L + bilinear(T, previous plane, v + d L)
// gives every voxel the optical depth to the grid exit at once (O(voxels) per direction; the
// bilinear weights are the same for the whole sweep; outside the grid T = 0). The value reported
// for v counts its own voxel as half a step: tau = sigma(v) L/2 + T_up. Planes perpendicular to a
// are made contiguous by a permuted copy of the grid.
//
// Skin is a second channel: B(v) = max(blocked(v), bilinear(B, upstream)) is the fraction of the
// (numerically diffused) beam that hits skin or the inside of closed skin; a direction escapes
// when B_up < 0.5. Tracking blocking as a fraction rather than as an infinite tau keeps the skin's
// shadow edge where the ray is (the scheme's diffusion blurs it symmetrically) instead of letting
// it grow by a voxel per plane. Through a closed surface B stays exactly 1: the stencil's paths
// are 26-connected and a conservative (triangle-box overlap) voxelisation is 26-separating. The
// own voxel's skin is left out of the test (B_up, not B(v)), so a skin voxel's value is "escape
// from its centre, own skin ignored": that is what hair roots sitting in skin voxels use.
//
// Threads: directions are independent, so workers take whole directions (each writes its own row
// of codes); a plane is too little work to hand to threads plane by plane.
#pragma once
#include <cstdint>
#include <cstring>
#include <vector>

#include "bake/active.hpp"
#include "bake/grid.hpp"

namespace hairusd {

// A voxel's result for one direction in 16 bits: tau as a bfloat16 (upper 16 bits of the float,
// rounded to nearest even; tau >= 0 so its sign bit is free) and, in the sign bit, "blocked": the
// ray does not escape (its tau still counts for the enclosed fallback, the least tau ignoring skin).
constexpr uint16_t kBlockedBit = 0x8000;
// Reported taus are clamped here, so that their codes stay finite bfloat16 values.
constexpr float kMaxTau = 1e37f;

inline uint16_t tau_code(float tau) {
    uint32_t u;
    std::memcpy(&u, &tau, sizeof u);
    return uint16_t((u + 0x7FFFu + ((u >> 16) & 1u)) >> 16);
}
inline float code_tau(uint16_t c) {
    uint32_t u = uint32_t(c) << 16;
    float f;
    std::memcpy(&f, &u, sizeof f);
    return f;
}

// Throws std::invalid_argument when the codes of `active` voxels x k directions (and, with debug,
// their float copies) would need more than kBakeMemoryLimit.
void check_sweep_memory(int64_t active, int k, bool debug);

// sigma, blocked: per voxel, canonical layout (Extinction::sigma, SkinVoxels::blocked); dirs: k unit
// directions, xyz interleaved. Returns the codes, [direction][active index].
std::vector<uint16_t> sweep_directions(const BakeGrid& g, const float* sigma, const float* blocked,
                                       const ActiveVoxels& active, const std::vector<double>& dirs);

}  // namespace hairusd
