// The compositing resolve's framebuffer (see resolve_composite.hpp).
#include "raster/resolve_composite.hpp"

namespace hairusd {

void Framebuffer::resize(int w, int h) {
    width = w;
    height = h;
    const size_t n = size_t(w) * size_t(h);
    rgba.resize(n * 4);
    depth.resize(n);
    hair_id.resize(n);
    transmittance.resize(n);
}

}  // namespace hairusd
