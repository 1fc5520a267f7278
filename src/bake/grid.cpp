// Bake stage 1, the grid (see grid.hpp).
#include "bake/grid.hpp"

#include <algorithm>
#include <limits>
#include <stdexcept>
#include <string>
#include <vector>

#include "common/parallel.hpp"

namespace hairusd {

PointBounds point_bounds(const float* points, const float* weights, size_t n) {
    const unsigned workers = worker_count();
    std::vector<double> wmin(size_t(workers) * 3, std::numeric_limits<double>::infinity());
    std::vector<double> wmax(size_t(workers) * 3, -std::numeric_limits<double>::infinity());
    std::vector<double> wabs(workers, 0.0), wwt(workers, 0.0);
    std::vector<int64_t> wvalid(workers, 0);
    parallel_for(n, [&](size_t b, size_t e, unsigned w) {
        double lo[3] = {wmin[3 * w], wmin[3 * w + 1], wmin[3 * w + 2]};
        double hi[3] = {wmax[3 * w], wmax[3 * w + 1], wmax[3 * w + 2]};
        double mabs = 0, mw = 0;
        int64_t cnt = 0;
        for (size_t i = b; i < e; ++i) {
            const float* p = points + 3 * i;
            if (!finite3(p)) continue;
            ++cnt;
            for (int a = 0; a < 3; ++a) {
                lo[a] = std::min(lo[a], double(p[a]));
                hi[a] = std::max(hi[a], double(p[a]));
                mabs = std::max(mabs, std::fabs(double(p[a])));
            }
            mw = std::max(mw, double(clean_weight(weights[i])));
        }
        for (int a = 0; a < 3; ++a) { wmin[3 * w + a] = lo[a]; wmax[3 * w + a] = hi[a]; }
        wabs[w] = mabs;
        wwt[w] = mw;
        wvalid[w] = cnt;
    });
    PointBounds pb;
    for (int a = 0; a < 3; ++a) {
        pb.lo[a] = std::numeric_limits<double>::infinity();
        pb.hi[a] = -pb.lo[a];
    }
    for (unsigned w = 0; w < workers; ++w) {
        for (int a = 0; a < 3; ++a) {
            pb.lo[a] = std::min(pb.lo[a], wmin[3 * w + a]);
            pb.hi[a] = std::max(pb.hi[a], wmax[3 * w + a]);
        }
        pb.max_abs = std::max(pb.max_abs, wabs[w]);
        pb.max_weight = std::max(pb.max_weight, wwt[w]);
        pb.valid += wvalid[w];
    }
    return pb;
}

BakeGrid bake_grid(const PointBounds& bounds, const BakeParams& params) {
    const double* lo = bounds.lo;
    const double* hi = bounds.hi;
    BakeGrid g;
    double ext = std::max({hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]});
    // A box of (nearly) zero size, all points in one spot or within a few float
    // ulps, still needs a voxel size: a thousandth of the coordinates'
    // magnitude or the hair's own scale (sqrt of the largest area), else 1e-3.
    if (!(ext > 1e-6 * bounds.max_abs) || !(ext > 0)) {
        double min_ext = std::max(1e-3 * bounds.max_abs, std::sqrt(bounds.max_weight));
        if (!(min_ext > 0) || !std::isfinite(min_ext)) min_ext = 1e-3;
        ext = std::max(ext, min_ext);
    }
    g.h = ext / params.resolution;
    g.inv_h = 1.0 / g.h;
    for (int a = 0; a < 3; ++a) {
        double cells = std::ceil((hi[a] - lo[a]) * g.inv_h - 1e-6);
        int64_t na = std::clamp<int64_t>(int64_t(cells), 1, params.resolution);
        g.n[a] = na + 2 * int64_t(params.padding);
        g.origin[a] = 0.5 * (lo[a] + hi[a]) - 0.5 * double(g.n[a]) * g.h;
    }
    const int64_t V = g.voxels();
    // sigma, blocked, flags, occupancy, active map, flood queue, one permuted
    // copy, records; deposit partials (9 bytes a worker) before the sweep.
    const double bytes = double(V) * (4 + 4 + 1 + 1 + 4 + 4 + 8 + 16 + 9.0 * std::min<unsigned>(worker_count(), 4));
    if (bytes > kBakeMemoryLimit || V > (int64_t(1) << 31))
        throw std::invalid_argument(
            "bake: a " + std::to_string(g.n[0]) + "x" + std::to_string(g.n[1]) + "x" +
            std::to_string(g.n[2]) + " voxel grid needs about " +
            std::to_string((long long)(bytes / double(1 << 20))) + " MiB; lower the resolution");
    return g;
}

}  // namespace hairusd
