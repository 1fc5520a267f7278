// Deep shadow map stage 2b, compression (Lokovic & Veach 2000, section 4.2): one map pixel's
// transmittance step function, as the raster's transmittance resolve leaves it (the transmittance
// behind each fragment in depth order, 1 in front of the first), turned into the few vertices of a
// piecewise-linear function that stays within eps of it at every depth. Called by the resolve
// (raster/resolve_transmittance.cpp) per pixel, so that the raw nodes of a pixel never outlive it.
#pragma once
#include <cstddef>
#include <vector>

namespace hairusd {

// Appends to (out_depth, out_t) the vertices of a piecewise-linear function within eps of the step
// function "1 in front of depth[0]; t[i] from depth[i] to depth[i + 1]; t[n - 1] behind": evaluated
// by eval_piecewise_linear, |compressed(z) - step(z)| <= eps at every z (two vertices at one depth
// are a jump). Depths must be non-decreasing; n == 0 appends nothing. Returns the vertices appended.
size_t compress_transmittance(const float* depth, const float* t, size_t n, float eps, std::vector<float>& out_depth,
                              std::vector<float>& out_t);

// The piecewise-linear function of vertices (depth[k], t[k]) at z: 1 in front of the first vertex,
// linear between vertices (the later one at equal depths), the last value behind the last.
float eval_piecewise_linear(const float* depth, const float* t, size_t n, float z);

// The raw step function of the resolve's nodes at z (see compress_transmittance).
float eval_step(const float* depth, const float* t, size_t n, float z);

}  // namespace hairusd
