// Tessellation: a curve's rows (see curve_rows.hpp).
#include "tessellate/curve_rows.hpp"

#include "tessellate/projection.hpp"

namespace hairusd {

HairPrimvars::HairPrimvars(const HairInput& in)
    : widths(in.topo, in.counts, in.curves, in.widths),
      color(in.topo, in.counts, in.curves, in.color),
      opacity(in.topo, in.counts, in.curves, in.opacity),
      normals(in.topo, in.counts, in.curves, in.normals) {}

RowLayout::RowLayout(const HairInput& in, const Offsets& vertex_offset, const PrimvarSampler& widths)
    : topo(in.topo), cubic(in.topo.type == CurveType::Cubic), vstep(in.topo.vstep()) {
    const size_t total_points = size_t(vertex_offset[in.curves]);
    const bool baked = in.baked();
    const bool vertex_widths = widths.valid() && in.widths.interp == Interp::Vertex && in.widths.value_count == total_points;
    kWidth = vertex_widths ? 3 : -1;
    kShadow = baked ? (vertex_widths ? 4 : 3) : -1;  // normal xyz, then depth
    K = 3 + (vertex_widths ? 1 : 0) + (baked ? 4 : 0);
    if (cubic) {
        basis_weights(topo.basis, 0.f, w_start, dw_start);
        basis_weights(topo.basis, 1.f, w_end, dw_end);
    }
}

void CurveRows::load(int32_t c, int nseg) {
    const int K = L_.K, kWidth = L_.kWidth, kShadow = L_.kShadow;
    const double* M = in_.to_camera;
    c_ = c;
    nseg_ = nseg;
    n_ = in_.counts[c];
    const int n = n_;
    const size_t off = size_t(off_[c]);
    const int lead = segment_rows_lead(L_.topo);
    rows_.resize(size_t(n + segment_rows_extra(L_.topo)) * K);
    for (int i = 0; i < n; ++i) {
        float* row = rows_.data() + size_t(lead + i) * K;
        const CamPoint q = to_cam(M, in_.points + (off + i) * 3);
        row[0] = float(q.x), row[1] = float(q.y), row[2] = float(q.z);
        if (kWidth >= 0) row[kWidth] = in_.widths.values[off + i];
        if (kShadow >= 0) {
            const Vec3 nc = to_cam_dir(M, in_.ss_normal + (off + i) * 3);
            row[kShadow] = nc.x, row[kShadow + 1] = nc.y, row[kShadow + 2] = nc.z;
            row[kShadow + 3] = in_.ss_depth[off + i];
        }
    }
    complete_segment_rows(L_.topo, rows_.data(), n, K);
}

}  // namespace hairusd
