// The "skin normal" self-shadow model (see skin_shadow.hpp).
#include "shading/skin_shadow.hpp"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <limits>
#include <numeric>

#include "common/parallel.hpp"
#include "curves/curves.hpp"

namespace hairusd {

namespace {

bool finite3(const float* p) { return std::isfinite(p[0]) && std::isfinite(p[1]) && std::isfinite(p[2]); }

constexpr double kMaxCells = double(1 << 22);  // 16 MB of cell starts at most

}  // namespace

namespace {

struct Neighbour {
    uint32_t of, nearest;
    double dist;
};

// The nearest other row of `samples` evenly strided finite rows of pts (n x 3; 0 = all); empty when
// fewer than two rows are finite.
std::vector<Neighbour> nearest_pairs(const PointGrid& grid, const std::vector<float>& pts, size_t n,
                                     size_t samples) {
    std::vector<uint32_t> finite;
    for (size_t c = 0; c < n; ++c)
        if (finite3(pts.data() + c * 3)) finite.push_back(uint32_t(c));
    if (finite.size() < 2) return {};
    const size_t m = samples == 0 ? finite.size() : std::min(samples, finite.size());
    std::vector<Neighbour> out(m, Neighbour{0, 0, -1.0});
    parallel_for(m, [&](size_t b, size_t e, unsigned) {
        for (size_t s = b; s < e; ++s) {
            const uint32_t c = finite[size_t((double(s) + 0.5) * double(finite.size()) / double(m))];
            double d2;
            const int64_t j = grid.nearest(pts.data() + size_t(c) * 3, int64_t(c), d2, 16);
            if (j >= 0) out[s] = Neighbour{c, uint32_t(j), std::sqrt(d2)};
        }
    }, 256);
    out.erase(std::remove_if(out.begin(), out.end(), [](const Neighbour& x) { return !(x.dist >= 0.0); }),
              out.end());
    return out;
}

}  // namespace

PointGrid::PointGrid(const float* points, size_t n, double cell) : pts_(points) {
    double lo[3] = {std::numeric_limits<double>::infinity(), std::numeric_limits<double>::infinity(),
                    std::numeric_limits<double>::infinity()};
    double hi[3] = {-lo[0], -lo[1], -lo[2]};
    size_t finite = 0;
    for (size_t i = 0; i < n; ++i) {
        const float* p = points + i * 3;
        if (!finite3(p)) continue;
        ++finite;
        for (int k = 0; k < 3; ++k) {
            lo[k] = std::min(lo[k], double(p[k]));
            hi[k] = std::max(hi[k], double(p[k]));
        }
    }
    if (finite == 0) return;
    const double ex = hi[0] - lo[0], ey = hi[1] - lo[1], ez = hi[2] - lo[2];
    const double extent = std::max({ex, ey, ez, 1e-30});
    if (!(cell > 0.0)) {
        const double surface = 2.0 * (ex * ey + ey * ez + ez * ex);
        cell = surface > 0.0 ? std::sqrt(surface / double(finite)) : extent / std::max(1.0, double(finite));
    }
    // a dense grid of at most kMaxCells cells: coarser cells where the set would need more
    cell = std::max(cell, 1e-30 + extent * 1e-7);
    for (;;) {
        for (int k = 0; k < 3; ++k) dims_[k] = int64_t(std::floor((hi[k] - lo[k]) / cell)) + 1;
        if (double(dims_[0]) * double(dims_[1]) * double(dims_[2]) <= kMaxCells) break;
        cell *= 1.25;
    }
    cell_ = cell;
    for (int k = 0; k < 3; ++k) origin_[k] = lo[k];
    const size_t cells = size_t(dims_[0] * dims_[1] * dims_[2]);
    start_.assign(cells + 1, 0);
    std::vector<uint32_t> slot(n, 0);
    for (size_t i = 0; i < n; ++i) {  // counting sort of the points by cell
        const float* p = points + i * 3;
        if (!finite3(p)) continue;
        slot[i] = uint32_t(index(cell_of(p[0], 0), cell_of(p[1], 1), cell_of(p[2], 2)));
        ++start_[slot[i] + 1];
    }
    for (size_t c = 0; c < cells; ++c) start_[c + 1] += start_[c];
    order_.resize(finite);
    std::vector<uint32_t> fill(start_.begin(), start_.end() - 1);
    for (size_t i = 0; i < n; ++i)
        if (finite3(points + i * 3)) order_[fill[slot[i]]++] = uint32_t(i);
}

int64_t PointGrid::cell_of(double v, int axis) const {
    return std::clamp(int64_t(std::floor((v - origin_[axis]) / cell_)), int64_t(0), dims_[axis] - 1);
}

int64_t PointGrid::index(int64_t x, int64_t y, int64_t z) const { return x + dims_[0] * (y + dims_[1] * z); }

template <class F>
void PointGrid::scan_cell(int64_t k, const float* q, int64_t exclude, F&& f) const {
    for (uint32_t e = start_[size_t(k)], end = start_[size_t(k) + 1]; e < end; ++e) {
        const uint32_t i = order_[e];
        if (int64_t(i) == exclude) continue;
        const float* p = pts_ + size_t(i) * 3;
        const double dx = double(p[0]) - q[0], dy = double(p[1]) - q[1], dz = double(p[2]) - q[2];
        f(i, dx * dx + dy * dy + dz * dz);
    }
}

int64_t PointGrid::nearest(const float* q, int64_t exclude, double& dist2, int max_rings) const {
    dist2 = std::numeric_limits<double>::infinity();
    if (order_.empty() || !finite3(q)) return -1;
    const int64_t cx = int64_t(std::floor((q[0] - origin_[0]) / cell_));
    const int64_t cy = int64_t(std::floor((q[1] - origin_[1]) / cell_));
    const int64_t cz = int64_t(std::floor((q[2] - origin_[2]) / cell_));
    int64_t best = -1;
    auto visit = [&](int64_t x, int64_t y, int64_t z) {
        if (x < 0 || y < 0 || z < 0 || x >= dims_[0] || y >= dims_[1] || z >= dims_[2]) return;
        scan_cell(index(x, y, z), q, exclude, [&](uint32_t i, double d2) {
            if (d2 < dist2) {
                dist2 = d2;
                best = int64_t(i);
            }
        });
    };
    for (int r = 0; r <= max_rings; ++r) {
        // the shell of cells at Chebyshev distance r from q's cell
        for (int64_t dz = -r; dz <= r; ++dz)
            for (int64_t dy = -r; dy <= r; ++dy) {
                const bool face = std::abs(dz) == r || std::abs(dy) == r;
                for (int64_t dx = -r; dx <= r; dx += (face ? 1 : 2 * std::max(r, 1)))
                    visit(cx + dx, cy + dy, cz + dz);
            }
        // every point not yet visited is farther than r cells from q
        if (best >= 0 && std::sqrt(dist2) <= double(r) * cell_) return best;
    }
    return best;  // the nearest within max_rings cells (not provably global beyond them), or -1
}

void PointGrid::count_within(const float* q, const double* r, int k, int64_t exclude, size_t* counts) const {
    std::fill(counts, counts + k, size_t(0));
    if (k <= 0 || order_.empty() || !finite3(q) || !(r[k - 1] >= 0.0)) return;
    const double rmax = r[k - 1];
    int64_t lo[3], hi[3];
    for (int a = 0; a < 3; ++a) {
        lo[a] = std::max(int64_t(0), int64_t(std::floor((q[a] - rmax - origin_[a]) / cell_)));
        hi[a] = std::min(dims_[a] - 1, int64_t(std::floor((q[a] + rmax - origin_[a]) / cell_)));
    }
    double r2[16];
    const int kk = std::min(k, 16);
    for (int j = 0; j < kk; ++j) r2[j] = r[j] * r[j];
    for (int64_t z = lo[2]; z <= hi[2]; ++z)
        for (int64_t y = lo[1]; y <= hi[1]; ++y)
            for (int64_t x = lo[0]; x <= hi[0]; ++x)
                scan_cell(index(x, y, z), q, exclude, [&](uint32_t, double d2) {
                    for (int j = kk - 1; j >= 0 && d2 <= r2[j]; --j) ++counts[j];
                });
}

namespace {

// The normal of one hair: the skin's at the root (root_normals row), else the direction of the first
// non-degenerate control-polygon segment; 0, 1 or 2 says which (2: none, (0, 0, 1)).
int hair_normal(const float* P, int64_t n, const float* root_normal, float dir[3]) {
    if (root_normal) {
        const float* r = root_normal;
        const double l = std::sqrt(double(r[0]) * r[0] + double(r[1]) * r[1] + double(r[2]) * r[2]);
        if (std::isfinite(l) && l > 1e-20) {
            dir[0] = float(r[0] / l), dir[1] = float(r[1] / l), dir[2] = float(r[2] / l);
            return 0;
        }
    }
    if (finite3(P)) {
        for (int64_t i = 1; i < n; ++i) {
            const float* Q = P + i * 3;
            if (!finite3(Q)) break;
            const double dx = Q[0] - P[0], dy = Q[1] - P[1], dz = Q[2] - P[2];
            const double l = std::sqrt(dx * dx + dy * dy + dz * dz);
            if (l > 1e-12 * (1.0 + std::abs(P[0]) + std::abs(P[1]) + std::abs(P[2]))) {
                dir[0] = float(dx / l), dir[1] = float(dy / l), dir[2] = float(dz / l);
                return 1;
            }
        }
    }
    dir[0] = 0.f, dir[1] = 0.f, dir[2] = 1.f;
    return 2;
}

struct HairLayer {
    double thinned = 0.0;  // the sum of l x w x g over the hair's segments
    double area = 0.0;     // the sum of l x w (the hair's area; 0 without widths)
    double height = 0.0;   // the largest height above the root along the normal
};

// One hair's depth per point (its share of the hair's material above the point's height, 1 at the root),
// and its area and height. k: the skin's curvature (>= 0); w: per point or null (1 for the depths, 0 for
// the area).
HairLayer hair_depth(const float* P, const float* w, int64_t n, const float dir[3], double k, float* depth,
                     std::vector<double>& z, std::vector<double>& m) {
    HairLayer layer;
    z.assign(size_t(n), std::numeric_limits<double>::quiet_NaN());
    m.assign(size_t(n), 0.0);  // m[j]: segment j -> j + 1
    if (finite3(P))
        for (int64_t i = 0; i < n; ++i)
            if (finite3(P + i * 3))
                z[size_t(i)] = std::max(0.0, double(P[i * 3] - P[0]) * dir[0] + double(P[i * 3 + 1] - P[1]) * dir[1] +
                                                 double(P[i * 3 + 2] - P[2]) * dir[2]);
    // the mean of g(z) = 1 / (1 + k z)^2 over a segment whose height runs linearly from za to zb
    auto g = [k](double za, double zb) { return 1.0 / ((1.0 + k * za) * (1.0 + k * zb)); };
    double total = 0.0, length = 0.0;
    bool monotonic = true;
    for (int64_t j = 0; j + 1 < n; ++j) {
        const double za = z[size_t(j)], zb = z[size_t(j) + 1];
        if (!std::isfinite(za) || !std::isfinite(zb)) continue;
        const float* p = P + j * 3;
        const float* q = p + 3;
        const double dx = q[0] - p[0], dy = q[1] - p[1], dz = q[2] - p[2];
        double lw = std::sqrt(dx * dx + dy * dy + dz * dz);
        length += lw;
        layer.height = std::max(layer.height, std::max(za, zb));
        if (w) {
            const double wj = 0.5 * (double(w[j]) + double(w[j + 1]));
            lw *= std::isfinite(wj) && wj > 0.0 ? wj : 0.0;
            layer.area += lw;
        }
        m[size_t(j)] = lw;
        total += lw * g(za, zb);
        monotonic = monotonic && zb >= za;
    }
    const double eps = 1e-6 * length;
    double suffix = 0.0;
    for (int64_t i = n - 1; i >= 0; --i) {
        const double zi = z[size_t(i)];
        double above = 0.0;
        if (!(total > 0.0) || !std::isfinite(zi)) {
            depth[i] = 0.f;
        } else if (monotonic) {  // the segments tip-ward of the point are the ones above it
            // (a segment next to a non-finite point carries nothing: m = 0, and g of its NaN height
            // must not reach the sum)
            if (i + 1 < n && m[size_t(i)] > 0.0) suffix += m[size_t(i)] * g(z[size_t(i)], z[size_t(i) + 1]);
            above = suffix;
        } else {  // each segment's part above the point's height
            for (int64_t j = 0; j + 1 < n; ++j) {
                if (m[size_t(j)] == 0.0) continue;
                const double lo = std::min(z[size_t(j)], z[size_t(j) + 1]), hi = std::max(z[size_t(j)], z[size_t(j) + 1]);
                if (hi - lo > eps) {
                    if (hi > zi) {
                        const double from = std::max(lo, zi);
                        above += m[size_t(j)] * (hi - from) / (hi - lo) * g(from, hi);
                    }
                } else if (lo > zi + eps || (hi >= zi - eps && j >= i)) {  // level: tip-ward counts as above
                    above += m[size_t(j)] * g(lo, hi);
                }
            }
        }
        if (total > 0.0 && std::isfinite(zi)) depth[i] = std::clamp(float(above / total), 0.f, 1.f);
    }
    layer.thinned = total;
    return layer;
}

}  // namespace

SkinShadowStats skin_shadow(const float* points, const int32_t* counts, size_t curves, const float* widths,
                            const float* root_normals, float* normal, float* depth, size_t density_samples,
                            const float* root_curvature) {
    SkinShadowStats st;
    const Offsets off = prefix_offsets(counts, curves);
    std::atomic<int64_t> from_skin{0}, from_segment{0}, fallback{0};
    std::vector<HairLayer> layers(curves);
    std::vector<char> skin_normal(curves, 0);  // the hair's normal is its root's skin normal
    std::vector<float> roots(curves * 3, std::numeric_limits<float>::quiet_NaN()), dirs(curves * 3, 0.f);
    // 1. each hair's normal and root
    parallel_for(curves, [&](size_t b, size_t e, unsigned) {
        int64_t from[3] = {0, 0, 0};
        for (size_t c = b; c < e; ++c) {
            const int64_t a = off[c], n = off[c + 1] - off[c];
            if (n <= 0) continue;
            const float* P = points + a * 3;
            float* dir = dirs.data() + c * 3;
            const int source = hair_normal(P, n, root_normals ? root_normals + c * 3 : nullptr, dir);
            ++from[source];
            skin_normal[c] = source == 0;
            for (int64_t i = 0; i < n; ++i) std::copy(dir, dir + 3, normal + (a + i) * 3);
            if (finite3(P)) std::copy(P, P + 3, roots.data() + c * 3);
        }
        from_skin += from[0];
        from_segment += from[1];
        fallback += from[2];
    }, 1024);
    st.skin_normal_curves = from_skin;
    st.segment_normal_curves = from_segment;
    st.fallback_curves = fallback;

    // 2. neighbouring roots: the spacing and the curvature between their normals,
    // (n_i - n_j).(p_i - p_j) / |p_i - p_j|^2 (1/R on a sphere of radius R), averaged
    const PointGrid grid(roots.data(), curves);
    const std::vector<Neighbour> pairs = nearest_pairs(grid, roots, curves, density_samples);
    double dsum = 0.0, ksum = 0.0;
    size_t kn = 0;
    for (const Neighbour& nb : pairs) {
        dsum += nb.dist;
        if (nb.dist > 0.0) {
            const float* u = dirs.data() + size_t(nb.of) * 3;
            const float* v = dirs.data() + size_t(nb.nearest) * 3;
            const float* pu = roots.data() + size_t(nb.of) * 3;
            const float* pv = roots.data() + size_t(nb.nearest) * 3;
            double dot = 0.0;
            for (int k = 0; k < 3; ++k) dot += (double(u[k]) - v[k]) * (double(pu[k]) - pv[k]);
            ksum += dot / (nb.dist * nb.dist);
            ++kn;
        }
    }
    const double neighbour_curvature = std::max(0.0, kn ? ksum / double(kn) : 0.0);
    st.mean_root_spacing = pairs.empty() ? 0.0 : dsum / double(pairs.size());

    // 3. each hair's depth: the share of its material above each point's height, thinned by
    // (R / (R + z))^2 where the skin curves (a layer rising over a sphere spreads as 1/r^2)
    std::vector<double> curvature(curves, 0.0);
    parallel_for(curves, [&](size_t b, size_t e, unsigned) {
        std::vector<double> z, m;
        for (size_t c = b; c < e; ++c) {
            const int64_t a = off[c], n = off[c + 1] - off[c];
            if (n <= 0) continue;
            // the skin's own curvature where the hair's normal is the skin's, else its neighbours'
            double k = neighbour_curvature;
            if (root_curvature && skin_normal[c] && std::isfinite(root_curvature[c]))
                k = std::max(0.0, double(root_curvature[c]));
            curvature[c] = k;
            layers[c] = hair_depth(points + a * 3, widths ? widths + a : nullptr, n, dirs.data() + c * 3, k,
                                   depth + a, z, m);
        }
    }, 1024);
    size_t hairs = 0;
    double csum = 0.0, thinned = 0.0, area_sum = 0.0, hsum = 0.0;
    for (size_t c = 0; c < curves; ++c)
        if (off[c + 1] > off[c]) {
            csum += curvature[c];
            thinned += layers[c].thinned;
            area_sum += layers[c].area;
            hsum += layers[c].height;
            ++hairs;
        }
    st.mean_hair_area = hairs ? area_sum / double(hairs) : 0.0;
    st.mean_height = hairs ? hsum / double(hairs) : 0.0;
    const double mean_curvature = hairs ? csum / double(hairs) : 0.0;
    st.skin_radius = mean_curvature > 0.0 ? 1.0 / mean_curvature : std::numeric_limits<double>::infinity();

    // 4. the scale: (pi/4) x root density x the mean thinned hair area
    st.scale = 1.0;
    if (!widths) return st;
    if (pairs.empty()) {
        st.scale = 1e-6;  // no neighbours: no layer to shadow through
        return st;
    }
    // density: the step kernel's estimate count / (pi r^2) around each sampled root, averaged over 7 radii
    // from 2.5 to 4 mean spacings (about 5 to 12 roots each): several radii, since one alone can land on a
    // ring of grid points (bounds tested in tests/test_skin_shadow.py: random, square, hexagonal, jittered)
    const double kPi = 3.14159265358979323846;
    constexpr int kRadii = 7;
    std::vector<double> per(pairs.size(), 0.0);
    double radii[kRadii];
    for (int k = 0; k < kRadii; ++k) radii[k] = st.mean_root_spacing * (2.5 + 1.5 * k / (kRadii - 1));
    parallel_for(pairs.size(), [&](size_t b, size_t e, unsigned) {
        size_t within[kRadii];
        for (size_t i = b; i < e; ++i) {
            grid.count_within(roots.data() + size_t(pairs[i].of) * 3, radii, kRadii, int64_t(pairs[i].of), within);
            double sum = 0.0;
            for (int k = 0; k < kRadii; ++k) sum += double(within[k]) / (kPi * radii[k] * radii[k]);
            per[i] = sum / kRadii;
        }
    }, 256);
    st.root_density = st.mean_root_spacing > 0.0
                          ? std::accumulate(per.begin(), per.end(), 0.0) / double(pairs.size()) : 0.0;
    st.scale = std::max(1e-6, 0.25 * kPi * st.root_density * (hairs ? thinned / double(hairs) : 0.0));
    if (!std::isfinite(st.scale)) st.scale = 1.0;
    return st;
}

void nearest_points(const float* points, size_t n, const float* queries, size_t q, int64_t* out, int max_rings) {
    const PointGrid grid(points, n);
    parallel_for(q, [&](size_t b, size_t e, unsigned) {
        for (size_t i = b; i < e; ++i) {
            double d2;
            out[i] = grid.nearest(queries + i * 3, -1, d2, max_rings);
        }
    }, 1024);
}

}  // namespace hairusd
