// Helpers shared by the binding files: numpy arrays in and out without copies.
#pragma once
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <initializer_list>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

namespace hairusd::bind {
namespace nb = nanobind;

template <class T>
using In = nb::ndarray<const T, nb::c_contig, nb::device::cpu>;
template <class T>
using Out = nb::ndarray<nb::numpy, T>;

// Moves a std::vector into a numpy array that owns it.
template <class T, class A>
Out<T> to_numpy(std::vector<T, A>&& v, std::initializer_list<size_t> shape) {
    auto* heap = new std::vector<T, A>(std::move(v));
    nb::capsule owner(heap, [](void* p) noexcept { delete static_cast<std::vector<T, A>*>(p); });
    return Out<T>(heap->data(), shape.size(), shape.begin(), owner);
}

template <class T, class A>
Out<T> to_numpy(std::vector<T, A>&& v, const std::vector<size_t>& shape) {
    auto* heap = new std::vector<T, A>(std::move(v));
    nb::capsule owner(heap, [](void* p) noexcept { delete static_cast<std::vector<T, A>*>(p); });
    return Out<T>(heap->data(), shape.size(), shape.data(), owner);
}

inline size_t rows(const nb::ndarray<>& a) { return a.ndim() == 0 ? 1 : a.shape(0); }

template <class A>
size_t row_width(const A& a) {
    size_t w = 1;
    for (size_t i = 1; i < a.ndim(); ++i) w *= a.shape(i);
    return w;
}

inline void require(bool ok, const std::string& what) {
    if (!ok) throw std::invalid_argument(what);
}
// A literal message is made a string only on failure: checks inside per-element loops cost nothing
// but the comparison (a std::string per call allocates for every message longer than its small buffer).
inline void require(bool ok, const char* what) {
    if (!ok) throw std::invalid_argument(what);
}

// The number of points of (N, 3) `points` split into curves by `counts`, checked: they must agree.
inline size_t checked_point_total(const In<float>& points, const In<int32_t>& counts, const char* what) {
    if (points.size() % 3 != 0) require(false, std::string(what) + ": points must be float32[N, 3]");
    int64_t total = 0;
    for (size_t c = 0; c < counts.size(); ++c) total += std::max(0, counts.data()[c]);
    if (total != int64_t(points.size() / 3))
        require(false, std::string(what) + ": curve vertex counts do not sum to the number of points");
    return size_t(total);
}

// An optional per-curve array: its data, or nullptr when absent or empty; any other size is an error.
template <class T>
const T* optional_per_curve(const std::optional<In<T>>& a, size_t curves, const char* name) {
    if (!a || a->size() == 0) return nullptr;
    require(a->size() == curves, std::string(name) + " must have shape (" + std::to_string(curves) +
                                     ",), one value per curve, got " + std::to_string(a->size()) + " values");
    return a->data();
}

}  // namespace hairusd::bind
