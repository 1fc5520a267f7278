// Tessellation: motion blur's time sampling (HairMotion, hair_input.hpp). How many copies a curve is
// drawn as (from its screen-space motion over the shutter, so that hair moving less than a step costs
// nothing extra), at which shutter time each copy is drawn, and where a shutter time falls between the
// prim's keys. The curve's rows are then loaded at that time (CurveRows::load_at) and every later
// stage runs unchanged on each copy.
#pragma once
#include <cstddef>
#include <cstdint>

#include "common/view.hpp"
#include "tessellate/hair_input.hpp"

namespace hairusd {

// A shutter time between two of the motion's keys: key `key` blended towards key + 1 by f in [0, 1].
struct ShutterTime {
    int key = 0;
    float f = 0.f;
};

// The keys around shutter fraction tau (clamped to the keys' span).
ShutterTime shutter_time(const HairMotion& m, float tau);

// The copies a curve of n points from point offset `off` is drawn as: one per step_px of the longest
// screen-space path of its control points through the keys, at least 1, at most max_copies. A point
// that does not project at some key (behind the camera) counts the path between the keys it projects at.
int motion_copies(const HairMotion& m, size_t off, int n, const ViewParams& view);

// The shutter fraction of copy k of `copies` of hair `id`: the shutter's centre for one copy; else
// (k + xi) / copies with one offset xi in [0, 1) per hair (a hash of its id), evenly spaced over the
// shutter and not lined up with the neighbouring hairs' copies.
float copy_time(int32_t id, int k, int copies);

}  // namespace hairusd
