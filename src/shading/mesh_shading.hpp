// Mesh shading (skin, props), between the mesh projection (hairusd/render/delegate.py sync_meshes)
// and the mesh layer the raster composites hair over (raster/mesh_layer.hpp): two-sided Lambert
// with the hair's diffuse albedo weight, the dome as ambient.
//  - per triangle, at its centre, unshadowed: the colours the mesh layer is drawn with;
//  - per pixel of a drawn mesh layer, with each light's transmittance from the deep shadow maps
//    (--self-shadow dsm: the hair and the meshes shadow the skin), replacing the layer's colours.
#pragma once
#include <cstddef>
#include <cstdint>
#include <vector>

#include "common/records.hpp"
#include "raster/mesh_layer.hpp"
#include "shadow/deep_shadow_map.hpp"

namespace hairusd {

// The diffuse albedo weight of the meshes' Lambert (as the hair's diffuse default)
constexpr double kMeshDiffuse = 0.8;

// Colour per triangle of cam (T x 9 camera-space corners, double) with base (T x 3): Lambert at the
// centre with the flat normal, two-sided, for every light; written to out (T x 3).
void shade_mesh_triangles(const double* cam, const double* base, size_t count, const std::vector<LightParams>& lights,
                          float* out);

// Replaces the colours of layer's mesh pixels with Lambert at the pixel (its camera-space position
// from the view and the layer's depth, the flat normal of the triangle drawn there: the layer's
// triangle index, the triangles of cam (count x 9 camera-space corners) being those the layer was
// drawn from) times each light's light fraction from maps[light_map[l]] (no map: 1; the dome: its
// map's mean over its directions).
void shade_mesh_pixels(MeshLayer& layer, const double* cam, const double* base, size_t count, const ViewParams& view,
                       const std::vector<LightParams>& lights, const std::vector<const DeepShadowMap*>& maps,
                       const std::vector<int>& light_map);

}  // namespace hairusd
