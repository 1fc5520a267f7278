// Self-shadow bake, the driver: checks the parameters and runs the stages (bake.hpp lists them)
// in order, freeing each stage's arrays as soon as the later stages no longer need them.
// HAIRUSD_BAKE_TIMING=1 prints each stage's wall and CPU time on stderr.
#include "bake/bake.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <stdexcept>
#include <string>

#include "bake/active.hpp"
#include "bake/deposit.hpp"
#include "bake/estimator.hpp"
#include "bake/grid.hpp"
#include "bake/interpolate.hpp"
#include "bake/skin.hpp"
#include "bake/sweep.hpp"

namespace hairusd {
namespace {

constexpr double kPi = 3.14159265358979323846;

// Wall and CPU time since the previous lap, on stderr, when HAIRUSD_BAKE_TIMING is set.
class StageTimer {
public:
    void lap(const char* what) {
        if (!enabled_) return;
        auto now = std::chrono::steady_clock::now();
        std::clock_t c = std::clock();
        std::fprintf(stderr, "bake %-10s wall %7.3f s  cpu %7.3f s\n", what,
                     std::chrono::duration<double>(now - wall_).count(), double(c - cpu_) / CLOCKS_PER_SEC);
        wall_ = now;
        cpu_ = c;
    }

private:
    bool enabled_ = std::getenv("HAIRUSD_BAKE_TIMING") != nullptr;
    std::chrono::steady_clock::time_point wall_ = std::chrono::steady_clock::now();
    std::clock_t cpu_ = std::clock();
};

}  // namespace

std::vector<double> bake_directions(int k) {
    if (k < 1) return {};
    std::vector<double> d(size_t(k) * 3);
    const double golden = kPi * (3.0 - std::sqrt(5.0));
    for (int i = 0; i < k; ++i) {
        double z = 1.0 - (2.0 * i + 1.0) / k;
        double r = std::sqrt(std::max(0.0, 1.0 - z * z));
        double phi = golden * i;
        d[3 * i] = r * std::cos(phi);
        d[3 * i + 1] = r * std::sin(phi);
        d[3 * i + 2] = z;
    }
    return d;
}

void check_bake_params(const BakeParams& params) {
    if (params.resolution < 1 || params.resolution > kMaxBakeResolution)
        throw std::invalid_argument("bake: resolution must be in 1.." + std::to_string(kMaxBakeResolution));
    if (params.directions < 1 || params.directions > kMaxBakeDirections)
        throw std::invalid_argument("bake: directions must be in 1.." + std::to_string(kMaxBakeDirections));
    if (params.padding < 0 || params.padding > 1024)
        throw std::invalid_argument("bake: padding must be in 0..1024");
}

BakeResult bake_self_shadow(const float* points, const float* weights, size_t n, const float* tris,
                            size_t t, const BakeParams& params, float* normals, float* depth) {
    check_bake_params(params);
    StageTimer timer;
    BakeResult res;
    BakeStats& st = res.stats;
    const int K = params.directions;
    st.directions = K;

    const PointBounds bounds = point_bounds(points, weights, n);
    st.invalid_points = int64_t(n) - bounds.valid;
    if (bounds.valid == 0) {
        for (size_t i = 0; i < n; ++i) {
            normals[3 * i] = 0.f;
            normals[3 * i + 1] = 0.f;
            normals[3 * i + 2] = 1.f;
            depth[i] = 0.f;
        }
        return res;
    }
    timer.lap("bbox");

    const BakeGrid g = bake_grid(bounds, params);
    for (int a = 0; a < 3; ++a) {
        st.grid[a] = g.n[a];
        st.origin[a] = g.origin[a];
    }
    st.voxel_size = g.h;

    Extinction ex = deposit_extinction(g, points, weights, n);
    timer.lap("deposit");

    SkinVoxels skin = skin_voxels(g, tris, t);
    st.skin_voxels = skin.skin;
    st.inside_voxels = skin.inside;
    timer.lap("skin");

    ActiveVoxels active = active_voxels(g, ex.occupancy.data());
    ex.occupancy = std::vector<uint8_t>();
    st.active_voxels = active.count();
    check_sweep_memory(active.count(), K, params.debug);
    timer.lap("active");

    const std::vector<double> dirs = bake_directions(K);
    std::vector<uint16_t> codes = sweep_directions(g, ex.sigma.data(), skin.blocked.data(), active, dirs);
    ex.sigma = std::vector<float>();
    skin.blocked = std::vector<float>();
    active.map = std::vector<int32_t>();
    timer.lap("sweeps");

    const HugeVector<VoxelRec> rec = estimate_voxels(size_t(g.voxels()), codes.data(), active.voxels,
                                                     skin.cls.data(), dirs);
    if (params.debug) estimator_debug(codes.data(), K, active.voxels, rec, res.debug);
    codes = std::vector<uint16_t>();
    st.max_depth = max_escape_depth(rec, active.voxels);
    active.voxels = std::vector<uint32_t>();
    timer.lap("estimate");

    const PointCounts pc = interpolate_points(g, rec.data(), float(st.max_depth), points, n, normals, depth);
    st.enclosed_points = pc.enclosed;
    st.fallback_points = pc.fallback;
    st.skin_points = pc.skin;
    timer.lap("points");
    return res;
}

}  // namespace hairusd
