// Raster stage 1, binning (see binning.hpp): segments into tile bins, and the depth sort of a bin.
#include "raster/binning.hpp"

#include <cstring>

#include "common/parallel.hpp"

namespace hairusd {

TileGrid::TileGrid(int width_, int height_, int tile) : width(width_), height(height_) {
    size = std::max(4, std::min(tile, 256));
    nx = (width + size - 1) / size;
    ny = (height + size - 1) / size;
    for (int k = 0; k < 9; ++k)
        if (size == 1 << k) shift = k;
}

namespace {

// fn(tile, V, V's bounds in the tile) for every tile a segment of parts [b, e) overlaps
template <class Fn>
void each_tile_of_segments(const Ribbons& ribbons, const TileGrid& g, size_t b, size_t e, Fn&& fn) {
    const int TS = g.size;
    for_each_segment(ribbons, b, e, [&](const RibbonVertex* V) {
        int x0, x1, y0, y1;
        if (!segment_bounds(V, g.width, g.height, x0, x1, y0, y1)) return;
        const int j1 = g.of(y1), k0 = g.of(x0), k1 = g.of(x1);
        for (int j = g.of(y0); j <= j1; ++j)
            for (int k = k0; k <= k1; ++k) {
                const int bx = k * TS, by = j * TS;  // the bounds inside this tile
                fn(size_t(j) * g.nx + k, V,
                   pack_box(std::max(x0, bx) - bx, std::min(x1, bx + TS - 1) - bx, std::max(y0, by) - by,
                            std::min(y1, by + TS - 1) - by));
            }
    });
}

inline float nearer_end(const RibbonVertex* V) { return std::min(V[0].z, V[1].z); }

}  // namespace

// Each worker counts its segments per tile, then fills its own stretch of every bin.
void bin_segments(const Ribbons& ribbons, const TileGrid& grid, const RasterOptions& opt, Bins& bins) {
    const size_t nparts = ribbons.parts.size(), ntiles = size_t(grid.count());
    bins.per_tile = opt.binning;
    bins.start.assign(ntiles + 1, 0);
    bins.entries.clear();
    if (!opt.binning) {
        for_each_segment(ribbons, 0, nparts, [&](const RibbonVertex* V) {
            bins.entries.push_back(BinEntry{nearer_end(V), kWholeTile, V});
        });
        std::vector<BinEntry> scratch;
        if (opt.early_termination) sort_by_depth(bins.entries.data(), bins.entries.size(), scratch);
        return;
    }
    const unsigned workers = worker_count();
    std::vector<std::vector<int64_t>> count(workers, std::vector<int64_t>(ntiles, 0));
    parallel_for(nparts, [&](size_t b, size_t e, unsigned w) {
        int64_t* c = count[w].data();
        each_tile_of_segments(ribbons, grid, b, e, [c](size_t t, const RibbonVertex*, uint32_t) { ++c[t]; });
    }, 1);
    for (size_t t = 0; t < ntiles; ++t) {
        int64_t at = bins.start[t];
        for (unsigned w = 0; w < workers; ++w) {
            const int64_t c = count[w][t];
            count[w][t] = at;  // this worker's first slot in the bin
            at += c;
        }
        bins.start[t + 1] = at;
    }
    bins.entries.resize(size_t(bins.start.back()));
    BinEntry* entries = bins.entries.data();
    parallel_for(nparts, [&](size_t b, size_t e, unsigned w) {
        int64_t* at = count[w].data();
        each_tile_of_segments(ribbons, grid, b, e, [&](size_t t, const RibbonVertex* V, uint32_t box) {
            entries[size_t(at[t]++)] = BinEntry{nearer_end(V), box, V};
        });
    }, 1);
}

namespace {

// Float depth as an unsigned key with the same order (negative depths of orthographic views too).
inline uint32_t depth_key(float z) {
    uint32_t u;
    std::memcpy(&u, &z, 4);
    return (u & 0x80000000u) ? ~u : (u | 0x80000000u);
}

}  // namespace

// LSD radix (11 + 11 + 10 bits; a pass whose digit is the same for every entry is skipped, which is
// common since a tile's depths share their high bits); std::stable_sort below 64 entries.
void sort_by_depth(BinEntry* a, size_t n, std::vector<BinEntry>& scratch) {
    if (n < 64) {
        std::stable_sort(a, a + n, [](const BinEntry& p, const BinEntry& q) { return p.z < q.z; });
        return;
    }
    constexpr int kBits[3] = {11, 11, 10}, kShift[3] = {0, 11, 22};
    uint32_t hist[3][2048] = {};
    for (size_t i = 0; i < n; ++i) {
        const uint32_t k = depth_key(a[i].z);
        ++hist[0][k & 2047u];
        ++hist[1][(k >> 11) & 2047u];
        ++hist[2][k >> 22];
    }
    scratch.resize(n);
    BinEntry *src = a, *dst = scratch.data();
    for (int pass = 0; pass < 3; ++pass) {
        uint32_t* h = hist[pass];
        const uint32_t buckets = 1u << kBits[pass];
        const uint32_t first = depth_key(src[0].z) >> kShift[pass] & (buckets - 1u);
        if (h[first] == n) continue;  // one digit for all: nothing to do
        uint32_t sum = 0;
        for (uint32_t b = 0; b < buckets; ++b) {
            const uint32_t c = h[b];
            h[b] = sum;
            sum += c;
        }
        for (size_t i = 0; i < n; ++i) dst[h[depth_key(src[i].z) >> kShift[pass] & (buckets - 1u)]++] = src[i];
        std::swap(src, dst);
    }
    if (src != a) std::copy(src, src + n, a);
}

}  // namespace hairusd
