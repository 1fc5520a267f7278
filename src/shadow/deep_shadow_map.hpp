// Deep shadow maps (Lokovic & Veach 2000), the map itself: per light, one or more faces, each the
// light's view of the hair and meshes (ViewParams and the camera -> light-view transform) with, per
// map pixel, the compressed transmittance function (shadow/compress.hpp) that the raster's
// transmittance resolve produced (raster/resolve_transmittance.hpp). Built by
// hairusd/render/shadow_maps.py (light views, tessellation facing the light, raster); looked up by the
// hair's shadow terms (shading/shadow_terms.cpp) and the mesh shading (shading/mesh_shading.cpp) at
// camera-space points: percentage-closer filtering over the function (bilinear over the 2 x 2 map
// pixels around the point, each evaluated at the point's depth minus a bias).
#pragma once
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <vector>

#include "common/vec3.hpp"
#include "common/view.hpp"
#include "raster/resolve_transmittance.hpp"

namespace hairusd {

// One vertex of a map pixel's compressed function: the value arriving at its depth from in front and
// the value behind it (they differ at a jump, which the compression's output spells as two vertices
// at one depth: here one vertex, so that a pixel's vertices have increasing depths).
struct ShadowNode {
    float depth, before, after;
};

// A map pixel: its deepest vertex (an empty pixel: depth -inf, values 1, so that every lookup reads its
// value from the record) and where its other vertices begin in the face's nodes. Most lookups fall behind all of a pixel's vertices, so that the value is
// read here, beside the neighbouring pixels' (the filter's 2 x 2 pixels are two such pairs), and the
// nodes are read only for a point within the hair the pixel sees.
struct ShadowPixel {
    float depth, before, after;
    uint32_t begin;
    bool empty() const { return depth == -INFINITY; }
};
static_assert(sizeof(ShadowPixel) == 16, "a pixel record is 16 bytes: a 2 x 2 footprint's pair shares a line");

// One view of the light: its projection, camera space -> its view space (row vectors, rigid), and
// per pixel the vertices of the compressed function, in tiles of kShadowTile x kShadowTile pixels (a
// tile without hair stores no pixels: most of a sparse map). Tile (tx, ty) (row-major) has its pixels'
// records from pixels[tiles[ty * tiles_x + tx]] on, row-major within the tile, or kNoTile; the record
// in slot s has the pixel's other vertices, in increasing depth, in nodes[pixels[s].begin,
// pixels[s + 1].begin) (one more record closes the last range; offsets in 32 bits). A tile's pixels
// beyond the map's edge are empty.
constexpr int kShadowTile = 8;
constexpr uint32_t kNoTile = UINT32_MAX;

struct ShadowMapFace {
    ViewParams view;
    double to_light[16];
    std::vector<uint32_t> tiles;
    std::vector<ShadowPixel> pixels;
    std::vector<ShadowNode> nodes;

    size_t tiles_x() const { return (size_t(view.width) + kShadowTile - 1) / kShadowTile; }
    // Pixel (x, y)'s slot in pixels (0 <= x < width, 0 <= y < height), or SIZE_MAX in a tile without hair.
    size_t slot(int x, int y) const {
        const uint32_t t = tiles[size_t(y / kShadowTile) * tiles_x() + size_t(x / kShadowTile)];
        return t == kNoTile ? SIZE_MAX : size_t(t) + size_t(y % kShadowTile) * kShadowTile + size_t(x % kShadowTile);
    }
    // Pixel (x, y)'s vertex count and its vertices in increasing depth (out: vertex_count entries).
    size_t vertex_count(int x, int y) const;
    void vertices(int x, int y, ShadowNode* out) const;
};

// The depth bias of a lookup, so that a fibre or a surface does not shadow itself: the lookup
// depth is the point's minus constant + texels x (one map pixel's size at the point) x the
// receiver's depth slope across the map (capped at max_slope), so that the filter's neighbouring
// pixels do not see the receiver itself in front of the point.
struct ShadowBias {
    float constant = 0.f;  // camera-space units (the builder: a few hair radii)
    float texels = 1.5f;   // the filter's reach in map pixels (bilinear: up to 1) and a margin
    float max_slope = 4.f;
};

// What a lookup's receiver is: a fibre (direction = its tangent), a surface (direction = its normal),
// or a point with no extent (no slope term).
enum class Receiver : int { Fibre = 0, Surface = 1, Point = 2 };

class DeepShadowMap {
public:
    // Cover: the face the point projects into (one face, or six of a cube map), 1 outside them all;
    // Average: the mean over the faces (the dome's directions).
    enum class Combine : int { Cover = 0, Average = 1 };

    Combine combine = Combine::Cover;
    ShadowBias bias;
    float eps = 0.f;  // the compression's bound on transmittance

    DeepShadowMap() : version_(next_version()) {}
    void add_face(ShadowMapFace&& face) {
        faces_.push_back(std::move(face));
        version_ = next_version();
    }
    const std::vector<ShadowMapFace>& faces() const { return faces_; }
    // Unique to this map's faces as they stand (a new face, or another map at this address, has
    // another): what a lookup kept for reuse is keyed by (shading/shadow_terms.cpp).
    uint64_t version() const { return version_; }

    // The light fraction at camera-space point p (direction: the receiver's tangent or normal, camera
    // space, for the bias; ignored for Receiver::Point).
    float light_fraction(Vec3 p, Vec3 direction, Receiver receiver) const;
    // Per point of (n, 3) arrays, on the workers; directions may be null (Receiver::Point).
    void light_fractions(const float* points, const float* directions, size_t n, Receiver receiver,
                         float* out) const;
    // Per point of a batch's coordinate arrays (p: points, t: directions, null for Receiver::Point), on
    // the calling thread, as light_fraction gives them: the points go through the lookup in chunks, so
    // that the map reads of a chunk overlap (the vertex shading's lookups fall at random map pixels).
    void light_fraction_batch(const float* px, const float* py, const float* pz, const float* tx, const float* ty,
                              const float* tz, size_t n, float* out, Receiver receiver = Receiver::Fibre) const;

    // Fibre receivers, each looked up in one face of its own: point i's value in face face[i] (< the face
    // count) into out[i], as that face alone gives it (the dome's faces that a vertex weighs,
    // shading/fiber_shading.cpp), chunked as light_fraction_batch.
    void chosen_face_fractions(const uint16_t* face, const float* px, const float* py, const float* pz,
                               const float* tx, const float* ty, const float* tz, size_t n, float* out) const;
    // Face f's direction towards the light, camera space (unit: its view's +Z).
    Vec3 face_direction(size_t f) const;

    int64_t node_count() const;
    int64_t bytes() const;  // the map's memory: its tiles' offsets and records, per other vertex a depth and two values

private:
    static uint64_t next_version();
    std::vector<ShadowMapFace> faces_;
    uint64_t version_;
};

// Rasterises ribbons (tessellated in the face's view, facing the light) over the face's mesh layer
// (may be null) into the face's compressed functions; adds to stats.
void render_shadow_face(const Ribbons& ribbons, const MeshLayer* mesh, const RasterOptions& opt, float eps,
                        ShadowMapFace& face, RasterStats& stats);

}  // namespace hairusd
