// Lane helpers of the moving kernel of temporal.cpp (its only includer, after common.h), for any V (a vf, a
// float, a double): a fused multiply-add, RGB <-> YCoCg, and the fetch of a tap row's two horizontal bilinear
// taps (window loads and permutes, or gathers). Header-only, in namespace ssgi_temporal; build.py hashes it
// into the kernels' cache key.

#pragma once

#include <algorithm>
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

// The four bilinear taps of a pixel: tap rows cy0 and cy1 (y0 and y0 + 1 clamped to the image), columns
// x0 and x0 + 1 clamped to the image, for a V; fetch(plane, q) reads q[oy][ox] of one plane (W columns per
// row), the same elements whichever way it reads them.
//
// For a vf two ways: where the lanes' tap rows span at most kWindowRows rows and their columns fit one
// window of 32 columns (a smooth or jittered motion field), per row of the span two vector loads of the
// window and one permute per tap column (vpermt2ps), shared by both tap rows and merged by the lanes' rows:
// a few single-cycle shuffles instead of gathers, which load one element per lane each; the next vectors'
// lines are prefetched. Elsewhere (divergent motion, narrow images, or `window` false) each tap row's pair
// is gathered as one 8-byte element per lane at column clamp(x0, 0, W - 2) (W >= kLanes there), each tap
// taking the pair's first or second value: half the gathered elements of two gathers.
template <typename V>
struct TapQuad;
template <typename T>
struct ScalarTapQuad {
    int32_t idx[2][2];
    ScalarTapQuad(T cy0, T cy1, T x0, T xmax, int32_t W, bool) {
        const int32_t row[2] = {to_int(cy0) * W, to_int(cy1) * W};
        for (int oy = 0; oy < 2; ++oy)
            for (int ox = 0; ox < 2; ++ox)
                idx[oy][ox] = row[oy] + to_int(min_of(max_of(x0 + T(ox), T(0)), xmax));
    }
    void fetch(const T* plane, T (*q)[2]) const {
        for (int oy = 0; oy < 2; ++oy)
            for (int ox = 0; ox < 2; ++ox) q[oy][ox] = plane[idx[oy][ox]];
    }
};
template <>
struct TapQuad<float> : ScalarTapQuad<float> {
    using ScalarTapQuad<float>::ScalarTapQuad;
};
template <>
struct TapQuad<double> : ScalarTapQuad<double> {
    using ScalarTapQuad<double>::ScalarTapQuad;
};

// The most rows one window fetch spans, both tap rows together (more: the gathers).
constexpr int kWindowRows = 4;

#if defined(__AVX512F__)
// The window row's cache line kPrefetchAhead floats on (the vectors after the next): a row of planes read
// one window at a time, in rows the hardware prefetcher does not follow.
constexpr int kPrefetchAhead = 64;
inline void prefetch_ahead(const float* p) {
    _mm_prefetch(reinterpret_cast<const char*>(p + kPrefetchAhead), _MM_HINT_T0);
}
#endif

