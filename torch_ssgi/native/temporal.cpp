// CPU kernels of TemporalAccumulation(strategy="native"): the seed's blend and the moving mode, with the
// per-pixel policies of torch_ssgi/temporal.py, torch_ssgi/reprojection.py and torch_ssgi/clamping.py (their
// docstrings state them; these kernels implement the same rules, in the same order of operations).
//
// Both run one output row at a time, each thread a band of the B * H rows (so batches run in parallel
// across images and rows alike), and write each pixel once, with one templated body per pixel group that
// serves a vector of kLanes floats (ssgi::Lanes), its scalar tail and the float64 kernel alike (the same
// operations, so the same bits lane for lane, for any number of threads):
//
// * seed blend: per vector, the finiteness of the current pixel (all channels) and the fill state of the
//   history pixel (channel 0 not NaN), then per channel one select-lerp-select; new history and output
//   streamed out in one sweep (memory bound). The fresh output tensor is advised onto huge pages before the
//   first write (common.h advise_huge_pages): at 3840x2160, 2 threads, 49.7 -> 22.3 ms (its page faults);
//   1920x1080 unchanged (old and new builds interleaved in one process).
// * moving mode: with the clip box, the rows' inputs [v, x v, x^2 v] (v the validity of the current
//   sample, x in YCoCg for C = 3) are prepared once into a ring of 3 rows with replicated border columns.
//   Then one vector loop over the row, from the raw inputs: the current sample's validity, sanitised
//   values and luminance moments (when fused: flag 8), the unit normal and geometry flag; the four
//   bilinear taps of the previous slot (planes: the G = C + M values, length, depth, unit normal) fetched
//   a plane at a time, all four taps together (temporal_lanes.h TapQuad: where the vector's taps span at
//   most 4 rows and 32 columns, as smooth and jittered motion does, row loads and permutes shared by both
//   tap rows, the next vectors' lines prefetched; elsewhere per tap row one gather of 8-byte pairs for
//   both horizontal taps), and tested (on screen, filled, same surface), the accepted ones
//   averaged; the 3x3 clip box in the row-major order of clamping.clip_box and the clip of the radiance
//   (the moments are never clipped); the history-length blend; the output and the new slot streamed out.
//
// Floating-point contraction is off (no fused multiply-add), so every operation rounds as the torch ops
// do, one kernel at a time (the luminance's explicit fma follows torch's vectorised add_(alpha=)). Built by
// torch_ssgi/native/build.py with the host compiler and loaded with ctypes; the C entry points at the end
// take contiguous NCHW arrays (the slots too: (B, G + 5, H, W)).

#if defined(__clang__)
#pragma clang fp contract(off)
#elif defined(__GNUC__)
#pragma GCC optimize("fp-contract=off")
#endif

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <type_traits>
#include <vector>

#include "common.h"
#include "temporal_lanes.h"

