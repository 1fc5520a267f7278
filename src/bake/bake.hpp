// Self-shadow bake (the seed's "normal and depth at each control point"): all
// points go into one voxel grid of extinction, skin triangles (and the inside of
// closed skin) block, and one semi-Lagrangian sweep per direction gives, for
// every voxel at once, the optical depth from the voxel centre to the grid exit.
// The least-depth direction per voxel is then interpolated to the points.
//
// Units: a point's weight is the hair area it stands for (segment length x
// width). A voxel's extinction is sigma = (pi/4) * sum(weights) / voxel volume
// (mean projected area of randomly oriented thin cylinders), so the optical
// depth tau = integral of sigma ds is absolute; depth is NOT normalised here.
//
// bake_self_shadow runs the stages in order, one file each in src/bake:
//   grid.hpp         bounds of the finite points, voxel size, dimensions
//   deposit.hpp      extinction per voxel, and which octants hold points
//   skin.hpp         skin voxels and the inside of closed skin
//   active.hpp       the voxels some point interpolates from
//   sweep.hpp        per direction, every active voxel's tau and escape
//   estimator.hpp    per active voxel, the escape normal and depth
//   interpolate.hpp  per point, the mix of its 8 surrounding voxels
#pragma once
#include <cstddef>
#include <cstdint>
#include <vector>

namespace hairusd {

struct BakeParams {
    int resolution = 64;  // voxels along the longest axis of the points' bounding box
    int directions = 64;  // Fibonacci-sphere directions, 1..kMaxBakeDirections
    int padding = 2;      // empty voxels added around the points' bounding box
    bool debug = false;   // also return the per-voxel, per-direction optical depths
};

// The escape normal of a voxel is not the bare least-tau direction: on sparse
// or thin hair many directions tie near the minimum and the argmin jumps
// between them by a sample spacing (~25 degrees at K = 64). It is a soft
// minimum over the escape directions (those that do not pass through skin):
//  - weights w = exp(-(tau - tau_min) / T), T = kBakeSoftAbs + kBakeSoftRel * tau_min
//    (tau is absolute optical depth, so T = 0.2 means "transmittance within ~20%");
//  - anchor: the escape direction with the largest w summed over its sampled
//    neighbours (blocked neighbours count zero, so it keeps off the escape
//    set's edge);
//  - mean shift: the direction moves to the w-weighted mean of the directions
//    within kBakeConeDeg of it, up to 2 times, each step kept only if the 3
//    sampled directions nearest the new direction all escape (so it stays in
//    the escape set where that set is not convex, e.g. a ring under an
//    overhang, whose plain mean would point through the overhang);
//  - depth: tau interpolated at the normal from the escape directions within
//    1.5 sample spacings, and never below tau_min.
constexpr double kBakeSoftAbs = 0.2;
constexpr double kBakeSoftRel = 0.5;
constexpr double kBakeConeDeg = 90.0;

constexpr int kMaxBakeDirections = 8192;
constexpr int kMaxBakeResolution = 4096;

// What a bake did, beside its per-point results.
struct BakeStats {
    int64_t grid[3] = {0, 0, 0};
    double origin[3] = {0, 0, 0};
    double voxel_size = 0;
    int64_t skin_voxels = 0;      // voxels the triangles touch
    int64_t inside_voxels = 0;    // non-skin voxels the boundary flood fill does not reach
    int64_t enclosed_points = 0;  // no escape around the point: fallback normal, depth = max tau
    int64_t fallback_points = 0;  // interpolated normal cancelled (corners disagree): nearest corner
    int64_t skin_points = 0;      // points in a skin voxel (roots): skin voxels join their interpolation
    int64_t invalid_points = 0;   // NaN/inf coordinates: normal (0,0,1), depth 0
    double max_depth = 0;         // largest escapable tau in the grid (the enclosed depth)
    int directions = 0;
    int64_t active_voxels = 0;    // voxels next to a point (the ones that keep results)
};

// With BakeParams::debug: per active voxel, its canonical index (x + nx*(y + ny*z)), its tau per
// direction ([voxel][direction], inf: no escape) and its escape normal and depth (-1: no escape).
struct BakeDebug {
    std::vector<int64_t> voxels;
    std::vector<float> tau, normal, depth;
};

struct BakeResult {
    BakeStats stats;
    BakeDebug debug;  // empty without BakeParams::debug
};

// Throws std::invalid_argument naming the first parameter out of its range.
void check_bake_params(const BakeParams& params);

// The K deterministic unit directions (Fibonacci sphere), xyz interleaved.
std::vector<double> bake_directions(int k);

// points: n x 3; weights: n; tris: t x 3 x 3 (world space). Writes normals
// (n x 3, unit) and depth (n, >= 0), always finite. Per point: the trilinear
// mix of the 8 surrounding voxel centres that are free (not skin, not inside
// closed skin) and escape; a point sitting in a skin voxel (a root) also mixes
// skin voxels that escape from their centre (their own skin ignored). No such
// corner: enclosed (normal = least tau direction ignoring skin, depth =
// max_depth). NaN/inf points: normal (0,0,1), depth 0, ignored in the grid.
// Non-finite or negative weights count as 0. Throws std::invalid_argument on
// bad parameters or a grid that would not fit in memory.
BakeResult bake_self_shadow(const float* points, const float* weights, size_t n, const float* tris,
                            size_t t, const BakeParams& params, float* normals, float* depth);

}  // namespace hairusd
