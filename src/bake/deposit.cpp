// Bake stage 2, the extinction grid (see deposit.hpp).
#include "bake/deposit.hpp"

#include <algorithm>

#include "common/parallel.hpp"

namespace hairusd {

namespace {
constexpr double kPi = 3.14159265358979323846;
}

Extinction deposit_extinction(const BakeGrid& g, const float* points, const float* weights, size_t n) {
    const int64_t V = g.voxels();
    Extinction ex;
    ex.sigma.assign(size_t(V), 0.f);
    ex.occupancy.assign(size_t(V), 0);
    // P partial grids (9 bytes a voxel each), each summing a contiguous range of the points
    const size_t cap = std::max<size_t>(1, size_t((256u << 20) / (9 * double(V))));
    const size_t P = std::max<size_t>(1, std::min<size_t>({size_t(worker_count()), cap, n / 65536 + 1}));
    std::vector<std::vector<double>> part(P);
    std::vector<std::vector<uint8_t>> pocc(P);
    parallel_for(P, [&](size_t b, size_t e, unsigned) {
        for (size_t p = b; p < e; ++p) {
            part[p].assign(size_t(V), 0.0);
            pocc[p].assign(size_t(V), 0);
            double* acc = part[p].data();
            uint8_t* oc = pocc[p].data();
            const size_t i0 = n * p / P, i1 = n * (p + 1) / P;
            for (size_t i = i0; i < i1; ++i) {
                const float* q = points + 3 * i;
                if (!finite3(q)) continue;
                int64_t ijk[3];
                int octant = 0;
                for (int a = 0; a < 3; ++a) {
                    const double gc = (double(q[a]) - g.origin[a]) * g.inv_h;
                    const double c = std::clamp(fast_floor(gc), 0.0, double(g.n[a] - 1));
                    ijk[a] = int64_t(c);
                    octant |= (gc - c >= 0.5) << a;
                }
                const int64_t v = g.index(ijk[0], ijk[1], ijk[2]);
                acc[v] += clean_weight(weights[i]);
                oc[v] |= uint8_t(1u << octant);
            }
        }
    }, 1);
    const double scale = 0.25 * kPi / (g.h * g.h * g.h);
    float* sigma = ex.sigma.data();
    uint8_t* occ = ex.occupancy.data();
    parallel_for(size_t(V), [&](size_t b, size_t e, unsigned) {
        for (size_t v = b; v < e; ++v) {
            double s = 0;
            uint8_t o = 0;
            for (size_t p = 0; p < P; ++p) s += part[p][v], o |= pocc[p][v];
            sigma[v] = float(std::min(kBakeMaxSigma, s * scale));
            occ[v] = o;
        }
    });
    return ex;
}

}  // namespace hairusd
