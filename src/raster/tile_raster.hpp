// The raster's tile stage, stages 2 and 3 per tile after binning (stage 1, binning.hpp): each tile's
// bin drawn front to back through the span walk (stage 2, span_walk.hpp) into fragments, depth-tested
// against the tile's cuts (tile_cuts.hpp); the fragments grouped by pixel (pixel_sort.hpp); and every
// pixel handed to the resolve (stage 3), the one stage that differs between the image's compositing
// (resolve_composite.hpp) and a transmittance function per pixel (resolve_transmittance.hpp, what a
// deep shadow map builds). The resolve is a template parameter so that its per-fragment code inlines
// into the walk: no virtual call or std::function per fragment.
//
// A resolve R provides:
//   R::Fragment  what a pixel keeps of a segment: at least `float z` and `uint16_t pixel` (the tile
//                pixel, y * tile_size + x from the tile's corner);
//   R::Segment   built once per drawn segment, `Segment(const RibbonVertex& va, const RibbonVertex& vb)`,
//                with `Fragment fragment(float z, float alpha, float t, uint16_t pixel) const`: the
//                fragment at parameter t along the segment, of depth z and opacity alpha (coverage
//                times the hair's opacity, at most 1);
//   r.worker(w)  the resolving state of worker w < worker_count() (r itself where the resolve keeps
//                nothing per worker), with `int64_t resolve_pixel(int px, int py, Fragment* first,
//                Fragment* last)`: image pixel (px, py) from its fragments, unsorted (in_depth_order
//                visits them front to back), returning how many it consumed.
// Every pixel of the image is resolved exactly once, with or without fragments.
#pragma once
#include <atomic>
#include <cstdint>
#include <vector>

#include "common/parallel.hpp"
#include "raster/binning.hpp"
#include "raster/mesh_layer.hpp"
#include "raster/pixel_sort.hpp"
#include "raster/raster_options.hpp"
#include "raster/span_walk.hpp"
#include "raster/tile_cuts.hpp"

namespace hairusd {

// One worker's tile stage: the buffers it reuses from tile to tile, and its counts.
template <class R>
class TileRaster {
public:
    using Fragment = typename R::Fragment;

    TileRaster(const TileGrid& grid, const MeshLayer* mesh, const RasterOptions& opt)
        : grid_(grid), mesh_(mesh), opt_(opt), cuts_(grid.size), lists_(size_t(grid.size) * grid.size) {}

    // Draws and resolves tile `tile` (sorting its bin in place by depth first, where binned and early
    // terminating; an unbinned list was sorted once for all tiles).
    template <class Worker>
    void run(int tile, Bins& bins, Worker& worker) {
        const TileRect r = grid_.rect(tile);
        cuts_.begin(r, mesh_, grid_.width);
        frags_.clear();
        size_t n;
        BinEntry* entries = bins.of_tile(tile, n);
        if (bins.per_tile && opt_.early_termination) sort_by_depth(entries, n, scratch_);
        draw(r, entries, n);
        fragments += int64_t(frags_.size());
        lists_.group(frags_);
        for (int py = r.y0; py < r.y1; ++py)
            for (int px = r.x0; px < r.x1; ++px) {
                const int lp = (py - r.y0) * grid_.size + (px - r.x0);
                Fragment *first = lists_.begin(lp), *last = lists_.end(lp);
                max_depth_complexity = std::max<int64_t>(max_depth_complexity, last - first);
                resolved += worker.resolve_pixel(px, py, first, last);
            }
    }

