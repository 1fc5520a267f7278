// The shading batches' vertex inputs (shading/vertex_shading.hpp, shading/fiber_shading.hpp): one float
// array per field in one buffer, so that a push checks the capacity once. Fields lie stride() floats
// apart, a cache line more than the capacity: at a power-of-two stride every field of one vertex would
// fall in the same cache set (the shading ran 8% slower than with separate vectors). Every batch's
// fields begin with the vertex's position, tangent, self-shadow normal and depth, and colour.
#pragma once
#include <algorithm>
#include <cmath>
#include <cstddef>
#include <vector>

#include "common/vec3.hpp"

namespace hairusd {

class VertexColumns {
public:
    // the fields every batch has first, in this order
    enum Common { PX, PY, PZ, TX, TY, TZ, NX, NY, NZ, DEPTH, CR, CG, CB, kCommon };

    explicit VertexColumns(int fields) : fields_(fields) {}
    size_t stride() const { return cap_ + 16; }
    float* field(int f) { return in_.data() + size_t(f) * stride(); }
    const float* field(int f) const { return in_.data() + size_t(f) * stride(); }

    // Writes the common fields of vertex i (growing the columns when i is at their capacity) and returns
    // its entry of field 0: field f of the vertex is at [f * stride()].
    float* push_common(size_t i, Vec3 p, Vec3 T, Vec3 n, float depth, Vec3 c) {
        if (i == cap_) grow(i);
        float* a = in_.data() + i;
        const size_t C = stride();
        a[PX * C] = p.x, a[PY * C] = p.y, a[PZ * C] = p.z;
        a[TX * C] = T.x, a[TY * C] = T.y, a[TZ * C] = T.z;
        a[NX * C] = n.x, a[NY * C] = n.y, a[NZ * C] = n.z;
        // the sphere model's depth: non-finite reads as the surface (0)
        a[DEPTH * C] = std::isfinite(depth) ? std::clamp(depth, 0.f, 1.f) : 0.f;
        a[CR * C] = c.x, a[CG * C] = c.y, a[CB * C] = c.z;
        return a;
    }

private:
    // doubles the capacity (at least 1024), keeping the first n vertices
    void grow(size_t n) {
        const size_t cap = std::max<size_t>(1024, 2 * cap_), stride = cap + 16;
        std::vector<float> in(size_t(fields_) * stride);
        for (int f = 0; f < fields_; ++f) std::copy_n(field(f), n, in.data() + size_t(f) * stride);
        in_.swap(in);
        cap_ = cap;
    }

    std::vector<float> in_;
    size_t cap_ = 0;
    int fields_;
};

}  // namespace hairusd
