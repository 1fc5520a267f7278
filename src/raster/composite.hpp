// Rasterisation and exact front-to-back compositing of hair ribbons over opaque meshes.
//
// Ribbons are binned into 32x32 tiles; each tile (in parallel) draws its segments
// front to back by depth (a radix sort per tile), never generating a fragment
// behind a pixel that is already opaque, then sorts the fragments by depth per
// pixel and composites front to back, stopping once a pixel is opaque. Coverage across a ribbon is analytic (the
// overlap of the ribbon's cross-section with the pixel), so thin and sub-pixel
// hair is antialiased without supersampling; along the ribbon, consecutive
// trapezoids share their joint edge (the bisector), so there are no cracks and
// no double coverage.
#pragma once
#include <cstdint>
#include <vector>

#include "common/uninit.hpp"
#include "common/ribbon_buffer.hpp"
#include "raster/mesh_layer.hpp"

namespace hairusd {

// The raster writes every pixel of every tile, so the planes start uninitialised: filling them first
// was 56 MB written on one core at 1920x1080 before the workers wrote them again.
struct Framebuffer {
    int width = 0, height = 0;
    UninitVector<float> rgba;      // premultiplied, 4 per pixel
    UninitVector<float> depth;     // nearest visible surface (inf where none)
    UninitVector<int32_t> hair_id; // hair contributing most (-1 where none)
    UninitVector<float> transmittance;  // composited self-shadow transmittance of the hair
    void resize(int w, int h);
};

struct RasterOptions {
    int tile = 32;
    bool early_termination = true;
    bool binning = true;  // false: every tile considers every segment (the plain path, for benchmarks)
    float opaque_threshold = 1e-4f;  // a pixel is done once its transmittance is below this
};

struct RasterStats {
    int64_t fragments = 0, composited = 0, tiles = 0, bin_entries = 0;
    int64_t segments_hidden = 0;  // skipped unfetched: behind cuts everywhere they could reach
    int64_t max_depth_complexity = 0;
};

// The ribbons' joint directions (mx, my) come from tessellation (set_joint_directions).
void raster_hair(const Ribbons& ribbons, const MeshLayer* mesh, const RasterOptions& opt, Framebuffer& fb,
                 RasterStats& stats);

}  // namespace hairusd
