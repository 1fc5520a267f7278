// Raster stage 2, the span walk (run per tile by tile_raster.hpp): the pixels one ribbon segment
// covers, each with its analytic coverage and the parameter t of the segment point nearest it.
// Coverage across the ribbon is the overlap of its cross-section with the pixel, so thin and
// sub-pixel hair is antialiased without supersampling; along it, the segment is cut by its joint
// lines (the bisector shared with the next segment of the strip; square at the strip's ends), so
// consecutive trapezoids neither crack nor overlap. Header-only: the walk calls its visitor for every
// pixel, and the tile stage's visitor (depth test, fragment, early termination) must inline into it.
#pragma once
#include <algorithm>
#include <cmath>

#include "common/fastmath.hpp"
#include "common/ribbon_buffer.hpp"

namespace hairusd {

// Length of [d - r, d + r] inside [-0.5, 0.5]: the box-filtered coverage of a ribbon of
// half-width r whose centre line is d pixels from the pixel centre.
inline float cross_coverage(float d, float r) {
    const float lo = std::max(-0.5f, d - r), hi = std::min(0.5f, d + r);
    return std::clamp(hi - lo, 0.f, 1.f);
}

// A segment's screen geometry, set up once: its direction, the joint lines cutting its ends, and its
// half-width along it.
struct SegmentSpan {
    float ax, ay, dx, dy, len, inv_len, ux, uy;
    float m0x, m0y, m1x, m1y;  // joint directions at the start and the end
    float r0, dr, reach;       // half-width at the start and its change; no coverage beyond reach
    bool dot_like;             // shorter than 1e-4 px: a disc

    SegmentSpan(const RibbonVertex& va, const RibbonVertex& vb) {
        ax = va.x, ay = va.y, dx = vb.x - ax, dy = vb.y - ay;
        len = std::sqrt(dx * dx + dy * dy);
        dot_like = len < 1e-4f;
        // the strip's ends are cut square; interior joints on the bisector
        const bool first = (va.flags & 1u) != 0, last = (vb.flags & 2u) != 0;
        inv_len = dot_like ? 0.f : 1.f / len;
        ux = dx * inv_len, uy = dy * inv_len;
        m0x = first || dot_like ? ux : va.mx, m0y = first || dot_like ? uy : va.my;
        m1x = last || dot_like ? ux : vb.mx, m1y = last || dot_like ? uy : vb.my;
        r0 = va.r, dr = vb.r - r0;
        reach = std::max(r0, vb.r) + 0.501f;  // cross_coverage is zero once the centre line is r + 1/2 away
    }

