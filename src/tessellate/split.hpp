// Tessellation stage 3a: the adaptive split (Neulander & van de Panne). Each segment's Bezier
// control points are projected, and the segment gets the pieces its projected deviation from its
// chord needs (a cubic stays within 3/4 of its control polygon's distance from the chord, and that
// deviation falls as 1/n^2 with n pieces), and no piece longer on screen than max_piece_px (the
// shading is per vertex). Segments partly behind the camera get a modest fixed split. The plan
// keeps what the merge (merge.hpp) needs: the screen control points, chord directions and the
// self-shadow optical depth at the segment boundaries; and the hull for the exact occlusion test.
#pragma once
#include <vector>

#include "common/view.hpp"
#include "tessellate/curve_rows.hpp"
#include "tessellate/occlusion.hpp"

namespace hairusd {

struct SegmentPlan {
    std::vector<double> screen;  // 8 per segment: the Bezier control points x0 y0 .. x3 y3 in pixels
    std::vector<int> nsub;       // pieces per segment
    std::vector<char> ok;        // all four control points projected
    std::vector<float> dir;      // 3 per segment: the unit camera-space chord
    std::vector<float> tau;      // the self-shadow optical depth at the segment boundaries (empty: no limit)
    ScreenHull hull;             // for the exact occlusion test (hull.ok false: none)
};

// Plans the loaded curve's segments. `optical`: the curve's self-shadow optical-depth scale (its
// material's); the tau limit applies when adaptive and the batch is baked.
void plan_segments(const HairInput& in, const TessellateOptions& opt, const CurveRows& rows, float optical,
                   const ViewParams& view, SegmentPlan& plan);

}  // namespace hairusd
