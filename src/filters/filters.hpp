// The render-time scene filters' per-hair work (docs/design.md §2; seed: "Hair Geometry", "Hair Culling").
//
// Each filter turns one prim's curves into a per-curve opacity weight (0: the hair is dropped before
// any tessellation) and, for LOD, a width multiplier. They run before the tessellator and read only
// the control points (plus widths and the baked self-shadow normals), in camera space through the
// double-precision object->camera matrix, so hair far from the origin is judged where it is.
//
//   clip   whole hairs whose cubic hull (Bezier control points of every segment), widened by their
//          largest width, lies outside one plane of the view frustum grown by a margin in pixels.
//   cull   the hair's self-shadow normal (mean of its control points', or the root's) against the
//          direction to the eye: weight 1 below the fade angle, 0 past the cull angle, linear in
//          angle between (the seed's two angles: no popping). The seed assumes the hair in front hides
//          what faces away; where it does not (a thin curtain seen through another), culling would punch
//          holes. So the factor applies only in proportion to how hidden the hair is: its visibility V
//          towards the eye, the mean over its points of the baked sphere model's transmittance
//          exp(-optical t(E)) with the eye as the light, gives weight 1 - (1 - factor) h, hidden
//          h = clamp(2 (1 - V / Vmax), 0, 1): fully culled where V <= Vmax / 2, not at all from Vmax. A
//          culled hair loses at most V h <= Vmax / 2 of its coverage, under the sphere model (which
//          underestimates how much of a thin curtain shows through another: docs/design.md §2).
//   lod    hair count follows projected density: a coarse screen grid of hair length per pixel
//          (bilinear splat, bilinear gather) gives each hair the number of hairs D that share its
//          pixels; it keeps the fraction f = clamp(max(D_target / D, w_px / max_width_px), f_min, 1)
//          of such hairs, chosen by a stable rank (a hash of the curve index): hairs whose rank lies in
//          a band [s(1 - band), s] fade linearly, those above s are dropped, and the widths of all that
//          remain are scaled by 1/E (E the expected weight, f for small f), so that the expected covered
//          area (sum of weight x width) is kept.
#pragma once
#include <cstddef>
#include <cstdint>

#include "curves/curves.hpp"
#include "common/records.hpp"

namespace hairusd {

// One prim's curves as the filters see them.
struct FilterCurves {
    Topology topo;
    const float* points = nullptr;  // (N, 3) object space
    const int32_t* counts = nullptr;
    size_t curves = 0;
    size_t point_count = 0;
    double to_camera[16];  // row vectors: p_cam = [p, 1] * M
    PrimvarView widths;    // values == nullptr: none authored
    const float* width_scale = nullptr;  // optional (C,): hairtype widthScale x earlier width multipliers
    float fallback_width_px;             // screen width of hair without widths
};

// The filters' settings: every value the caller's (FilterSettings and the schema's fallbacks).
struct ClipParams {
    double margin_px;  // the frustum grows by this many pixels on each side
};

struct CullParams {
    const float* fade_deg = nullptr;  // optional (C,) per-curve fade angle (degrees), else fade_const
    const float* cull_deg = nullptr;  // optional (C,) per-curve cull angle, else cull_const
    float fade_const, cull_const;
    bool mean_normal;  // false: the root's normal
    // The visibility bound: depth (N,) the baked normalised depth per point (nullptr: the angle alone
    // decides, as the seed's culling), optical the sphere model's optical-depth scale per curve
    // (nullptr: optical_const), max_visibility Vmax in (0, 1].
    const float* depth = nullptr;
    const float* optical = nullptr;
    float optical_const = 0.f;
    float max_visibility = 1.f;
};

struct LodParams {
    float hairs_per_pixel;  // D_target: hairs kept through a pixel where they are this dense
    float max_width_px;     // never boost a hair past this screen width (keep f >= w_px / this)
    float band;             // relative width of the fade band in rank (0 < band <= 0.95)
    float min_fraction;     // never keep fewer than this fraction (caps the width boost)
    int cell_px;            // density grid cell, pixels
    uint64_t seed;          // rank hash seed
};

// weight: (C,) in/out (multiplied by the filter's factor). width_scale_out (lod): (C,) written.
void clip_curves(const FilterCurves& in, const ViewParams& view, const ClipParams& p, float* weight,
                 FilterStats& stats);
void cull_curves(const FilterCurves& in, const float* ss_normal, const ViewParams& view, const CullParams& p,
                 float* weight, FilterStats& stats);
void lod_curves(const FilterCurves& in, const ViewParams& view, const LodParams& p, float* weight,
                float* width_scale_out, float* fraction_out, FilterStats& stats);

// The pieces of LOD, exposed for tests.
float lod_rank(uint64_t curve, uint64_t seed);          // stable, uniform in [0, 1)
float lod_threshold(float fraction, float band);         // rank threshold s for a keep fraction f
float lod_expected(float threshold, float band);         // E[weight] over uniform ranks (= f for small f)
float lod_weight(float rank, float threshold, float band);  // clamp((s - r) / (band s), 0, 1)
float cull_factor(float angle_deg, float fade_deg, float cull_deg);

}  // namespace hairusd
