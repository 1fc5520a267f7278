// The "skin normal" self-shadow model (the seed's cheap alternative to the voxel bake):
// every control point of a hair takes the skin normal at the hair's root as its
// sphere-model normal. The hair layer is modelled as uniform over the skin: at height z
// above the skin (along the normal) its extinction is the bake's (pi/4 x hair area per
// volume), thinned by (R / (R + z))^2 where the skin curves (radius R: a layer rising over a
// sphere spreads as 1/r^2), so that the optical depth along the normal from height z out is
//   tau(z) = (pi/4) x root density x mean over hairs of the integral of
//            width x (R / (R + z'))^2 ds over the hair's parts above z,
// each hair standing for its neighbours (mean field). A point's depth is its own hair's
// share above its height, tau(z) / tau(0) (1 at the root, 0 at the tip; a level stretch
// counts tip-ward as above), and the scale (the optical depth at depth 1, what the bake's
// scale is) is tau(0). Straight radial hair of length L on a sphere of radius R: the exact
// integral, tau(0) = (pi/4) rho w L R / (R + L) and depth (1/r - 1/(R+L)) / (1/R - 1/(R+L));
// a flat skin: linear in height. The root density (hairs per area) comes from how many
// roots lie within r of each sampled root,
// count / (pi r^2) averaged over r = 2.5 to 4 d (d: the mean nearest-root distance): within 3%
// for random roots, 6% for square and hexagonal grids, 8% for a jittered layer (the root itself
// is not counted; tests/test_skin_shadow.py); 1/R is the normal
// curvature (n_i - n_j).(p_i - p_j) / |p_i - p_j|^2 (exact on a sphere): given per hair
// (root_curvature, from the skin mesh's vertex normals) or else averaged over neighbouring
// roots' normals. A concave skin (1/R < 0) is taken as flat; a hair below its root's
// tangent plane counts as at height 0 (long hanging hair is over-darkened: use the bake).
#pragma once
#include <cstddef>
#include <cstdint>
#include <vector>

#include "common/records.hpp"

namespace hairusd {

// Exact nearest neighbours among a fixed point set, on a dense uniform grid (at most 4M cells).
class PointGrid {
public:
    // points: n x 3; non-finite points are left out. cell <= 0: from the bounding box's
    // surface area over n (about one point per cell on a surface-like set).
    PointGrid(const float* points, size_t n, double cell = 0.0);
    // The index of the point nearest q (not `exclude`), or -1 when none lies within
    // max_rings cells; dist2 gets its squared distance.
    int64_t nearest(const float* q, int64_t exclude, double& dist2, int max_rings = 8) const;
    // How many points (not `exclude`) lie within each of k distances r[0] <= ... <= r[k-1] of q
    // (one scan of the cells within r[k-1]); counts gets k values.
    void count_within(const float* q, const double* r, int k, int64_t exclude, size_t* counts) const;
    double cell() const { return cell_; }
    size_t size() const { return order_.size(); }

private:
    int64_t cell_of(double v, int axis) const;
    int64_t index(int64_t x, int64_t y, int64_t z) const;
    // f(point index, squared distance to q) for each point of cell k but `exclude`
    template <class F>
    void scan_cell(int64_t k, const float* q, int64_t exclude, F&& f) const;
    const float* pts_;
    double cell_ = 1.0, origin_[3] = {0, 0, 0};
    int64_t dims_[3] = {0, 0, 0};
    std::vector<uint32_t> start_;  // cell c's points: order_[start_[c] .. start_[c + 1])
    std::vector<uint32_t> order_;  // finite point indices, by cell
};

// points: N x 3 object space; counts: C curves; widths: N per point (or null: the
// scale is then 1); root_normals: C x 3 (or null: the direction of each hair's first
// non-degenerate control-polygon segment; a zero or non-finite row also falls back
// to it). Writes normal (N x 3, unit) and depth (N, in [0, 1]), along the control
// polygon. Curves of 1 point: depth 0; non-finite points: depth 0.
// density_samples: roots queried for the spacing (evenly strided), 0 = all. root_curvature:
// C per hair, the skin's curvature 1/R under the root, used where the hair's normal is its
// root_normals row (null, NaN, or a hair whose normal falls back: from neighbouring roots' normals).
SkinShadowStats skin_shadow(const float* points, const int32_t* counts, size_t curves, const float* widths,
                            const float* root_normals, float* normal, float* depth,
                            size_t density_samples, const float* root_curvature);

// For each of q query points (q x 3) the row index of the nearest of the n
// points (n x 3), -1 where none is within max_rings grid cells.
void nearest_points(const float* points, size_t n, const float* queries, size_t q, int64_t* out,
                    int max_rings);

}  // namespace hairusd
