// The transmittance resolve (see resolve_transmittance.hpp).
#include "raster/resolve_transmittance.hpp"

#include <cmath>
#include <cstring>

#include "common/parallel.hpp"
#include "raster/binning.hpp"
#include "raster/tile_raster.hpp"
#include "shadow/compress.hpp"

namespace hairusd {

TransmittanceResolve::TransmittanceResolve(int width, int height, const MeshLayer* mesh, const RasterOptions& opt,
                                           float compress_eps)
    : width_(width), height_(height), mesh_(mesh), early_(opt.early_termination),
      threshold_(opt.opaque_threshold), eps_(compress_eps), workers_(worker_count()) {
    for (size_t w = 0; w < workers_.size(); ++w) {
        workers_[w].owner_ = this;
        workers_[w].index_ = uint16_t(w);
    }
    const size_t n = size_t(width) * size_t(height);
    owner_of_.resize(n);
    offset_.resize(n);
    count_.resize(n);
}

int64_t TransmittanceResolve::Worker::resolve_pixel(int px, int py, Fragment* first, Fragment* last) {
    const TransmittanceResolve& o = *owner_;
    const size_t pix = size_t(py) * size_t(o.width_) + size_t(px);
    const size_t at = depth_.size();
    // compressed: the raw nodes go to the pixel's scratch, and only their compression to the worker's arrays
    const bool compress = o.eps_ > 0.f;
    std::vector<float>& zs = compress ? raw_depth_ : depth_;
    std::vector<float>& ts = compress ? raw_transmittance_ : transmittance_;
    if (compress) zs.clear(), ts.clear();
    float T = 1.f;
    const int64_t used = in_depth_order(first, last, o.early_ ? 16 : 0, [&](const Fragment& f) {
        T *= (1.f - f.a);
        zs.push_back(f.z);
        ts.push_back(T);
        return !(o.early_ && T < o.threshold_);
    });
    if (o.mesh_ && std::isfinite(o.mesh_->depth[pix])) {  // every fragment is in front of the mesh
        zs.push_back(o.mesh_->depth[pix]);
        ts.push_back(0.f);
    }
    if (compress && !zs.empty()) compress_transmittance(zs.data(), ts.data(), zs.size(), o.eps_, depth_, transmittance_);
    owner_->owner_of_[pix] = index_;
    owner_->offset_[pix] = int64_t(at);
    owner_->count_[pix] = int32_t(depth_.size() - at);
    return used;
}

void TransmittanceResolve::collect(DeepTransmittance& out) const {
    const size_t n = count_.size();
    out.width = width_;
    out.height = height_;
    out.start.assign(n + 1, 0);
    for (size_t p = 0; p < n; ++p) out.start[p + 1] = out.start[p] + count_[p];
    out.depth.resize(size_t(out.start[n]));
    out.transmittance.resize(size_t(out.start[n]));
    parallel_for(n, [&](size_t b, size_t e, unsigned) {
        for (size_t p = b; p < e; ++p) {
            const PixelNodes q = nodes_of(p);
            if (q.count == 0) continue;
            const size_t to = size_t(out.start[p]);
            std::memcpy(out.depth.data() + to, q.depth, q.count * sizeof(float));
            std::memcpy(out.transmittance.data() + to, q.transmittance, q.count * sizeof(float));
        }
    });
}

void raster_transmittance(const Ribbons& ribbons, const RasterOptions& opt, TransmittanceResolve& resolve,
                          RasterStats& stats) {
    const TileGrid grid(resolve.width(), resolve.height(), opt.tile);
    Bins bins;
    bin_segments(ribbons, grid, opt, bins);
    if (bins.per_tile) stats.bin_entries += int64_t(bins.entries.size());
    raster_tiles(bins, grid, resolve.mesh(), opt, resolve, stats);
}

void raster_transmittance(const Ribbons& ribbons, int width, int height, const MeshLayer* mesh,
                          const RasterOptions& opt, DeepTransmittance& out, RasterStats& stats,
                          float compress_eps) {
    TransmittanceResolve resolve(width, height, mesh, opt, compress_eps);
    raster_transmittance(ribbons, opt, resolve, stats);
    resolve.collect(out);
}

}  // namespace hairusd
