// Tessellation stage 2: occlusion culling. A hair wholly behind the opaque mesh layer is dropped
// before it is shaded, by two tests that pad their screen bounds alike (ribbon_hidden):
//   early  from the curve's rows alone (before any sample): every Bezier control point lies in the
//          rows' camera-space box (grown by a sixth of its extent for Catmull-Rom's inner points), so
//          the box's screen bounds and nearest depth bound the hull's;
//   exact  from the hull of the projected Bezier control points that the split stage gathers
//          (ScreenHull), widened by the samples' largest width.
// The exact test must never hide less than the early one assumes: both take ribbon_hidden.
#pragma once
#include <cstdint>
#include <vector>

#include "common/view.hpp"
#include "raster/mesh_layer.hpp"
#include "tessellate/curve_rows.hpp"

namespace hairusd {

// The screen bounds and nearest depth of a curve's projected Bezier control points; `ok` is false
// once a point fails to project (or when there is no occluder to test against).
struct ScreenHull {
    bool ok = false;
    double x0 = 1e300, y0 = 1e300, x1 = -1e300, y1 = -1e300, z = 1e300;
    void reset(bool test) {
        ok = test;
        x0 = 1e300, y0 = 1e300, x1 = -1e300, y1 = -1e300, z = 1e300;
    }
    void add(double x, double y, double d) {
        x0 = std::min(x0, x); x1 = std::max(x1, x);
        y0 = std::min(y0, y); y1 = std::max(y1, y);
        z = std::min(z, d);
    }
};

// True when the occluder is nearer than `zmin` everywhere a ribbon could draw whose centre line lies
// within screen bounds [x0, x1] x [y0, y1]: the bounds grown by its largest half-width (`wmax` world
// units at `scale` pixels per unit over sx) or half the minimum width, and the joints' reach.
bool ribbon_hidden(const MeshLayer& occluder, const ViewParams& view, double x0, double y0, double x1, double y1,
                   double zmin, double wmax, double scale, float min_width_px);

// The early test of the loaded curve (in.occluder set), its widths scaled by `width_scale`. False
// whenever the box is not wholly in front of the camera, anything is not finite, or the widths are
// not known from the rows (varying widths): the exact test decides then.
bool early_occluded(const HairInput& in, const CurveRows& rows, const PrimvarSampler& widths, float width_scale,
                    float min_width_px, const ViewParams& view);

// The exact test of a curve whose hull the split stage gathered and whose samples are `samples`.
bool hull_occluded(const HairInput& in, const ScreenHull& hull, const PrimvarSampler& widths,
                   const std::vector<Sample>& samples, float width_scale, float min_width_px, const ViewParams& view);

}  // namespace hairusd
