// The raster: hair ribbons rasterised and composited in exact front-to-back order over opaque meshes.
// Its stages, one file each: binning.hpp (segments into 32x32 tile bins), tile_raster.hpp (per tile,
// in parallel: the bin sorted by depth and drawn front to back through span_walk.hpp's analytic
// coverage, with tile_cuts.hpp's early termination, then the fragments grouped and sorted per pixel
// by pixel_sort.hpp), and the resolve, resolve_composite.hpp here. A deep shadow map runs the same
// stages with another resolve (resolve_transmittance.hpp).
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
