// Hair length per control point, the bake's measure of how much hair a point stands for.
#pragma once
#include <cstddef>
#include <cstdint>

namespace hairusd {

// out[i] = half the length of each polyline segment that touches point i (segments never join two
// curves; a segment with a non-finite end counts 0). Threaded over curves.
void point_length_shares(const float* points, const int32_t* counts, size_t curves, float* out);

// The bake's point weights in one pass: out[i] = (share_i * max(widths[i], 0)) * scale, in float32
// and in that order (the same values as numpy's lengths * np.maximum(widths, 0) * np.float32(scale)).
void point_hair_areas(const float* points, const int32_t* counts, size_t curves, const float* widths,
                      float scale, float* out);

}  // namespace hairusd
