// Tessellation stage 5, the vertex shading step (see shade_step.hpp).
#include "tessellate/shade_step.hpp"

#include <algorithm>
#include <cmath>

#include "shading/shadow_volume.hpp"

namespace hairusd {

ShadeSetup::ShadeSetup(const HairInput& in, const ViewParams& view, const std::vector<LightParams>& lights) {
    // reference mode: skip the shading point's own strand (one voxel of the splat), and the
    // directions the dome's occlusion is averaged over
    const float skip = in.shadow_volume ? 1.5f * in.shadow_volume->voxel_size() : 0.f;
    if (in.shadow_volume) {
        const int ND = 8;  // the dome's occlusion is smooth: a few directions do
        for (int k = 0; k < ND; ++k) {  // Fibonacci sphere
            const float z = 1.f - 2.f * (k + 0.5f) / ND, r = std::sqrt(std::max(0.f, 1.f - z * z));
            const float phi = 2.39996323f * k;
            dome_dirs_.push_back({r * std::cos(phi), r * std::sin(phi), z});
        }
    }
    ctx_.lights = &lights;
    ctx_.ortho = view.ortho;
    ctx_.baked = in.baked();
    ctx_.volume = in.shadow_volume;
    ctx_.volume_skip = skip;
    ctx_.dome_dirs = &dome_dirs_;
    ctx_.shadow_maps = in.shadow_maps;
    ctx_.light_map = in.light_map;
}

void RibbonShader::flush(RibbonPart& R) {
    if (batch_.size() == 0) return;
    batch_.shade(ctx_);
    RibbonVertex* V = R.v.data() + (R.v.size() - batch_.size());
    const float *r = batch_.r(), *g = batch_.g(), *bl = batch_.b(), *key = batch_.key_transmittance();
    for (size_t i = 0; i < batch_.size(); ++i) {
        V[i].rgb[0] = r[i], V[i].rgb[1] = g[i], V[i].rgb[2] = bl[i];
        V[i].transmittance = key[i];
    }
    batch_.clear();
}

}  // namespace hairusd
