// Deep shadow map compression (see compress.hpp).
#include "shadow/compress.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

namespace hairusd {
namespace {

// The greedy segment builder: from an origin, the range of slopes [lo, hi] whose line passes within
// eps of every point accepted since; a point that empties the range ends the segment at the last
// accepted depth, on the line of the range's middle slope, and starts the next one there.
class SegmentBuilder {
public:
    SegmentBuilder(float eps, std::vector<float>& od, std::vector<float>& ot) : eps_(eps), out_z_(od), out_t_(ot) {}

    void start(float z, float t) {
        emit(z, t);
    }

    void add(float z, float t) {
        for (;;) {
            const double dz = double(z) - oz_;
            if (dz <= 0.0) {  // at the origin's depth: any slope passes; a larger step is a jump
                if (std::fabs(double(t) - ot_) > eps_) emit(z, t);
                return;
            }
            const double a = (double(t) - eps_ - ot_) / dz, b = (double(t) + eps_ - ot_) / dz;
            const double lo = std::max(lo_, a), hi = std::min(hi_, b);
            if (lo <= hi) {
                lo_ = lo, hi_ = hi, last_z_ = z, open_ = true;
                return;
            }
            close();  // (open_ holds: an unconstrained range takes any point) and test again from there
        }
    }

    void finish() {
        if (open_) close();
    }

private:
    void emit(float z, float t) {
        out_z_.push_back(z);
        out_t_.push_back(t);
        oz_ = z, ot_ = t;
        lo_ = -std::numeric_limits<double>::infinity(), hi_ = std::numeric_limits<double>::infinity();
        open_ = false;
    }
    void close() {
        const double s = 0.5 * (lo_ + hi_);
        emit(last_z_, float(ot_ + s * (double(last_z_) - oz_)));
    }

    const double eps_;
    std::vector<float>& out_z_;
    std::vector<float>& out_t_;
    double oz_ = 0.0, ot_ = 1.0, lo_ = 0.0, hi_ = 0.0;
    float last_z_ = 0.f;
    bool open_ = false;
};

}  // namespace

size_t compress_transmittance(const float* depth, const float* t, size_t n, float eps, std::vector<float>& out_depth,
                              std::vector<float>& out_t) {
    if (n == 0) return 0;
    const size_t before = out_depth.size();
    SegmentBuilder seg(std::max(eps, 0.f), out_depth, out_t);
    // the step function as a polyline: (depth[i], t[i - 1]) then (depth[i], t[i]), t[-1] = 1
    seg.start(depth[0], 1.f);
    float prev = 1.f;
    for (size_t i = 0; i < n; ++i) {
        if (i > 0) seg.add(depth[i], prev);
        seg.add(depth[i], t[i]);
        prev = t[i];
    }
    seg.finish();
    return out_depth.size() - before;
}

float eval_piecewise_linear(const float* depth, const float* t, size_t n, float z) {
    if (n == 0 || !(z >= depth[0])) return 1.f;
    // the last vertex at or in front of z
    const size_t k = size_t(std::upper_bound(depth, depth + n, z) - depth) - 1;
    if (k + 1 >= n) return t[n - 1];
    const float dz = depth[k + 1] - depth[k];
    const float f = dz > 0.f ? (z - depth[k]) / dz : 1.f;
    return t[k] + f * (t[k + 1] - t[k]);
}

float eval_step(const float* depth, const float* t, size_t n, float z) {
    if (n == 0 || !(z >= depth[0])) return 1.f;
    const size_t k = size_t(std::upper_bound(depth, depth + n, z) - depth) - 1;
    return t[k];
}

}  // namespace hairusd