    int64_t fragments = 0, resolved = 0, segments_hidden = 0, max_depth_complexity = 0;

private:
    // The fragments of the bin's segments in tile r, front to back by each segment's nearer end when
    // early terminating: none is generated behind a pixel's cut.
    void draw(const TileRect& r, const BinEntry* entries, size_t nb) {
        const bool early = opt_.early_termination;  // then depth sorted, here or for all tiles
        const float threshold = opt_.opaque_threshold;
        const int TS = grid_.size;
        // in depth order the segments' vertices are scattered over the whole array: fetch ahead
        constexpr size_t kAhead = 8;
        for (size_t q = 0; q < std::min(nb, kAhead); ++q) __builtin_prefetch(entries[q].v);
        for (size_t q = 0; q < nb; ++q) {
            if (!(entries[q].z < cuts_.tile_far())) {  // every pixel of the tile is covered in front
                if (early) break;  // and so is every later segment
                continue;
            }
            if (q + kAhead < nb && !cuts_.hidden(entries[q + kAhead])) {  // (a cut never moves back)
                const char* ahead = reinterpret_cast<const char*>(entries[q + kAhead].v);
                for (size_t b = 0; b < 2 * sizeof(RibbonVertex); b += 64) __builtin_prefetch(ahead + b);
                __builtin_prefetch(ahead + 2 * sizeof(RibbonVertex) - 1);
            }
            if (cuts_.hidden(entries[q])) {
                ++segments_hidden;
                continue;
            }
            const RibbonVertex* V = entries[q].v;
            int x0, x1, y0, y1;
            if (!segment_bounds(V, grid_.width, grid_.height, x0, x1, y0, y1)) continue;
            x0 = std::max(x0, r.x0); x1 = std::min(x1, r.x1 - 1);
            y0 = std::max(y0, r.y0); y1 = std::min(y1, r.y1 - 1);
            if (x0 > x1 || y0 > y1) continue;
            const RibbonVertex &va = V[0], &vb = V[1];
            const SegmentSpan span(va, vb);
            const typename R::Segment seg(va, vb);
            const float z0 = va.z, dz = vb.z - z0, al0 = va.alpha, dal = vb.alpha - al0;
            walk_segment(span, x0, x1, y0, y1, [&](int px, int py, float t, float cov) {
                const float z = z0 + t * dz;
                const int lx = px - r.x0, ly = py - r.y0, lp = ly * TS + lx;
                if (!(z < cuts_.cut(lp))) return;
                const float a = std::min(cov * (al0 + t * dal), 1.f);
                if (!(a > 0.f)) return;
                frags_.push_back(seg.fragment(z, a, t, uint16_t(lp)));
                if (early) cuts_.add(lp, lx, ly, z, a, threshold);
            });
        }
    }

    const TileGrid& grid_;
    const MeshLayer* mesh_;
    const RasterOptions& opt_;
    TileCuts cuts_;
    PixelLists<Fragment> lists_;
    std::vector<Fragment> frags_;
    std::vector<BinEntry> scratch_;
};

// Stage 3 over every tile of grid, in parallel (the workers take tiles as they go), with resolve r;
// adds the counts to stats (a resolve's `resolved` is stats.composited).
template <class R>
void raster_tiles(Bins& bins, const TileGrid& grid, const MeshLayer* mesh, const RasterOptions& opt, R& r,
                  RasterStats& stats) {
    const int ntiles = grid.count();
    std::atomic<int> next_tile{0};
    std::atomic<int64_t> total_frags{0}, total_resolved{0}, max_dc{0}, total_hidden{0};
    parallel_for(worker_count(), [&](size_t, size_t, unsigned w) {
        TileRaster<R> tiles(grid, mesh, opt);
        auto&& worker = r.worker(w);
        for (int tile; (tile = next_tile.fetch_add(1)) < ntiles;) tiles.run(tile, bins, worker);
        total_frags += tiles.fragments;
        total_hidden += tiles.segments_hidden;
        total_resolved += tiles.resolved;
        int64_t cur = max_dc.load();
        while (tiles.max_depth_complexity > cur && !max_dc.compare_exchange_weak(cur, tiles.max_depth_complexity)) {}
    }, 1);
    stats.fragments += total_frags.load();
    stats.composited += total_resolved.load();
    stats.segments_hidden += total_hidden.load();
    stats.tiles += ntiles;
    stats.max_depth_complexity = std::max(stats.max_depth_complexity, max_dc.load());
}

}  // namespace hairusd
