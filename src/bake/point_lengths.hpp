// Hair length per control point, the bake's measure of how much hair a point stands for.
#pragma once
#include <cstddef>
#include <cstdint>

namespace hairusd {

// out[i] = half the length of each polyline segment that touches point i (segments never join two
// curves; a segment with a non-finite end counts 0). Threaded over curves.
void point_length_shares(const float* points, const int32_t* counts, size_t curves, float* out);

}  // namespace hairusd
