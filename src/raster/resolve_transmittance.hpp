// Raster stage 3 for a deep shadow map, the transmittance resolve (plugged into the tile stage,
// tile_raster.hpp, in place of the image's compositing): per pixel, the hair's transmittance as a
// function of depth, as the (depth, transmittance behind it) pair after each fragment in depth order,
// ending where the pixel turns opaque (early termination) and, over an opaque mesh, with the mesh's
// depth and transmittance 0. This is the function a deep shadow map stores per map pixel before
// compression; rendered from the camera, 1 minus its last transmittance is the image's hair alpha.
// With a compression bound eps > 0, each pixel's nodes are compressed as soon as the pixel is resolved
// (shadow/compress.hpp): the nodes are then the vertices of a piecewise-linear function within eps of
// the step function, and a pixel's raw fragments never outlive it.
#pragma once
#include <cstdint>
#include <vector>

#include "common/ribbon_buffer.hpp"
#include "common/uninit.hpp"
#include "raster/mesh_layer.hpp"
#include "raster/pixel_sort.hpp"
#include "raster/raster_options.hpp"

namespace hairusd {

struct DeepTransmittance {
    int width = 0, height = 0;
    std::vector<int64_t> start;  // pixel p = y * width + x has the nodes [start[p], start[p + 1])
    std::vector<float> depth;           // per node, increasing along a pixel's nodes
    std::vector<float> transmittance;   // per node: the transmittance behind that depth
};

class TransmittanceResolve {
public:
    struct Fragment {
        float z, a;
        uint16_t pixel;
    };
    struct Segment {  // nothing but depth and opacity, which the tile stage interpolates
        Segment(const RibbonVertex&, const RibbonVertex&) {}
        Fragment fragment(float z, float a, float, uint16_t pixel) const { return Fragment{z, a, pixel}; }
    };

    // One worker's nodes, in the order it resolved its pixels.
    class Worker {
    public:
        int64_t resolve_pixel(int px, int py, Fragment* first, Fragment* last);

    private:
        friend class TransmittanceResolve;
        TransmittanceResolve* owner_ = nullptr;
        uint16_t index_ = 0;
        std::vector<float> depth_, transmittance_;
        std::vector<float> raw_depth_, raw_transmittance_;  // one pixel's nodes before compression
    };

    // One pixel's nodes where a worker left them: count (depth, transmittance) pairs.
    struct PixelNodes {
        const float* depth;
        const float* transmittance;
        size_t count;
    };

    // For a width x height raster over mesh (may be null; else that size); compress_eps > 0 compresses.
    TransmittanceResolve(int width, int height, const MeshLayer* mesh, const RasterOptions& opt,
                         float compress_eps = 0.f);
    Worker& worker(unsigned w) { return workers_[w]; }
    int width() const { return width_; }
    int height() const { return height_; }
    const MeshLayer* mesh() const { return mesh_; }
    size_t pixels() const { return count_.size(); }
    // Pixel p = y * width + x's nodes (after raster_tiles), valid while the resolve lives: read in
    // place, so that a deep shadow map packs its face straight from them.
    PixelNodes nodes_of(size_t p) const {
        const Worker& w = workers_[owner_of_[p]];
        const size_t at = size_t(offset_[p]);
        return PixelNodes{w.depth_.data() + at, w.transmittance_.data() + at, size_t(count_[p])};
    }
    // The nodes of every pixel, in pixel order (after raster_tiles).
    void collect(DeepTransmittance& out) const;

private:
    int width_, height_;
    const MeshLayer* mesh_;
    bool early_;
    float threshold_;
    float eps_;
    std::vector<Worker> workers_;
    // per pixel: the worker that resolved it, and where its nodes start in that worker's arrays and
    // how many there are (every pixel is resolved once, so they start unwritten)
    UninitVector<uint16_t> owner_of_;
    UninitVector<int64_t> offset_;
    UninitVector<int32_t> count_;
};

// The ribbons' transmittance functions over resolve's raster (its size and mesh), through the same
// stages as raster_hair (binning, tiles, span walk, cuts, per-pixel sort), left in the resolve's
// workers (nodes_of); adds to stats.
void raster_transmittance(const Ribbons& ribbons, const RasterOptions& opt, TransmittanceResolve& resolve,
                          RasterStats& stats);

// The same over a width x height raster, compressed when compress_eps > 0, collected into out (for the
// binding, _core.raster_transmittance, which the tests read the raw functions through).
void raster_transmittance(const Ribbons& ribbons, int width, int height, const MeshLayer* mesh,
                          const RasterOptions& opt, DeepTransmittance& out, RasterStats& stats,
                          float compress_eps = 0.f);

}  // namespace hairusd
