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
    ctx_.shadow.baked = in.baked();
    ctx_.shadow.exact = in.exact_self_shadow;
    ctx_.shadow.volume = in.shadow_volume;
    ctx_.shadow.volume_skip = skip;
    ctx_.shadow.dome_dirs = &dome_dirs_;
    ctx_.shadow.lights = &lights;
    ctx_.shadow.shadow_maps = in.shadow_maps;
    ctx_.shadow.light_map = in.light_map;
    fiber_ = in.fiber_models != nullptr;
}

namespace {

// the shaded batch's colour and key-light transmittance into the last batch.size() vertices of R
template <class Batch>
void write_back(Batch& batch, RibbonPart& R) {
    RibbonVertex* V = R.v.data() + (R.v.size() - batch.size());
    const float *r = batch.r(), *g = batch.g(), *bl = batch.b(), *key = batch.key_transmittance();
    for (size_t i = 0; i < batch.size(); ++i) {
        V[i].rgb[0] = r[i], V[i].rgb[1] = g[i], V[i].rgb[2] = bl[i];
        V[i].transmittance = key[i];
    }
    batch.clear();
}

}  // namespace

void RibbonShader::flush(RibbonPart& R) {
    if (pending() == 0) return;
    if (fiber_) {
        fiber_batch_.shade(ctx_);
        write_back(fiber_batch_, R);
    } else {
        batch_.shade(ctx_);
        write_back(batch_, R);
    }
}

}  // namespace hairusd
