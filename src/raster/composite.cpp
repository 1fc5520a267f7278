// Tile-binned ribbon rasterisation with exact per-pixel depth sorting (see composite.hpp).
#include "raster/composite.hpp"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <limits>
#include <numeric>

#include "common/fastmath.hpp"
#include "common/parallel.hpp"

namespace hairusd {
namespace {

constexpr float kInf = std::numeric_limits<float>::infinity();

// Length of [d - r, d + r] inside [-0.5, 0.5]: the box-filtered coverage of a
// ribbon of half-width r whose centre line is d pixels from the pixel centre.
inline float cross_coverage(float d, float r) {
    const float lo = std::max(-0.5f, d - r), hi = std::min(0.5f, d + r);
    return std::clamp(hi - lo, 0.f, 1.f);
}

struct Fragment {
    float z;
    float r, g, b, a;  // premultiplied
    float trans;
    int32_t id;
    uint16_t pixel;
};

}  // namespace

void Framebuffer::resize(int w, int h) {
    width = w;
    height = h;
    const size_t n = size_t(w) * size_t(h);
    rgba.assign(n * 4, 0.f);
    depth.assign(n, kInf);
    hair_id.assign(n, -1);
    transmittance.assign(n, 1.f);
}

void raster_meshes(const float* tris, const float* colors, size_t count, int width, int height, MeshLayer& out) {
    const size_t n = size_t(width) * size_t(height);
    out.depth.assign(n, kInf);
    out.rgb.assign(n * 3, 0.f);
    for (size_t t = 0; t < count; ++t) {
        const float* v = tris + t * 9;
        bool ok = true;
        for (int k = 0; k < 9; ++k) ok = ok && std::isfinite(v[k]);
        if (!ok || v[2] <= 0.f || v[5] <= 0.f || v[8] <= 0.f) continue;
        const float x0 = v[0], y0 = v[1], x1 = v[3], y1 = v[4], x2 = v[6], y2 = v[7];
        const float area = (x1 - x0) * (y2 - y0) - (x2 - x0) * (y1 - y0);
        if (!(std::fabs(area) > 1e-12f)) continue;
        const int xa = std::max(0, floor_int(std::min({x0, x1, x2}) - 0.5f));
        const int xb = std::min(width - 1, ceil_int(std::max({x0, x1, x2}) + 0.5f));
        const int ya = std::max(0, floor_int(std::min({y0, y1, y2}) - 0.5f));
        const int yb = std::min(height - 1, ceil_int(std::max({y0, y1, y2}) + 0.5f));
        const float iz0 = 1.f / v[2], iz1 = 1.f / v[5], iz2 = 1.f / v[8];
        for (int py = ya; py <= yb; ++py) {
            for (int px = xa; px <= xb; ++px) {
                const float qx = px + 0.5f, qy = py + 0.5f;
                float w0 = ((x1 - qx) * (y2 - qy) - (x2 - qx) * (y1 - qy)) / area;
                float w1 = ((x2 - qx) * (y0 - qy) - (x0 - qx) * (y2 - qy)) / area;
                float w2 = 1.f - w0 - w1;
                if (w0 < 0.f || w1 < 0.f || w2 < 0.f) continue;
                const float z = 1.f / (w0 * iz0 + w1 * iz1 + w2 * iz2);
                const size_t p = size_t(py) * width + px;
                if (z < out.depth[p]) {
                    out.depth[p] = z;
                    out.rgb[p * 3 + 0] = colors[t * 3 + 0];
                    out.rgb[p * 3 + 1] = colors[t * 3 + 1];
                    out.rgb[p * 3 + 2] = colors[t * 3 + 2];
                }
            }
        }
    }
}

void raster_hair(Ribbons& R, const MeshLayer* mesh, const RasterOptions& opt, Framebuffer& fb,
                 RasterStats& stats) {
    const int W = fb.width, H = fb.height, TS = std::max(4, opt.tile);
    RibbonVertex* V = R.v.data();
    // joint directions: the shared edge of two trapezoids is perpendicular to the
    // mean of their screen directions
    const size_t strips = R.strip_start.empty() ? 0 : R.strip_start.size() - 1;
    parallel_for(strips, [&](size_t b, size_t e, unsigned) {
        for (size_t s = b; s < e; ++s) {
            const int64_t a = R.strip_start[s], z = R.strip_start[s + 1];
            for (int64_t i = a; i < z; ++i) {
                float dx = 0, dy = 0;
                for (int64_t j : {i - 1, i}) {  // segments (i-1, i) and (i, i+1)
                    if (j < a || j + 1 >= z) continue;
                    float ex = V[j + 1].x - V[j].x, ey = V[j + 1].y - V[j].y;
                    const float l = std::hypot(ex, ey);
                    if (l > 1e-6f) { dx += ex / l; dy += ey / l; }
                }
                const float l = std::hypot(dx, dy);
                V[i].mx = l > 1e-6f ? dx / l : 1.f;
                V[i].my = l > 1e-6f ? dy / l : 0.f;
            }
        }
    }, 256);
    // segment list: segment k starts at vertex seg[k]
    std::vector<uint32_t> seg;
    seg.reserve(R.segments);
    for (size_t s = 0; s < strips; ++s)
        for (int64_t i = R.strip_start[s]; i + 1 < R.strip_start[s + 1]; ++i) seg.push_back(uint32_t(i));
    const int tx = (W + TS - 1) / TS, ty = (H + TS - 1) / TS, ntiles = tx * ty;
    auto bounds = [&](uint32_t i, int& x0, int& x1, int& y0, int& y1) {
        const RibbonVertex &p = V[i], &q = V[i + 1];
        const float ra = p.r + 1.f, rb = q.r + 1.f;  // joint wedges reach past r + 1/2
        const float lx = std::min(p.x - ra, q.x - rb), hx = std::max(p.x + ra, q.x + rb);
        const float ly = std::min(p.y - ra, q.y - rb), hy = std::max(p.y + ra, q.y + rb);
        if (!(hx >= 0.f && lx < float(W) && hy >= 0.f && ly < float(H))) return false;
        x0 = std::max(0, floor_int(lx));
        x1 = std::min(W - 1, floor_int(hx));
        y0 = std::max(0, floor_int(ly));
        y1 = std::min(H - 1, floor_int(hy));
        return true;
    };
    // binning: count, prefix, fill
    std::vector<int64_t> bin_start(size_t(ntiles) + 1, 0);
    std::vector<uint32_t> bins;
    if (opt.binning) {
        for (uint32_t k = 0; k < seg.size(); ++k) {
            int x0, x1, y0, y1;
            if (!bounds(seg[k], x0, x1, y0, y1)) continue;
            for (int j = y0 / TS; j <= y1 / TS; ++j)
                for (int i = x0 / TS; i <= x1 / TS; ++i) ++bin_start[size_t(j) * tx + i + 1];
        }
        std::partial_sum(bin_start.begin(), bin_start.end(), bin_start.begin());
        bins.resize(size_t(bin_start.back()));
        std::vector<int64_t> fill(bin_start.begin(), bin_start.end() - 1);
        for (uint32_t k = 0; k < seg.size(); ++k) {
            int x0, x1, y0, y1;
            if (!bounds(seg[k], x0, x1, y0, y1)) continue;
            for (int j = y0 / TS; j <= y1 / TS; ++j)
                for (int i = x0 / TS; i <= x1 / TS; ++i) bins[size_t(fill[size_t(j) * tx + i]++)] = k;
        }
        stats.bin_entries += int64_t(bins.size());
    }

    std::atomic<int> next_tile{0};
    std::atomic<int64_t> total_frags{0}, total_comp{0}, max_dc{0};
    const unsigned workers = worker_count();
    auto work = [&](size_t, size_t, unsigned) {
        std::vector<Fragment> frags;
        std::vector<Fragment> sorted;
        std::vector<std::pair<float, uint32_t>> tile_segs;
        std::vector<float> zcut(size_t(TS) * TS, kInf);
        float zfar_tile = kInf;  // nearest depth behind which every pixel of the tile is hidden
        // Sorts the fragments so far per pixel, cuts each opaque pixel behind the fragment that
        // made it opaque, and drops what lies behind the cut.
        auto prune = [&]() {
            std::vector<int32_t> count(size_t(TS) * TS + 1, 0);
            for (const Fragment& f : frags) ++count[f.pixel + 1];
            std::partial_sum(count.begin(), count.end(), count.begin());
            sorted.resize(frags.size());
            {
                std::vector<int32_t> pos(count.begin(), count.end() - 1);
                for (const Fragment& f : frags) sorted[size_t(pos[f.pixel]++)] = f;
            }
            frags.clear();
            float far_cut = 0.f;
            for (int p = 0; p < TS * TS; ++p) {
                Fragment* b = sorted.data() + count[p];
                Fragment* e = sorted.data() + count[p + 1];
                std::sort(b, e, [](const Fragment& u, const Fragment& v) { return u.z < v.z; });
                float T = 1.f;
                Fragment* keep = e;
                for (Fragment* f = b; f < e; ++f) {
                    T *= (1.f - f->a);
                    if (T < opt.opaque_threshold) { keep = f + 1; zcut[p] = f->z; break; }
                }
                frags.insert(frags.end(), b, keep);
                far_cut = std::max(far_cut, zcut[p]);
            }
            zfar_tile = far_cut;
        };
        std::vector<int32_t> per_pixel(size_t(TS) * TS + 1);
        int64_t my_frags = 0, my_comp = 0, my_max = 0;
        for (int tile; (tile = next_tile.fetch_add(1)) < ntiles;) {
            const int tx0 = (tile % tx) * TS, ty0 = (tile / tx) * TS;
            const int tx1 = std::min(W, tx0 + TS), ty1 = std::min(H, ty0 + TS);
            frags.clear();
            const int64_t nb = opt.binning ? bin_start[tile + 1] - bin_start[tile] : int64_t(seg.size());
            // the tile's segments front to back by their nearer end, drawn in batches: after each
            // batch, pixels that are already opaque get a depth cut, and fragments behind it are
            // never generated (the same image as compositing everything with early termination)
            tile_segs.clear();
            for (int64_t q = 0; q < nb; ++q) {
                const uint32_t i = seg[opt.binning ? bins[size_t(bin_start[tile] + q)] : uint32_t(q)];
                tile_segs.emplace_back(std::min(V[i].z, V[i + 1].z), i);
            }
            if (opt.early_termination) std::sort(tile_segs.begin(), tile_segs.end());
            std::fill(zcut.begin(), zcut.end(), kInf);
            zfar_tile = kInf;
            const size_t nseg_tile = tile_segs.size();
            const size_t batch = opt.early_termination ? std::max<size_t>(256, (nseg_tile + 7) / 8) : nseg_tile;
            for (size_t b0 = 0; b0 < nseg_tile; b0 += batch) {
            if (b0 > 0) prune();
            for (size_t q = b0; q < std::min(nseg_tile, b0 + batch); ++q) {
                const uint32_t i = tile_segs[q].second;
                if (!(tile_segs[q].first < zfar_tile)) break;  // the whole tile is opaque in front
                int x0, x1, y0, y1;
                if (!bounds(i, x0, x1, y0, y1)) continue;
                x0 = std::max(x0, tx0); x1 = std::min(x1, tx1 - 1);
                y0 = std::max(y0, ty0); y1 = std::min(y1, ty1 - 1);
                if (x0 > x1 || y0 > y1) continue;
                const uint32_t j = i + 1;
                const RibbonVertex &va = V[i], &vb = V[j];
                const float ax = va.x, ay = va.y, dx = vb.x - ax, dy = vb.y - ay;
                const float l2 = dx * dx + dy * dy, len = std::sqrt(l2);
                const bool dot_like = len < 1e-4f;
                // the strip's ends are cut square; interior joints on the bisector
                const bool first = (va.flags & 1u) != 0, last = (vb.flags & 2u) != 0;
                const float m0x = first || dot_like ? dx / std::max(len, 1e-20f) : va.mx;
                const float m0y = first || dot_like ? dy / std::max(len, 1e-20f) : va.my;
                const float m1x = last || dot_like ? dx / std::max(len, 1e-20f) : vb.mx;
                const float m1y = last || dot_like ? dy / std::max(len, 1e-20f) : vb.my;
                // attributes at the segment's ends, and their change along it
                const float r0 = va.r, dr = vb.r - r0, z0 = va.z, dz = vb.z - z0;
                const float al0 = va.alpha, dal = vb.alpha - al0;
                const float c0r = va.rgb[0], c0g = va.rgb[1], c0b = va.rgb[2];
                const float dcr = vb.rgb[0] - c0r, dcg = vb.rgb[1] - c0g, dcb = vb.rgb[2] - c0b;
                const float tr0 = va.transmittance, dtr = vb.transmittance - tr0;
                const int32_t hid = va.id;
                const float inv_len = dot_like ? 0.f : 1.f / len;
                const float ux = dx * inv_len, uy = dy * inv_len;
                // cross_coverage is zero once the centre line is r + 1/2 away
                const float reach = std::max(r0, vb.r) + 0.501f;
                auto visit = [&](int px, int py) {
                    const float qx = px + 0.5f - ax, qy = py + 0.5f - ay;
                    float t, dist;
                    if (dot_like) {
                        t = 0.f;
                        dist = std::sqrt(qx * qx + qy * qy);
                    } else {
                        dist = std::fabs(qx * uy - qy * ux);
                        if (dist >= reach) return;
                        if (qx * m0x + qy * m0y < 0.f) return;
                        if ((qx - dx) * m1x + (qy - dy) * m1y >= 0.f) return;
                        t = std::clamp((qx * ux + qy * uy) * inv_len, 0.f, 1.f);
                    }
                    const float cov = cross_coverage(dist, r0 + t * dr);
                    if (cov <= 0.f) return;
                    const float z = z0 + t * dz;
                    const int lp = (py - ty0) * TS + (px - tx0);
                    if (!(z < zcut[lp])) return;
                    if (mesh && !(z < mesh->depth[size_t(py) * W + px])) return;
                    const float a = cov * (al0 + t * dal);
                    if (!(a > 0.f)) return;
                    Fragment& f = frags.emplace_back();
                    f.z = z;
                    f.r = a * (c0r + t * dcr);
                    f.g = a * (c0g + t * dcg);
                    f.b = a * (c0b + t * dcb);
                    f.a = std::min(a, 1.f);
                    f.trans = tr0 + t * dtr;
                    f.id = hid;
                    f.pixel = uint16_t(lp);
                };
                // walk the minor axis inside the span that the centre line's reach allows on
                // each line of the major axis: a thin diagonal ribbon tests few empty pixels
                if (dot_like || std::fabs(dy) >= std::fabs(dx)) {
                    for (int py = y0; py <= y1; ++py) {
                        int sx0 = x0, sx1 = x1;
                        if (!dot_like) {
                            const float yc = py + 0.5f - ay;
                            const float a0 = (yc * dx - reach * len) / dy, a1 = (yc * dx + reach * len) / dy;
                            // pixel centres px + 1/2 inside the reach: px in [lo - 1/2, hi - 1/2]
                            sx0 = std::max(x0, ceil_int(ax + std::min(a0, a1) - 0.5f));
                            sx1 = std::min(x1, floor_int(ax + std::max(a0, a1) - 0.5f));
                        }
                        for (int px = sx0; px <= sx1; ++px) visit(px, py);
                    }
                } else {
                    for (int px = x0; px <= x1; ++px) {
                        const float xc = px + 0.5f - ax;
                        const float b0 = (xc * dy - reach * len) / dx, b1 = (xc * dy + reach * len) / dx;
                        const int sy0 = std::max(y0, ceil_int(ay + std::min(b0, b1) - 0.5f));
                        const int sy1 = std::min(y1, floor_int(ay + std::max(b0, b1) - 0.5f));
                        for (int py = sy0; py <= sy1; ++py) visit(px, py);
                    }
                }
            }
            }  // batches
            my_frags += int64_t(frags.size());
            // counting sort by pixel (moving the fragments, so each pixel's list is contiguous)
            std::fill(per_pixel.begin(), per_pixel.end(), 0);
            for (const Fragment& f : frags) ++per_pixel[f.pixel + 1];
            std::partial_sum(per_pixel.begin(), per_pixel.end(), per_pixel.begin());
            sorted.resize(frags.size());
            {
                std::vector<int32_t> pos(per_pixel.begin(), per_pixel.end() - 1);
                for (const Fragment& f : frags) sorted[size_t(pos[f.pixel]++)] = f;
            }
            const auto nearer = [](const Fragment& u, const Fragment& v) { return u.z < v.z; };
            for (int py = ty0; py < ty1; ++py) {
                for (int px = tx0; px < tx1; ++px) {
                    const int lp = (py - ty0) * TS + (px - tx0);
                    const int32_t b = per_pixel[lp], e = per_pixel[lp + 1];
                    my_max = std::max<int64_t>(my_max, e - b);
                    float T = 1.f, cr = 0, cg = 0, cb = 0, trans = 0, best = 0;
                    int32_t id = -1;
                    float zfirst = kInf;
                    // depth order in chunks: a pixel that turns opaque after a few layers
                    // never pays for sorting the hundreds behind them
                    Fragment* first = sorted.data() + b;
                    Fragment* last = sorted.data() + e;
                    bool done = false;
                    for (Fragment* chunk = first; chunk < last && !done;) {
                        const ptrdiff_t left = last - chunk;
                        // the first 16 by partial sort; if the pixel is still not opaque, the rest in full
                        Fragment* chunk_end = chunk + std::min<ptrdiff_t>(left, opt.early_termination && chunk == first ? 16 : left);
                        if (chunk_end < last) std::partial_sort(chunk, chunk_end, last, nearer);
                        else std::sort(chunk, last, nearer);
                        for (Fragment* f = chunk; f < chunk_end; ++f) {
                            if (f == first) zfirst = f->z;
                            cr += T * f->r; cg += T * f->g; cb += T * f->b;
                            const float w = T * f->a;
                            trans += w * f->trans;
                            if (w > best) { best = w; id = f->id; }
                            T *= (1.f - f->a);
                            ++my_comp;
                            if (opt.early_termination && T < opt.opaque_threshold) { done = true; break; }
                        }
                        chunk = chunk_end;
                    }
                    const size_t pix = size_t(py) * W + px;
                    float alpha = 1.f - T;
                    fb.transmittance[pix] = alpha > 0.f ? trans / alpha : 1.f;
                    float depth = zfirst;
                    if (mesh && std::isfinite(mesh->depth[pix])) {
                        cr += T * mesh->rgb[pix * 3]; cg += T * mesh->rgb[pix * 3 + 1]; cb += T * mesh->rgb[pix * 3 + 2];
                        alpha = 1.f;
                        depth = std::min(depth, mesh->depth[pix]);
                    }
                    fb.rgba[pix * 4 + 0] = cr; fb.rgba[pix * 4 + 1] = cg; fb.rgba[pix * 4 + 2] = cb;
                    fb.rgba[pix * 4 + 3] = alpha;
                    fb.depth[pix] = depth;
                    fb.hair_id[pix] = id;
                }
            }
        }
        total_frags += my_frags;
        total_comp += my_comp;
        int64_t cur = max_dc.load();
        while (my_max > cur && !max_dc.compare_exchange_weak(cur, my_max)) {}
    };
    parallel_for(workers, work, 1);
    stats.fragments += total_frags.load();
    stats.composited += total_comp.load();
    stats.tiles += ntiles;
    stats.max_depth_complexity = std::max(stats.max_depth_complexity, max_dc.load());
}

}  // namespace hairusd
