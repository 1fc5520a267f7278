// Shaded screen-space ribbons: what tessellation writes and the raster reads.
#pragma once
#include <cstddef>
#include <cstdint>
#include <vector>

namespace hairusd {

// One shaded screen-space ribbon vertex. An array of these (not one array per field): the
// rasteriser reads two neighbouring vertices per segment, so one record is one cache miss.
struct RibbonVertex {
    float x, y, z, r;        // pixels, depth, half-width in pixels
    float rgb[3], alpha;     // shaded colour (not premultiplied), opacity
    float transmittance;     // self-shadow transmittance towards the key light
    float mx, my;            // joint direction: the mean of the neighbouring segments' screen directions
    int32_t id;              // hair id
    uint32_t flags;          // 1: first vertex of its strip, 2: last
};

// Strips of screen-space ribbon vertices in one array: what one chunk of the tessellation writes.
struct RibbonPart {
    std::vector<RibbonVertex> v;
    std::vector<int64_t> strip_start;  // strip k spans [strip_start[k], strip_start[k+1])
    size_t segments = 0;

    void reserve(size_t vertices, size_t strips);
    size_t strip_count() const { return strip_start.empty() ? 0 : strip_start.size() - 1; }
};

// Screen-space ribbon vertices of many strips, as the tessellation's parts in input order. They are
// not joined into one array: the raster addresses a segment by its vertex's address, and a join would
// copy every vertex into fresh pages.
struct Ribbons {
    std::vector<RibbonPart> parts;
    size_t segments = 0;

    void add_parts(std::vector<RibbonPart>&& more);  // moved in, empty ones dropped
    size_t vertex_count() const;
    size_t strip_count() const;
};

// Sets the joint directions of the vertices [begin, end) of one strip: the shared edge of two
// trapezoids is perpendicular to the mean of their screen directions.
void set_joint_directions(RibbonVertex* v, size_t count);

}  // namespace hairusd
