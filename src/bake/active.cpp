// Bake stage 4, the active voxels (see active.hpp).
#include "bake/active.hpp"

#include "common/parallel.hpp"

namespace hairusd {

ActiveVoxels active_voxels(const BakeGrid& g, const uint8_t* occ) {
    const int64_t V = g.voxels();
    ActiveVoxels act;
    act.map.assign(size_t(V), -1);
    int64_t A = 0;
    // voxel u is a corner of a point in neighbour v = u - d (d in {-1,0,1}^3)
    // when, on every axis, d = +1 needs the upper half, d = -1 the lower.
    uint8_t mask[27];
    for (int m = 0; m < 27; ++m) {
        const int d[3] = {m % 3 - 1, (m / 3) % 3 - 1, m / 9 - 1};
        uint8_t bits = 0;
        for (int o = 0; o < 8; ++o) {
            bool fits = true;
            for (int a = 0; a < 3; ++a) {
                const int upper = (o >> a) & 1;
                if ((d[a] == 1 && !upper) || (d[a] == -1 && upper)) fits = false;
            }
            if (fits) bits |= uint8_t(1u << o);
        }
        mask[m] = bits;
    }
    std::vector<uint8_t> hits(size_t(V), 0);
    parallel_for(size_t(g.n[2]), [&](size_t zb, size_t ze, unsigned) {
        for (int64_t z = int64_t(zb); z < int64_t(ze); ++z)
            for (int64_t y = 0; y < g.n[1]; ++y)
                for (int64_t x = 0; x < g.n[0]; ++x) {
                    uint8_t hit = 0;
                    for (int m = 0; m < 27 && !hit; ++m) {
                        const int64_t vx = x - (m % 3 - 1), vy = y - ((m / 3) % 3 - 1), vz = z - (m / 9 - 1);
                        if (vx < 0 || vy < 0 || vz < 0 || vx >= g.n[0] || vy >= g.n[1] || vz >= g.n[2]) continue;
                        hit = occ[size_t(g.index(vx, vy, vz))] & mask[m];
                    }
                    hits[size_t(g.index(x, y, z))] = hit ? 1 : 0;
                }
    }, 1);
    for (int64_t v = 0; v < V; ++v)
        if (hits[size_t(v)]) act.map[size_t(v)] = int32_t(A++);
    act.voxels.resize(size_t(A));
    for (int64_t v = 0; v < V; ++v)
        if (act.map[size_t(v)] >= 0) act.voxels[size_t(act.map[size_t(v)])] = uint32_t(v);
    return act;
}

}  // namespace hairusd
