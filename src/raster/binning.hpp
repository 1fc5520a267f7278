// Raster stage 1, binning: the image cut into square tiles, and every ribbon segment listed in the
// bin of each tile its pixel bounds overlap, with its nearer depth (the front-to-back sort key) and
// its bounds inside that tile. The tile stage (tile_raster.hpp) then draws one tile's bin at a time.
#pragma once
#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <vector>

#include "common/fastmath.hpp"
#include "common/ribbon_buffer.hpp"
#include "raster/raster_options.hpp"

namespace hairusd {

struct TileRect {
    int x0, y0, x1, y1;  // pixels [x0, x1) x [y0, y1) of the image
};

struct TileGrid {
    int width = 0, height = 0;  // the image, in pixels
    int size = 32;              // tile side in pixels
    int nx = 0, ny = 0;         // tiles across and down
    int shift = -1;             // log2(size) where size is a power of two

    TileGrid(int width, int height, int tile);  // tile clamped to [4, 256]
    int count() const { return nx * ny; }
    // the tile column (row) of a pixel column (row) >= 0: a shift for the usual power-of-two tile,
    // not a division (four per segment in the binning, at 20-odd cycles each)
    int of(int x) const { return shift >= 0 ? x >> shift : x / size; }
    TileRect rect(int tile) const {
        const int x0 = (tile % nx) * size, y0 = (tile / nx) * size;
        return TileRect{x0, y0, std::min(width, x0 + size), std::min(height, y0 + size)};
    }
};

// The pixel bounds [x0, x1] x [y0, y1] of the segment from vertex V[0] to V[1], clamped to the
// width x height image; false when it misses the image. The joint wedges reach past r + 1/2, so the
// bounds pad each end by its half-width r + 1.
inline bool segment_bounds(const RibbonVertex* V, int width, int height, int& x0, int& x1, int& y0, int& y1) {
    const RibbonVertex &p = V[0], &q = V[1];
    const float ra = p.r + 1.f, rb = q.r + 1.f;
    const float lx = std::min(p.x - ra, q.x - rb), hx = std::max(p.x + ra, q.x + rb);
    const float ly = std::min(p.y - ra, q.y - rb), hy = std::max(p.y + ra, q.y + rb);
    if (!(hx >= 0.f && lx < float(width) && hy >= 0.f && ly < float(height))) return false;
    x0 = std::max(0, floor_int(lx));
    x1 = std::min(width - 1, floor_int(hx));
    y0 = std::max(0, floor_int(ly));
    y1 = std::min(height - 1, floor_int(hy));
    return true;
}

// fn(V) for the first vertex V of every segment of the parts [part_begin, part_end), in strip order
// (a segment runs from V[0] to V[1], two vertices of one strip).
template <class Fn>
inline void for_each_segment(const Ribbons& ribbons, size_t part_begin, size_t part_end, Fn&& fn) {
    for (size_t k = part_begin; k < part_end; ++k) {
        const RibbonPart& part = ribbons.parts[k];
        for (size_t s = 0; s < part.strip_count(); ++s)
            for (int64_t i = part.strip_start[s]; i + 1 < part.strip_start[s + 1]; ++i) fn(part.v.data() + i);
    }
}

// A segment in a tile's bin: its nearer end's depth (the sort key), its pixel bounds inside the tile
// (x0, x1, y0, y1 from the tile's corner, a byte each; kWholeTile without binning), so that a segment
// hidden everywhere it could reach is skipped before its vertices are fetched (the raster waits on
// those fetches more than on anything else), and its first vertex (the next is the one after it, in
// the same part).
struct BinEntry {
    float z;
    uint32_t box;
    const RibbonVertex* v;
    // a user-provided constructor that leaves the entry as it is: the bins are sized before they are
    // filled, and value-initialising them wrote every page of them on one core before the workers'
    // fill wrote them again
    BinEntry() {}
    BinEntry(float z_, uint32_t box_, const RibbonVertex* v_) : z(z_), box(box_), v(v_) {}
};
constexpr uint32_t kWholeTile = 0xffffffffu;

inline uint32_t pack_box(int x0, int x1, int y0, int y1) {
    return uint32_t(x0) | uint32_t(x1) << 8 | uint32_t(y0) << 16 | uint32_t(y1) << 24;
}

// Every tile's bin in one array. Without binning (RasterOptions::binning false) there is one list of
// every segment, which serves every tile.
struct Bins {
    bool per_tile = true;
    std::vector<int64_t> start;  // tile t's entries are [start[t], start[t + 1]) (per_tile only)
    std::vector<BinEntry> entries;

    BinEntry* of_tile(int tile, size_t& n) {
        if (!per_tile) {
            n = entries.size();
            return entries.data();
        }
        n = size_t(start[size_t(tile) + 1] - start[size_t(tile)]);
        return entries.data() + start[size_t(tile)];
    }
};

// Fills bins with the ribbons' segments, in parallel over the parts; each bin keeps strip order, so
// the result does not depend on the number of workers. Without binning, the one list is sorted by
// depth when early termination is on (with binning, the tile stage sorts each bin as it draws it).
void bin_segments(const Ribbons& ribbons, const TileGrid& grid, const RasterOptions& opt, Bins& bins);

// Sorts entries by depth, stably.
void sort_by_depth(BinEntry* entries, size_t n, std::vector<BinEntry>& scratch);

}  // namespace hairusd
