// Tile-binned ribbon rasterisation with exact per-pixel depth sorting (see composite.hpp).
#include "raster/composite.hpp"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstring>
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
    rgba.resize(n * 4);
    depth.resize(n);
    hair_id.resize(n);
    transmittance.resize(n);
}

namespace {

// A segment in a tile's bin: its nearer end's depth (the sort key), its pixel bounds inside the tile
// (x0, x1, y0, y1 from the tile's corner, a byte each; kWholeTile without binning), so that a segment
// hidden everywhere it could reach is skipped before its vertices are fetched (the raster waits on
// those fetches more than on anything else), and its first vertex (the next is the one after it, in
// the same part).
struct BinEntry {
    float z;
    uint32_t box;
    const RibbonVertex* v;
    // a user-provided constructor that leaves the entry as it is: the bins are sized before they are
    // filled, and value-initialising them wrote every page of them (100 MB for 1M hairs) on one core
    // before the two workers' fill wrote them again
    BinEntry() {}
    BinEntry(float z_, uint32_t box_, const RibbonVertex* v_) : z(z_), box(box_), v(v_) {}
};
constexpr uint32_t kWholeTile = 0xffffffffu;

inline uint32_t pack_box(int x0, int x1, int y0, int y1) {
    return uint32_t(x0) | uint32_t(x1) << 8 | uint32_t(y0) << 16 | uint32_t(y1) << 24;
}

// Float depth as an unsigned key with the same order (negative depths of orthographic views too).
inline uint32_t depth_key(float z) {
    uint32_t u;
    std::memcpy(&u, &z, 4);
    return (u & 0x80000000u) ? ~u : (u | 0x80000000u);
}

// Sorts entries by depth, stably: LSD radix (11 + 11 + 10 bits; a pass whose digit is the same
// for every entry is skipped, which is common since a tile's depths share their high bits).
void sort_by_depth(BinEntry* a, size_t n, std::vector<BinEntry>& scratch) {
    if (n < 64) {
        std::stable_sort(a, a + n, [](const BinEntry& p, const BinEntry& q) { return p.z < q.z; });
        return;
    }
    constexpr int kBits[3] = {11, 11, 10}, kShift[3] = {0, 11, 22};
    uint32_t hist[3][2048] = {};
    for (size_t i = 0; i < n; ++i) {
        const uint32_t k = depth_key(a[i].z);
        ++hist[0][k & 2047u];
        ++hist[1][(k >> 11) & 2047u];
        ++hist[2][k >> 22];
    }
    scratch.resize(n);
    BinEntry *src = a, *dst = scratch.data();
    for (int pass = 0; pass < 3; ++pass) {
        uint32_t* h = hist[pass];
        const uint32_t buckets = 1u << kBits[pass];
        const uint32_t first = depth_key(src[0].z) >> kShift[pass] & (buckets - 1u);
        if (h[first] == n) continue;  // one digit for all: nothing to do
        uint32_t sum = 0;
        for (uint32_t b = 0; b < buckets; ++b) {
            const uint32_t c = h[b];
            h[b] = sum;
            sum += c;
        }
        for (size_t i = 0; i < n; ++i) dst[h[depth_key(src[i].z) >> kShift[pass] & (buckets - 1u)]++] = src[i];
        std::swap(src, dst);
    }
    if (src != a) std::copy(src, src + n, a);
}

}  // namespace

