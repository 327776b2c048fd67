// CPU kernels of TemporalAccumulation(strategy="native"): the seed's blend and the moving mode, with the
// per-pixel policies of torch_ssgi/temporal.py, torch_ssgi/reprojection.py and torch_ssgi/clamping.py (their
// docstrings state them; these kernels implement the same rules, in the same order of operations).
//
// Both run one output row at a time, each thread a band of the B * H rows (so batches run in parallel
// across images and rows alike), and write each pixel once:
//
// * seed blend: per row, the finiteness of the current pixel (all channels) and the fill state of the
//   history pixel (channel 0 not NaN), then per channel one select-lerp-select; new history and output in
//   one pass over the inputs (memory bound).
// * moving mode: per row, (1) the current row's clip-box inputs [v, x v, x^2 v] (x in YCoCg for C = 3) are
//   prepared once into a ring of 3 rows with replicated border columns (each row prepared once per band);
//   (2) the 3x3 sums in the row-major order of clamping.clip_box; (3) the bilinear reprojection: per
//   pixel the four taps of the previous slot (pixel-major, C + 5 floats per pixel: radiance, length,
//   depth, unit normal) are tested (on screen, filled, same surface) and the accepted ones averaged;
//   (4) clip, history-length blend and the new slot row. Steps 1, 2 and 4 are loops over the row that the
//   compiler vectorises; step 3 gathers.
//
// Floating-point contraction is off (no fused multiply-add), so every operation rounds as the torch ops
// do, one kernel at a time. Built by torch_ssgi/native/build.py with the host compiler and loaded with
// ctypes; the C entry points at the end take contiguous NCHW arrays (the slots: NHWC).

#if defined(__clang__)
#pragma clang fp contract(off)
#elif defined(__GNUC__)
#pragma GCC optimize("fp-contract=off")
#endif

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <vector>

#include "common.h"

