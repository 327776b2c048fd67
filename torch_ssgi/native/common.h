// Machinery shared by the native kernels of torch_ssgi (bilateral_blur.cpp, atrous.cpp, ...), written once:
// the vector type and its lanes, the inline exp, the hard-case sanitising of the G-buffer (finite tests,
// normalised normals, the geometry flag), the normal term, the row-ring and border helpers, and the thread
// bands. Like PyTorch's ATen/native/cpu kernels over their `vec` headers, each kernel is its own translation
// unit (one shared library each, built by build.py, which hashes every header of this folder into the
// cache key) that includes this header.
//
// Everything is header-only and inline, in namespace ssgi: the kernels' C entry points are their only
// exported symbols.

#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#if defined(__AVX512F__)
#include <immintrin.h>
#endif
#include <exception>
#include <thread>
#include <vector>
#if defined(_OPENMP)
#include <omp.h>
#endif
#if defined(__linux__)
#include <sys/mman.h>
#endif

namespace ssgi {

// ---- vectors ----------------------------------------------------------------------------------------------

// One vector register of floats on the target: wider vector types would be split and spilled (16 lanes
// without AVX-512 ran 6x slower than 8).
#if defined(__AVX512F__)
constexpr int kLanes = 16;
#elif defined(__AVX__)
constexpr int kLanes = 8;
#else
constexpr int kLanes = 4;  // SSE2, NEON
#endif
typedef float vf __attribute__((vector_size(kLanes * sizeof(float))));
typedef int32_t vi __attribute__((vector_size(kLanes * sizeof(int32_t))));

// Unaligned vector loads and stores as float accesses (an under-aligned vector type, not memcpy): memcpy
// accesses may alias anything, so after each one the compiler reloaded every pointer and size from memory.
typedef float vf_unaligned __attribute__((vector_size(kLanes * sizeof(float)), aligned(alignof(float))));
inline vf load(const float* p) { return *reinterpret_cast<const vf_unaligned*>(p); }
inline void store(float* p, vf v) { *reinterpret_cast<vf_unaligned*>(p) = v; }
inline vf splat(float s) { return vf{} + s; }
// The first n (<= kLanes) lanes of v into p.
inline void store_first(float* p, vf v, int64_t n) { std::memcpy(p, &v, n * sizeof(float)); }

// The bits of a float (vector) as an int32 (vector) and back.
inline int32_t bits_of(float v) {
    int32_t b;
    std::memcpy(&b, &v, sizeof b);
    return b;
}
inline float from_bits(int32_t b) {
    float v;
    std::memcpy(&v, &b, sizeof v);
    return v;
}
inline vi bits_of(vf v) { return (vi)v; }  // vector casts reinterpret the bits
inline vf from_bits(vi b) { return (vf)b; }

// |v| and max(v, 0) for a float or a vf, branch-free.
template <typename V>
inline V abs_of(V v) {
    return v < 0.0f ? -v : v;
}
template <typename V>
inline V positive_part(V v) {
    return v > 0.0f ? v : V{};
}

// ---- exp ---------------------------------------------------------------------------------------------------

constexpr float kExpLo = -104.0f, kExpHi = 88.0f, kRound = 12582912.0f;  // 1.5 * 2^23
constexpr float kLog2e = 1.44269504088896341f, kLn2Hi = 0.693359375f, kLn2Lo = -2.12194440e-4f;
constexpr float kP0 = 1.9875691500e-4f, kP1 = 1.3981999507e-3f, kP2 = 8.3334519073e-3f;
constexpr float kP3 = 4.1665795894e-2f, kP4 = 1.6666665459e-1f, kP5 = 5.0000001201e-1f;

// The Cody-Waite range reduction and the Cephes polynomial, for a float or a vf: exp(x) = p * 2^n for x in
// [kExpLo, kExpHi], n integral (within ~2 ulp of expf in the normal range).
template <typename V>
inline V exp_poly(V x, V& n) {
    const V shifted = x * kLog2e + kRound;  // round(x / ln 2) in the low mantissa bits
    n = shifted - kRound;
    const V r = (x - n * kLn2Hi) - n * kLn2Lo;
    V p = V{} + kP0;
    p = p * r + kP1;
    p = p * r + kP2;
    p = p * r + kP3;
    p = p * r + kP4;
    p = p * r + kP5;
    return p * r * r + r + 1.0f;
}

inline int32_t to_int(float v) { return static_cast<int32_t>(v); }
inline vi to_int(vf v) { return __builtin_convertvector(v, vi); }

// exp(x) for a float or a vf: 2^n is applied in two halves so that results down to the denormals
// (x >= -103.9) fall off as gradually as expf's. NaN stays NaN; -inf gives 0. Branch-free, so the loops
// calling it vectorise; scalar and vector calls run the same operations and give the same bits.
template <typename V>
inline V exp_approx(V x) {
    const V lo = V{} + kExpLo, hi = V{} + kExpHi;
    x = x < lo ? lo : x;
    x = x > hi ? hi : x;
    V n;
    const V p = exp_poly(x, n);
    const auto ni = to_int(n);
    const auto n1 = ni >> 1;
    const auto n2 = ni - n1;
    return p * from_bits((n1 + 127) << 23) * from_bits((n2 + 127) << 23);
}

#if defined(__AVX512F__)
// The same exp on an AVX-512 register, with the same bits: max/min in one instruction each (the operand
// order keeps NaN), and 2^n applied by vscalefps, whose single rounding is that of the two-halves product
// (both exact for normal results). About a third fewer instructions.
inline vf exp_approx(vf x) {
    x = (vf)_mm512_min_ps(_mm512_set1_ps(kExpHi), _mm512_max_ps(_mm512_set1_ps(kExpLo), (__m512)x));
    vf n;
    const vf p = exp_poly(x, n);
    return (vf)_mm512_scalef_ps((__m512)p, (__m512)n);
}
#endif

inline float exp_of(float x) { return exp_approx(x); }
inline double exp_of(double x) { return std::exp(x); }

// ---- the normal term ---------------------------------------------------------------------------------------

// The exponent of the vector normal term: sigma_normal = 2^sq (sq = -1 for sigma_normal = 0, no term), or -2
// where sigma_normal is not 0 or a power of two up to 1024.
inline int squarings(float sigma_normal) {
    if (sigma_normal == 0.0f) return -1;
    for (int sq = 0; sq <= 10; ++sq)
        if (sigma_normal == static_cast<float>(1 << sq)) return sq;
    return -2;
}

// max(a . b, 0)^(2^sq) for unit normals (sq >= 0), for a float or a vf. The exponent is the same for every
// pixel, so the squaring loop costs no vector work (as fast as a compile-time count, measured, with one
// instantiation instead of one per exponent).
template <typename V>
inline V normal_power(V a0, V a1, V a2, V b0, V b1, V b2, int sq) {
    V c = positive_part(a0 * b0 + a1 * b1 + a2 * b2);
    for (int j = 0; j < sq; ++j) c *= c;
    return c;
}

// The seed's pair weight s * exp(-|d_a - d_b|) * max(n_a . n_b, 0)^(2^sq) (sq = -1: no normal term), depth
// already divided by sigma_depth, for a float or a vf: symmetric in a, b.
template <typename V>
inline V seed_weight(V da, V a0, V a1, V a2, V db, V b0, V b1, V b2, float s, int sq) {
    V w = s * exp_approx(-abs_of(db - da));
    if (sq >= 0) w *= normal_power(a0, a1, a2, b0, b1, b2, sq);
    return w;
}

// ---- sanitising (the hard-case policy of torch_ssgi/bilateral.py) ------------------------------------------

// v is finite (not NaN or +-inf): v - v is 0 exactly then, NaN otherwise; branch-free and vectorisable.
template <typename T>
inline bool is_finite(T v) {
    return v - v == T(0);
}

// The guides of one row: depth / sigma_depth (non-finite: 0), the normal normalised as n / max(|n|, 1e-6)
// (a non-finite normal: 0), and the 0/1 geometry flag (finite depth and normal). restrict parameters: what
// lets the compiler vectorise the loop.
template <typename T>
void prepare_guides(T* __restrict d, T* __restrict n0, T* __restrict n1, T* __restrict n2, T* __restrict geom,
                    const T* __restrict dep, const T* __restrict na, const T* __restrict nb,
                    const T* __restrict nc, T inv_sd, int64_t W) {
    const T eps2 = T(1e-12);  // bilateral.NORMAL_EPS ** 2
    for (int64_t i = 0; i < W; ++i) {
        const T dv = dep[i], a = na[i], bb = nb[i], cc = nc[i];
        const bool d_ok = is_finite(dv), n_ok = is_finite((a - a) + (bb - bb) + (cc - cc));
        const T a0 = n_ok ? a : T(0), a1 = n_ok ? bb : T(0), a2 = n_ok ? cc : T(0);
        const T len2 = a0 * a0 + a1 * a1 + a2 * a2;
        const T inv = T(1) / std::sqrt(len2 > eps2 ? len2 : eps2);
        d[i] = d_ok ? dv * inv_sd : T(0);
        n0[i] = a0 * inv;
        n1[i] = a1 * inv;
        n2[i] = a2 * inv;
        geom[i] = d_ok && n_ok ? T(1) : T(0);
    }
}

// Whether every one of the C channels (stride `stride`) of pixels [0, n) is finite: no exponent field all
// ones. An integer OR-reduction (it vectorises, where a float sum would not without reassociation); no
// stores, so a finite row (nearly every row) skips nonfinite_probe's sweeps and the selects after it.
inline bool all_finite(const float* __restrict x, int64_t C, int64_t stride, int64_t n) {
    constexpr uint32_t kExponent = 0x7f800000u;
    uint32_t bad = 0;
    for (int64_t ch = 0; ch < C; ++ch) {
        const float* __restrict row = x + ch * stride;
        for (int64_t i = 0; i < n; ++i) {
            uint32_t b;
            std::memcpy(&b, row + i, sizeof b);
            bad |= (b & kExponent) == kExponent;
        }
    }
    return bad == 0;
}

// probe[i] = 0 where every one of the C channels (stride `stride`) of pixel i is finite, NaN otherwise:
// x * 0 is 0 for finite x and NaN otherwise, so the sum over channels is 0 exactly where all are finite.
template <typename T>
void nonfinite_probe(T* __restrict probe, const T* __restrict x, int64_t C, int64_t stride, int64_t n) {
    for (int64_t i = 0; i < n; ++i) probe[i] = T(0);
    for (int64_t ch = 0; ch < C; ++ch)
        for (int64_t i = 0; i < n; ++i) probe[i] += x[ch * stride + i] * T(0);
}

// ---- rows: clamped coordinates, rings, replicated padding --------------------------------------------------

inline int64_t clamp_index(int64_t u, int64_t n) { return std::min(std::max(u, int64_t(0)), n - 1); }

// The slot of row u (any integer) in a ring of k slots.
inline int64_t ring_slot(int64_t u, int64_t k) { return ((u % k) + k) % k; }

// Columns [0, i0) and [i1, Wp) of a padded row field repeat its columns i0 and i1 - 1: the same as
// preparing the clamped pixel (coordinates clamped to the image, as textureLoad does).
template <typename T>
void replicate_edges(T* field, int64_t i0, int64_t i1, int64_t Wp) {
    std::fill(field, field + i0, field[i0]);
    std::fill(field + i1, field + Wp, field[i1 - 1]);
}

// ---- threads -----------------------------------------------------------------------------------------------

// The number of row bands for `threads` threads over H rows, and band t's rows [y0, y1) (nearly equal).
inline int64_t band_count(int threads, int64_t H) { return std::max<int64_t>(1, std::min<int64_t>(threads, H)); }
inline int64_t band_start(int64_t t, int64_t bands, int64_t H) { return H * t / bands; }

// Runs work(t) for t in [0, bands), band 0 on the calling thread. Each band's result must not depend on the
// number of bands or on which thread runs it (what makes 1 vs N threads bitwise equal).
//
// Built with OpenMP (build.py adds -fopenmp when torch's own parallel backend is OpenMP), the bands run on
// the process's one OpenMP team, torch's: after a torch op its workers spin-wait for more work, and threads
// of our own would share the cores with them (a 1080p blur after a kornia call: 23 ms instead of 10), where
// the team picks the bands up at once. Otherwise, and inside an enclosing parallel region, one std::thread
// per band beyond the first; if a thread cannot be started, the started ones finish and the
// std::system_error propagates. An exception in a band is rethrown on the calling thread either way (the
// C entry points turn it into an error code).
template <typename Work>
void run_bands(int64_t bands, const Work& work) {
    if (bands <= 1) {
        work(int64_t(0));
        return;
    }
#if defined(_OPENMP)
    if (!omp_in_parallel()) {
        std::exception_ptr error;
#pragma omp parallel num_threads(static_cast<int>(bands))
        {
            // The team may be smaller than asked for: each thread takes every team-size-th band.
            for (int64_t t = omp_get_thread_num(); t < bands; t += omp_get_num_threads()) {
                try {
                    work(t);
                } catch (...) {
#pragma omp critical(ssgi_run_bands_error)
                    if (!error) error = std::current_exception();
                }
            }
        }
        if (error) std::rethrow_exception(error);
        return;
    }
#endif
    std::vector<std::thread> pool;
    try {
        for (int64_t t = 1; t < bands; ++t) pool.emplace_back(work, t);
    } catch (...) {
        for (auto& th : pool) th.join();
        throw;
    }
    work(int64_t(0));
    for (auto& th : pool) th.join();
}

// Calls fn() and maps the C++ exceptions that must not unwind into ctypes to the entry points' error code:
// 0 on success, 2 when memory or threads could not be had.
template <typename Fn>
int guarded(const Fn& fn) {
    try {
        fn();
    } catch (...) {  // std::bad_alloc, std::system_error from std::thread
        return 2;
    }
    return 0;
}

// ---- lane packs: one kernel body for a vf, a float or a double (temporal.cpp) -----------------------------

// Lanes<V> describes V = vf (kLanes floats), float or double, so that one templated body serves the vector
// loop, its scalar float tail and the float64 kernel with the same operations (and, for float, the same
// bits lane for lane). Masks are what V's comparisons give: a vi of 0 / -1 for a vf, a bool otherwise; the
// select `m ? a : b` works on both.
template <typename V>
struct Lanes;
template <>
struct Lanes<vf> {
    using S = float;
    using I = vi;
    static constexpr int n = kLanes;
    static vf load(const float* p) { return ssgi::load(p); }
    static void store(float* p, vf v) { ssgi::store(p, v); }
    static vf iota(float start) {  // start, start + 1, ...
        vf r;
        for (int l = 0; l < kLanes; ++l) r[l] = static_cast<float>(l);
        return r + start;
    }
};
template <typename T>
struct ScalarLanes {
    using S = T;
    using I = int32_t;
    static constexpr int n = 1;
    static T load(const T* p) { return *p; }
    static void store(T* p, T v) { *p = v; }
    static T iota(T start) { return start; }
};
template <>
struct Lanes<float> : ScalarLanes<float> {};
template <>
struct Lanes<double> : ScalarLanes<double> {};

inline bool mask_not(bool m) { return !m; }
inline vi mask_not(vi m) { return ~m; }

// min / max with std::min / std::max's operand order (a NaN in the first argument is kept), for any V.
template <typename V>
inline V min_of(V a, V b) {
    return b < a ? b : a;
}
template <typename V>
inline V max_of(V a, V b) {
    return a < b ? b : a;
}

inline float sqrt_of(float v) { return std::sqrt(v); }
inline double sqrt_of(double v) { return std::sqrt(v); }
inline float floor_of(float v) { return std::floor(v); }
inline double floor_of(double v) { return std::floor(v); }
inline int32_t to_int(double v) { return static_cast<int32_t>(v); }

// base[idx] per lane.
inline float gather(const float* base, int32_t i) { return base[i]; }
inline double gather(const double* base, int32_t i) { return base[i]; }

// The first index when the lanes' indices are consecutive (idx[l] = idx[0] + l), else -1.
inline int32_t consecutive_from(int32_t i) { return i; }
inline int32_t consecutive_from(vi idx) {
    vi step;
    for (int l = 0; l < kLanes; ++l) step[l] = l;
    const vi same = idx == idx[0] + step;
    for (int l = 0; l < kLanes; ++l)
        if (!same[l]) return -1;
    return idx[0];
}

// A store that bypasses the caches where the target has one (a full frame written once and read a frame
// later: streaming saves reading the lines before writing them) and p is vector-aligned; call
// stream_fence() before the data is handed to another thread.
inline void store_stream(float* p, float v) { *p = v; }
inline void store_stream(double* p, double v) { *p = v; }

#if defined(__AVX512F__)
inline vf sqrt_of(vf v) { return (vf)_mm512_sqrt_ps((__m512)v); }
inline vf floor_of(vf v) { return (vf)_mm512_roundscale_ps((__m512)v, _MM_FROUND_TO_NEG_INF | _MM_FROUND_NO_EXC); }
inline vf gather(const float* base, vi idx) { return (vf)_mm512_i32gather_ps((__m512i)idx, base, 4); }
inline void store_stream(float* p, vf v) {
    if (reinterpret_cast<uintptr_t>(p) % sizeof(vf) == 0)
        _mm512_stream_ps(p, (__m512)v);
    else
        store(p, v);
}
inline void stream_fence() { _mm_sfence(); }
#else
inline vf sqrt_of(vf v) {
    vf r;
    for (int l = 0; l < kLanes; ++l) r[l] = std::sqrt(v[l]);
    return r;
}
inline void store_stream(float* p, vf v) { store(p, v); }
inline void stream_fence() {}
inline vf floor_of(vf v) {
    vf r;
    for (int l = 0; l < kLanes; ++l) r[l] = std::floor(v[l]);
    return r;
}
inline vf gather(const float* base, vi idx) {
    vf r;
    for (int l = 0; l < kLanes; ++l) r[l] = base[idx[l]];
    return r;
}
#endif

// ---- exp2 (after floor_of) ------------------------------------------------------------------------------

// 2^y for y <= 0 or NaN, for a float or a vf: the a-trous weights' exp in base 2, their exponents carrying the
// factor log2(e) already (the depth and luminance scales are multiplied by it once per pixel), so the range
// reduction is one exact step: n = floor(y), f = y - n in [0, 1), 2^f a degree-6 polynomial (fitted minimax
// on [0, 1]: within 0.94 ulp of 2^f, relative error 6.2e-8, 2^0 and 2^1 exact), times 2^n in two halves as
// exp_approx (results down to the denormals fall off as exp2f's). y < -150 gives 0, as 2^y rounds to; NaN
// stays NaN. On AVX-512, nine operations against exp_approx's fourteen: vreduceps gives f, and vscalefps
// multiplies by 2^floor(y) itself.
constexpr float kExp2Lo = -150.0f;
constexpr float kQ0 = 2.17022418e-4f, kQ1 = 1.24396919e-3f, kQ2 = 9.67884064e-3f, kQ3 = 5.54833412e-2f;
constexpr float kQ4 = 2.40229830e-1f, kQ5 = 6.93147004e-1f;

template <typename V>
inline V exp2_poly(V f) {
    V p = V{} + kQ0;
    p = p * f + kQ1;
    p = p * f + kQ2;
    p = p * f + kQ3;
    p = p * f + kQ4;
    p = p * f + kQ5;
    return p * f + 1.0f;
}

template <typename V>
inline V exp2_nonpositive(V y) {
    const V lo = V{} + kExp2Lo;
    y = y < lo ? lo : y;  // NaN compares false: kept
    const V n = floor_of(y);
    const V p = exp2_poly(y - n);
    const auto ni = to_int(n);
    const auto n1 = ni >> 1;
    const auto n2 = ni - n1;
    return p * from_bits((n1 + 127) << 23) * from_bits((n2 + 127) << 23);
}

#if defined(__AVX512F__) && defined(__AVX512DQ__)
// The same on an AVX-512 register (vreduceps, vscalefps: the same values as the template's steps).
inline vf exp2_nonpositive(vf y) {
    y = (vf)_mm512_max_ps(_mm512_set1_ps(kExp2Lo), (__m512)y);  // the operand order keeps NaN
    const vf f = (vf)_mm512_reduce_ps((__m512)y, _MM_FROUND_TO_NEG_INF | _MM_FROUND_NO_EXC);  // y - floor(y)
    return (vf)_mm512_scalef_ps((__m512)exp2_poly(f), (__m512)y);  // times 2^floor(y)
}
// A float through the same instructions (lane 0): a scalar polynomial was contracted otherwise by the
// compiler and differed from the lanes by an ulp in ~0.06% of arguments.
inline float exp2_nonpositive(float y) { return exp2_nonpositive(splat(y))[0]; }
#endif

// base[idx] per lane: one vector load where run >= 0 (consecutive_from(idx)), else a gather.
template <typename V, typename T, typename I>
inline V gather_or_load(const T* base, I idx, int32_t run) {
    if constexpr (Lanes<V>::n == 1) {
        return base[idx];
    } else {
        return run >= 0 ? load(base + run) : gather(base, idx);
    }
}

// ---- split exponentials: exp(-|a - b|) of pair weights without an exp per pair -------------------------------

// 2^x for |x| <= 1/2 (plus a rounding): Cephes exp2f's polynomial, within an ulp; for a float or a vf.
template <typename V>
inline V exp2_half(V x) {
    V p = V{} + 1.535336188319500e-4f;
    p = p * x + 1.339887440266574e-3f;
    p = p * x + 9.618437357674640e-3f;
    p = p * x + 5.550332471162809e-2f;
    p = p * x + 2.402264791363012e-1f;
    p = p * x + 6.931472028550421e-1f;
    return p * x + 1.0f;
}

#if defined(__AVX512F__)
// exp(d) = 2^t, t = d log2(e), as n + f with n integral and f in [-1/2, 1/2], P = 2^f and Q = 2^-f: then
// exp(-|d_a - d_b|) = min(Q_a P_b 2^(n_b - n_a), P_a Q_b 2^(n_a - n_b)), two multiplies, two exact scalings
// (scale_pow2) and a min per pair instead of an exp, the exp evaluated once per pixel here. t is d log2(e)
// to twice float precision (the product's rounding error by an FMA), so f carries what the float t loses;
// the scalings are exact while |n| < 2^24 (|d| < 1.1e7). For |t| >= 2^23, n = t, f = 0; t = +-inf gives
// n = t, P = Q = 1, so that a pair's weight is 0 against a finite d and NaN between equal infinities, as
// exp(-|a - b|) is.
inline void split_exponent(vf d, vf& n, vf& P, vf& Q) {
    constexpr float kHi = 1.44269502162933349609375f, kLo = 1.925963033500011079e-8f;  // log2(e) = kHi + kLo
    const __m512 dv = (__m512)d, hi = _mm512_mul_ps(dv, _mm512_set1_ps(kHi));
    const vf lo = (vf)_mm512_fmsub_ps(dv, _mm512_set1_ps(kHi), hi) + d * kLo;
    n = (vf)_mm512_roundscale_ps(hi, _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC);
    const auto small = abs_of((vf)hi) < 8388608.0f;  // 2^23: larger floats are integral
    const vf f = small ? ((vf)hi - n) + lo : vf{};
    P = exp2_half(f);
    Q = exp2_half(-f);
}
#endif

// -|v| (one bitwise or on the sign) and max(v, 0) (NaN: 0) for a vf (min_of and sqrt_of: above).
inline vf neg_abs(vf v) { return from_bits(bits_of(v) | (vi{} + INT32_MIN)); }
#if defined(__AVX512F__)
inline vf max0(vf v) { return (vf)_mm512_max_ps((__m512)v, _mm512_setzero_ps()); }
// x * 2^e for integral e (vscalefps: exact, underflowing to 0 and overflowing to inf like the product).
inline vf scale_pow2(vf x, vf e) { return (vf)_mm512_scalef_ps((__m512)x, (__m512)e); }
#else
inline vf max0(vf v) { return v > 0.0f ? v : vf{}; }
#endif

// ---- output buffers ------------------------------------------------------------------------------------------

// Asks the kernel to back the 2 MB aligned part of [p, p + bytes) with huge pages (Linux, transparent huge
// pages in "madvise" or "always" mode; elsewhere, or when refused, nothing changes). A fresh output tensor is
// fresh memory: its first touch takes a page fault per 4 KB page, a third of the native blur's time at 3840x2160
// (100 MB of output: 134 -> 97 ms single-threaded with huge pages). Call before the first write.
inline void advise_huge_pages(void* p, size_t bytes) {
#if defined(__linux__) && defined(MADV_HUGEPAGE)
    constexpr uintptr_t kHuge = uintptr_t(1) << 21;
    const uintptr_t lo = (reinterpret_cast<uintptr_t>(p) + kHuge - 1) & ~(kHuge - 1);
    const uintptr_t hi = (reinterpret_cast<uintptr_t>(p) + bytes) & ~(kHuge - 1);
    if (hi > lo) madvise(reinterpret_cast<void*>(lo), hi - lo, MADV_HUGEPAGE);
#else
    (void)p, (void)bytes;
#endif
}

}  // namespace ssgi
