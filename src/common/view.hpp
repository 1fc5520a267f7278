// The view every projecting stage shares (scene filters, tessellation, raster, skin shadow): image
// size and the camera's projection to pixels.
#pragma once

namespace hairusd {

struct ViewParams {
    int width = 640, height = 480;
    // pixel = (cx + sx * X / D, cy - sy * Y / D) with D = -Z (perspective) or 1 (ortho)
    double sx = 1, sy = 1, cx = 0, cy = 0;
    bool ortho = false;
    double near_clip = 0.1, far_clip = 1e6;
};

}  // namespace hairusd
