// The per-pixel sort, between raster stages 2 and 3 (tile_raster.hpp): a tile's fragments grouped by
// pixel (a counting sort), and one pixel's fragments visited front to back, which is the order every
// resolve consumes them in. Header-only, templated on the resolve's fragment type (it needs a float z
// and a uint16_t pixel).
#pragma once
#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <numeric>
#include <vector>

namespace hairusd {

template <class Fragment>
class PixelLists {
public:
    explicit PixelLists(size_t tile_pixels) : start_(tile_pixels + 1), pos_(tile_pixels) {}

    // Copies frags grouped by pixel: each pixel's fragments contiguous, in the order they were drawn.
    void group(const std::vector<Fragment>& frags) {
        std::fill(start_.begin(), start_.end(), 0);
        for (const Fragment& f : frags) ++start_[size_t(f.pixel) + 1];
        std::partial_sum(start_.begin(), start_.end(), start_.begin());
        sorted_.resize(frags.size());
        std::copy(start_.begin(), start_.end() - 1, pos_.begin());
        for (const Fragment& f : frags) sorted_[size_t(pos_[f.pixel]++)] = f;
    }
    // Tile pixel lp's fragments (after group): [begin(lp), end(lp)).
    Fragment* begin(int lp) { return sorted_.data() + start_[size_t(lp)]; }
    Fragment* end(int lp) { return sorted_.data() + start_[size_t(lp) + 1]; }

private:
    std::vector<int32_t> start_, pos_;
    std::vector<Fragment> sorted_;
};

// fn(f) for the fragments [first, last) in depth order (nearest first) until fn returns false;
// returns how many fn saw. They are sorted in chunks: the nearest first_chunk by a partial sort and,
// if fn has not stopped by then, the rest in full, so that a pixel that turns opaque after a few
// layers never pays for sorting the hundreds behind them (first_chunk 0: all at once).
template <class Fragment, class Fn>
inline int64_t in_depth_order(Fragment* first, Fragment* last, ptrdiff_t first_chunk, Fn&& fn) {
    const auto nearer = [](const Fragment& u, const Fragment& v) { return u.z < v.z; };
    int64_t seen = 0;
    for (Fragment* chunk = first; chunk < last;) {
        const ptrdiff_t left = last - chunk;
        Fragment* chunk_end = chunk + std::min<ptrdiff_t>(left, first_chunk > 0 && chunk == first ? first_chunk : left);
        if (chunk_end < last) std::partial_sort(chunk, chunk_end, last, nearer);
        else std::sort(chunk, last, nearer);
        for (Fragment* f = chunk; f < chunk_end; ++f) {
            ++seen;
            if (!fn(*f)) return seen;
        }
        chunk = chunk_end;
    }
    return seen;
}

}  // namespace hairusd