template <>
struct TapQuad<ssgi::vf> {
    using vf = ssgi::vf;
    using vi = ssgi::vi;
    vi pidx[2], first[2];  // gathers: each tap row's pair indices; first[ox]: the tap is the pair's first value
#if defined(__AVX512F__)
    int32_t rows = 0;                     // window: the rows it spans (0: the gathers)
    int32_t start = 0;                    // window: the index of its first row's first column
    int32_t W;                            // the row stride
    __m512i col[2];                       // window: each tap column within the window (0..31)
    __mmask16 lanes[2][kWindowRows] = {};  // window: the lanes whose tap row oy is the span's row k
#endif
    TapQuad(vf cy0, vf cy1, vf x0, float xmax, int32_t W_, bool window) {
        const vf left = min_of(max_of(x0, vf{}), vf{} + (xmax - 1.0f));
        const vi c0 = to_int(left);
        pidx[0] = to_int(cy0) * W_ + c0;
        pidx[1] = to_int(cy1) * W_ + c0;
        for (int ox = 0; ox < 2; ++ox) first[ox] = min_of(max_of(x0 + float(ox), vf{}), vf{} + xmax) == left;
#if defined(__AVX512F__)
        W = W_;
        if (!window || W < 32) return;
        // The taps' columns are c0 (first) or c0 + 1; the tap rows cy0 <= cy1.
        const int32_t lo = _mm512_reduce_min_epi32((__m512i)c0), hi = _mm512_reduce_max_epi32((__m512i)c0) + 1;
        const int32_t from = std::min(lo, W - 32);
        const vi r0 = to_int(cy0), r1 = to_int(cy1);
        const int32_t top = _mm512_reduce_min_epi32((__m512i)r0);
        const int32_t span = _mm512_reduce_max_epi32((__m512i)r1) - top + 1;
        if (hi - from > 31 || span > kWindowRows) return;
        rows = span;
        start = top * W + from;
        for (int ox = 0; ox < 2; ++ox) col[ox] = (__m512i)(c0 - from + 1 + first[ox]);  // first: -1
        for (int k = 1; k < span; ++k) {
            lanes[0][k] = _mm512_cmpeq_epi32_mask((__m512i)r0, _mm512_set1_epi32(top + k));
            lanes[1][k] = _mm512_cmpeq_epi32_mask((__m512i)r1, _mm512_set1_epi32(top + k));
        }
#endif
    }
    void fetch(const float* plane, vf (*q)[2]) const {
#if defined(__AVX512F__)
        if (rows > 0) {
            const float* p = plane + start;
            prefetch_ahead(p);
            __m512 a = _mm512_loadu_ps(p), b = _mm512_loadu_ps(p + 16);
            __m512 t[2][2];
            for (int ox = 0; ox < 2; ++ox) t[0][ox] = t[1][ox] = _mm512_permutex2var_ps(a, col[ox], b);
            for (int k = 1; k < rows; ++k) {
                p += W;
                prefetch_ahead(p);
                a = _mm512_loadu_ps(p);
                b = _mm512_loadu_ps(p + 16);
                for (int ox = 0; ox < 2; ++ox) {
                    const __m512 r = _mm512_permutex2var_ps(a, col[ox], b);
                    for (int oy = 0; oy < 2; ++oy) t[oy][ox] = _mm512_mask_mov_ps(t[oy][ox], lanes[oy][k], r);
                }
            }
            for (int oy = 0; oy < 2; ++oy)
                for (int ox = 0; ox < 2; ++ox) q[oy][ox] = (vf)t[oy][ox];
            return;
        }
#endif
        for (int oy = 0; oy < 2; ++oy) {
#if defined(__AVX512F__)
            const __m512i iv = (__m512i)pidx[oy];
            const __m512 pa = _mm512_castpd_ps(_mm512_i32gather_pd(_mm512_castsi512_si256(iv), plane, 4));
            const __m256i upper = _mm512_extracti64x4_epi64(iv, 1);
            const __m512 pb = _mm512_castpd_ps(_mm512_i32gather_pd(upper, plane, 4));
            const __m512i even = _mm512_setr_epi32(0, 2, 4, 6, 8, 10, 12, 14, 16, 18, 20, 22, 24, 26, 28, 30);
            const __m512i odd = _mm512_setr_epi32(1, 3, 5, 7, 9, 11, 13, 15, 17, 19, 21, 23, 25, 27, 29, 31);
            const vf lo = (vf)_mm512_permutex2var_ps(pa, even, pb), hi = (vf)_mm512_permutex2var_ps(pa, odd, pb);
#else
            const int32_t run = ssgi::consecutive_from(pidx[oy]);  // a smooth motion field: plain loads
            const vf lo = run >= 0 ? ssgi::load(plane + run) : ssgi::gather(plane, pidx[oy]);
            const vf hi = run >= 0 ? ssgi::load(plane + run + 1) : ssgi::gather(plane, pidx[oy] + 1);
#endif
            q[oy][0] = first[0] ? lo : hi;
            q[oy][1] = first[1] ? lo : hi;
        }
    }
};

}  // namespace ssgi_temporal
