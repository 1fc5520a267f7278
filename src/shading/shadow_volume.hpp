// The reference self-shadowing: hair material counted against the actual strands.
//
// The ground truth that the seed's sphere model approximates: the optical depth of
// hair between a shading point and a light. Strands are splatted into a fine grid
// of extinction (sigma = pi/4 * width * length / volume per piece, the mean
// projected area of randomly oriented thin cylinders), and rays are marched through
// it. Slow by design (render --reference); the fast path never uses it.
#pragma once
#include <cstdint>
#include <vector>

#include "shading/kajiya_kay.hpp"

namespace hairusd {

class ShadowVolume {
public:
    // Polylines (camera-space points, per-curve counts, per-point widths) into a grid with
    // `resolution` voxels on its longest axis.
    void build(const float* points, const int32_t* counts, size_t curves, const float* widths, int resolution);
    void add_polylines(const float* points, const int32_t* counts, size_t curves, const float* widths);
    // Opaque surface samples (skin): each makes its voxel neighbourhood block light, about
    // `optical_depth` per voxel crossed. Samples should be spaced below half a voxel.
    void add_opaque(const float* points, size_t count, float optical_depth);
    // Optical depth from p along unit direction d to the grid's edge; the first `skip`
    // world units are not counted (the shading point's own strand).
    float optical_depth(Vec3 p, Vec3 d, float skip) const;
    bool empty() const { return sigma_.empty(); }
    float voxel_size() const { return h_; }
    int dim(int a) const { return n_[a]; }

    // bounds are set from the first build(); later add_polylines() calls splat into the same grid
    void set_bounds(Vec3 lo, Vec3 hi, int resolution);

private:
    float sample(float x, float y, float z) const;  // trilinear, voxel coordinates
    void splat(float x, float y, float z, float amount);
    std::vector<float> sigma_;
    int n_[3] = {0, 0, 0};
    Vec3 origin_;
    float h_ = 1.f;
};

}  // namespace hairusd
