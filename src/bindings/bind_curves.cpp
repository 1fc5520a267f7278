// Bindings for curve evaluation (src/curves).
#include <nanobind/stl/string.h>

#include <algorithm>
#include <stdexcept>
#include <string>

#include "bindings/ndarray_util.hpp"
#include "curves/curves.hpp"

namespace nb = nanobind;
using namespace hairusd;
using namespace hairusd::bind;

namespace {

Topology make_topology(int type, int basis, int wrap) {
    require(type >= 0 && type <= 1 && basis >= 0 && basis <= 2 && wrap >= 0 && wrap <= 2,
            "unknown curve type/basis/wrap code");
    return Topology{CurveType(type), Basis(basis), Wrap(wrap)};
}

Out<int32_t> segment_counts(In<int32_t> counts, int type, int basis, int wrap) {
    Topology topo = make_topology(type, basis, wrap);
    const size_t C = counts.size();
    std::vector<int32_t> out(C);
    for (size_t c = 0; c < C; ++c) out[c] = segment_count(topo, counts.data()[c]);
    return to_numpy(std::move(out), {C});
}

Out<int32_t> varying_counts(In<int32_t> counts, int type, int basis, int wrap) {
    Topology topo = make_topology(type, basis, wrap);
    const size_t C = counts.size();
    std::vector<int32_t> out(C);
    for (size_t c = 0; c < C; ++c) out[c] = varying_count(topo, counts.data()[c]);
    return to_numpy(std::move(out), {C});
}

// Rows a primvar needs for the core to index it without reading past its end; the pinned
// n - 2 reading of varying data is accepted too (see curves.hpp).
bool enough_values(const Topology& topo, const int32_t* counts, size_t C, Interp interp, size_t have,
                   size_t& need) {
    int64_t standard = 0, alt = 0;
    for (size_t c = 0; c < C; ++c) {
        const int n = std::max<int32_t>(0, counts[c]);
        if (interp == Interp::Vertex) standard += n;
        if (interp == Interp::Varying) {
            standard += varying_count(topo, n);
            alt += topo.pinned() ? std::max(0, n - 2) : varying_count(topo, n);
        }
    }
    if (interp == Interp::Constant) standard = 1;
    if (interp == Interp::Uniform) standard = int64_t(C);
    need = size_t(standard);
    return have == 0 || have >= need || (interp == Interp::Varying && int64_t(have) == alt);
}

nb::tuple evaluate_py(In<float> values, int interp, In<int32_t> counts, int type, int basis, int wrap,
                      In<int32_t> sample_curve, In<float> sample_u, bool with_derivative) {
    Topology topo = make_topology(type, basis, wrap);
    require(interp >= 0 && interp <= 3, "unknown interpolation code");
    require(sample_curve.size() == sample_u.size(), "sample_curve and sample_u differ in length");
    const size_t K = values.ndim() <= 1 ? 1 : row_width(values);
    const size_t S = sample_u.size();
    PrimvarView pv{values.data(), values.ndim() == 0 ? 1 : values.shape(0), int(K), Interp(interp)};
    size_t need = 0;
    if (!enough_values(topo, counts.data(), counts.size(), pv.interp, pv.value_count, need))
        throw std::invalid_argument("values has " + std::to_string(pv.value_count) + " rows; the curves need " +
                                    std::to_string(need) + " for this interpolation");
    std::vector<float> out(S * K), der(with_derivative ? S * K : 0);
    {
        nb::gil_scoped_release release;
        evaluate(topo, counts.data(), counts.size(), pv, sample_curve.data(), sample_u.data(), S,
                 out.data(), with_derivative ? der.data() : nullptr);
    }
    std::vector<size_t> shape = values.ndim() <= 1 ? std::vector<size_t>{S} : std::vector<size_t>{S, K};
    auto o = to_numpy(std::move(out), shape);
    if (!with_derivative) return nb::make_tuple(o, nb::none());
    return nb::make_tuple(o, to_numpy(std::move(der), shape));
}

nb::tuple uniform_samples_py(In<int32_t> counts, int type, int basis, int wrap, int per_segment) {
    Topology topo = make_topology(type, basis, wrap);
    std::vector<int32_t> cid;
    std::vector<float> u;
    {
        nb::gil_scoped_release release;
        uniform_samples(topo, counts.data(), counts.size(), per_segment, cid, u);
    }
    const size_t n = u.size();
    return nb::make_tuple(to_numpy(std::move(cid), {n}), to_numpy(std::move(u), {n}));
}

int64_t count_nonfinite_rows_py(In<float> values) {
    const size_t width = values.ndim() <= 1 ? 1 : row_width(values), n = values.ndim() == 0 ? 1 : values.shape(0);
    nb::gil_scoped_release release;
    return count_nonfinite_rows(values.data(), n, width);
}

int64_t count_bad_widths_py(In<float> values) {
    nb::gil_scoped_release release;
    return count_bad_widths(values.data(), values.size());
}

}  // namespace

void bind_curves(nb::module_& m) {
    m.def("count_nonfinite_rows", &count_nonfinite_rows_py, nb::arg("values"),
          "Rows of values (N, K) with a NaN or inf among them (both cores).");
    m.def("count_bad_widths", &count_bad_widths_py, nb::arg("values"),
          "Values that are negative, NaN or inf (both cores); zero is a legitimate taper.");
    m.def("segment_counts", &segment_counts, nb::arg("counts"), nb::arg("type"), nb::arg("basis"),
          nb::arg("wrap"), "Segments per curve (never negative).");
    m.def("varying_counts", &varying_counts, nb::arg("counts"), nb::arg("type"), nb::arg("basis"),
          nb::arg("wrap"), "Varying primvar values per curve under the USD rule.");
    m.def("evaluate", &evaluate_py, nb::arg("values"), nb::arg("interp"), nb::arg("counts"),
          nb::arg("type"), nb::arg("basis"), nb::arg("wrap"), nb::arg("sample_curve"),
          nb::arg("sample_u"), nb::arg("with_derivative") = false,
          "Evaluate a primvar (or the points, interp=vertex) at samples (curve, u); returns (values, d/du).");
    m.def("uniform_samples", &uniform_samples_py, nb::arg("counts"), nb::arg("type"), nb::arg("basis"),
          nb::arg("wrap"), nb::arg("per_segment"),
          "Evenly spaced parameter samples, per_segment per segment plus each curve's end.");
}
