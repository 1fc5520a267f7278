// What every raster pass over ribbons takes and reports, whichever resolve ends it (the image's
// compositing, a deep transmittance function): the tiling and early-termination options, and the
// counts the stages accumulate.
#pragma once
#include <cstdint>

namespace hairusd {

struct RasterOptions {
    int tile = 32;  // tile side in pixels, clamped to [4, 256]
    bool early_termination = true;
    bool binning = true;  // false: every tile considers every segment (the plain path, for benchmarks)
    float opaque_threshold = 1e-4f;  // a pixel is done once its transmittance is below this
};

struct RasterStats {
    int64_t fragments = 0, composited = 0, tiles = 0, bin_entries = 0;
    int64_t segments_hidden = 0;  // skipped unfetched: behind cuts everywhere they could reach
    int64_t max_depth_complexity = 0;
};

}  // namespace hairusd
