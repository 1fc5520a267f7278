// Small numeric helpers for hot loops. std::floor/std::ceil compile to library calls
// without SSE4.1, which we do not assume. Inputs are clamped to +-2^30 first (NaN maps to
// the lower bound), so huge or non-finite coordinates cannot overflow the conversion.
#pragma once
#include <cmath>

namespace hairusd {

inline float clamp_for_int(float x) {
    constexpr float kLimit = 1073741824.f;
    // comparisons, not std::fmin/fmax (without -ffast-math those are calls through the PLT);
    // NaN fails the first test and maps to the lower bound
    x = x > -kLimit ? x : -kLimit;
    return x < kLimit ? x : kLimit;
}

inline int floor_int(float x) {
    x = clamp_for_int(x);
    const int i = int(x);
    return i - (float(i) > x);
}

inline int ceil_int(float x) {
    x = clamp_for_int(x);
    const int i = int(x);
    return i + (float(i) < x);
}

}  // namespace hairusd
