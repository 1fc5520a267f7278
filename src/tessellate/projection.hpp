// Camera space and the projection to pixels, as every tessellation stage takes them: points through
// the double-precision object->camera matrix (row vectors), then (cx + sx X / D, cy - sy Y / D).
#pragma once
#include <cmath>

#include "common/vec3.hpp"
#include "common/view.hpp"

namespace hairusd {

struct CamPoint {
    double x, y, z;
};

inline CamPoint to_cam(const double* M, const float* p) {
    return {p[0] * M[0] + p[1] * M[4] + p[2] * M[8] + M[12], p[0] * M[1] + p[1] * M[5] + p[2] * M[9] + M[13],
            p[0] * M[2] + p[1] * M[6] + p[2] * M[10] + M[14]};
}
inline Vec3 to_cam_dir(const double* M, const float* v) {
    return {float(v[0] * M[0] + v[1] * M[4] + v[2] * M[8]), float(v[0] * M[1] + v[1] * M[5] + v[2] * M[9]),
            float(v[0] * M[2] + v[1] * M[6] + v[2] * M[10])};
}

// Projects to pixels; returns false behind the near plane or beyond the far plane.
inline bool project(const ViewParams& v, const CamPoint& p, double& px, double& py, double& depth, double& scale) {
    depth = -p.z;
    if (!std::isfinite(depth)) return false;
    if (v.ortho) {
        scale = 1.0;
    } else {
        if (depth < v.near_clip) return false;
        scale = 1.0 / depth;
    }
    if (depth > v.far_clip) return false;
    px = v.cx + v.sx * p.x * scale;
    py = v.cy - v.sy * p.y * scale;
    return std::isfinite(px) && std::isfinite(py);
}

}  // namespace hairusd
