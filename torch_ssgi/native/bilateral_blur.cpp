// CPU kernel of torch_ssgi.bilateral_blur(strategy="native"): the seed's formula with the hard-case policy of
// torch_ssgi/bilateral.py (see its module docstring), streamed one output row at a time.
//
// Each thread owns a band of output rows. The k input rows around the current output row are prepared once
// (sanitised, depth divided by sigma_depth, normals normalised, columns clamped by replication into rows of
// W + 2r) in a ring of k slots, so every input row is prepared once per band. Each window offset then runs
// one vectorisable loop over the output row (an inline exp, no library call) that computes the weight and
// adds it to the denominator and every channel; accumulators and prepared rows stay in the L1/L2 cache.
//
// Built by torch_ssgi/native/build.py with the host compiler (-O3 -march=native) and loaded with ctypes; the
// C entry points at the end take contiguous NCHW arrays.

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>
#include <thread>
#include <type_traits>
#include <vector>

namespace {

// exp(x) for float, branch-free so that the loops calling it vectorise. Cody-Waite range reduction and the
// Cephes polynomial (within ~2 ulp of expf in the normal range); 2^n is applied in two halves so that
// results down to the denormals (x >= -103.9) fall off as gradually as expf's. NaN stays NaN.
inline float exp_approx(float x) {
    x = x < -104.0f ? -104.0f : x;
    x = x > 88.0f ? 88.0f : x;
    const float shifted = x * 1.44269504088896341f + 12582912.0f;  // round(x / ln 2) in the low mantissa bits
    const float n = shifted - 12582912.0f;
    int32_t bits;
    std::memcpy(&bits, &shifted, sizeof bits);
    const int32_t ni = bits - 0x4B400000;
    const float r = (x - n * 0.693359375f) - n * -2.12194440e-4f;
    float p = 1.9875691500e-4f;
    p = p * r + 1.3981999507e-3f;
    p = p * r + 8.3334519073e-3f;
    p = p * r + 4.1665795894e-2f;
    p = p * r + 1.6666665459e-1f;
    p = p * r + 5.0000001201e-1f;
    p = p * r * r + r + 1.0f;
    const int32_t n1 = ni >> 1, n2 = ni - n1;
    const int32_t b1 = (n1 + 127) << 23, b2 = (n2 + 127) << 23;
    float s1, s2;
    std::memcpy(&s1, &b1, sizeof s1);
    std::memcpy(&s2, &b2, sizeof s2);
    return p * s1 * s2;
}

inline float exp_of(float x) { return exp_approx(x); }
inline double exp_of(double x) { return std::exp(x); }

template <typename T>
inline bool is_finite(T v) {
    return v - v == T(0);  // NaN and +-inf give NaN
}

template <typename T>
struct Params {
    const T* x;       // radiance (B, C, H, W)
    const T* depth;   // (B, 1, H, W)
    const T* normal;  // (B, 3, H, W)
    T* out;           // (B, C, H, W)
    int64_t B, C, H, W;
    int r;
    const T* spatial;  // (2r + 1)^2 spatial weights, row-major over (dy, dx)
    T inv_sigma_depth;
    T sigma_normal;
};

// Field offsets (in units of Wp) inside one prepared row: depth / sigma_depth, the unit normal, the 0/1
// sample gate (finite radiance and geometry), the 0/1 geometry flag, then the C sanitised radiance channels.
enum Field : int64_t { kDepth = 0, kN0, kN1, kN2, kGate, kGeom, kRadiance };

template <typename T>
void prepare_row(const Params<T>& p, int64_t b, int64_t y, T* row) {
    const int64_t W = p.W, Wp = W + 2 * p.r, HW = p.H * W, C = p.C;
    const T* dep = p.depth + b * HW + y * W;
    const T* nor = p.normal + b * 3 * HW + y * W;
    const T* rad = p.x + b * C * HW + y * W;
    const T eps2 = T(1e-12);  // bilateral.NORMAL_EPS ** 2
    for (int64_t i = 0; i < Wp; ++i) {
        const int64_t c = std::min(std::max(i - p.r, int64_t(0)), W - 1);
        const T dv = dep[c], a = nor[c], bb = nor[HW + c], cc = nor[2 * HW + c];
        const bool d_ok = is_finite(dv), n_ok = is_finite(a) && is_finite(bb) && is_finite(cc);
        bool x_ok = true;
        for (int64_t ch = 0; ch < C; ++ch) x_ok = x_ok && is_finite(rad[ch * HW + c]);
        const T a0 = n_ok ? a : T(0), a1 = n_ok ? bb : T(0), a2 = n_ok ? cc : T(0);
        const T inv = T(1) / std::sqrt(std::max(a0 * a0 + a1 * a1 + a2 * a2, eps2));
        row[kDepth * Wp + i] = d_ok ? dv * p.inv_sigma_depth : T(0);
        row[kN0 * Wp + i] = a0 * inv;
        row[kN1 * Wp + i] = a1 * inv;
        row[kN2 * Wp + i] = a2 * inv;
        row[kGate * Wp + i] = d_ok && n_ok && x_ok ? T(1) : T(0);
        row[kGeom * Wp + i] = d_ok && n_ok ? T(1) : T(0);
        for (int64_t ch = 0; ch < C; ++ch) row[(kRadiance + ch) * Wp + i] = x_ok ? rad[ch * HW + c] : T(0);
    }
}

// One window offset over an output row: q points at the neighbour row shifted by the offset, p at the centre
// row; den and num (C rows of W) accumulate. w and cosv are scratch rows for the general tap.
template <typename T>
struct Tap {
    T* den;
    T* num;
    const T* q;
    const T* p;
    T s;
    int64_t W, Wp, C;
    T sigma_normal;
    T* w;
    T* cosv;
};

// The fused tap: weight, denominator and CC channels in one loop, the normal term max(cos, 0)^(2^SQ) by SQ
// squarings (SQ = -1: sigma_normal = 0, no normal term). Restrict parameters let the compiler vectorise.
template <typename T, int SQ, int CC>
void fused_tap_loop(T* __restrict den, T* __restrict num, const T* __restrict qd, const T* __restrict qg,
                    const T* __restrict qn0, const T* __restrict qn1, const T* __restrict qn2,
                    const T* __restrict qx, const T* __restrict pd, const T* __restrict pn0,
                    const T* __restrict pn1, const T* __restrict pn2, T s, int64_t W, int64_t Wp) {
    for (int64_t i = 0; i < W; ++i) {
        T w = s * qg[i] * exp_of(-std::fabs(qd[i] - pd[i]));
        if constexpr (SQ >= 0) {
            T c = pn0[i] * qn0[i] + pn1[i] * qn1[i] + pn2[i] * qn2[i];
            c = c > T(0) ? c : T(0);
            for (int j = 0; j < SQ; ++j) c *= c;
            w *= c;
        }
        den[i] += w;
        for (int ch = 0; ch < CC; ++ch) num[ch * W + i] += w * qx[ch * Wp + i];
    }
}

template <typename T, int SQ, int CC>
void fused_tap(const Tap<T>& t) {
    const int64_t Wp = t.Wp;
    fused_tap_loop<T, SQ, CC>(t.den, t.num, t.q + kDepth * Wp, t.q + kGate * Wp, t.q + kN0 * Wp, t.q + kN1 * Wp,
                              t.q + kN2 * Wp, t.q + kRadiance * Wp, t.p + kDepth * Wp, t.p + kN0 * Wp,
                              t.p + kN1 * Wp, t.p + kN2 * Wp, t.s, t.W, Wp);
}

template <typename T>
void weight_loop(T* __restrict w, T* __restrict cosv, const T* __restrict qd, const T* __restrict qg,
                 const T* __restrict qn0, const T* __restrict qn1, const T* __restrict qn2,
                 const T* __restrict pd, const T* __restrict pn0, const T* __restrict pn1,
                 const T* __restrict pn2, T s, int64_t W) {
    for (int64_t i = 0; i < W; ++i) {
        w[i] = s * qg[i] * exp_of(-std::fabs(qd[i] - pd[i]));
        cosv[i] = pn0[i] * qn0[i] + pn1[i] * qn1[i] + pn2[i] * qn2[i];
    }
}

// w *= max(cos, 0)^sigma_normal over a row, for any sigma_normal > 0 (cos is overwritten).
template <typename T>
void normal_term_loops(T* __restrict w, T* __restrict cosv, int64_t W, T sigma_normal) {
    const bool integer = sigma_normal >= T(1) && sigma_normal <= T(1024) && std::floor(sigma_normal) == sigma_normal;
    if (!integer) {
        for (int64_t i = 0; i < W; ++i) w[i] *= cosv[i] > T(0) ? std::pow(cosv[i], sigma_normal) : T(0);
        return;
    }
    // Repeated squaring, one vectorised pass per bit (the exponent is the same for every pixel).
    for (int64_t i = 0; i < W; ++i) cosv[i] = cosv[i] > T(0) ? cosv[i] : T(0);
    for (int e = static_cast<int>(sigma_normal); e; e >>= 1) {
        if (e & 1)
            for (int64_t i = 0; i < W; ++i) w[i] *= cosv[i];
        if (e > 1)
            for (int64_t i = 0; i < W; ++i) cosv[i] *= cosv[i];
    }
}

template <typename T>
void add_loop(T* __restrict acc, const T* __restrict w, const T* __restrict x, int64_t W) {
    for (int64_t i = 0; i < W; ++i) acc[i] += w[i] * x[i];
}

template <typename T>
void add_loop(T* __restrict acc, const T* __restrict w, int64_t W) {
    for (int64_t i = 0; i < W; ++i) acc[i] += w[i];
}

// The general tap (any C, any sigma_normal, double): the weights of the row first, then one loop per sum.
template <typename T>
void general_tap(const Tap<T>& t) {
    const int64_t Wp = t.Wp, W = t.W;
    weight_loop(t.w, t.cosv, t.q + kDepth * Wp, t.q + kGate * Wp, t.q + kN0 * Wp, t.q + kN1 * Wp, t.q + kN2 * Wp,
                t.p + kDepth * Wp, t.p + kN0 * Wp, t.p + kN1 * Wp, t.p + kN2 * Wp, t.s, W);
    if (t.sigma_normal > T(0)) normal_term_loops(t.w, t.cosv, W, t.sigma_normal);
    add_loop(t.den, t.w, W);
    for (int64_t ch = 0; ch < t.C; ++ch) add_loop(t.num + ch * W, t.w, t.q + (kRadiance + ch) * Wp, W);
}

template <typename T>
using TapFn = void (*)(const Tap<T>&);

template <typename T, int SQ>
TapFn<T> fused_for_channels(int64_t C) {
    switch (C) {
        case 1: return fused_tap<T, SQ, 1>;
        case 3: return fused_tap<T, SQ, 3>;
        case 4: return fused_tap<T, SQ, 4>;
        default: return general_tap<T>;
    }
}

// The fused tap for float when C is 1, 3 or 4 and sigma_normal is 0 or a power of two up to 64 (the
// defaults: C = 3, sigma_normal = 16), else the general one.
template <typename T>
TapFn<T> pick_tap(int64_t C, T sigma_normal) {
    if constexpr (std::is_same_v<T, float>) {
        if (sigma_normal == T(0)) return fused_for_channels<T, -1>(C);
        switch (static_cast<int>(sigma_normal) == sigma_normal ? static_cast<int>(sigma_normal) : 0) {
            case 1: return fused_for_channels<T, 0>(C);
            case 2: return fused_for_channels<T, 1>(C);
            case 4: return fused_for_channels<T, 2>(C);
            case 8: return fused_for_channels<T, 3>(C);
            case 16: return fused_for_channels<T, 4>(C);
            case 32: return fused_for_channels<T, 5>(C);
            case 64: return fused_for_channels<T, 6>(C);
            default: break;
        }
    }
    return general_tap<T>;
}

// One thread's buffers, allocated before any thread starts (so that the threads never allocate or throw):
// the ring of k prepared rows and the row accumulators and scratch rows.
template <typename T>
struct Workspace {
    std::vector<T> ring, den, num, w, cosv;
    Workspace(const Params<T>& p) {
        const int64_t Wp = p.W + 2 * p.r;
        ring.resize((2 * p.r + 1) * (kRadiance + p.C) * Wp);
        den.resize(p.W);
        num.resize(p.C * p.W);
        w.resize(p.W);
        cosv.resize(p.W);
    }
};

template <typename T>
void run_band(const Params<T>& p, Workspace<T>& ws, int64_t b, int64_t y0, int64_t y1) {
    const int r = p.r, k = 2 * r + 1;
    const int64_t W = p.W, Wp = W + 2 * r, C = p.C, H = p.H, HW = H * W, row_size = (kRadiance + C) * Wp;
    std::vector<T> &ring = ws.ring, &den = ws.den, &num = ws.num, &w = ws.w, &cosv = ws.cosv;
    auto slot = [&](int64_t u) { return ring.data() + ((u % k) + k) % k * row_size; };
    auto clamp_row = [&](int64_t u) { return std::min(std::max(u, int64_t(0)), H - 1); };
    const TapFn<T> tap = pick_tap<T>(C, p.sigma_normal);
    const T tiny = std::numeric_limits<T>::min();
    for (int64_t u = y0 - r; u < y0 + r; ++u) prepare_row(p, b, clamp_row(u), slot(u));
    for (int64_t y = y0; y < y1; ++y) {
        prepare_row(p, b, clamp_row(y + r), slot(y + r));
        const T* centre = slot(y);
        std::fill(den.begin(), den.end(), T(0));
        std::fill(num.begin(), num.end(), T(0));
        for (int dy = -r; dy <= r; ++dy) {
            const T* q = slot(y + dy);
            for (int dx = -r; dx <= r; ++dx) {
                const Tap<T> t{den.data(), num.data(), q + r + dx, centre + r, p.spatial[(dy + r) * k + dx + r],
                               W, Wp, C, p.sigma_normal, w.data(), cosv.data()};
                tap(t);
            }
        }
        // num / den where the pixel has geometry and den does not underflow, else the centre value.
        const T* geom = centre + kGeom * Wp + r;
        for (int64_t ch = 0; ch < C; ++ch) {
            const T* x0 = centre + (kRadiance + ch) * Wp + r;
            const T* nm = num.data() + ch * W;
            T* o = p.out + (b * C + ch) * HW + y * W;
            for (int64_t i = 0; i < W; ++i) {
                const bool ok = geom[i] > T(0) && den[i] >= tiny;
                o[i] = ok ? nm[i] / den[i] : x0[i];
            }
        }
    }
}

template <typename T>
void run(const Params<T>& p, int threads) {
    const int64_t bands = std::max<int64_t>(1, std::min<int64_t>(threads, p.H));
    std::vector<Workspace<T>> spaces;
    for (int64_t t = 0; t < bands; ++t) spaces.emplace_back(p);
    auto work = [&](int64_t t) {
        const int64_t y0 = p.H * t / bands, y1 = p.H * (t + 1) / bands;
        for (int64_t b = 0; b < p.B; ++b) run_band(p, spaces[t], b, y0, y1);
    };
    std::vector<std::thread> pool;
    try {
        for (int64_t t = 1; t < bands; ++t) pool.emplace_back(work, t);
    } catch (...) {  // could not start every thread: let the started ones finish, then report
        for (auto& th : pool) th.join();
        throw;
    }
    work(0);
    for (auto& th : pool) th.join();
}

template <typename T>
int entry(const T* x, const T* depth, const T* normal, T* out, int64_t B, int64_t C, int64_t H, int64_t W, int r,
          const T* spatial, T inv_sigma_depth, T sigma_normal, int threads) {
    if (B < 1 || C < 1 || H < 1 || W < 1 || r < 0 || threads < 1) return 1;
    try {
        run(Params<T>{x, depth, normal, out, B, C, H, W, r, spatial, inv_sigma_depth, sigma_normal}, threads);
    } catch (...) {  // std::bad_alloc, std::system_error from std::thread: never unwind into ctypes
        return 2;
    }
    return 0;
}

}  // namespace

extern "C" {

// Returns 0 on success, 1 for invalid sizes, 2 when memory or threads could not be had.
int ssgi_bilateral_blur_f32(const float* x, const float* depth, const float* normal, float* out, int64_t B,
                            int64_t C, int64_t H, int64_t W, int r, const float* spatial, float inv_sigma_depth,
                            float sigma_normal, int threads) {
    return entry(x, depth, normal, out, B, C, H, W, r, spatial, inv_sigma_depth, sigma_normal, threads);
}

int ssgi_bilateral_blur_f64(const double* x, const double* depth, const double* normal, double* out, int64_t B,
                            int64_t C, int64_t H, int64_t W, int r, const double* spatial, double inv_sigma_depth,
                            double sigma_normal, int threads) {
    return entry(x, depth, normal, out, B, C, H, W, r, spatial, inv_sigma_depth, sigma_normal, threads);
}

}  // extern "C"
