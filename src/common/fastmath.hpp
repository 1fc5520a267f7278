// Small numeric helpers for hot loops. std::floor/std::ceil compile to library calls
// without SSE4.1, which we do not assume. Inputs are clamped to +-2^30 first (NaN maps to
// the lower bound), so huge or non-finite coordinates cannot overflow the conversion.
#pragma once
#include <cmath>
#include <cstdint>
#include <cstring>
#if defined(__SSE__)
#include <xmmintrin.h>
#endif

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

inline int ceil_int(double x) {
    constexpr double kLimit = 1073741824.0;
    x = x > -kLimit ? x : -kLimit;  // NaN maps to the lower bound
    x = x < kLimit ? x : kLimit;
    const int i = int(x);
    return i + (double(i) < x);
}

// exp2, natural log, exp and pow for the shading's batch loops (shading/vertex_shading.cpp):
// branch-free, so that the compiler vectorises the loops that call them (std::exp and std::pow
// are library calls, one value at a time). Cephes' polynomials: relative error 1e-7 for exp2 of a
// float and 8e-8 for log over the normal floats; exp(-tau) to tau = 80 within 4e-6 (the rounding of
// tau log2 e) and c^p within 8e-6 to p = 500 (tests/test_stability.py checks both against numpy).
inline float bits_to_float(uint32_t b) {
    float f;
    std::memcpy(&f, &b, sizeof f);
    return f;
}
inline uint32_t float_to_bits(float f) {
    uint32_t b;
    std::memcpy(&b, &f, sizeof b);
    return b;
}

// 2^y; y is clamped to [-126, 126] (NaN maps to -126: about 1e-38), so the result is a normal float
inline float fast_exp2(float y) {
    y = y > -126.f ? y : -126.f;
    y = y < 126.f ? y : 126.f;
    const float yr = y + 0.5f;  // round to nearest: f in [-0.5, 0.5]
    int i = int(yr);
    i -= float(i) > yr;
    const float f = y - float(i);
    float p = 1.535336188319500e-4f;
    p = p * f + 1.339887440266574e-3f;
    p = p * f + 9.618437357674640e-3f;
    p = p * f + 5.550332471162809e-2f;
    p = p * f + 2.402264791363012e-1f;
    p = p * f + 6.931472028550421e-1f;
    return (1.f + f * p) * bits_to_float(uint32_t(i + 127) << 23);
}

// ln(x) for x > 0; x is clamped to [1e-30, 3e38] first (NaN and x <= 0 map to 1e-30)
inline float fast_log(float x) {
    x = x > 1e-30f ? x : 1e-30f;
    x = x < 3e38f ? x : 3e38f;
    const uint32_t b = float_to_bits(x);
    float e = float(int((b >> 23) & 0xffu) - 126);
    float m = bits_to_float((b & 0x807fffffu) | 0x3f000000u);  // [0.5, 1)
    const bool low = m < 0.707106781186547524f;
    e = low ? e - 1.f : e;
    m = low ? m + m - 1.f : m - 1.f;  // [sqrt(1/2) - 1, sqrt(2) - 1)
    const float z = m * m;
    float y = 7.0376836292e-2f;
    y = y * m - 1.1514610310e-1f;
    y = y * m + 1.1676998740e-1f;
    y = y * m - 1.2420140846e-1f;
    y = y * m + 1.4249322787e-1f;
    y = y * m - 1.6668057665e-1f;
    y = y * m + 2.0000714765e-1f;
    y = y * m - 2.4999993993e-1f;
    y = y * m + 3.3333331174e-1f;
    y = y * m * z;
    y += -2.12194440e-4f * e;
    y += -0.5f * z;
    return m + y + 0.693359375f * e;
}

inline float fast_exp(float x) { return fast_exp2(x * 1.44269504088896341f); }

// x^p for x > 0 (see fast_log's clamp)
inline float fast_pow(float x, float p) { return fast_exp2(p * fast_log(x) * 1.44269504088896341f); }

// While alive, denormal results and operands count as zero on this thread (x86's FTZ and DAZ; a
// no-op elsewhere). A product of small shading terms (a specular lobe of 1e-38, an attenuation of
// 1e-30) is a denormal, and each operation on one costs a hundred cycles of microcode: the vertex
// shading ran 3x slower on them. Nothing below 1e-38 is visible.
class FlushDenormals {
public:
#if defined(__SSE__)
    FlushDenormals() : saved_(_mm_getcsr()) { _mm_setcsr(saved_ | 0x8040u); }
    ~FlushDenormals() { _mm_setcsr(saved_); }
#else
    FlushDenormals() = default;
#endif
    FlushDenormals(const FlushDenormals&) = delete;
    FlushDenormals& operator=(const FlushDenormals&) = delete;

private:
#if defined(__SSE__)
    unsigned saved_;
#endif
};

}  // namespace hairusd
