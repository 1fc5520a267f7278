// The live preview's shading (hairusd/preview): points already on the curves (the preview's drawn
// polylines), shaded for one camera by the render's own vertex shading. Each point gives its curve
// and curve parameter u, and takes what the tessellator's strips would give a ribbon vertex there:
// the curve's material (tessellate/material.hpp: hairtype row, fibre model, optical depth), its
// colour (strand samples root -> tip, else the colour primvar, else the prim's base colour), the
// camera-space position, unit tangent and self-shadow normal; the batch is then shaded by the same
// FiberBatch (or VertexBatch under Kajiya-Kay) with the same Context as the render's shading step
// (tessellate/shade_step.hpp's ShadeSetup). Not a second shader: the only work here is the
// gathering of inputs, in chunks of the shading step's batch size across all cores.
#pragma once
#include <cstddef>
#include <cstdint>
#include <vector>

#include "common/records.hpp"
#include "tessellate/hair_input.hpp"

namespace hairusd {

// n points of one prim, world space (rows of 3 floats).
struct PointInputs {
    const float* positions = nullptr;  // (n, 3)
    const float* tangents = nullptr;   // (n, 3), any length (normalised here)
    const float* normals = nullptr;    // (n, 3) self-shadow escape normals, or null (unbaked)
    const float* depths = nullptr;     // (n,) normalised self-shadow depth, or null
    const int32_t* curve = nullptr;    // (n,) the point's curve in the prim
    const float* u = nullptr;          // (n,) its curve parameter (0 .. segments, as the strips')
    // (n, 3) radiance added to each point's, or null: the other lights' share, shaded once for a camera
    // while only the key light moves (the shading is a sum over the lights)
    const float* base = nullptr;
    // (n, FiberBatch::kEyeTerms) or null: each point's terms that depend on the camera and not on the
    // lights (fibre model only), written by a call, read back by the next from the same camera where
    // reuse_eye_terms (the entries it reads must have been written: the same points, or a subset)
    float* eye_terms = nullptr;
    bool reuse_eye_terms = false;
    size_t n = 0;
};

// Shades the points into linear RGB radiance rgb (n, 3) (plus pts.base where given) as seen from a camera (world_to_camera:
// row-vector 4x4, ortho: an orthographic camera) under lights (camera space, the render's records).
// srgb8 (n, 3), when not null, takes the 8-bit sRGB code of each value as the render's PNG encodes
// an opaque pixel (clamped to [0, 1], no exposure). A point whose curve the scene filters drop
// (weight 0) or whose curve is out of range is black.
// stride > 1 (while the light is dragged): along each run of one curve's consecutive points only the
// first, every stride-th after it and the last are shaded; the points between take the radiance linear
// in u between their neighbours (as the drawn line interpolates colour), then pts.base and the encoding.
void shade_points(const HairInput& in, const PointInputs& pts, const double world_to_camera[16], bool ortho,
                  const std::vector<LightParams>& lights, float* rgb, uint8_t* srgb8, int stride = 1);

}  // namespace hairusd
