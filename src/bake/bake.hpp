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
#pragma once
#include <cstddef>
#include <cstdint>
#include <vector>

namespace hairusd {

struct BakeParams {
    int resolution = 64;  // voxels along the longest axis of the points' bounding box
    int directions = 64;  // Fibonacci-sphere directions, 1..kMaxBakeDirections
    int padding = 2;      // empty voxels added around the points' bounding box
};

constexpr int kMaxBakeDirections = 8192;
constexpr int kMaxBakeResolution = 4096;

struct BakeResult {
    int64_t grid[3] = {0, 0, 0};
    double origin[3] = {0, 0, 0};
    double voxel_size = 0;
    int64_t skin_voxels = 0;      // voxels the triangles touch
    int64_t inside_voxels = 0;    // non-skin voxels the boundary flood fill does not reach
    int64_t enclosed_points = 0;  // no escape around the point: fallback normal, depth = max tau
    int64_t fallback_points = 0;  // interpolated normal cancelled: nearest voxel's normal
    int64_t skin_points = 0;      // only skin voxels around: their escape (own skin ignored)
    int64_t invalid_points = 0;   // NaN/inf coordinates: normal (0,0,1), depth 0
    double max_depth = 0;         // largest escapable tau in the grid (the enclosed depth)
    int directions = 0;
};

// The K deterministic unit directions (Fibonacci sphere), xyz interleaved.
std::vector<double> bake_directions(int k);

// points: n x 3; weights: n; tris: t x 3 x 3 (world space). Writes normals
// (n x 3, unit) and depth (n). Throws std::invalid_argument on bad parameters
// or a grid that would not fit in memory.
BakeResult bake_self_shadow(const float* points, const float* weights, size_t n, const float* tris,
                            size_t t, const BakeParams& params, float* normals, float* depth);

}  // namespace hairusd