namespace {

using ssgi::is_finite;
using ssgi::nonfinite_probe;

// Runs fn(first_row, end_row, band) over `rows` rows (the B * H rows of a batch) in `bands` nearly equal
// bands, one per thread (ssgi::run_bands).
template <typename Fn>
void parallel_rows(int64_t rows, int64_t bands, const Fn& fn) {
    ssgi::run_bands(bands, [&](int64_t t) {
        fn(ssgi::band_start(t, bands, rows), ssgi::band_start(t + 1, bands, rows), t);
    });
}

// torch.lerp's formula (ATen's lerp): exact at both ends and monotonic. Both branches are computed and one
// selected, so that loops calling it vectorise.
template <typename T>
inline T lerp(T a, T b, T w) {
    const T diff = b - a;
    const T from_a = a + w * diff, from_b = b - diff * (T(1) - w);
    return std::abs(w) < T(0.5) ? from_a : from_b;
}

// ---- seed blend -------------------------------------------------------------------------------------------

template <typename T>
struct Seed {
    const T* history;  // (B, C, H, W), NaN = empty; null on the first frame
    const T* cur;      // (B, C, H, W)
    T* out;            // (B, C, H, W)
    T* next;           // (B, C, H, W): the new history
    int64_t B, C, H, W;
    T blend;
};

template <typename T>
void seed_row(const Seed<T>& p, int64_t row, T* __restrict ok, T* __restrict filled) {
    const int64_t b = row / p.H, y = row % p.H, W = p.W, HW = p.H * W;
    const int64_t base = b * p.C * HW + y * W;
    nonfinite_probe(ok, p.cur + base, p.C, HW, W);  // 0 where every channel is finite, NaN otherwise
    if (p.history) {
        const T* __restrict h0 = p.history + base;
        for (int64_t i = 0; i < W; ++i) filled[i] = h0[i] == h0[i] ? T(1) : T(0);
    }
    const T nan = std::numeric_limits<T>::quiet_NaN();
    for (int64_t c = 0; c < p.C; ++c) {
        const int64_t at = base + c * HW;
        const T* __restrict x = p.cur + at;
        T* __restrict out = p.out + at;
        T* __restrict next = p.next + at;
        if (!p.history) {
            for (int64_t i = 0; i < W; ++i) {
                const bool valid = ok[i] == T(0);
                next[i] = valid ? x[i] : nan;
                out[i] = valid ? x[i] : T(0);
            }
            continue;
        }
        const T* __restrict h = p.history + at;
        const T blend = p.blend;
        for (int64_t i = 0; i < W; ++i) {
            const bool valid = ok[i] == T(0);
            const T cs = valid ? x[i] : T(0);
            const T start = filled[i] != T(0) ? h[i] : cs;
            const T nh = valid ? lerp(start, cs, blend) : h[i];
            next[i] = nh;
            out[i] = nh == nh ? nh : T(0);
        }
    }
}

template <typename T>
void run_seed(const Seed<T>& p, int threads) {
    const int64_t bands = ssgi::band_count(threads, p.B * p.H);
    std::vector<std::vector<T>> scratch(bands, std::vector<T>(2 * p.W));
    parallel_rows(p.B * p.H, bands, [&](int64_t r0, int64_t r1, int64_t t) {
        T* ok = scratch[t].data();
        for (int64_t row = r0; row < r1; ++row) seed_row(p, row, ok, ok + p.W);
    });
}

// ---- moving mode ------------------------------------------------------------------------------------------

constexpr double kMinAcceptedWeight = 0.01;  // reprojection.MIN_ACCEPTED_WEIGHT
constexpr double kNormalEps2 = 1e-12;        // bilateral.NORMAL_EPS ** 2
constexpr double kVarianceEps = 1e-12;       // clamping.VARIANCE_EPS
constexpr int64_t kMaxFields = 64;           // C + 1 <= kMaxFields (checked by the entry point)

template <typename T>
struct Moving {
    const T* prev;    // (B, H, W, K) previous slot, K = C + 5; null on the first frame
    const T* cur;     // (B, C, H, W)
    const T* motion;  // (B, 2, H, W)
    const T* depth;   // (B, 1, H, W)
    const T* normal;  // (B, 3, H, W)
    T* out;           // (B, C, H, W)
    T* slot;          // (B, H, W, K) new slot
    int64_t B, C, H, W;
    T blend, depth_threshold, normal_threshold, gamma, max_history;
    bool history_length, clamp, ycocg;
};

// One thread's rows: the clip-box ring (3 rows of F = 1 + 2C fields of W + 2 columns), the sanitised
// current row (C x W) and its validity (plus W of scratch), the reprojected history (C x W) and length, the
// unit normals and geometry flags, the clip box (lo: 2 C x W, its second half scratch; hi: C x W).
template <typename T>
struct MovingSpace {
    int64_t C, W, F, Wp;
    std::vector<T> ring, cur, ok, hist, len, unit, geom, lo, hi;
    int64_t ring_row[3] = {-1, -1, -1};  // which image row each ring slot holds
    MovingSpace(int64_t C_, int64_t W_)
        : C(C_), W(W_), F(1 + 2 * C_), Wp(W_ + 2), ring(3 * F * Wp), cur(C_ * W_), ok(2 * W_), hist(C_ * W_),
          len(W_), unit(3 * W_), geom(W_), lo(2 * C_ * W_), hi(C_ * W_) {}
    T* ring_slot(int64_t k) { return ring.data() + k * F * Wp; }
};

// RGB <-> YCoCg as clamping.rgb_to_ycocg / ycocg_to_rgb compute them.
template <typename T>
inline void to_ycocg(T r, T g, T b, T& y, T& co, T& cg) {
    y = T(0.25) * r + T(0.5) * g + T(0.25) * b;
    co = T(0.5) * (r - b);
    cg = T(-0.25) * r + T(0.5) * g - T(0.25) * b;
}
template <typename T>
inline void from_ycocg(T y, T co, T cg, T& r, T& g, T& b) {
    r = y + co - cg;
    g = y + cg;
    b = y - co - cg;
}

// The clip-box fields of image row y of image b into ring slot k: v, then x v (C), then x x v (C), x in
// the clipping space, one replicated column on each side.
template <typename T>
void prepare_clip_row(const Moving<T>& p, MovingSpace<T>& s, int64_t b, int64_t y, int64_t k) {
    const int64_t W = p.W, HW = p.H * W, C = p.C, Wp = s.Wp;
    T* dst = s.ring_slot(k);
    const T* x = p.cur + b * C * HW + y * W;
    T* v = dst;
    nonfinite_probe(v + 1, x, C, HW, W);
    for (int64_t i = 0; i < W; ++i) v[i + 1] = v[i + 1] == T(0) ? T(1) : T(0);
    auto field = [&](int64_t f) { return dst + f * Wp + 1; };
    if (p.ycocg) {
        T *y0 = field(1), *y1 = field(2), *y2 = field(3);
        for (int64_t i = 0; i < W; ++i) {
            const bool good = v[i + 1] != T(0);
            const T r = good ? x[i] : T(0), g = good ? x[HW + i] : T(0), bl = good ? x[2 * HW + i] : T(0);
            T a, bb, cc;
            to_ycocg(r, g, bl, a, bb, cc);
            y0[i] = a * v[i + 1];
            y1[i] = bb * v[i + 1];
            y2[i] = cc * v[i + 1];
        }
    } else {
        for (int64_t c = 0; c < C; ++c) {
            T* xv = field(1 + c);
            const T* xc = x + c * HW;
            for (int64_t i = 0; i < W; ++i) xv[i] = (v[i + 1] != T(0) ? xc[i] : T(0)) * v[i + 1];
        }
    }
    for (int64_t c = 0; c < C; ++c) {
        const T* xv = field(1 + c);
        T* x2v = field(1 + C + c);
        // x * (x v): with v = 0 it is x * 0 = 0 (x finite), the same as torch's.
        for (int64_t i = 0; i < W; ++i) x2v[i] = (v[i + 1] != T(0) ? xv[i] : T(0)) * xv[i];
    }
    for (int64_t f = 0; f < s.F; ++f) ssgi::replicate_edges(dst + f * Wp, 1, W + 1, Wp);
}

// The clip box [lo, hi] (C x W, clipping space) of image row y, its rows y - 1, y, y + 1 in the ring.
template <typename T>
void clip_box_row(const Moving<T>& p, MovingSpace<T>& s, int64_t b, int64_t y) {
    const int64_t H = p.H, W = p.W, C = p.C, Wp = s.Wp;
    const int64_t rows[3] = {std::max<int64_t>(0, y - 1), y, std::min<int64_t>(H - 1, y + 1)};
    const T* src[3];
    for (int k = 0; k < 3; ++k) {
        const int64_t slot = ssgi::ring_slot(rows[k], 3);
        if (s.ring_row[slot] != rows[k]) {
            prepare_clip_row(p, s, b, rows[k], slot);
            s.ring_row[slot] = rows[k];
        }
        src[k] = s.ring_slot(slot);
    }
    const T ninth = T(9), g = p.gamma;
    const T* vr[3] = {src[0], src[1], src[2]};
    T* own_v = s.ok.data();  // the centre's v (0/1)
    for (int64_t i = 0; i < W; ++i) own_v[i] = src[1][i + 1];
    // Row-major 3x3 sum of one field, then / 9, as clip_box does.
    auto sum9 = [&](int64_t f, int64_t i) {
        const int64_t o = f * Wp + i;
        T t = vr[0][o];
        t = t + vr[0][o + 1];
        t = t + vr[0][o + 2];
        t = t + vr[1][o];
        t = t + vr[1][o + 1];
        t = t + vr[1][o + 2];
        t = t + vr[2][o];
        t = t + vr[2][o + 1];
        t = t + vr[2][o + 2];
        return t / ninth;
    };
    std::vector<T>& safe = s.len;  // scratch: overwritten by the reprojection afterwards
    for (int64_t i = 0; i < W; ++i) safe[i] = std::max(sum9(0, i), T(1e-6));
    for (int64_t c = 0; c < C; ++c) {
        T* lo = s.lo.data() + c * W;
        T* hi = s.hi.data() + c * W;
        const T* xv = src[1] + (1 + c) * Wp + 1;
        for (int64_t i = 0; i < W; ++i) {
            const T mean = sum9(1 + c, i) / safe[i];
            const T second = sum9(1 + C + c, i) / safe[i];
            const T std_ = std::sqrt(std::max(second - mean * mean, T(0)) + T(kVarianceEps));
            const T low = mean - g * std_, high = mean + g * std_;
            const T own = own_v[i] != T(0) ? xv[i] : mean;
            lo[i] = std::min(low, own);
            hi[i] = std::max(high, own);
        }
    }
}

// The reprojected history (C x W, NaN where disoccluded) and length of image row y (reprojection.reproject).
template <typename T>
void reproject_row(const Moving<T>& p, MovingSpace<T>& s, int64_t b, int64_t y, const T* d) {
    const int64_t H = p.H, W = p.W, HW = H * W, C = p.C, K = C + 5;
    const T nan = std::numeric_limits<T>::quiet_NaN();
    const T* mx = p.motion + b * 2 * HW + y * W;
    const T* my = mx + HW;
    const T* prev = p.prev + b * HW * K;
    const T *u0 = s.unit.data(), *u1 = u0 + W, *u2 = u1 + W, *geom = s.geom.data();
    T* hist = s.hist.data();
    T* len = s.len.data();
    const T xmax = T(W - 1), ymax = T(H - 1);
    T a[kMaxFields];
    for (int64_t i = 0; i < W; ++i) {
        const bool m_ok = mx[i] * T(0) + my[i] * T(0) == T(0);
        const T u = T(i) + (m_ok ? mx[i] : T(0)), v = T(y) + (m_ok ? my[i] : T(0));
        const T x0 = std::floor(u), y0 = std::floor(v);
        const T fx = u - x0, fy = v - y0;
        const bool g = geom[i] != T(0);
        const T di = d[i], tol = p.depth_threshold * std::abs(di);
        T wsum = T(0);
        for (int tap = 0; tap < 4; ++tap) {
            const int ox = tap & 1, oy = tap >> 1;
            const T tx = x0 + T(ox), ty = y0 + T(oy);
            T w = (ox ? fx : T(1) - fx) * (oy ? fy : T(1) - fy);
            const bool inside = tx >= T(0) && tx <= xmax && ty >= T(0) && ty <= ymax && m_ok;
            const T cx = std::min(std::max(tx, T(0)), xmax), cy = std::min(std::max(ty, T(0)), ymax);
            const T* q = prev + (static_cast<int64_t>(cy) * W + static_cast<int64_t>(cx)) * K;
            const T pd = q[C + 1];
            const bool filled = q[C] > T(0), pg = pd == pd;
            const bool depth_ok = std::abs(pd - di) <= tol;
            const T dot = (q[C + 2] * u0[i] + q[C + 3] * u1[i]) + q[C + 4] * u2[i];
            const bool same = (g & pg & depth_ok & (dot >= p.normal_threshold)) | (!g & !pg);
            w = (inside & filled & same) ? w : T(0);
            if (tap == 0) {
                for (int64_t c = 0; c <= C; ++c) a[c] = w * q[c];
                wsum = w;
            } else {
                for (int64_t c = 0; c <= C; ++c) a[c] = a[c] + w * q[c];
                wsum = wsum + w;
            }
        }
        const bool kept = wsum >= T(kMinAcceptedWeight);
        const T den = kept ? wsum : T(1);
        for (int64_t c = 0; c < C; ++c) hist[c * W + i] = kept ? a[c] / den : nan;
        len[i] = kept ? a[C] / den : T(0);
    }
}

template <typename T>
void moving_row(const Moving<T>& p, MovingSpace<T>& s, int64_t row) {
    const int64_t b = row / p.H, y = row % p.H, H = p.H, W = p.W, HW = H * W, C = p.C, K = C + 5;
    const T nan = std::numeric_limits<T>::quiet_NaN();
    if (p.clamp) clip_box_row(p, s, b, y);
    // Sanitised current row and its validity.
    const T* x = p.cur + b * C * HW + y * W;
    T* ok = s.ok.data();
    nonfinite_probe(ok, x, C, HW, W);
    for (int64_t i = 0; i < W; ++i) ok[i] = ok[i] == T(0) ? T(1) : T(0);
    for (int64_t c = 0; c < C; ++c)
        for (int64_t i = 0; i < W; ++i) s.cur[c * W + i] = ok[i] != T(0) ? x[c * HW + i] : T(0);
    // Unit normals and geometry (reprojection.unit_normals, geometry_mask): the shared sanitising (its
    // depth output, sanitised, is scratch: the tests read the raw depth), then |unit normal|^2 > 1/4.
    const T* d = p.depth + b * HW + y * W;
    const T* n = p.normal + b * 3 * HW + y * W;
    T *u0 = s.unit.data(), *u1 = u0 + W, *u2 = u1 + W, *geom = s.geom.data();
    ssgi::prepare_guides(s.len.data(), u0, u1, u2, geom, d, n, n + HW, n + 2 * HW, T(1), W);
    for (int64_t i = 0; i < W; ++i) {
        const T len2 = (u0[i] * u0[i] + u1[i] * u1[i]) + u2[i] * u2[i];
        geom[i] = geom[i] != T(0) && len2 > T(0.25) ? T(1) : T(0);
    }
    // Reprojection (reprojection.reproject): four tested bilinear taps of the previous slot, branch-free
    // (a rejected tap adds 0 times its finite values, as the torch ops do).
    T* hist = s.hist.data();
    T* len = s.len.data();
    if (!p.prev) {
        for (int64_t i = 0; i < C * W; ++i) hist[i] = nan;
        for (int64_t i = 0; i < W; ++i) len[i] = T(0);
    } else {
        reproject_row(p, s, b, y, d);
    }
    // Clip, blend, new slot (temporal._moving_tile): per channel over the row, then the slot's pixels.
    T* out = p.out + b * C * HW + y * W;
    T* __restrict alpha = s.ok.data() + W;  // the scratch past ok (see MovingSpace)
    const T blend = p.blend;
    for (int64_t i = 0; i < W; ++i) alpha[i] = p.history_length ? std::max(T(1) / (len[i] + T(1)), blend) : blend;
    T* __restrict st = s.lo.data() + C * W;  // the start value of the blend, per channel (scratch)
    for (int64_t c = 0; c < C; ++c)
        for (int64_t i = 0; i < W; ++i) {
            const T h = hist[c * W + i];
            st[c * W + i] = hist[i] == hist[i] ? h : s.cur[c * W + i];
        }
    if (p.clamp && p.ycocg) {
        T *r = st, *g = st + W, *bl = st + 2 * W;
        const T *lo = s.lo.data(), *hi = s.hi.data();
        for (int64_t i = 0; i < W; ++i) {
            T ya, co, cg;
            to_ycocg(r[i], g[i], bl[i], ya, co, cg);
            ya = std::min(std::max(ya, lo[i]), hi[i]);
            co = std::min(std::max(co, lo[W + i]), hi[W + i]);
            cg = std::min(std::max(cg, lo[2 * W + i]), hi[2 * W + i]);
            from_ycocg(ya, co, cg, r[i], g[i], bl[i]);
        }
    } else if (p.clamp) {
        for (int64_t i = 0; i < C * W; ++i) st[i] = std::min(std::max(st[i], s.lo[i]), s.hi[i]);
    }
    for (int64_t c = 0; c < C; ++c) {
        const T* __restrict sc = st + c * W;
        const T* __restrict cs = s.cur.data() + c * W;
        const T* __restrict h = hist + c * W;
        T* __restrict o = out + c * HW;
        for (int64_t i = 0; i < W; ++i) {
            const T nr = ok[i] != T(0) ? lerp(sc[i], cs[i], alpha[i]) : h[i];
            o[i] = nr == nr ? nr : T(0);
        }
    }
    T* slot = p.slot + (b * HW + y * W) * K;
    for (int64_t i = 0; i < W; ++i) {
        T* px = slot + i * K;
        for (int64_t c = 0; c < C; ++c) px[c] = out[c * HW + i];
        px[C] = ok[i] != T(0) ? std::min(len[i] + T(1), p.max_history) : len[i];
        px[C + 1] = geom[i] != T(0) ? d[i] : nan;
        px[C + 2] = u0[i];
        px[C + 3] = u1[i];
        px[C + 4] = u2[i];
    }
}

template <typename T>
void run_moving(const Moving<T>& p, int threads) {
    const int64_t bands = ssgi::band_count(threads, p.B * p.H);
    std::vector<MovingSpace<T>> spaces;
    spaces.reserve(bands);
    for (int64_t t = 0; t < bands; ++t) spaces.emplace_back(p.C, p.W);
    parallel_rows(p.B * p.H, bands, [&](int64_t r0, int64_t r1, int64_t t) {
        MovingSpace<T>& s = spaces[t];
        for (int64_t row = r0; row < r1; ++row) {
            if (row % p.H == 0) s.ring_row[0] = s.ring_row[1] = s.ring_row[2] = -1;  // a new image
            moving_row(p, s, row);
        }
    });
}

template <typename T>
int seed_entry(const T* history, const T* cur, T* out, T* next, int64_t B, int64_t C, int64_t H, int64_t W,
               T blend, int threads) {
    if (B < 1 || C < 1 || H < 1 || W < 1 || threads < 1) return 1;
    return ssgi::guarded([&] { run_seed(Seed<T>{history, cur, out, next, B, C, H, W, blend}, threads); });
}

template <typename T>
int moving_entry(const T* prev, const T* cur, const T* motion, const T* depth, const T* normal, T* out, T* slot,
                 int64_t B, int64_t C, int64_t H, int64_t W, const T* params, int flags, int threads) {
    if (B < 1 || C < 1 || C + 1 > kMaxFields || H < 1 || W < 1 || threads < 1) return 1;
    const Moving<T> p{prev,      cur,       motion,    depth,     normal,    out,          slot,
                      B,         C,         H,         W,         params[0], params[1],    params[2],
                      params[3], params[4], (flags & 1) != 0, (flags & 2) != 0, (flags & 4) != 0 && C == 3};
    return ssgi::guarded([&] { run_moving(p, threads); });
}

}  // namespace

