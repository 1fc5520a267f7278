// The raster: hair ribbons rasterised and composited in exact front-to-back order over opaque meshes.
// Its stages, one file each: 1. binning.hpp (segments into 32x32 tile bins); then per tile, in
// parallel (tile_raster.hpp): the bin sorted by depth and drawn front to back through 2. the span
// walk's analytic coverage (span_walk.hpp), with early termination (tile_cuts.hpp), the fragments
// grouped and sorted per pixel (pixel_sort.hpp), and 3. the resolve, here the compositing
// (resolve_composite.hpp). A deep shadow map runs the same stages with another resolve
// (resolve_transmittance.hpp).
#pragma once
#include "common/ribbon_buffer.hpp"
#include "raster/mesh_layer.hpp"
#include "raster/raster_options.hpp"
#include "raster/resolve_composite.hpp"

namespace hairusd {

// Draws ribbons over mesh (may be null; else fb's size) into fb (sized already), adding to stats.
// The ribbons' joint directions (mx, my) come from tessellation (set_joint_directions).
void raster_hair(const Ribbons& ribbons, const MeshLayer* mesh, const RasterOptions& opt, Framebuffer& fb,
                 RasterStats& stats);

}  // namespace hairusd