    // The coverage of pixel (px, py) and t in [0, 1]; false where the segment does not cover it.
    bool cover(int px, int py, float& t, float& cov) const {
        const float qx = px + 0.5f - ax, qy = py + 0.5f - ay;
        float dist;
        if (dot_like) {
            t = 0.f;
            dist = std::sqrt(qx * qx + qy * qy);
        } else {
            dist = std::fabs(qx * uy - qy * ux);
            if (dist >= reach) return false;
            if (qx * m0x + qy * m0y < 0.f) return false;
            if ((qx - dx) * m1x + (qy - dy) * m1y >= 0.f) return false;
            t = std::clamp((qx * ux + qy * uy) * inv_len, 0.f, 1.f);
        }
        cov = cross_coverage(dist, r0 + t * dr);
        return !(cov <= 0.f);
    }
};

// visit(px, py, t, cov) for every pixel of [x0, x1] x [y0, y1] that s covers, every pixel of the box
// tested: how a disc is drawn, and the reference the span walk's bounds are checked against.
template <class Visit>
inline void walk_box(const SegmentSpan& s, int x0, int x1, int y0, int y1, Visit&& visit) {
    float t, cov;
    for (int py = y0; py <= y1; ++py)
        for (int px = x0; px <= x1; ++px)
            if (s.cover(px, py, t, cov)) visit(px, py, t, cov);
}

// visit(px, py, t, cov) for every pixel of [x0, x1] x [y0, y1] that s covers, each tested by cover.
// The walk runs along the major axis and tests, on each line, only the span of the minor axis that
// the centre line's reach allows, cut by the two joint lines: a thin diagonal ribbon tests few empty
// pixels, and a short one few beyond its ends. Every bound is linear in the line's offset c from the
// segment's start (set up once per segment, no division per line), and a little wider than exact
// (kSlack): cover decides each pixel.
template <class Visit>
inline void walk_segment(const SegmentSpan& s, int x0, int x1, int y0, int y1, Visit&& visit) {
    if (s.dot_like) {
        walk_box(s, x0, x1, y0, y1, visit);
        return;
    }
    const bool rows = std::fabs(s.dy) >= std::fabs(s.dx);  // the major axis is y
    const float d_maj = rows ? s.dy : s.dx, d_min = rows ? s.dx : s.dy;
    const float base_maj = rows ? s.ay : s.ax, base_min = rows ? s.ax : s.ay;
    const int lo_maj = rows ? y0 : x0, hi_maj = rows ? y1 : x1;
    const int lo_min = rows ? x0 : y0, hi_min = rows ? x1 : y1;
    constexpr float kSlack = 1e-3f;
    // the minor offset q of a pixel centre on line c: lower bounds lo_p + c lo_q, upper
    // bounds hi_p + c hi_q (the band, then each joint line), pixel = q + base_min - 1/2
    float lo_p[3], lo_q[3], hi_p[3], hi_q[3];
    int nlo = 0, nhi = 0;
    const float k = d_min / d_maj, hw = s.reach * s.len / std::fabs(d_maj) + kSlack;
    lo_p[nlo] = base_min - 0.5f - hw, lo_q[nlo++] = k;
    hi_p[nhi] = base_min - 0.5f + hw, hi_q[nhi++] = k;
    // joint j keeps A q + B0 + c B1 >= 0: q . m0 >= 0 at the start, (q - d) . m1 < 0 at the end;
    // a joint parallel to the minor axis bounds the lines instead (rowcut)
    const float jA[2] = {rows ? s.m0x : s.m0y, rows ? -s.m1x : -s.m1y};
    const float jB0[2] = {0.f, s.dx * s.m1x + s.dy * s.m1y};
    const float jB1[2] = {rows ? s.m0y : s.m0x, rows ? -s.m1y : -s.m1x};
    float cut_b0[2], cut_b1[2];
    int ncut = 0;
    for (int j = 0; j < 2; ++j) {
        if (std::fabs(jA[j]) > 1e-6f) {
            const float inv = 1.f / jA[j], p = base_min - 0.5f - jB0[j] * inv, q = -jB1[j] * inv;
            if (jA[j] > 0.f) lo_p[nlo] = p - kSlack, lo_q[nlo++] = q;
            else hi_p[nhi] = p + kSlack, hi_q[nhi++] = q;
        } else {
            cut_b0[ncut] = jB0[j], cut_b1[ncut++] = jB1[j];
        }
    }
    float t, cov;
    for (int pm = lo_maj; pm <= hi_maj; ++pm) {
        const float c = pm + 0.5f - base_maj;
        bool out = false;
        for (int j = 0; j < ncut; ++j) out |= cut_b0[j] + c * cut_b1[j] < -1e-3f;
        if (out) continue;
        float lo = lo_p[0] + c * lo_q[0], hi = hi_p[0] + c * hi_q[0];
        for (int j = 1; j < nlo; ++j) lo = std::max(lo, lo_p[j] + c * lo_q[j]);
        for (int j = 1; j < nhi; ++j) hi = std::min(hi, hi_p[j] + c * hi_q[j]);
        const int s0 = std::max(lo_min, ceil_int(lo)), s1 = std::min(hi_min, floor_int(hi));
        if (rows) {
            for (int p = s0; p <= s1; ++p)
                if (s.cover(p, pm, t, cov)) visit(p, pm, t, cov);
        } else {
            for (int p = s0; p <= s1; ++p)
                if (s.cover(pm, p, t, cov)) visit(pm, p, t, cov);
        }
    }
}

}  // namespace hairusd
