// Binding of the preview's point shading (shading/point_shading.hpp): one prim's drawn points shaded
// for one camera by the render's vertex shading, GIL released, all cores.
#include <nanobind/stl/optional.h>
#include <nanobind/stl/vector.h>

#include <cstdint>
#include <optional>
#include <string>

#include "bindings/hair_batch.hpp"
#include "bindings/ndarray_util.hpp"
#include "common/records.hpp"
#include "common/uninit.hpp"
#include "shading/fiber_shading.hpp"
#include "shading/point_shading.hpp"

namespace nb = nanobind;
using namespace hairusd;
using namespace hairusd::bind;

namespace {

using Srgb8Out = nb::ndarray<uint8_t, nb::c_contig, nb::device::cpu>;
using TermsOut = nb::ndarray<float, nb::c_contig, nb::device::cpu>;

// One prim's drawn points (the arrays kept alive and checked once, at construction): what shade_points
// shades, frame after frame, for any camera.
struct PointSet {
    In<float> positions, tangents;
    In<int32_t> curve;
    In<float> u;
    std::optional<In<float>> normals, depths;
    size_t n = 0;

    PointSet(In<float> positions_, In<float> tangents_, In<int32_t> curve_, In<float> u_,
             std::optional<In<float>> normals_, std::optional<In<float>> depths_)
        : positions(positions_), tangents(tangents_), curve(curve_), u(u_), normals(normals_), depths(depths_),
          n(positions_.size() / 3) {
        require(positions.size() == 3 * n && tangents.size() == 3 * n,
                "PointSet: positions and tangents must be float32 (N, 3) alike");
        require(curve.size() == n && u.size() == n, "PointSet: curve (int32) and u (float32) need one entry per point");
        require(normals.has_value() == depths.has_value(), "PointSet: normals and depths go together");
        require(!normals || (normals->size() == 3 * n && depths->size() == n),
                "PointSet: normals must be float32 (N, 3) and depths (N,)");
    }

    PointInputs inputs() const {
        PointInputs pts;
        pts.positions = positions.data();
        pts.tangents = tangents.data();
        pts.normals = normals ? normals->data() : nullptr;
        pts.depths = depths ? depths->data() : nullptr;
        pts.curve = curve.data();
        pts.u = u.data();
        pts.n = n;
        return pts;
    }
};

Out<float> shade_points_py(const HairBatch& hair, const PointSet& points, In<double> world_to_camera,
                           const std::vector<LightParams>& lights, bool ortho, std::optional<Srgb8Out> srgb8,
                           std::optional<In<float>> base, int stride, std::optional<TermsOut> eye_terms,
                           bool reuse_eye_terms) {
    const size_t n = points.n;
    require(world_to_camera.size() == 16, "shade_points: world_to_camera must be float64 (4, 4)");
    require(!srgb8 || srgb8->size() == 3 * n, "shade_points: srgb8 must be uint8 (N, 3)");
    require(!base || base->size() == 3 * n, "shade_points: base must be float32 (N, 3)");
    require(stride >= 1, "shade_points: stride must be at least 1");
    require(!eye_terms || eye_terms->size() == size_t(FiberBatch::kEyeTerms) * n,
            "shade_points: eye_terms must be float32 (N, 12)");
    require(eye_terms || !reuse_eye_terms, "shade_points: reuse_eye_terms needs eye_terms");
    const HairInput in = hair.input();
    PointInputs pts = points.inputs();
    pts.base = base ? base->data() : nullptr;
    pts.eye_terms = eye_terms ? eye_terms->data() : nullptr;
    pts.reuse_eye_terms = reuse_eye_terms;
    UninitVector<float> rgb(3 * n);  // every value written by shade_points
    {
        nb::gil_scoped_release release;
        shade_points(in, pts, world_to_camera.data(), ortho, lights, rgb.data(), srgb8 ? srgb8->data() : nullptr,
                     stride);
    }
    return to_numpy(std::move(rgb), {n, size_t(3)});
}

}  // namespace

void bind_point_shading(nb::module_& m) {
    m.attr("POINT_EYE_TERMS") = FiberBatch::kEyeTerms;  // shade_points' eye_terms per point
    nb::class_<PointSet>(m, "PointSet",
                         "One prim's drawn points for shade_points: world positions and tangents (float32 (N, 3)),\n"
                         "each point's curve (int32 (N,)) and curve parameter u (float32 (N,)); normals (N, 3) and\n"
                         "depths (N,): the bake's self-shadow inputs where the prim is baked. The arrays are kept,\n"
                         "not copied, and checked once.")
        .def(nb::init<In<float>, In<float>, In<int32_t>, In<float>, std::optional<In<float>>, std::optional<In<float>>>(),
             nb::arg("positions"), nb::arg("tangents"), nb::arg("curve"), nb::arg("u"),
             nb::arg("normals").none() = nb::none(), nb::arg("depths").none() = nb::none())
        .def_ro("n", &PointSet::n);
    m.def("shade_points", &shade_points_py, nb::arg("hair"), nb::arg("points"), nb::arg("world_to_camera"),
          nb::arg("lights"), nb::arg("ortho") = false, nb::arg("srgb8").none() = nb::none(),
          nb::arg("base").none() = nb::none(), nb::arg("stride") = 1, nb::arg("eye_terms").none() = nb::none(),
          nb::arg("reuse_eye_terms") = false,
          "The render's vertex shading of one prim's points (the preview's; points: a PointSet) for a camera\n"
          "(world_to_camera float64 (4, 4), row vectors) and its lights (camera space, the render's records).\n"
          "The batch gives each curve's material, colour and fibre model as the tessellator reads them.\n"
          "Returns linear RGB radiance float32 (N, 3); srgb8, a writable uint8 (N, 3) array, also takes the\n"
          "8-bit sRGB codes (the render's PNG encoding of an opaque pixel). base (N, 3) float32: radiance added to\n"
          "each point's before the encoding (the other lights' share while only the key light moves).\n"
          "stride > 1: along each run of one curve's points only its first, every stride-th and its last are\n"
          "shaded, the points between linear in u between them (the preview while the light is dragged).\n"
          "eye_terms, a writable float32 (N, 12): each point's terms that depend on the camera and not the\n"
          "lights (fibre model), written; with reuse_eye_terms read instead (the same points and camera as the\n"
          "call that wrote them, or a subset: a stride's points after every point's): the same radiance.\n"
          "GIL released; all cores.");
}
