// Ribbon buffers (see ribbon_buffer.hpp).
#include "common/ribbon_buffer.hpp"

#include <cmath>

namespace hairusd {

void set_joint_directions(RibbonVertex* V, size_t n) {
    float px = 0.f, py = 0.f;  // the unit direction of the segment before vertex i (0 at the start)
    for (size_t i = 0; i < n; ++i) {
        float nx = 0.f, ny = 0.f;  // the segment after it
        if (i + 1 < n) {
            const float ex = V[i + 1].x - V[i].x, ey = V[i + 1].y - V[i].y, l = std::sqrt(ex * ex + ey * ey);
            if (l > 1e-6f) { nx = ex / l; ny = ey / l; }
        }
        const float dx = px + nx, dy = py + ny, l = std::sqrt(dx * dx + dy * dy);
        V[i].mx = l > 1e-6f ? dx / l : 1.f;
        V[i].my = l > 1e-6f ? dy / l : 0.f;
        px = nx;
        py = ny;
    }
}

void RibbonPart::reserve(size_t vertices, size_t strips) {
    v.reserve(vertices);
    strip_start.reserve(strips);
}

void Ribbons::add_parts(std::vector<RibbonPart>&& more) {
    for (RibbonPart& p : more) {
        if (p.strip_count() == 0) continue;
        segments += p.segments;
        parts.push_back(std::move(p));
    }
}

size_t Ribbons::vertex_count() const {
    size_t n = 0;
    for (const RibbonPart& p : parts) n += p.v.size();
    return n;
}

size_t Ribbons::strip_count() const {
    size_t n = 0;
    for (const RibbonPart& p : parts) n += p.strip_count();
    return n;
}

}  // namespace hairusd