extern "C" {

// Return codes: 0 success, 1 invalid sizes, 2 memory or threads could not be had.
// Seed blend: history may be null (the first frame).
int ssgi_temporal_seed_f32(const float* history, const float* cur, float* out, float* next, int64_t B, int64_t C,
                           int64_t H, int64_t W, float blend, int threads) {
    return seed_entry(history, cur, out, next, B, C, H, W, blend, threads);
}
int ssgi_temporal_seed_f64(const double* history, const double* cur, double* out, double* next, int64_t B,
                           int64_t C, int64_t H, int64_t W, double blend, int threads) {
    return seed_entry(history, cur, out, next, B, C, H, W, blend, threads);
}

// Moving mode: prev may be null (the first frame). params: blend, depth_threshold, normal_threshold,
// clamp_gamma, max_history. flags: 1 history length, 2 clamp, 4 YCoCg clip space.
int ssgi_temporal_moving_f32(const float* prev, const float* cur, const float* motion, const float* depth,
                             const float* normal, float* out, float* slot, int64_t B, int64_t C, int64_t H,
                             int64_t W, const float* params, int flags, int threads) {
    return moving_entry(prev, cur, motion, depth, normal, out, slot, B, C, H, W, params, flags, threads);
}
int ssgi_temporal_moving_f64(const double* prev, const double* cur, const double* motion, const double* depth,
                             const double* normal, double* out, double* slot, int64_t B, int64_t C, int64_t H,
                             int64_t W, const double* params, int flags, int threads) {
    return moving_entry(prev, cur, motion, depth, normal, out, slot, B, C, H, W, params, flags, threads);
}

}  // extern "C"