namespace {

using ssgi::abs_of;
using ssgi::gather;
using ssgi::Lanes;
using ssgi::mask_not;
using ssgi::max_of;
using ssgi::min_of;
using ssgi::sqrt_of;
using ssgi::store_stream;
using ssgi::to_int;
using ssgi_temporal::fma_of;
using ssgi_temporal::from_ycocg;
using ssgi_temporal::to_ycocg;
using ssgi_temporal::TapQuad;

// Runs fn(first_row, end_row, band) over `rows` rows (the B * H rows of a batch) in `bands` nearly equal
// bands, one per thread (ssgi::run_bands).
template <typename Fn>
void parallel_rows(int64_t rows, int64_t bands, const Fn& fn) {
    ssgi::run_bands(bands, [&](int64_t t) {
        fn(ssgi::band_start(t, bands, rows), ssgi::band_start(t + 1, bands, rows), t);
    });
}

// torch.lerp's formula (ATen's lerp): exact at both ends and monotonic, for a V (vf, float, double) and a
// weight that is a V or one scalar. Both branches are computed and one selected (branch-free).
template <typename V, typename Wt>
inline V lerp(V a, V b, Wt w) {
    const V diff = b - a;
    const V from_a = a + w * diff, from_b = b - diff * ((Wt{} + 1) - w);
    return abs_of(w) < 0.5f ? from_a : from_b;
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

// Pixels [i, i + n) (n the lanes of V) of row `row` of the B * H rows: the validity of the current sample
// (every channel finite), the fill state of the history pixel (channel 0 not NaN), then per channel one
// select-lerp-select, the new history and the output streamed out (one sweep over the frame).
template <typename V, typename T>
inline void seed_pixels(const Seed<T>& p, int64_t row, int64_t i) {
    using L = Lanes<V>;
    const int64_t b = row / p.H, y = row % p.H, W = p.W, HW = p.H * W;
    const int64_t base = b * p.C * HW + y * W + i;
    V probe = V{};  // 0 where every channel is finite, NaN otherwise (nonfinite_probe's sum)
    for (int64_t c = 0; c < p.C; ++c) probe = probe + L::load(p.cur + base + c * HW) * T(0);
    const auto valid = probe == T(0);
    const V nan = V{} + std::numeric_limits<T>::quiet_NaN();
    const auto filled = p.history ? L::load(p.history + base) == L::load(p.history + base) : valid != valid;
    for (int64_t c = 0; c < p.C; ++c) {
        const int64_t at = base + c * HW;
        const V x = L::load(p.cur + at);
        if (!p.history) {
            store_stream(p.next + at, valid ? x : nan);
            store_stream(p.out + at, valid ? x : V{});
            continue;
        }
        const V h = L::load(p.history + at), cs = valid ? x : V{};
        const V nh = valid ? lerp(filled ? h : cs, cs, p.blend) : h;
        store_stream(p.next + at, nh);
        store_stream(p.out + at, nh == nh ? nh : V{});
    }
}

template <typename T>
void run_seed(const Seed<T>& p, int threads) {
    const int64_t bands = ssgi::band_count(threads, p.B * p.H);
    parallel_rows(p.B * p.H, bands, [&](int64_t r0, int64_t r1, int64_t) {
        for (int64_t row = r0; row < r1; ++row) {
            int64_t i = 0;
            if constexpr (std::is_same_v<T, float>)
                for (; i + ssgi::kLanes <= p.W; i += ssgi::kLanes) seed_pixels<ssgi::vf>(p, row, i);
            for (; i < p.W; ++i) seed_pixels<T>(p, row, i);
        }
        ssgi::stream_fence();
    });
}

// ---- moving mode ------------------------------------------------------------------------------------------

constexpr double kMinAcceptedWeight = 0.01;  // reprojection.MIN_ACCEPTED_WEIGHT
constexpr double kVarianceEps = 1e-12;       // clamping.VARIANCE_EPS
constexpr int64_t kMaxFields = 64;           // G + 1 <= kMaxFields (checked by the entry point)
constexpr double kLuma[3] = {0.2126, 0.7152, 0.0722};  // variance.LUMA_WEIGHTS

template <typename T>
struct Moving {
    const T* prev;    // (B, K, H, W) previous slot, K = G + 5, G = C + M; null on the first frame
    const T* cur;     // (B, C, H, W)
    const T* motion;  // (B, 2, H, W)
    const T* depth;   // (B, 1, H, W)
    const T* normal;  // (B, 3, H, W)
    T* out;           // (B, C, H, W)
    T* slot;          // (B, K, H, W) new slot
    int64_t B, C, M, H, W;  // M: 2 with the luminance moments, else 0
    T blend, depth_threshold, normal_threshold, gamma, max_history;
    bool history_length, clamp, ycocg, window;  // window: the taps' window fetch (TapQuad)
    int64_t G() const { return C + M; }
    int64_t K() const { return C + M + 5; }
};

// The channel counts of a moving-mode call as the pixel bodies read them: compile-time constants for the
// common cases (kC > 0: C = kC; kM >= 0: M = kM), so that their per-field loops unroll into registers,
// else Moving's run-time values. The same operations either way (the same bits).
template <int kC, int kM>
struct Dims {
    template <typename T>
    static int64_t C(const Moving<T>& p) { return kC > 0 ? kC : p.C; }
    template <typename T>
    static int64_t M(const Moving<T>& p) { return kM >= 0 ? kM : p.M; }
    template <typename T>
    static int64_t G(const Moving<T>& p) { return C(p) + M(p); }
};
using AnyDims = Dims<0, -1>;

// One thread's clip-box ring: 3 rows of F = 1 + 2C fields of W + 2 columns (the validity, x v, x^2 v).
template <typename T>
struct MovingSpace {
    int64_t F, Wp;
    std::vector<T> ring;
    int64_t ring_row[3] = {-1, -1, -1};  // which image row each ring slot holds
    const T* box[3] = {};                // the ring slots of the current row's clip box: rows y - 1, y, y + 1
    MovingSpace(int64_t C, int64_t W) : F(1 + 2 * C), Wp(W + 2), ring(3 * F * Wp) {}
    T* ring_slot(int64_t k) { return ring.data() + k * F * Wp; }
};

// The current samples of pixels [i, i + n) (x: their first channel in image row y): their validity (the
// mask returned) and their sanitised values into cs[0..G): the C channels, then with the moments their
// luminance moments (l, l^2: variance.luminance_moments), 0 where invalid. A sample is valid when its
// channels (nonfinite_probe's sum of x * 0 is 0) and its moments are finite (the moments of a finite sample
// overflow only for |l| > 1e19).
template <typename D, typename V, typename T>
inline auto current_sample(const Moving<T>& p, const T* x, int64_t i, V* cs) {
    using L = Lanes<V>;
    const int64_t HW = p.H * p.W, C = D::C(p);
    V probe = V{};
    for (int64_t c = 0; c < C; ++c) {
        cs[c] = L::load(x + c * HW + i);
        probe = probe + cs[c] * T(0);
    }
    auto ok = probe == T(0);
    if (D::M(p) != 0) {
        V l;
        if (C == 3) {  // x0 r, then the fused multiply-adds of torch's add_(alpha=) on the vector path
            l = fma_of(cs[2], V{} + T(kLuma[2]), fma_of(cs[1], V{} + T(kLuma[1]), cs[0] * T(kLuma[0])));
        } else {  // the channel mean
            l = cs[0];
            for (int64_t c = 1; c < C; ++c) l = l + cs[c];
            l = l / T(C);
        }
        cs[C] = l;
        cs[C + 1] = l * l;
        ok = ok & (cs[C + 1] - cs[C + 1] == T(0));
    }
    for (int64_t f = 0; f < D::G(p); ++f) cs[f] = ok ? cs[f] : V{};
    return ok;
}

// Pixels [i, i + n) (n the lanes of V) of the clip-box fields of one row: the validity v (1 / 0), then
// x v (C), then x x v (C), x in the clipping space; dst points at the fields' first image column.
template <typename D, typename V, typename T>
inline void clip_fields(const Moving<T>& p, T* dst, int64_t Wp, const T* x, int64_t i) {
    using L = Lanes<V>;
    const int64_t C = D::C(p);
    V cs[kMaxFields];
    const auto good = current_sample<D>(p, x, i, cs);
    const V v = good ? V{} + T(1) : V{};
    L::store(dst + i, v);
    V xv[kMaxFields];
    if (p.ycocg) {
        to_ycocg(cs[0], cs[1], cs[2], xv[0], xv[1], xv[2]);
        for (int c = 0; c < 3; ++c) xv[c] = xv[c] * v;
    } else {
        for (int64_t c = 0; c < C; ++c) xv[c] = cs[c] * v;
    }
    for (int64_t c = 0; c < C; ++c) {
        L::store(dst + (1 + c) * Wp + i, xv[c]);
        // x * (x v): with v = 0 it is x * 0 = 0 (x finite), the same as torch's.
        L::store(dst + (1 + C + c) * Wp + i, (good ? xv[c] : V{}) * xv[c]);
    }
}

// Row y of image b into ring slot k (one replicated column on each side of every field).
template <typename D, typename T>
void prepare_clip_row(const Moving<T>& p, MovingSpace<T>& s, int64_t b, int64_t y, int64_t k) {
    const int64_t W = p.W, Wp = s.Wp;
    T* dst = s.ring_slot(k);
    const T* x = p.cur + b * p.C * p.H * W + y * W;
    int64_t i = 0;
    if constexpr (std::is_same_v<T, float>)
        for (; i + ssgi::kLanes <= W; i += ssgi::kLanes) clip_fields<D, ssgi::vf>(p, dst + 1, Wp, x, i);
    for (; i < W; ++i) clip_fields<D, T>(p, dst + 1, Wp, x, i);
    for (int64_t f = 0; f < s.F; ++f) ssgi::replicate_edges(dst + f * Wp, 1, W + 1, Wp);
}

// Row-major 3x3 sum at columns [i, i + n) of one ring field (its three rows r0, r1, r2), then / 9, as
// clamping.clip_box sums.
template <typename V, typename T>
inline V mean9(const T* r0, const T* r1, const T* r2, int64_t i) {
    using L = Lanes<V>;
    V t = L::load(r0 + i);
    t = t + L::load(r0 + i + 1);
    t = t + L::load(r0 + i + 2);
    t = t + L::load(r1 + i);
    t = t + L::load(r1 + i + 1);
    t = t + L::load(r1 + i + 2);
    t = t + L::load(r2 + i);
    t = t + L::load(r2 + i + 1);
    t = t + L::load(r2 + i + 2);
    return t / T(9);
}

// The ring rows y - 1, y, y + 1 of image row y (clamped to the image), prepared where the ring lacks them.
template <typename D, typename T>
void clip_rows(const Moving<T>& p, MovingSpace<T>& s, int64_t b, int64_t y) {
    const int64_t rows[3] = {std::max<int64_t>(0, y - 1), y, std::min<int64_t>(p.H - 1, y + 1)};
    for (int k = 0; k < 3; ++k) {
        const int64_t slot = ssgi::ring_slot(rows[k], 3);
        if (s.ring_row[slot] != rows[k]) {
            prepare_clip_row<D>(p, s, b, rows[k], slot);
            s.ring_row[slot] = rows[k];
        }
        s.box[k] = s.ring_slot(slot);
    }
}

// The start values st[0..C) clipped into the clip box of pixels [i, i + n) (clamping.clip_box and
// clip_history): mean -+ gamma std of the valid 3x3 neighbourhood, widened to the pixel's own sample.
template <typename D, typename V, typename T>
inline void clip_start(const Moving<T>& p, const MovingSpace<T>& s, int64_t i, V* st) {
    const int64_t C = D::C(p), Wp = s.Wp;
    const T *r0 = s.box[0], *r1 = s.box[1], *r2 = s.box[2];
    const V safe = max_of(mean9<V>(r0, r1, r2, i), V{} + T(1e-6));
    const auto own_ok = Lanes<V>::load(r1 + 1 + i) != T(0);
    V x[kMaxFields];
    if (p.ycocg) {
        to_ycocg(st[0], st[1], st[2], x[0], x[1], x[2]);
    } else {
        for (int64_t c = 0; c < C; ++c) x[c] = st[c];
    }
    for (int64_t c = 0; c < C; ++c) {
        const int64_t f1 = (1 + c) * Wp, f2 = (1 + C + c) * Wp;
        const V mean = mean9<V>(r0 + f1, r1 + f1, r2 + f1, i) / safe;
        const V second = mean9<V>(r0 + f2, r1 + f2, r2 + f2, i) / safe;
        const V std_ = sqrt_of(max_of(second - mean * mean, V{}) + T(kVarianceEps));
        const V low = mean - p.gamma * std_, high = mean + p.gamma * std_;
        const V own = own_ok ? Lanes<V>::load(r1 + f1 + 1 + i) : mean;
        x[c] = min_of(max_of(x[c], min_of(low, own)), max_of(high, own));
    }
    if (p.ycocg) {
        from_ycocg(x[0], x[1], x[2], st[0], st[1], st[2]);
    } else {
        for (int64_t c = 0; c < C; ++c) st[c] = x[c];
    }
}

// Pixels [i, i + n) of image row y, n the lanes of V (a vf, or one float / double): the bilinear
// reprojection with its per-tap tests (reprojection.reproject), clip, history-length blend and the new slot
// (temporal_moving._moving_tile), branch-free, from the raw inputs (the current sample, its moments and
// validity, the unit normal and geometry flag computed here); s: the clip box.
template <typename D, typename V, typename T>
inline void moving_pixels(const Moving<T>& p, const MovingSpace<T>& s, int64_t b, int64_t y, int64_t i) {
    using L = Lanes<V>;
    const int64_t H = p.H, W = p.W, HW = H * W, C = D::C(p), G = D::G(p), K = G + 5;
    const int64_t at = y * W + i;
    const V nan = V{} + std::numeric_limits<T>::quiet_NaN();
    const V mx = L::load(p.motion + b * 2 * HW + at), my = L::load(p.motion + b * 2 * HW + HW + at);
    const auto m_ok = mx * T(0) + my * T(0) == T(0);
    const V d = L::load(p.depth + b * HW + at);
    // Unit normal and geometry (reprojection.unit_normals, geometry_mask; ssgi::prepare_guides's
    // sanitising): n / max(|n|, 1e-6) (a non-finite normal: 0), geometry where the depth and normal are
    // finite and |unit normal|^2 > 1/4.
    const T* nrm = p.normal + b * 3 * HW + at;
    const V na = L::load(nrm), nb = L::load(nrm + HW), nc = L::load(nrm + 2 * HW);
    const auto n_ok = ((na - na) + (nb - nb)) + (nc - nc) == T(0);
    const V a0 = n_ok ? na : V{}, a1 = n_ok ? nb : V{}, a2 = n_ok ? nc : V{};
    const V nlen2 = (a0 * a0 + a1 * a1) + a2 * a2;
    const V inv = T(1) / sqrt_of(max_of(nlen2, V{} + T(1e-12)));
    const V u0 = a0 * inv, u1 = a1 * inv, u2 = a2 * inv;
    const auto g = n_ok & (d - d == T(0)) & ((u0 * u0 + u1 * u1) + u2 * u2 > T(0.25));
    V hist[kMaxFields];
    V len = V{};
    if (!p.prev) {
        for (int64_t f = 0; f < G; ++f) hist[f] = nan;
    } else {
        const T* prev = p.prev + b * K * HW;
        const T xmax = T(W - 1), ymax = T(H - 1);
        // Beyond one pixel off the image every tap is off screen (weight 0 whatever its value): clamping
        // there keeps the coordinates in int32 range.
        V u = L::iota(T(i)) + (m_ok ? mx : V{}), v = T(y) + (m_ok ? my : V{});
        u = min_of(max_of(u, V{} + T(-2)), V{} + T(W + 1));
        v = min_of(max_of(v, V{} + T(-2)), V{} + T(H + 1));
        const V x0 = ssgi::floor_of(u), y0 = ssgi::floor_of(v);
        const V fx = u - x0, fy = v - y0;
        const V tol = p.depth_threshold * abs_of(d);
        const auto no_g = mask_not(g);
        V a[kMaxFields];
        V wsum = V{};
        // The four taps (oy, ox), both tap rows read together (a window row serves both).
        V cy[2];
        std::remove_const_t<decltype(m_ok)> row_in[2];
        for (int oy = 0; oy < 2; ++oy) {
            const V ty = y0 + T(oy);
            row_in[oy] = (ty >= T(0)) & (ty <= ymax) & m_ok;
            cy[oy] = min_of(max_of(ty, V{}), V{} + ymax);
        }
        const TapQuad<V> taps(cy[0], cy[1], x0, xmax, static_cast<int32_t>(W), p.window);
        V plen[2][2], w[2][2];
        {
            V pd[2][2], n0[2][2], n1[2][2], n2[2][2];
            taps.fetch(prev + G * HW, plen);
            taps.fetch(prev + (G + 1) * HW, pd);
            taps.fetch(prev + (G + 2) * HW, n0);
            taps.fetch(prev + (G + 3) * HW, n1);
            taps.fetch(prev + (G + 4) * HW, n2);
            for (int oy = 0; oy < 2; ++oy) {
                for (int ox = 0; ox < 2; ++ox) {
                    const V tx = x0 + T(ox);
                    const auto inside = (tx >= T(0)) & (tx <= xmax) & row_in[oy];
                    const auto filled = plen[oy][ox] > T(0), pg = pd[oy][ox] == pd[oy][ox];
                    const auto depth_ok = abs_of(pd[oy][ox] - d) <= tol;
                    const V dot = (n0[oy][ox] * u0 + n1[oy][ox] * u1) + n2[oy][ox] * u2;
                    const auto same =
                        (g & pg & depth_ok & (dot >= p.normal_threshold)) | (no_g & mask_not(pg));
                    const V wt = (ox ? fx : T(1) - fx) * (oy ? fy : T(1) - fy);
                    w[oy][ox] = inside & filled & same ? wt : V{};
                }
            }
        }
        // The taps in the order (0, 0), (1, 0), (0, 1), (1, 1).
        for (int64_t f = 0; f < G; ++f) {
            V q[2][2];
            taps.fetch(prev + f * HW, q);
            a[f] = ((w[0][0] * q[0][0] + w[0][1] * q[0][1]) + w[1][0] * q[1][0]) + w[1][1] * q[1][1];
        }
        len = ((w[0][0] * plen[0][0] + w[0][1] * plen[0][1]) + w[1][0] * plen[1][0]) + w[1][1] * plen[1][1];
        wsum = ((w[0][0] + w[0][1]) + w[1][0]) + w[1][1];
        const auto kept = wsum >= T(kMinAcceptedWeight);
        const V den = kept ? wsum : V{} + T(1);
        for (int64_t f = 0; f < G; ++f) hist[f] = kept ? a[f] / den : nan;
        len = kept ? len / den : V{};
    }
    // Clip and blend (temporal_moving._moving_tile): the history seeds from the current sample where it is
    // empty; the radiance (not the moments) is clipped; a rejected sample holds the reprojected history.
    V cs[kMaxFields], st[kMaxFields];
    const auto ok = current_sample<D>(p, p.cur + b * C * HW + y * W, i, cs);
    const auto has = hist[0] == hist[0];
    const V alpha = p.history_length ? max_of(T(1) / (len + T(1)), V{} + p.blend) : V{} + p.blend;
    for (int64_t f = 0; f < G; ++f) st[f] = has ? hist[f] : cs[f];
    if (p.clamp) clip_start<D>(p, s, i, st);
    T* out = p.out + b * C * HW + at;
    T* slot = p.slot + b * K * HW + at;
    for (int64_t f = 0; f < G; ++f) {
        const V nr = ok ? lerp(st[f], cs[f], alpha) : hist[f];
        const V o = nr == nr ? nr : V{};
        if (f < C) store_stream(out + f * HW, o);
        store_stream(slot + f * HW, o);
    }
    store_stream(slot + G * HW, ok ? min_of(len + T(1), V{} + p.max_history) : len);
    store_stream(slot + (G + 1) * HW, g ? d : nan);
    store_stream(slot + (G + 2) * HW, u0);
    store_stream(slot + (G + 3) * HW, u1);
    store_stream(slot + (G + 4) * HW, u2);
}

template <typename D, typename T>
void moving_row(const Moving<T>& p, MovingSpace<T>& s, int64_t row) {
    const int64_t b = row / p.H, y = row % p.H, W = p.W;
    if (p.clamp) clip_rows<D>(p, s, b, y);
    int64_t i = 0;
    if constexpr (std::is_same_v<T, float>)
        for (; i + ssgi::kLanes <= W; i += ssgi::kLanes) moving_pixels<D, ssgi::vf>(p, s, b, y, i);
    for (; i < W; ++i) moving_pixels<D, T>(p, s, b, y, i);
}

// One row through the pixel bodies for its channel counts (RGB with or without the moments: constants).
template <typename T>
void moving_row(const Moving<T>& p, MovingSpace<T>& s, int64_t row) {
    if (p.C == 3 && p.M == 0) return moving_row<Dims<3, 0>>(p, s, row);
    if (p.C == 3 && p.M == 2) return moving_row<Dims<3, 2>>(p, s, row);
    moving_row<AnyDims>(p, s, row);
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
        ssgi::stream_fence();
    });
}

