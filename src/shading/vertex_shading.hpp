// Shading of ribbon vertices in batches: Kajiya-Kay diffuse and specular for every light (the
// seed's model, `--shading kajiya-kay`), attenuated by the shadow terms (shading/shadow_terms.hpp:
// the sphere self-shadow model, the deep shadow maps, or for --reference a shadow volume of the actual
// strands); the dome light is ambient, occluded as the shadow terms say.
//
// The tessellator's strips (tessellate/strips.cpp) evaluate each vertex's position, tangent, colour
// and self-shadow normal/depth, and its shading step (tessellate/shade_step.hpp) pushes them here; a
// batch is shaded light by light over arrays, so that the compiler vectorises the loops (fast_exp /
// fast_pow from common/fastmath.hpp instead of the one-value-at-a-time library calls). Same formulas
// as shading/kajiya_kay.hpp.
#pragma once
#include <cstddef>
#include <vector>

#include "common/records.hpp"
#include "shading/vertex_columns.hpp"
#include "shading/kajiya_kay.hpp"
#include "shading/shadow_terms.hpp"

namespace hairusd {

class FiberModel;

// One hair's material, as the vertices of its curve share it.
struct VertexMaterial {
    float kd, ks, exponent;
    Vec3 specular_color;
    float optical;  // the sphere model's optical-depth scale (self_shadow_scale * density)
    float density;  // extinction scale of the reference's shadow volume
    // the fibre model (shading/fiber_shading.hpp): the hairtype's tables, and whether the vertex
    // colour gives the absorption (Chiang's inversion) rather than the model's own
    const FiberModel* fiber = nullptr;
    bool fiber_color = false;
    // the fibre model's per-strand artist controls (FiberStrand): the strand's lobe colours (9 floats,
    // R, TT, TRT RGB; null: the hairtype's) and its random number for the glints (0 without glints)
    const float* fiber_lobe_color = nullptr;
    float fiber_random = 0.f;
};

// Structure of arrays: one entry per vertex; outputs r, g, b (radiance) and key-light transmittance.
class VertexBatch {
public:
    // pos: camera space; T: unit tangent; n: unit self-shadow normal (camera space), depth in [0, 1]
    // (both ignored unless the batch is shaded with `baked`)
    void push(Vec3 pos, Vec3 T, Vec3 n, float depth, Vec3 color, const VertexMaterial& m);
    void pop() { --n_; }
    void clear() { n_ = 0; }
    size_t size() const { return n_; }
    const float* r() const { return r_.data(); }
    const float* g() const { return g_.data(); }
    const float* b() const { return b_.data(); }
    const float* key_transmittance() const { return key_.data(); }

    struct Context {
        const std::vector<LightParams>* lights = nullptr;
        bool ortho = false;
        ShadowContext shadow;
    };
    // Shades every entry into r, g, b and the transmittance towards the first non-dome light (1
    // without one).
    void shade(const Context& ctx);

private:
    // the inputs (shading/vertex_columns.hpp), the common fields first
    enum Field { PX, PY, PZ, TX, TY, TZ, NX, NY, NZ, DEPTH, CR, CG, CB, KD, KS, EXPONENT, SR, SG, SB, OPTICAL,
                 DENSITY, kFields };
    static_assert(CB == VertexColumns::CB && CB + 1 == VertexColumns::kCommon, "the common fields first");
    float* field(int f) { return cols_.field(f); }
    const float* field(int f) const { return cols_.field(f); }
    VertexColumns cols_{kFields};
    size_t n_ = 0;
    // scratch and outputs, sized by shade()
    std::vector<float> te_, se_, att_, r_, g_, b_, key_;
};

}  // namespace hairusd