void raster_hair(const Ribbons& R, const MeshLayer* mesh, const RasterOptions& opt, Framebuffer& fb,
                 RasterStats& stats) {
    const int W = fb.width, H = fb.height, TS = std::max(4, std::min(opt.tile, 256));
    const size_t nparts = R.parts.size();
    const int tx = (W + TS - 1) / TS, ty = (H + TS - 1) / TS, ntiles = tx * ty;
    // the tile of a pixel coordinate (>= 0): a shift for the usual power-of-two tile, not a division
    // (four per segment in the binning, at 20-odd cycles each)
    int ts_shift = -1;
    for (int k = 0; k < 9; ++k)
        if (TS == 1 << k) ts_shift = k;
    auto tile_of = [TS, ts_shift](int x) { return ts_shift >= 0 ? x >> ts_shift : x / TS; };
    // pixel bounds of the segment from vertex V[0] to V[1], false when it misses the image
    auto bounds = [&](const RibbonVertex* V, int& x0, int& x1, int& y0, int& y1) {
        const RibbonVertex &p = V[0], &q = V[1];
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
    auto nearer_end = [](const RibbonVertex* V) { return std::min(V[0].z, V[1].z); };
    // fn(V) for the first vertex V of every segment of parts [b, e), in strip order
    auto each_segment = [&](size_t b, size_t e, auto&& fn) {
        for (size_t k = b; k < e; ++k) {
            const RibbonPart& part = R.parts[k];
            for (size_t s = 0; s < part.strip_count(); ++s)
                for (int64_t i = part.strip_start[s]; i + 1 < part.strip_start[s + 1]; ++i) fn(part.v.data() + i);
        }
    };

    // binning, in parallel over the parts: each worker counts its segments per tile, then fills
    // its own stretch of every bin (bins keep strip order, so the result does not depend on
    // the number of workers). Without binning, one list of every segment serves every tile.
    const unsigned workers = worker_count();
    std::vector<int64_t> bin_start(size_t(ntiles) + 1, 0);
    std::vector<BinEntry> bins;
    if (opt.binning) {
        std::vector<std::vector<int64_t>> count(workers, std::vector<int64_t>(size_t(ntiles), 0));
        // fn(tile, V, its bounds in the tile) for every tile a segment of parts [b, e) overlaps
        auto for_segments = [&](size_t b, size_t e, auto&& fn) {
            each_segment(b, e, [&](const RibbonVertex* V) {
                int x0, x1, y0, y1;
                if (!bounds(V, x0, x1, y0, y1)) return;
                const int j1 = tile_of(y1), k0 = tile_of(x0), k1 = tile_of(x1);
                for (int j = tile_of(y0); j <= j1; ++j)
                    for (int k = k0; k <= k1; ++k) {
                        const int bx = k * TS, by = j * TS;  // the bounds inside this tile
                        fn(size_t(j) * tx + k, V,
                           pack_box(std::max(x0, bx) - bx, std::min(x1, bx + TS - 1) - bx, std::max(y0, by) - by,
                                    std::min(y1, by + TS - 1) - by));
                    }
            });
        };
        parallel_for(nparts, [&](size_t b, size_t e, unsigned w) {
            int64_t* c = count[w].data();
            for_segments(b, e, [c](size_t t, const RibbonVertex*, uint32_t) { ++c[t]; });
        }, 1);
        for (int t = 0; t < ntiles; ++t) {
            int64_t at = bin_start[size_t(t)];
            for (unsigned w = 0; w < workers; ++w) {
                const int64_t c = count[w][size_t(t)];
                count[w][size_t(t)] = at;  // this worker's first slot in the bin
                at += c;
            }
            bin_start[size_t(t) + 1] = at;
        }
        bins.resize(size_t(bin_start.back()));
        parallel_for(nparts, [&](size_t b, size_t e, unsigned w) {
            int64_t* at = count[w].data();
            for_segments(b, e, [&](size_t t, const RibbonVertex* V, uint32_t box) {
                bins[size_t(at[t]++)] = BinEntry{nearer_end(V), box, V};
            });
        }, 1);
        stats.bin_entries += int64_t(bins.size());
    } else {
        each_segment(0, nparts, [&](const RibbonVertex* V) { bins.push_back(BinEntry{nearer_end(V), kWholeTile, V}); });
        std::vector<BinEntry> scratch;
        if (opt.early_termination) sort_by_depth(bins.data(), bins.size(), scratch);
    }

    std::atomic<int> next_tile{0};
    std::atomic<int64_t> total_frags{0}, total_comp{0}, max_dc{0}, total_hidden{0};
    auto work = [&](size_t, size_t, unsigned) {
        std::vector<Fragment> frags, sorted;
        std::vector<BinEntry> scratch;
        const size_t tile_pixels = size_t(TS) * TS;
        // per pixel: the depth behind which nothing can show (the mesh's, or where the hair
        // drawn so far became opaque), the transmittance of the hair drawn so far, its farthest depth
        std::vector<float> zcut(tile_pixels), trans_acc(tile_pixels), zmax(tile_pixels);
        std::vector<int32_t> per_pixel(tile_pixels + 1), pos(tile_pixels);
        // per 8x8 block of the tile: the farthest cut in it (inf while a pixel has none), recomputed
        // when a cut in it has changed since (dirty)
        const int nbk = (TS + 7) / 8;
        std::vector<float> block_far(size_t(nbk) * nbk);
        std::vector<char> block_dirty(size_t(nbk) * nbk);
        int64_t my_frags = 0, my_comp = 0, my_max = 0, my_hidden = 0;
        for (int tile; (tile = next_tile.fetch_add(1)) < ntiles;) {
            const int tx0 = (tile % tx) * TS, ty0 = (tile / tx) * TS;
            const int tx1 = std::min(W, tx0 + TS), ty1 = std::min(H, ty0 + TS);
            // pixels with a finite cut; once every pixel has one, no later segment can show
            int closed = 0;
            const int area = (tx1 - tx0) * (ty1 - ty0);
            float tile_far = kInf;
            std::fill(trans_acc.begin(), trans_acc.end(), 1.f);
            std::fill(zmax.begin(), zmax.end(), -kInf);
            for (int py = ty0; py < ty1; ++py)
                for (int px = tx0; px < tx1; ++px) {
                    const float zm = mesh ? mesh->depth[size_t(py) * W + px] : kInf;
                    zcut[size_t((py - ty0) * TS + (px - tx0))] = zm;
                    closed += zm < kInf;
                }
            std::fill(block_dirty.begin(), block_dirty.end(), char(1));
            auto far_of_block = [&](int bx, int by) {
                const size_t b = size_t(by) * nbk + bx;
                if (block_dirty[b]) {
                    float far = 0.f;
                    const int x1b = std::min(tx1 - tx0, bx * 8 + 8), y1b = std::min(ty1 - ty0, by * 8 + 8);
                    for (int y = by * 8; y < y1b; ++y)
                        for (int x = bx * 8; x < x1b; ++x) far = std::max(far, zcut[size_t(y) * TS + x]);
                    block_far[b] = far;
                    block_dirty[b] = 0;
                }
                return block_far[b];
            };
            // once every pixel has a cut: the farthest of them, behind which nothing can show. Cuts
            // only come nearer, so a stale tile_far is merely less tight: it is brought up to date
            // when the tile closes and then after every 64 more pixels turn opaque (each pixel
            // turning opaque was a scan of the whole tile: 28% of the fragment work on the furball)
            int opaque_since = 0;
            auto close_tile = [&]() {  // the farthest of the blocks' farthest cuts
                float far = 0.f;
                for (int by = 0; by * 8 < ty1 - ty0; ++by)
                    for (int bx = 0; bx * 8 < tx1 - tx0; ++bx) far = std::max(far, far_of_block(bx, by));
                tile_far = far;
                opaque_since = 0;
            };
            if (closed == area) close_tile();
            // true when every pixel a segment could reach has a cut in front of its nearer end: none of
            // its fragments could pass visit's depth test (with a margin of a few ulps for the rounding
            // of the depth interpolated along it)
            auto hidden = [&](const BinEntry& en) {
                if (en.box == kWholeTile) return false;
                const float z = en.z - 4.f * std::numeric_limits<float>::epsilon() * std::fabs(en.z);
                const int bx0 = int(en.box & 0xffu) / 8, bx1 = int(en.box >> 8 & 0xffu) / 8;
                const int by0 = int(en.box >> 16 & 0xffu) / 8, by1 = int(en.box >> 24) / 8;
                for (int by = by0; by <= by1; ++by)
                    for (int bx = bx0; bx <= bx1; ++bx)
                        if (!(z >= far_of_block(bx, by))) return false;
                return true;
            };
            frags.clear();
            BinEntry* entries = opt.binning ? bins.data() + bin_start[size_t(tile)] : bins.data();
            const size_t nb = opt.binning ? size_t(bin_start[size_t(tile) + 1] - bin_start[size_t(tile)]) : bins.size();
            // front to back by each segment's nearer end: a pixel turns opaque (its transmittance
            // below the threshold) at the farthest depth drawn into it so far, and whatever comes
            // later behind that depth cannot show (sorted compositing would stop before it), so it
            // is never generated. The image is that of compositing everything with early termination.
            if (opt.binning && opt.early_termination) sort_by_depth(entries, nb, scratch);
            const bool depth_sorted = opt.early_termination;  // here, or once for all tiles without binning
            // in depth order the segments' vertices are scattered over the whole array: fetch ahead
            constexpr size_t kAhead = 8;
            for (size_t q = 0; q < std::min(nb, kAhead); ++q) __builtin_prefetch(entries[q].v);
            for (size_t q = 0; q < nb; ++q) {
                if (!(entries[q].z < tile_far)) {  // every pixel of the tile is covered in front
                    if (depth_sorted) break;  // and so is every later segment
                    continue;
                }
                if (q + kAhead < nb && !hidden(entries[q + kAhead])) {  // (a cut never moves back)
                    const char* ahead = reinterpret_cast<const char*>(entries[q + kAhead].v);
                    for (size_t b = 0; b < 2 * sizeof(RibbonVertex); b += 64) __builtin_prefetch(ahead + b);
                    __builtin_prefetch(ahead + 2 * sizeof(RibbonVertex) - 1);
                }
                if (hidden(entries[q])) {
                    ++my_hidden;
                    continue;
                }
                const RibbonVertex* V = entries[q].v;
                int x0, x1, y0, y1;
                if (!bounds(V, x0, x1, y0, y1)) continue;
                x0 = std::max(x0, tx0); x1 = std::min(x1, tx1 - 1);
                y0 = std::max(y0, ty0); y1 = std::min(y1, ty1 - 1);
                if (x0 > x1 || y0 > y1) continue;
                const RibbonVertex &va = V[0], &vb = V[1];
                const float ax = va.x, ay = va.y, dx = vb.x - ax, dy = vb.y - ay;
                const float l2 = dx * dx + dy * dy, len = std::sqrt(l2);
                const bool dot_like = len < 1e-4f;
                // the strip's ends are cut square; interior joints on the bisector
                const bool first = (va.flags & 1u) != 0, last = (vb.flags & 2u) != 0;
                const float inv_len = dot_like ? 0.f : 1.f / len;
                const float ux = dx * inv_len, uy = dy * inv_len;
                const float m0x = first || dot_like ? ux : va.mx, m0y = first || dot_like ? uy : va.my;
                const float m1x = last || dot_like ? ux : vb.mx, m1y = last || dot_like ? uy : vb.my;
                // attributes at the segment's ends, and their change along it
                const float r0 = va.r, dr = vb.r - r0, z0 = va.z, dz = vb.z - z0;
                const float al0 = va.alpha, dal = vb.alpha - al0;
                const float c0r = va.rgb[0], c0g = va.rgb[1], c0b = va.rgb[2];
                const float dcr = vb.rgb[0] - c0r, dcg = vb.rgb[1] - c0g, dcb = vb.rgb[2] - c0b;
                const float tr0 = va.transmittance, dtr = vb.transmittance - tr0;
                const int32_t hid = va.id;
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
                    if (!(z < zcut[size_t(lp)])) return;
                    const float a = std::min(cov * (al0 + t * dal), 1.f);
                    if (!(a > 0.f)) return;
                    Fragment& f = frags.emplace_back();
                    f.z = z;
                    f.r = a * (c0r + t * dcr);
                    f.g = a * (c0g + t * dcg);
                    f.b = a * (c0b + t * dcb);
                    f.a = a;
                    f.trans = tr0 + t * dtr;
                    f.id = hid;
                    f.pixel = uint16_t(lp);
                    if (!opt.early_termination) return;
                    float& T = trans_acc[size_t(lp)];
                    const bool was_open = T >= opt.opaque_threshold;
                    T *= 1.f - a;
                    float& zm = zmax[size_t(lp)];
                    zm = std::max(zm, z);
                    if (was_open && T < opt.opaque_threshold) {
                        float& zc = zcut[size_t(lp)];
                        const bool newly = !(zc < kInf);
                        closed += newly;
                        zc = std::min(zc, zm);
                        block_dirty[size_t((py - ty0) / 8) * nbk + (px - tx0) / 8] = 1;
                        ++opaque_since;
                        if (closed == area && (newly || opaque_since >= 64)) close_tile();
                    }
                };
                // walk the minor axis inside the span that the centre line's reach allows on each
                // line of the major axis, cut by the two joint lines: a thin diagonal ribbon tests
                // few empty pixels, and a short one few beyond its ends. Every bound is linear in the
                // line's offset c from the segment's start (set up once per segment, no division per
                // line), and a little wider than exact (kSlack): visit's own tests decide each pixel.
                if (dot_like) {
                    for (int py = y0; py <= y1; ++py)
                        for (int px = x0; px <= x1; ++px) visit(px, py);
                    continue;
                }
                const bool rows = std::fabs(dy) >= std::fabs(dx);  // the major axis is y
                const float d_maj = rows ? dy : dx, d_min = rows ? dx : dy;
                const float base_maj = rows ? ay : ax, base_min = rows ? ax : ay;
                const int lo_maj = rows ? y0 : x0, hi_maj = rows ? y1 : x1;
                const int lo_min = rows ? x0 : y0, hi_min = rows ? x1 : y1;
                constexpr float kSlack = 1e-3f;
                // the minor offset q of a pixel centre on line c: lower bounds lo_p + c lo_q, upper
                // bounds hi_p + c hi_q (the band, then each joint line), pixel = q + base_min - 1/2
                float lo_p[3], lo_q[3], hi_p[3], hi_q[3];
                int nlo = 0, nhi = 0;
                const float k = d_min / d_maj, hw = reach * len / std::fabs(d_maj) + kSlack;
                lo_p[nlo] = base_min - 0.5f - hw, lo_q[nlo++] = k;
                hi_p[nhi] = base_min - 0.5f + hw, hi_q[nhi++] = k;
                // joint j keeps A q + B0 + c B1 >= 0: q . m0 >= 0 at the start, (q - d) . m1 < 0 at the end;
                // a joint parallel to the minor axis bounds the lines instead (rowcut)
                const float jA[2] = {rows ? m0x : m0y, rows ? -m1x : -m1y};
                const float jB0[2] = {0.f, dx * m1x + dy * m1y};
                const float jB1[2] = {rows ? m0y : m0x, rows ? -m1y : -m1x};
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
                for (int pm = lo_maj; pm <= hi_maj; ++pm) {
                    const float c = pm + 0.5f - base_maj;
                    bool out = false;
                    for (int j = 0; j < ncut; ++j) out |= cut_b0[j] + c * cut_b1[j] < -1e-3f;
                    if (out) continue;
                    float lo = lo_p[0] + c * lo_q[0], hi = hi_p[0] + c * hi_q[0];
                    for (int j = 1; j < nlo; ++j) lo = std::max(lo, lo_p[j] + c * lo_q[j]);
                    for (int j = 1; j < nhi; ++j) hi = std::min(hi, hi_p[j] + c * hi_q[j]);
                    const int s0 = std::max(lo_min, ceil_int(lo)), s1 = std::min(hi_min, floor_int(hi));
                    if (rows) for (int p = s0; p <= s1; ++p) visit(p, pm);
                    else for (int p = s0; p <= s1; ++p) visit(pm, p);
                }
            }
            my_frags += int64_t(frags.size());
            // counting sort by pixel (moving the fragments, so each pixel's list is contiguous)
            std::fill(per_pixel.begin(), per_pixel.end(), 0);
            for (const Fragment& f : frags) ++per_pixel[size_t(f.pixel) + 1];
            std::partial_sum(per_pixel.begin(), per_pixel.end(), per_pixel.begin());
            sorted.resize(frags.size());
            std::copy(per_pixel.begin(), per_pixel.end() - 1, pos.begin());
            for (const Fragment& f : frags) sorted[size_t(pos[f.pixel]++)] = f;
            const auto nearer = [](const Fragment& u, const Fragment& v) { return u.z < v.z; };
            for (int py = ty0; py < ty1; ++py) {
                for (int px = tx0; px < tx1; ++px) {
                    const int lp = (py - ty0) * TS + (px - tx0);
                    const int32_t b = per_pixel[size_t(lp)], e = per_pixel[size_t(lp) + 1];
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
        total_hidden += my_hidden;
        total_comp += my_comp;
        int64_t cur = max_dc.load();
        while (my_max > cur && !max_dc.compare_exchange_weak(cur, my_max)) {}
    };
    parallel_for(workers, work, 1);
    stats.fragments += total_frags.load();
    stats.composited += total_comp.load();
    stats.segments_hidden += total_hidden.load();
    stats.tiles += ntiles;
    stats.max_depth_complexity = std::max(stats.max_depth_complexity, max_dc.load());
}

}  // namespace hairusd
