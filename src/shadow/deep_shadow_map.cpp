// Deep shadow map lookup and construction (see deep_shadow_map.hpp).
#include "shadow/deep_shadow_map.hpp"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdint>
#include <stdexcept>

#include "common/parallel.hpp"

namespace hairusd {
namespace {

// Pixel px's function at depth z, its vertices but the deepest in inner[0, m) (as eval_piecewise_linear
// over all of them): the deepest vertex first, since most lookups fall behind it.
float eval_pixel(const ShadowPixel& px, const ShadowNode* inner, size_t m, float z) {
    if (z >= px.depth) return px.after;  // behind every vertex (an empty pixel's depth is +inf)
    if (m == 0 || !(z >= inner[0].depth)) return 1.f;
    // the first vertex behind z (index m: the deepest, which is behind z): a scan over the few vertices
    // of most pixels, a binary search over many
    size_t k = 1;
    if (m <= 16) {
        while (k < m && inner[k].depth <= z) ++k;
    } else {
        k = size_t(std::upper_bound(inner + 1, inner + m, z, [](float v, const ShadowNode& a) { return v < a.depth; }) -
                   inner);
    }
    const ShadowNode a = inner[k - 1], b = k < m ? inner[k] : ShadowNode{px.depth, px.before, px.after};
    return a.after + (z - a.depth) / (b.depth - a.depth) * (b.before - a.after);  // b.depth > a.depth
}

// One point's lookup in one face, between its stages: the lookup depth, the filter's 2 x 2 pixels
// (x0, y0) .. (x0 + 1, y0 + 1) with weights fx, fy, their slots (SIZE_MAX: off the map or in a tile
// without hair), and (after locate) each pixel's value, or (open bit j) none yet, where the value needs
// the pixel's other vertices.
struct Lookup {
    float z, fx, fy;
    int x0, y0;
    float t[4];       // pixels (x0, y0), (x0 + 1, y0), (x0, y0 + 1), (x0 + 1, y0 + 1)
    uint32_t open;    // bit j: t[j] is still to be evaluated over slot[j]'s nodes
    size_t slot[4];
};

inline void prefetch(const void* p) {
#if defined(__GNUC__) || defined(__clang__)
    __builtin_prefetch(p);
#else
    (void)p;
#endif
}

// Stage 1's end: the slots of the 2 x 2 pixels (one tile's offset read where they share a tile, as
// most do).
void slots(const ShadowMapFace& f, Lookup& L) {
    const int x = L.x0, y = L.y0, T = kShadowTile;
    if (x >= 0 && y >= 0 && x + 1 < f.view.width && y + 1 < f.view.height && x % T != T - 1 && y % T != T - 1) {
        const size_t s = f.slot(x, y);
        for (int j = 0; j < 4; ++j) L.slot[j] = s == SIZE_MAX ? s : s + size_t((j >> 1) * T + (j & 1));
        return;
    }
    for (int j = 0; j < 4; ++j) {
        const int xj = x + (j & 1), yj = y + (j >> 1);
        const bool on = xj >= 0 && yj >= 0 && xj < f.view.width && yj < f.view.height;
        L.slot[j] = on ? f.slot(xj, yj) : SIZE_MAX;
    }
}

// Stage 2 of a lookup: each pixel's value where the point is behind its vertices (or the pixel is off
// the map, or empty), else a prefetch of its nodes.
void locate(const ShadowMapFace& f, Lookup& L) {
    L.open = 0;
    for (int j = 0; j < 4; ++j) {
        if (L.slot[j] == SIZE_MAX) {
            L.t[j] = 1.f;
            continue;
        }
        const ShadowPixel& px = f.pixels[L.slot[j]];
        if (L.z >= px.depth) {
            L.t[j] = px.after;
            continue;
        }
        L.open |= 1u << j;
        prefetch(f.nodes.data() + px.begin);
    }
}

// Stage 3: bilinear percentage-closer filtering over the 2 x 2 pixels' functions at the lookup depth.
float filtered(const ShadowMapFace& f, Lookup& L) {
    for (int j = 0; j < 4; ++j) {
        if (!(L.open >> j & 1u)) continue;
        const ShadowPixel* px = f.pixels.data() + L.slot[j];
        L.t[j] = eval_pixel(px[0], f.nodes.data() + px[0].begin, px[1].begin - px[0].begin, L.z);
    }
    const float* t = L.t;
    const float fx = L.fx, fy = L.fy;
    const float v = (1.f - fy) * ((1.f - fx) * t[0] + fx * t[1]) + fy * ((1.f - fx) * t[2] + fx * t[3]);
    return std::clamp(v, 0.f, 1.f);
}

// Points in chunks of this many go through each lookup stage together, so that the memory reads of a
// chunk's points overlap (prefetched one stage ahead) instead of waiting one after another.
constexpr size_t kChunk = 256;

// Stage 1: where p falls in the face and the lookup depth; false where p is outside the face's view.
bool setup(const ShadowMapFace& f, const ShadowBias& bias, Vec3 p, Vec3 dir, Receiver receiver, Lookup& L) {
    const ViewParams& v = f.view;
    const Vec3 q = transform_point(f.to_light, p);
    const float depth = -q.z;
    if (!std::isfinite(depth)) return false;
    if (!v.ortho && depth <= 0.f) return false;
    const float scale = v.ortho ? 1.f : 1.f / depth;
    const float px = float(v.cx + v.sx * q.x * scale), py = float(v.cy - v.sy * q.y * scale);
    if (!(px >= 0.f && py >= 0.f && px <= float(v.width) && py <= float(v.height))) return false;
    // the receiver's depth slope against the ray to the light (ortho: the view's +Z)
    float slope = 0.f;
    if (receiver != Receiver::Point) {
        const Vec3 ray = v.ortho ? Vec3{0.f, 0.f, 1.f} : normalize_or(q * -1.f, Vec3{0.f, 0.f, 1.f});
        const Vec3 d = normalize_or(transform_direction(f.to_light, dir), ray);
        const float along = std::min(1.f, std::fabs(dot(d, ray)));
        const float across = std::sqrt(std::max(0.f, 1.f - along * along));
        // a fibre's depth changes by along/across per unit across the map; a surface's by across/along
        const float num = receiver == Receiver::Fibre ? along : across;
        const float den = receiver == Receiver::Fibre ? across : along;
        slope = num < bias.max_slope * den ? num / std::max(den, 1e-20f) : bias.max_slope;
    }
    const float texel = float((v.ortho ? 1.0 : double(depth)) / v.sx);
    L.z = depth - bias.constant - bias.texels * texel * slope;
    // the 2 x 2 pixels whose centres surround the point
    const float u = px - 0.5f, w = py - 0.5f;
    L.x0 = int(std::floor(u)), L.y0 = int(std::floor(w));
    L.fx = u - float(L.x0), L.fy = w - float(L.y0);
    return true;
}

// After setup: the filter's four pixels' record slots, and a prefetch of those records.
void slots_and_prefetch(const ShadowMapFace& f, Lookup& L) {
    slots(f, L);
    for (int j = 0; j < 4; ++j)
        if (L.slot[j] != SIZE_MAX) prefetch(f.pixels.data() + L.slot[j]);
}

// Up to kChunk points (coordinate c of point i at P[c][i * stride]; D[0] null: no directions) through
// the lookup's stages together, face by face, combined as light_fraction combines them.
void fraction_chunk(const DeepShadowMap& map, const float* const P[3], const float* const D[3], size_t stride,
                    size_t n, Receiver receiver, float* out) {
    const std::vector<ShadowMapFace>& faces = map.faces();
    Lookup L[kChunk];
    bool pending[kChunk];  // Cover: no face has taken the point yet
    bool hit[kChunk];
    const bool average = map.combine == DeepShadowMap::Combine::Average;
    for (size_t i = 0; i < n; ++i) {
        out[i] = average ? 0.f : 1.f;
        pending[i] = true;
    }
    for (const ShadowMapFace& f : faces) {
        // stage 1: project, and prefetch the records of the filter's four pixels
        for (size_t i = 0; i < n; ++i) {
            hit[i] = false;
            if (!pending[i]) continue;
            const size_t k = i * stride;
            const Vec3 p{P[0][k], P[1][k], P[2][k]};
            const Vec3 d = D[0] ? Vec3{D[0][k], D[1][k], D[2][k]} : Vec3{};
            hit[i] = setup(f, map.bias, p, d, receiver, L[i]);
            if (!hit[i]) continue;
            slots_and_prefetch(f, L[i]);
        }
        // stage 2: the pixels behind whose vertices the point lies, and a prefetch of the others' nodes
        for (size_t i = 0; i < n; ++i)
            if (hit[i]) locate(f, L[i]);
        // stage 3: filter
        for (size_t i = 0; i < n; ++i) {
            if (average) {
                out[i] += hit[i] ? filtered(f, L[i]) : 1.f;
            } else if (hit[i]) {
                out[i] = filtered(f, L[i]);
                pending[i] = false;
            }
        }
    }
    if (average)
        for (size_t i = 0; i < n; ++i) out[i] /= float(faces.size());
}

}  // namespace

uint64_t DeepShadowMap::next_version() {
    static std::atomic<uint64_t> counter{0};
    return ++counter;
}

float DeepShadowMap::light_fraction(Vec3 p, Vec3 direction, Receiver receiver) const {
    if (faces_.empty()) return 1.f;
    const float* const P[3] = {&p.x, &p.y, &p.z};
    const float* const D[3] = {&direction.x, &direction.y, &direction.z};
    float out;
    fraction_chunk(*this, P, D, 1, 1, receiver, &out);  // a chunk of one point
    return out;
}

void DeepShadowMap::light_fraction_batch(const float* px, const float* py, const float* pz, const float* tx,
                                         const float* ty, const float* tz, size_t n, float* out,
                                         Receiver receiver) const {
    if (faces_.empty()) {
        std::fill(out, out + n, 1.f);
        return;
    }
    const float* const P[3] = {px, py, pz};
    const float* const D[3] = {tx, ty, tz};
    for (size_t b = 0; b < n; b += kChunk) {
        const float* const Pb[3] = {P[0] + b, P[1] + b, P[2] + b};
        const float* const Db[3] = {D[0] ? D[0] + b : nullptr, D[1] ? D[1] + b : nullptr, D[2] ? D[2] + b : nullptr};
        fraction_chunk(*this, Pb, Db, 1, std::min(kChunk, n - b), D[0] ? receiver : Receiver::Point, out + b);
    }
}

void DeepShadowMap::chosen_face_fractions(const uint16_t* face, const float* px, const float* py, const float* pz,
                                          const float* tx, const float* ty, const float* tz, size_t n,
                                          float* out) const {
    // fraction_chunk's three stages, each point in its own face
    Lookup L[kChunk];
    bool hit[kChunk];
    for (size_t b = 0; b < n; b += kChunk) {
        const size_t m = std::min(kChunk, n - b);
        for (size_t i = 0; i < m; ++i) {
            const size_t k = b + i;
            const ShadowMapFace& f = faces_[face[k]];
            hit[i] = setup(f, bias, Vec3{px[k], py[k], pz[k]}, Vec3{tx[k], ty[k], tz[k]}, Receiver::Fibre, L[i]);
            if (!hit[i]) continue;
            slots_and_prefetch(f, L[i]);
        }
        for (size_t i = 0; i < m; ++i)
            if (hit[i]) locate(faces_[face[b + i]], L[i]);
        for (size_t i = 0; i < m; ++i) out[b + i] = hit[i] ? filtered(faces_[face[b + i]], L[i]) : 1.f;
    }
}

void DeepShadowMap::light_fractions(const float* points, const float* directions, size_t n, Receiver receiver,
                                    float* out) const {
    if (faces_.empty()) {
        std::fill(out, out + n, 1.f);
        return;
    }
    parallel_for(n, [&](size_t b, size_t e, unsigned) {
        for (size_t c = b; c < e; c += kChunk) {
            const float* p = points + 3 * c;
            const float* d = directions ? directions + 3 * c : nullptr;
            const float* const P[3] = {p, p + 1, p + 2};
            const float* const D[3] = {d, d ? d + 1 : nullptr, d ? d + 2 : nullptr};
            fraction_chunk(*this, P, D, 3, std::min(kChunk, e - c), directions ? receiver : Receiver::Point, out + c);
        }
    }, 1024);
}

Vec3 DeepShadowMap::face_direction(size_t f) const {
    const double* M = faces_[f].to_light;  // rigid: camera space = view space x M^T, +Z's image is M's column 2
    return normalize_or(Vec3{float(M[2]), float(M[6]), float(M[10])}, Vec3{0.f, 0.f, 1.f});
}

size_t ShadowMapFace::vertex_count(int x, int y) const {
    const size_t s = slot(x, y);
    if (s == SIZE_MAX) return 0;
    return pixels[s + 1].begin - pixels[s].begin + (pixels[s].empty() ? 0 : 1);
}

void ShadowMapFace::vertices(int x, int y, ShadowNode* out) const {
    const size_t s = slot(x, y);
    if (s == SIZE_MAX) return;
    const ShadowPixel& px = pixels[s];
    out = std::copy(nodes.data() + px.begin, nodes.data() + pixels[s + 1].begin, out);
    if (!px.empty()) *out = ShadowNode{px.depth, px.before, px.after};
}

int64_t DeepShadowMap::node_count() const {
    int64_t n = 0;
    for (const ShadowMapFace& f : faces_) {
        n += int64_t(f.nodes.size());
        for (size_t p = 0; p + 1 < f.pixels.size(); ++p) n += !f.pixels[p].empty();
    }
    return n;
}

int64_t DeepShadowMap::bytes() const {
    int64_t b = 0;
    for (const ShadowMapFace& f : faces_)
        b += int64_t(f.tiles.size() * sizeof(uint32_t) + f.pixels.size() * sizeof(ShadowPixel) +
                     f.nodes.size() * sizeof(ShadowNode));
    return b;
}

namespace {

// Pixel q's vertices in increasing depth with the vertices at one depth (a jump) merged into one
// (the value arriving from in front, and the value behind the last of them): emit(vertex) for each.
template <class Emit>
void for_each_merged(const TransmittanceResolve::PixelNodes& q, Emit&& emit) {
    size_t i = 0;
    while (i < q.count) {
        ShadowNode v{q.depth[i], q.transmittance[i], q.transmittance[i]};
        for (++i; i < q.count && q.depth[i] == v.depth; ++i) v.after = q.transmittance[i];
        emit(v);
    }
}

// The raster's functions, read where its workers left them (pixel p's merged vertex count merged[p]), into face's tiles: each pixel's
// deepest vertex into its record, the others into nodes, tile by tile.
void pack_face(const TransmittanceResolve& resolve, const std::vector<uint32_t>& merged, ShadowMapFace& face) {
    const int W = face.view.width, H = face.view.height, T = kShadowTile;
    const size_t tx = face.tiles_x(), ty = (size_t(H) + T - 1) / T;
    auto raster_pixel = [&](size_t tile, int k) -> int64_t {  // tile's pixel k, -1 beyond the map
        const int x = int(tile % tx) * T + k % T, y = int(tile / tx) * T + k / T;
        return x < W && y < H ? int64_t(y) * W + x : -1;
    };
    std::vector<uint8_t> has_hair(tx * ty);
    parallel_for(tx * ty, [&](size_t b, size_t e, unsigned) {
        for (size_t t = b; t < e; ++t) {
            bool any = false;
            for (int k = 0; k < T * T && !any; ++k) {
                const int64_t p = raster_pixel(t, k);
                any = p >= 0 && merged[size_t(p)] > 0;
            }
            has_hair[t] = any;
        }
    });
    face.tiles.assign(tx * ty, kNoTile);
    std::vector<size_t> used;  // the tiles with hair, in order
    for (size_t t = 0; t < tx * ty; ++t) {
        if (!has_hair[t]) continue;
        face.tiles[t] = uint32_t(used.size() * size_t(T * T));
        used.push_back(t);
    }
    const size_t slots = used.size() * size_t(T * T);
    if (slots >= size_t(UINT32_MAX)) throw std::length_error("a deep shadow map face has too many pixels");
    face.pixels.resize(slots + 1);
    uint64_t total = 0;
    for (size_t s = 0; s < slots; ++s) {
        face.pixels[s].begin = uint32_t(total);
        const int64_t p = raster_pixel(used[s / size_t(T * T)], int(s % size_t(T * T)));
        total += p >= 0 && merged[size_t(p)] ? merged[size_t(p)] - 1 : 0;
        if (total >= uint64_t(UINT32_MAX)) throw std::length_error("a deep shadow map face has too many vertices");
    }
    face.pixels[slots] = ShadowPixel{-INFINITY, 1.f, 1.f, uint32_t(total)};
    face.nodes.resize(total);
    parallel_for(slots, [&](size_t b, size_t e, unsigned) {
        for (size_t s = b; s < e; ++s) {
            ShadowPixel& px = face.pixels[s];
            ShadowNode* out = face.nodes.data() + px.begin;
            ShadowNode last{-INFINITY, 1.f, 1.f};  // an empty pixel's record
            bool any = false;
            const int64_t p = raster_pixel(used[s / size_t(T * T)], int(s % size_t(T * T)));
            if (p >= 0)  // every vertex but the deepest into nodes, the deepest into the record
                for_each_merged(resolve.nodes_of(size_t(p)), [&](const ShadowNode& v) {
                    if (any) *out++ = last;
                    last = v, any = true;
                });
            px.depth = last.depth, px.before = last.before, px.after = last.after;
        }
    });
}

}  // namespace

void render_shadow_face(const Ribbons& ribbons, const MeshLayer* mesh, const RasterOptions& opt, float eps,
                        ShadowMapFace& face, RasterStats& stats) {
    TransmittanceResolve resolve(face.view.width, face.view.height, mesh, opt, eps);
    raster_transmittance(ribbons, opt, resolve, stats);
    // each pixel's vertices, read where the raster's workers left them, with the vertices at one depth
    // (a jump) merged into one
    const size_t pixels = resolve.pixels();
    std::vector<uint32_t> merged(pixels);
    parallel_for(pixels, [&](size_t b, size_t e, unsigned) {
        for (size_t p = b; p < e; ++p) {
            uint32_t m = 0;
            for_each_merged(resolve.nodes_of(p), [&](const ShadowNode&) { ++m; });
            merged[p] = m;
        }
    });
    pack_face(resolve, merged, face);
}

}  // namespace hairusd
