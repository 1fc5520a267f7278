// Deep shadow map lookup and construction (see deep_shadow_map.hpp).
#include "shadow/deep_shadow_map.hpp"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <stdexcept>

#include "common/parallel.hpp"

namespace hairusd {
namespace {

Vec3 to_face(const double* M, Vec3 p) {
    return {float(p.x * M[0] + p.y * M[4] + p.z * M[8] + M[12]), float(p.x * M[1] + p.y * M[5] + p.z * M[9] + M[13]),
            float(p.x * M[2] + p.y * M[6] + p.z * M[10] + M[14])};
}
Vec3 to_face_dir(const double* M, Vec3 v) {
    return {float(v.x * M[0] + v.y * M[4] + v.z * M[8]), float(v.x * M[1] + v.y * M[5] + v.z * M[9]),
            float(v.x * M[2] + v.y * M[6] + v.z * M[10])};
}

// The function of map pixel (x, y) at depth z (as eval_piecewise_linear); 1 off the map.
float texel_at(const ShadowMapFace& f, int x, int y, float z) {
    if (x < 0 || y < 0 || x >= f.view.width || y >= f.view.height) return 1.f;
    const size_t p = size_t(y) * size_t(f.view.width) + size_t(x);
    const ShadowNode* n = f.nodes.data() + f.start[p];
    const size_t count = f.start[p + 1] - f.start[p];
    if (count == 0 || !(z >= n[0].depth)) return 1.f;
    // the first vertex behind z: a scan over the few vertices of most pixels, a binary search over many
    size_t k = 1;
    if (count <= 16) {
        while (k < count && n[k].depth <= z) ++k;
    } else {
        k = size_t(std::upper_bound(n + 1, n + count, z, [](float v, const ShadowNode& a) { return v < a.depth; }) - n);
    }
    if (k == count) return n[count - 1].transmittance;
    const ShadowNode a = n[k - 1], b = n[k];
    const float dz = b.depth - a.depth;
    return dz > 0.f ? a.transmittance + (z - a.depth) / dz * (b.transmittance - a.transmittance) : b.transmittance;
}

}  // namespace

bool DeepShadowMap::face_fraction(const ShadowMapFace& f, Vec3 p, Vec3 dir, Receiver receiver, float& out) const {
    const ViewParams& v = f.view;
    const Vec3 q = to_face(f.to_light, p);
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
        const Vec3 d = normalize_or(to_face_dir(f.to_light, dir), ray);
        const float along = std::min(1.f, std::fabs(dot(d, ray)));
        const float across = std::sqrt(std::max(0.f, 1.f - along * along));
        // a fibre's depth changes by along/across per unit across the map; a surface's by across/along
        const float num = receiver == Receiver::Fibre ? along : across;
        const float den = receiver == Receiver::Fibre ? across : along;
        slope = num < bias.max_slope * den ? num / std::max(den, 1e-20f) : bias.max_slope;
    }
    const float texel = float((v.ortho ? 1.0 : double(depth)) / v.sx);
    const float z = depth - bias.constant - bias.texels * texel * slope;
    // bilinear percentage-closer filtering over the 2 x 2 pixels whose centres surround the point
    const float u = px - 0.5f, w = py - 0.5f;
    const int x0 = int(std::floor(u)), y0 = int(std::floor(w));
    const float fx = u - float(x0), fy = w - float(y0);
    const float t00 = texel_at(f, x0, y0, z), t10 = texel_at(f, x0 + 1, y0, z);
    const float t01 = texel_at(f, x0, y0 + 1, z), t11 = texel_at(f, x0 + 1, y0 + 1, z);
    const float t = (1.f - fy) * ((1.f - fx) * t00 + fx * t10) + fy * ((1.f - fx) * t01 + fx * t11);
    out = std::clamp(t, 0.f, 1.f);
    return true;
}

float DeepShadowMap::light_fraction(Vec3 p, Vec3 direction, Receiver receiver) const {
    if (faces_.empty()) return 1.f;
    if (combine == Combine::Average) {
        float sum = 0.f;
        for (const ShadowMapFace& f : faces_) {
            float t = 1.f;
            face_fraction(f, p, direction, receiver, t);
            sum += t;
        }
        return sum / float(faces_.size());
    }
    for (const ShadowMapFace& f : faces_) {
        float t;
        if (face_fraction(f, p, direction, receiver, t)) return t;
    }
    return 1.f;  // outside every face: nothing that casts lies between the point and the light
}

void DeepShadowMap::light_fractions(const float* points, const float* directions, size_t n, Receiver receiver,
                                    float* out) const {
    parallel_for(n, [&](size_t b, size_t e, unsigned) {
        for (size_t i = b; i < e; ++i) {
            const float* p = points + 3 * i;
            const Vec3 d = directions ? Vec3{directions[3 * i], directions[3 * i + 1], directions[3 * i + 2]} : Vec3{};
            out[i] = light_fraction({p[0], p[1], p[2]}, d, directions ? receiver : Receiver::Point);
        }
    }, 1024);
}

int64_t DeepShadowMap::node_count() const {
    int64_t n = 0;
    for (const ShadowMapFace& f : faces_) n += int64_t(f.nodes.size());
    return n;
}

int64_t DeepShadowMap::bytes() const {
    int64_t b = 0;
    for (const ShadowMapFace& f : faces_)
        b += int64_t(f.start.size() * sizeof(uint32_t) + f.nodes.size() * sizeof(ShadowNode));
    return b;
}

void render_shadow_face(const Ribbons& ribbons, const MeshLayer* mesh, const RasterOptions& opt, float eps,
                        ShadowMapFace& face, RasterStats& stats) {
    DeepTransmittance d;
    raster_transmittance(ribbons, face.view.width, face.view.height, mesh, opt, d, stats, eps);
    if (d.depth.size() >= size_t(UINT32_MAX)) throw std::length_error("a deep shadow map face has too many vertices");
    face.start.resize(d.start.size());
    face.nodes.resize(d.depth.size());
    parallel_for(d.start.size(), [&](size_t b, size_t e, unsigned) {
        for (size_t i = b; i < e; ++i) face.start[i] = uint32_t(d.start[i]);
    });
    parallel_for(d.depth.size(), [&](size_t b, size_t e, unsigned) {
        for (size_t i = b; i < e; ++i) face.nodes[i] = ShadowNode{d.depth[i], d.transmittance[i]};
    });
}

}  // namespace hairusd
