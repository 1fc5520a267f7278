// The raster's driver (see raster_hair.hpp): binning, then the tile stage with the compositing resolve.
#include "raster/raster_hair.hpp"

#include "raster/binning.hpp"
#include "raster/tile_raster.hpp"

namespace hairusd {

void raster_hair(const Ribbons& ribbons, const MeshLayer* mesh, const RasterOptions& opt, Framebuffer& fb,
                 RasterStats& stats) {
    const TileGrid grid(fb.width, fb.height, opt.tile);
    Bins bins;
    bin_segments(ribbons, grid, opt, bins);
    if (bins.per_tile) stats.bin_entries += int64_t(bins.entries.size());
    CompositeResolve resolve(fb, mesh, opt);
    raster_tiles(bins, grid, mesh, opt, resolve, stats);
}

}  // namespace hairusd
