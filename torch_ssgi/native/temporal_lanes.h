// Lane helpers of the moving kernel of temporal.cpp (its only includer, after common.h), for any V (a vf, a
// float, a double): a fused multiply-add, RGB <-> YCoCg, and the pair fetch of a tap row's two horizontal
// bilinear taps. Header-only, in namespace ssgi_temporal; build.py hashes it into the kernels' cache key.

#pragma once

#include <cmath>
#include <cstdint>

#include "common.h"

namespace ssgi_temporal {

using ssgi::max_of;
using ssgi::min_of;
using ssgi::to_int;

// a * b + c rounded once (std::fma), for any V.
inline float fma_of(float a, float b, float c) { return std::fma(a, b, c); }
inline double fma_of(double a, double b, double c) { return std::fma(a, b, c); }
inline ssgi::vf fma_of(ssgi::vf a, ssgi::vf b, ssgi::vf c) {
#if defined(__AVX512F__)
    return (ssgi::vf)_mm512_fmadd_ps((__m512)a, (__m512)b, (__m512)c);
#else
    ssgi::vf r;
    for (int l = 0; l < ssgi::kLanes; ++l) r[l] = std::fma(a[l], b[l], c[l]);
    return r;
#endif
}

// RGB <-> YCoCg as clamping.rgb_to_ycocg / ycocg_to_rgb compute them, for any V.
template <typename V>
inline void to_ycocg(V r, V g, V b, V& y, V& co, V& cg) {
    y = 0.25f * r + 0.5f * g + 0.25f * b;
    co = 0.5f * (r - b);
    cg = -0.25f * r + 0.5f * g - 0.25f * b;
}
template <typename V>
inline void from_ycocg(V y, V co, V cg, V& r, V& g, V& b) {
    r = y + co - cg;
    g = y + cg;
    b = y - co - cg;
}

// The two horizontal taps (x0, x0 + 1) of one tap row (`row`: its first pixel's index in a plane), their
// columns clamped to the image, for a V; fetch(plane, q) reads both taps' values q[0], q[1] of one plane.
// For a vf the pair is read as one 8-byte element per lane at column clamp(x0, 0, W - 2) (W >= kLanes
// there), each tap taking the pair's first or second value: half the gathered elements of two gathers.
template <typename V>
struct TapPair;
template <typename T>
struct ScalarTapPair {
    int32_t idx[2];
    ScalarTapPair(int32_t row, T x0, T xmax) {
        for (int ox = 0; ox < 2; ++ox) idx[ox] = row + to_int(min_of(max_of(x0 + T(ox), T(0)), xmax));
    }
    void fetch(const T* plane, T* q) const {
        q[0] = plane[idx[0]];
        q[1] = plane[idx[1]];
    }
};
template <>
struct TapPair<float> : ScalarTapPair<float> {
    using ScalarTapPair<float>::ScalarTapPair;
};
template <>
struct TapPair<double> : ScalarTapPair<double> {
    using ScalarTapPair<double>::ScalarTapPair;
};
template <>
struct TapPair<ssgi::vf> {
    using vf = ssgi::vf;
    using vi = ssgi::vi;
    vi pidx, first[2];  // first[ox]: the tap is the pair's first value
    int32_t run;
    TapPair(vi row, vf x0, float xmax) {
        const vf left = min_of(max_of(x0, vf{}), vf{} + (xmax - 1.0f));
        pidx = row + to_int(left);
        for (int ox = 0; ox < 2; ++ox) first[ox] = min_of(max_of(x0 + float(ox), vf{}), vf{} + xmax) == left;
        run = ssgi::consecutive_from(pidx);  // a smooth motion field: plain loads
    }
    void fetch(const float* plane, vf* q) const {
        vf lo, hi;
        if (run >= 0) {
            lo = ssgi::load(plane + run);
            hi = ssgi::load(plane + run + 1);
        } else {
#if defined(__AVX512F__)
            const __m512i iv = (__m512i)pidx;
            const __m512 pa = _mm512_castpd_ps(_mm512_i32gather_pd(_mm512_castsi512_si256(iv), plane, 4));
            const __m256i upper = _mm512_extracti64x4_epi64(iv, 1);
            const __m512 pb = _mm512_castpd_ps(_mm512_i32gather_pd(upper, plane, 4));
            const __m512i even = _mm512_setr_epi32(0, 2, 4, 6, 8, 10, 12, 14, 16, 18, 20, 22, 24, 26, 28, 30);
            const __m512i odd = _mm512_setr_epi32(1, 3, 5, 7, 9, 11, 13, 15, 17, 19, 21, 23, 25, 27, 29, 31);
            lo = (vf)_mm512_permutex2var_ps(pa, even, pb);
            hi = (vf)_mm512_permutex2var_ps(pa, odd, pb);
#else
            lo = ssgi::gather(plane, pidx);
            hi = ssgi::gather(plane, pidx + 1);
#endif
        }
        q[0] = first[0] ? lo : hi;
        q[1] = first[1] ? lo : hi;
    }
};

}  // namespace ssgi_temporal
