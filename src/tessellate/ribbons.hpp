// Tessellation of curves into camera-facing ribbons, shaded at their vertices.
//
// Each curve becomes strips of screen-space vertices (x, y in pixels, depth,
// half-width in pixels); consecutive vertices of a strip bound one trapezoid.
// Subdivision is adaptive (Neulander & van de Panne): a cubic segment is split
// until its projected deviation from the chord is below a tolerance in pixels,
// so straight or small hairs get few pieces. Shading (Kajiya-Kay with the
// sphere self-shadow model) is evaluated per vertex, as the seed does.
//
// The driver (ribbons.cpp) runs each curve through the stages, in chunks on the workers:
//   material.hpp    1. the curve's material (hairtype rows, per-curve attributes, filter weight)
//   curve_rows.hpp     its rows in camera space, and the samples evaluated from them
//   occlusion.hpp   2. early occlusion from the rows' box (and 3c, the exact test from the hull)
//   split.hpp       3a. the adaptive split of each segment, projected
//   merge.hpp       3b. merged runs, and the samples
//   strips.hpp      4. strips of ribbon vertices, cut at the near plane
//   shade_step.hpp  5. the vertices shaded in batches
#pragma once
#include <vector>

#include "common/records.hpp"
#include "common/ribbon_buffer.hpp"
#include "tessellate/hair_input.hpp"

namespace hairusd {

// Appends the ribbons of every curve of `in` to `out` (parts in curve order) and adds to `stats`.
void tessellate_and_shade(const HairInput& in, const TessellateOptions& opt, const ViewParams& view,
                          const std::vector<LightParams>& lights, Ribbons& out, TessellateStats& stats);

}  // namespace hairusd
