// Raster stage 3 for the image, the compositing resolve (plugged into the tile stage, tile_raster.hpp):
// each pixel's hair fragments composited front to back in exact depth order over the opaque mesh
// layer, stopping once the pixel is opaque, into the framebuffer's colour, depth, hair id and
// self-shadow transmittance.
#pragma once
#include <cmath>
#include <cstdint>
#include <limits>

#include "common/ribbon_buffer.hpp"
#include "common/uninit.hpp"
#include "raster/mesh_layer.hpp"
#include "raster/pixel_sort.hpp"
#include "raster/raster_options.hpp"

namespace hairusd {

// The resolve writes every pixel, so the planes start uninitialised (not filled on one core, then
// written again by the workers).
struct Framebuffer {
    int width = 0, height = 0;
    UninitVector<float> rgba;      // premultiplied, 4 per pixel
    UninitVector<float> depth;     // nearest visible surface (inf where none)
    UninitVector<int32_t> hair_id; // hair contributing most (-1 where none)
    UninitVector<float> transmittance;  // composited self-shadow transmittance of the hair
    void resize(int w, int h);
};

class CompositeResolve {
public:
    struct Fragment {
        float z;
        float r, g, b, a;  // premultiplied
        float trans;
        int32_t id;
        uint16_t pixel;
    };

    // a segment's colour, self-shadow transmittance and hair id, interpolated along it
    struct Segment {
        float c0r, c0g, c0b, dcr, dcg, dcb, tr0, dtr;
        int32_t id;
        Segment(const RibbonVertex& va, const RibbonVertex& vb)
            : c0r(va.rgb[0]), c0g(va.rgb[1]), c0b(va.rgb[2]),
              dcr(vb.rgb[0] - va.rgb[0]), dcg(vb.rgb[1] - va.rgb[1]), dcb(vb.rgb[2] - va.rgb[2]),
              tr0(va.transmittance), dtr(vb.transmittance - va.transmittance), id(va.id) {}
        Fragment fragment(float z, float a, float t, uint16_t pixel) const {
            Fragment f;
            f.z = z;
            f.r = a * (c0r + t * dcr);
            f.g = a * (c0g + t * dcg);
            f.b = a * (c0b + t * dcb);
            f.a = a;
            f.trans = tr0 + t * dtr;
            f.id = id;
            f.pixel = pixel;
            return f;
        }
    };

    // Writes every pixel of fb (sized already); mesh, when given, is fb's size.
    CompositeResolve(Framebuffer& fb, const MeshLayer* mesh, const RasterOptions& opt)
        : fb_(fb), mesh_(mesh), early_(opt.early_termination), threshold_(opt.opaque_threshold) {}

    CompositeResolve& worker(unsigned) { return *this; }  // pixels are written by one worker each

    // Colour: the fragments' premultiplied colour over each other, then over the mesh's; alpha 1 over
    // a mesh. Depth: the nearest fragment's, or the mesh's where nearer. Hair id: the fragment that
    // contributes most. Transmittance: the fragments' self-shadow transmittance weighted by their
    // contribution (1 where no hair).
    int64_t resolve_pixel(int px, int py, Fragment* first, Fragment* last) {
        float T = 1.f, cr = 0, cg = 0, cb = 0, trans = 0, best = 0;
        int32_t id = -1;
        const int64_t used = in_depth_order(first, last, early_ ? 16 : 0, [&](const Fragment& f) {
            cr += T * f.r; cg += T * f.g; cb += T * f.b;
            const float w = T * f.a;
            trans += w * f.trans;
            if (w > best) { best = w; id = f.id; }
            T *= (1.f - f.a);
            return !(early_ && T < threshold_);
        });
        const size_t pix = size_t(py) * size_t(fb_.width) + size_t(px);
        float alpha = 1.f - T;
        fb_.transmittance[pix] = alpha > 0.f ? trans / alpha : 1.f;
        float depth = first < last ? first->z : std::numeric_limits<float>::infinity();  // sorted: the nearest
        if (mesh_ && std::isfinite(mesh_->depth[pix])) {
            cr += T * mesh_->rgb[pix * 3]; cg += T * mesh_->rgb[pix * 3 + 1]; cb += T * mesh_->rgb[pix * 3 + 2];
            alpha = 1.f;
            depth = std::min(depth, mesh_->depth[pix]);
        }
        fb_.rgba[pix * 4 + 0] = cr; fb_.rgba[pix * 4 + 1] = cg; fb_.rgba[pix * 4 + 2] = cb;
        fb_.rgba[pix * 4 + 3] = alpha;
        fb_.depth[pix] = depth;
        fb_.hair_id[pix] = id;
        return used;
    }

private:
    Framebuffer& fb_;
    const MeshLayer* mesh_;
    bool early_;
    float threshold_;
};

}  // namespace hairusd