template <typename T>
int seed_entry(const T* history, const T* cur, T* out, T* next, int64_t B, int64_t C, int64_t H, int64_t W,
               T blend, int threads) {
    if (B < 1 || C < 1 || H < 1 || W < 1 || threads < 1) return 1;
    ssgi::advise_huge_pages(out, static_cast<size_t>(B * C * H * W) * sizeof(T));  // a fresh tensor
    return ssgi::guarded([&] { run_seed(Seed<T>{history, cur, out, next, B, C, H, W, blend}, threads); });
}

template <typename T>
int moving_entry(const T* prev, const T* cur, const T* motion, const T* depth, const T* normal, T* out, T* slot,
                 int64_t B, int64_t C, int64_t H, int64_t W, const T* params, int flags, int threads) {
    const int64_t M = (flags & 8) != 0 ? 2 : 0;
    if (B < 1 || C < 1 || C + M > kMaxFields || H < 1 || W < 1 || threads < 1) return 1;
    if (H * W * (C + M + 5) > std::numeric_limits<int32_t>::max()) return 1;  // int32 tap indices
    const Moving<T> p{prev,      cur,       motion,           depth,           normal,
                      out,       slot,      B,                C,               M,
                      H,         W,         params[0],        params[1],       params[2],
                      params[3], params[4], (flags & 1) != 0, (flags & 2) != 0, (flags & 4) != 0 && C == 3,
                      (flags & 16) == 0};
    ssgi::advise_huge_pages(out, static_cast<size_t>(B * C * H * W) * sizeof(T));  // a fresh tensor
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
// clamp_gamma, max_history. flags: 1 history length, 2 clamp, 4 YCoCg clip space, 8 the luminance moments
// (the slots then hold C + 2 values per pixel, the moments after the radiance), 16 the taps by gathers only
// (no window fetch: the same bits, for tests).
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
