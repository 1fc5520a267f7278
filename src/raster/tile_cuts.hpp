// Early termination within a tile, part of raster stage 2 (tile_raster.hpp): per pixel, the cut, the
// depth behind which nothing can show (the mesh's, or where the hair drawn so far became opaque), so
// that the tile stage (tile_raster.hpp) generates no fragment behind it and skips, unfetched, any
// segment that is behind the cuts everywhere it could reach. Segments come front to back by their
// nearer end, so a pixel turns opaque at the farthest depth drawn into it so far, and whatever comes
// later behind that depth would not show once the resolve's own early termination stopped before it:
// the result is that of resolving every fragment. Header-only: add runs for every fragment.
#pragma once
#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

#include "raster/binning.hpp"
#include "raster/mesh_layer.hpp"

namespace hairusd {

class TileCuts {
public:
    static constexpr float kInf = std::numeric_limits<float>::infinity();

    explicit TileCuts(int tile_size)
        : ts_(tile_size),
          nbk_((tile_size + 7) / 8),
          zcut_(size_t(tile_size) * tile_size),
          trans_(size_t(tile_size) * tile_size),
          zmax_(size_t(tile_size) * tile_size),
          block_far_(size_t(nbk_) * nbk_),
          block_dirty_(size_t(nbk_) * nbk_) {}

    // Starts tile r of a width-wide image: no hair drawn, the cuts at the mesh's depth (none without).
    void begin(const TileRect& r, const MeshLayer* mesh, int width) {
        w_ = r.x1 - r.x0, h_ = r.y1 - r.y0;
        closed_ = 0;
        area_ = w_ * h_;
        tile_far_ = kInf;
        opaque_since_ = 0;
        std::fill(trans_.begin(), trans_.end(), 1.f);
        std::fill(zmax_.begin(), zmax_.end(), -kInf);
        for (int py = r.y0; py < r.y1; ++py)
            for (int px = r.x0; px < r.x1; ++px) {
                const float zm = mesh ? mesh->depth[size_t(py) * width + px] : kInf;
                zcut_[size_t((py - r.y0) * ts_ + (px - r.x0))] = zm;
                closed_ += zm < kInf;
            }
        std::fill(block_dirty_.begin(), block_dirty_.end(), char(1));
        if (closed_ == area_) close_tile();
    }

    // The cut of tile pixel lp (= y * tile_size + x, from the tile's corner).
    float cut(int lp) const { return zcut_[size_t(lp)]; }
    // Once every pixel has a cut, the farthest of them (inf before): nothing at or behind it can show.
    float tile_far() const { return tile_far_; }

    // True when every pixel a bin entry could reach has a cut in front of its nearer end: none of its
    // fragments could pass the depth test (with a margin of a few ulps for the rounding of the depth
    // interpolated along it).
    bool hidden(const BinEntry& en) {
        if (en.box == kWholeTile) return false;
        const float z = en.z - 4.f * std::numeric_limits<float>::epsilon() * std::fabs(en.z);
        const int bx0 = int(en.box & 0xffu) / 8, bx1 = int(en.box >> 8 & 0xffu) / 8;
        const int by0 = int(en.box >> 16 & 0xffu) / 8, by1 = int(en.box >> 24) / 8;
        for (int by = by0; by <= by1; ++by)
            for (int bx = bx0; bx <= bx1; ++bx)
                if (!(z >= far_of_block(bx, by))) return false;
        return true;
    }

    // A fragment of opacity a at depth z drawn into tile pixel (x, y), lp = y * tile_size + x: the
    // hair's transmittance there falls, and once below threshold the pixel's cut moves to the farthest
    // depth drawn into it.
    void add(int lp, int x, int y, float z, float a, float threshold) {
        float& T = trans_[size_t(lp)];
        const bool was_open = T >= threshold;
        T *= 1.f - a;
        float& zm = zmax_[size_t(lp)];
        zm = std::max(zm, z);
        if (was_open && T < threshold) {
            float& zc = zcut_[size_t(lp)];
            const bool newly = !(zc < kInf);
            closed_ += newly;
            zc = std::min(zc, zm);
            block_dirty_[size_t(y / 8) * nbk_ + x / 8] = 1;
            ++opaque_since_;
            if (closed_ == area_ && (newly || opaque_since_ >= 64)) close_tile();
        }
    }

private:
    // The farthest cut in 8x8 block (bx, by) (inf while a pixel has none), recomputed when a cut in it
    // has changed since.
    float far_of_block(int bx, int by) {
        const size_t b = size_t(by) * nbk_ + bx;
        if (block_dirty_[b]) {
            float far = 0.f;
            const int x1b = std::min(w_, bx * 8 + 8), y1b = std::min(h_, by * 8 + 8);
            for (int y = by * 8; y < y1b; ++y)
                for (int x = bx * 8; x < x1b; ++x) far = std::max(far, zcut_[size_t(y) * ts_ + x]);
            block_far_[b] = far;
            block_dirty_[b] = 0;
        }
        return block_far_[b];
    }

    // tile_far from the blocks' farthest cuts. Cuts only come nearer, so a stale tile_far is merely
    // less tight: it is brought up to date when the tile closes and then after every 64 more pixels
    // turn opaque (a scan of the whole tile at every pixel turning opaque cost more than it saved).
    void close_tile() {
        float far = 0.f;
        for (int by = 0; by * 8 < h_; ++by)
            for (int bx = 0; bx * 8 < w_; ++bx) far = std::max(far, far_of_block(bx, by));
        tile_far_ = far;
        opaque_since_ = 0;
    }

    int ts_, nbk_;
    int w_ = 0, h_ = 0;      // the tile's pixels (smaller at the image's right and bottom edges)
    int closed_ = 0;         // pixels with a finite cut; once all area_ have one, tile_far_ is finite
    int area_ = 0;
    int opaque_since_ = 0;   // pixels turned opaque since tile_far_ was last brought up to date
    float tile_far_ = kInf;
    std::vector<float> zcut_, trans_, zmax_;  // per pixel: cut, transmittance and farthest depth so far
    std::vector<float> block_far_;
    std::vector<char> block_dirty_;
};

}  // namespace hairusd
