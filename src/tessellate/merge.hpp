// Tessellation stage 3b: the samples from the split's plan. A segment that needs pieces gets them;
// runs of segments that need none are merged into one piece while the merged stretch stays within
// the tolerance of its chord and no longer than max_piece_px (short hairs made of many control
// points would otherwise cost a vertex per control point, however small they are on screen), its
// direction within about 10 degrees of the first segment's, and its self-shadow attenuation
// within 0.02 of linear.
#pragma once
#include <vector>

#include "tessellate/curve_rows.hpp"
#include "tessellate/split.hpp"

namespace hairusd {

// The segment index e > s up to which segments s .. e-1 (each fine as one piece, all projected)
// can be drawn as a single piece (see merge.cpp).
int mergeable_run(const double* screen, const float* dir, const float* tau, const int* nsub, const char* ok, int s,
                  int nseg, double tol, double max_len, double min_cos, double max_shadow_error);

// The loaded curve's samples, root to tip, from its plan (replacing `samples`).
void plan_samples(const TessellateOptions& opt, const CurveRows& rows, const SegmentPlan& plan,
                  std::vector<Sample>& samples);

}  // namespace hairusd
