// CPU kernel of torch_ssgi.bilateral_blur(strategy="native"): the seed's formula with the hard-case policy of
// torch_ssgi/bilateral.py (see its module docstring), streamed one output row at a time.
//
// Each thread owns a band of output rows, processed in column strips (so that its buffers stay in its L2
// cache at any width: at most 1024 columns, or the pair path's pair_columns(r)). The k input rows around the current output row are prepared once
// (sanitised, depth divided by sigma_depth, normals normalised, the strip's columns plus an r-column halo,
// clamped by replication at the image border) in a ring of k slots, so every input row is prepared once per
// band and strip. Two paths then sum the window:
//
// * the pair path (float; C = 1, 3 or 4; sigma_normal 0 or a power of two up to 1024; k = 3, 5, 7 or 9; the
//   defaults are C = 3, sigma_normal = 16, k = 5): w(p, p + o) = w(p + o, p), so each forward offset o =
//   (dy, dx) (dy > 0, or dy = 0 and dx > 0) has one pair weight row g_o(u) = w(u, u + o), spatial weight
//   included, computed once and read twice: by output row u (tap +o) and by output row u + dy (tap -o, at
//   column shift -dx). Replicated columns make g_o on the padded grid the exact clamped-coordinate weight.
//   Each forward offset keeps its last r + 1 rows of g_o in a ring. The sums run on blocks of kLanes pixels,
//   one vector register (16 with AVX-512, 8 with AVX, 4 otherwise; GCC/Clang vector extensions), all window
//   offsets per block unrolled at compile time (one loop per radius), the accumulators in registers. Rows
//   keep their fields a compile-time stride apart, so one register addresses every field of a row. With
//   AVX-512 a row holds depth as its split exponent (common.h split_exponent: n, 2^f, 2^-f, computed once per
//   pixel), so a pair's depth term is two multiplies, two vscalefps and a min instead of an exp.
// * the general path (any C, any sigma_normal, any k, double): every tap computes its weight, one loop per sum.
//
// Measured (single thread, time.process_time, 1920x1080 float32 C = 3 k = 5 into a preallocated output, each
// step against its predecessor interleaved in one process on the project's 2-core AVX-512 VM, which drifts
// by ~10% between runs; ms):
//   39.0  the pair path before (runtime offsets and strides, accumulators spilled to the stack)
//   26.3  offsets unrolled per radius, fields a compile-time stride apart: accumulators stay in registers
//   24.9  one fused vector pass prepares a row (was 8 loops over it); depth's split exponent per pixel
//   20.1  the next input row prefetched into L2 a block at a time (rows are a stride apart: the hardware
//         prefetchers do not follow them)
//   18.3  strips as wide as a thread's rows fit in ~1 MB of L2 per radius (k = 5: 2048 columns, one strip at
//         1920; k = 3: 17.9 -> 10.8)
// At 3840x2160 a fresh output tensor's page faults took 134 -> 97 ms with huge pages (common.h
// advise_huge_pages; 86 ms into an output already touched). Not zeroing the work buffers and caching the
// spatial weights took a call's fixed cost (8x8 image, through bilateral_blur) from 104 to 54 us.
// Before -> now, interleaved in one run (single thread, ms): 1920x1080 38.6 -> 18.7, 3840x2160 (fresh output)
// 196.6 -> 93.1, 640x480 5.8 -> 2.9, 256x256 1.7 -> 0.8; at 1920x1080 k = 3 23.3 -> 9.8, k = 7 63.6 -> 37.3,
// k = 9 112.7 -> 79.5.
// Tried and dropped: strips of 256/512 (1.3-2x slower), padding the field stride (4K aliasing: no change),
// prefetching 2 rows ahead or into L1, prefetchw of the output rows (no change or slower), the normal
// term's squarings as a template parameter (2-4% at sigma_normal = 16 for twice the build time), x * (1 / den)
// for x / den (no change), a loop over dy instead of unrolling every offset (k = 9: 83 -> 62 ms, but k = 5
// and 7 slower as written; worth redoing for k = 9 alone). With all
// loads aligned (a wrong-result experiment) the pair loop ran 1.3x faster: it is bound by its ~18 mostly
// cache-line-splitting loads per pair and its ~26 vector operations per pair (llvm-mca: ~185 cycles per
// block of 16 pixels on Ice Lake's ports 0 and 5). Its shares of the time (wrong-result experiments, same
// setup): the normal term ~21%, the depth term ~12%, the taps' fields loaded at shifted columns ~7%; an
// image 128 columns wide (its rows in L1) runs no faster per pixel: it is bound by the core, not by L2.
// Tried and dropped later (same setup, against the kernel as it is, ratio of the medians): two blocks per
// iteration (1.19: spilled registers; 1.00 with a compile-time squaring count), shifted copies of the taps'
// fields so that those loads are aligned (1.58: one more pass and twice the rows), the taps -o of dy = 0
// from this block's registers and the previous block's whole store (valignd, no load across two stores in
// flight: 1.00), the cosines of a row of offsets squared together (one squaring loop per row, not per pair:
// 1.01), the taps -o summed into accumulators of their own (a shorter chain: 1.02, other bits), the squaring
// count as a compile-time constant (0.98-0.99, other bits: the compiler contracts the centre tap otherwise),
// streaming stores of the output (0.975; the output then leaves the caches its reader would find it in).
// exp is the inline polynomial of common.h (no library call) where an exp is left, so that both paths
// vectorise; the vector type, the guides' sanitising, the normal term and the thread bands are common.h's
// too. Built by torch_ssgi/native/build.py with the host compiler (-O3 -march=native) and loaded with ctypes;
// the C entry points at the end take contiguous NCHW arrays.

#include <limits>
#include <memory>
#include <type_traits>
#include <utility>
#include <vector>

#include "common.h"

namespace {

using namespace ssgi;

// ---- inputs and prepared rows ---------------------------------------------------------------------------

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

// Field offsets (in units of the padded width Wp) inside one prepared row: depth / sigma_depth, the unit
// normal, the 0/1 sample gate (finite radiance and geometry), the 0/1 geometry flag, the C sanitised radiance
// channels (non-finite pixels set to 0: the fallback), then the C gated ones (radiance times the gate).
enum Field : int64_t { kDepth = 0, kN0, kN1, kN2, kGate, kGeom, kRadiance };

constexpr int64_t gated(int64_t C) { return kRadiance + C; }
constexpr int64_t row_fields(int64_t C) { return kRadiance + 2 * C; }
// Fields of a pair path row (the same values, and with AVX-512 the split exponent of depth / sigma_depth,
// common.h split_exponent: n, P = 2^f, Q = 2^-f; else depth / sigma_depth in kPN): the guides first, so that
// the weights' code does not depend on C.
enum PairField : int64_t { kPN0 = 0, kPN1, kPN2, kPGate, kPGeom, kPN, kPP, kPQ, kPRadiance };
constexpr int64_t pair_gated(int64_t C) { return kPRadiance + C; }
constexpr int64_t pair_fields(int64_t C) { return kPRadiance + 2 * C; }

// The sample gate and the finiteness flag of one row: on entry ok[i] is 0 where every radiance channel is
// finite (NaN otherwise); on exit 1 there, else 0; gate = ok and geometry.
template <typename T>
void gate_loop(T* __restrict gate, T* __restrict ok, const T* __restrict geom, int64_t W) {
    for (int64_t i = 0; i < W; ++i) {
        const bool x_ok = ok[i] == T(0);
        gate[i] = x_ok && geom[i] > T(0) ? T(1) : T(0);
        ok[i] = x_ok ? T(1) : T(0);
    }
}

// Prepares image row y into `row` (fields `stride` floats apart): padded columns i in [0, Wp) hold image column
// x0 - r + i, clamped into [0, W). The image columns run in vectorisable loops (selects, no branches); the
// clamped ones then repeat the first and last prepared column, which is the same as preparing the clamped
// pixel. `ok`: Wp scratch.
template <typename T>
void prepare_row(const Params<T>& p, int64_t b, int64_t y, int64_t x0, T* __restrict row, int64_t stride, int64_t Wp,
                 T* __restrict ok) {
    const int64_t W = p.W, HW = p.H * W, C = p.C, lo = x0 - p.r;
    const int64_t i0 = std::max<int64_t>(0, -lo), i1 = std::min<int64_t>(Wp, W - lo), n = i1 - i0;
    const T* __restrict dep = p.depth + b * HW + y * W + lo + i0;
    const T* __restrict nor = p.normal + b * 3 * HW + y * W + lo + i0;
    const T* __restrict rad = p.x + b * C * HW + y * W + lo + i0;
    nonfinite_probe(ok, rad, C, HW, n);
    T* gate = row + kGate * stride + i0;
    prepare_guides(row + kDepth * stride + i0, row + kN0 * stride + i0, row + kN1 * stride + i0,
                   row + kN2 * stride + i0, row + kGeom * stride + i0, dep, nor, nor + HW, nor + 2 * HW,
                   p.inv_sigma_depth, n);
    gate_loop(gate, ok, row + kGeom * stride + i0, n);
    for (int64_t ch = 0; ch < C; ++ch) {
        const T* __restrict src = rad + ch * HW;
        T *x0v = row + (kRadiance + ch) * stride + i0, *xg = row + (gated(C) + ch) * stride + i0;
        for (int64_t i = 0; i < n; ++i) {
            const T v = ok[i] > T(0) ? src[i] : T(0);
            x0v[i] = v;
            xg[i] = gate[i] > T(0) ? v : T(0);
        }
    }
    for (int64_t f = 0; f < row_fields(C); ++f) replicate_edges(row + f * stride, i0, i1, Wp);
}

// Rows of image b stream through a ring of k slots: slot u mod k holds row u (clamped into the image), `fields`
// fields `stride` floats apart, its padded columns (from image column x0 - r, Wp of them) from `origin` on.
template <typename T>
struct RowRing {
    const Params<T>& p;
    T* data;
    int64_t b, x0, k, fields, stride, origin, Wp;
    T* scratch;  // Wp values
    T* slot(int64_t u) const { return data + ring_slot(u, k) * fields * stride; }
    void prepare(int64_t u) const {
        prepare_row(p, b, clamp_index(u, p.H), x0, slot(u) + origin, stride, Wp, scratch);
    }
};

// Forward offsets of the pair path, in the order their g rows are stored: (0, 1) ... (0, r), then dy = 1 ... r
// with dx = -r ... r.
inline std::vector<std::pair<int, int>> forward_offsets(int r) {
    std::vector<std::pair<int, int>> offsets;
    for (int dy = 0; dy <= r; ++dy)
        for (int dx = -r; dx <= r; ++dx)
            if (dy > 0 || dx > 0) offsets.emplace_back(dy, dx);
    return offsets;
}

// n floats at a 64-byte aligned address (a vector register's width on AVX-512), not initialised: every value
// the kernel reads is written first, and the pair path's rows are sized for its widest strip (zeroing them took
// most of a small image's time).
template <typename T>
struct Aligned {
    std::unique_ptr<T[]> storage;
    T* data() { return reinterpret_cast<T*>((reinterpret_cast<uintptr_t>(storage.get()) + 63) & ~uintptr_t(63)); }
    void resize(size_t n) { storage.reset(new T[n + 64 / sizeof(T)]); }
};

// Column strips of at most kStripColumns (nearly equal) for the general path, so a thread's prepared rows stay
// in its L2 cache at any width (the pair path's: pair_columns). At 3840x2160 strips of 1024 columns ran 1.15x
// faster than whole rows (2 threads); at 1920 wide no change.
constexpr int64_t kStripColumns = 1024;

// One thread's buffers, allocated before any thread starts (so that the threads never allocate or throw):
// the ring of k prepared rows, the general path's accumulator and scratch rows, the pair path's g rings
// (r + 1 slots of one row per forward offset).
template <typename T>
struct Workspace {
    int64_t Wp;  // the general path's padded width; the pair path's rows are kPairStride apart
    Aligned<T> ring, g;
    std::vector<T> ok, den, num, w, cosv;
    std::vector<T> spatial;  // the pair path's spatial weight per forward offset
    Workspace(const Params<T>& p, bool pairs, int64_t strip);
};

// ---- the general path -----------------------------------------------------------------------------------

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

// Output rows [y0, y1) and columns [x0, x0 + W) of image b.
template <typename T>
void general_band(const Params<T>& p, Workspace<T>& ws, int64_t b, int64_t y0, int64_t y1, int64_t x0, int64_t W) {
    const int r = p.r, k = 2 * r + 1;
    const int64_t Wp = ws.Wp, C = p.C, HW = p.H * p.W;
    const RowRing<T> rows{p, ws.ring.data(), b, x0, k, row_fields(C), Wp, 0, Wp, ws.ok.data()};
    T *den = ws.den.data(), *num = ws.num.data(), *w = ws.w.data(), *cosv = ws.cosv.data();
    const T tiny = std::numeric_limits<T>::min();
    for (int64_t u = y0 - r; u < y0 + r; ++u) rows.prepare(u);
    for (int64_t y = y0; y < y1; ++y) {
        rows.prepare(y + r);
        const T* P = rows.slot(y) + r;
        std::fill(ws.den.begin(), ws.den.end(), T(0));
        std::fill(ws.num.begin(), ws.num.end(), T(0));
        for (int dy = -r; dy <= r; ++dy) {
            const T* Q = rows.slot(y + dy) + r;
            for (int dx = -r; dx <= r; ++dx) {
                weight_loop(w, cosv, Q + kDepth * Wp + dx, Q + kGate * Wp + dx, Q + kN0 * Wp + dx,
                            Q + kN1 * Wp + dx, Q + kN2 * Wp + dx, P + kDepth * Wp, P + kN0 * Wp, P + kN1 * Wp,
                            P + kN2 * Wp, p.spatial[(dy + r) * k + dx + r], W);
                if (p.sigma_normal > T(0)) normal_term_loops(w, cosv, W, p.sigma_normal);
                add_loop(den, w, W);
                for (int64_t ch = 0; ch < C; ++ch) add_loop(num + ch * W, w, Q + (kRadiance + ch) * Wp + dx, W);
            }
        }
        // num / den where the pixel has geometry and den does not underflow, else the centre value.
        for (int64_t ch = 0; ch < C; ++ch) {
            const T *xc = P + (kRadiance + ch) * Wp, *geom = P + kGeom * Wp, *nm = num + ch * W;
            T* o = p.out + (b * C + ch) * HW + y * p.W + x0;
            for (int64_t i = 0; i < W; ++i) o[i] = geom[i] > T(0) && den[i] >= tiny ? nm[i] / den[i] : xc[i];
        }
    }
}

// ---- the pair path --------------------------------------------------------------------------------------

// The largest window radius the pair path takes (k <= 9): its loops are unrolled per radius, and its g rings
// grow as r^3. Wider windows take the general path.
constexpr int kMaxPairRadius = 4;

// The pair path's widest column strip per radius: a thread's (2r + 1) prepared rows of pair_fields(C) and r + 1
// g rows per forward offset stay within ~1 MB of its L2 (measured with 2 MB: at k = 5 one strip of 1920
// columns ran 1.12x faster than two of 960, at k = 3 1.6x; at k = 9 two of 960 ran 1.3x faster than one).
constexpr int64_t pair_columns(int R) { return R <= 1 ? 4096 : R == 2 ? 2048 : 1024; }

// The pair path's rows (prepared rows and g rows) keep their fields pair_stride(r) floats apart, a
// compile-time constant: every field of a row is a constant displacement from one pointer, so the unrolled
// blocks address the 2r + 1 prepared rows and r + 1 g slots with as many registers. Image column x0 of a strip
// sits at kPairOrigin (aligned, like the g stores), its halo before and after it.
constexpr int64_t kPairOrigin = kLanes;
constexpr int64_t pair_stride(int R) { return (kPairOrigin + pair_columns(R) + R + kLanes - 1) / kLanes * kLanes; }


template <typename T>
Workspace<T>::Workspace(const Params<T>& p, bool pairs, int64_t strip) : Wp(strip + 2 * p.r) {
    if (pairs) {
        const auto offsets = forward_offsets(p.r);
        const size_t J = offsets.size();
        const int64_t S = pair_stride(p.r);
        ring.resize((2 * p.r + 1) * pair_fields(p.C) * S);
        g.resize(J * (p.r + 1) * S);
        spatial.resize(J);
        for (size_t j = 0; j < J; ++j)
            spatial[j] = p.spatial[(offsets[j].first + p.r) * (2 * p.r + 1) + offsets[j].second + p.r];
    } else {
        ring.resize((2 * p.r + 1) * row_fields(p.C) * Wp);
        ok.resize(Wp);
        den.resize(strip);
        num.resize(p.C * strip);
        w.resize(strip);
        cosv.resize(strip);
    }
}

// Forward offset j of radius R, in the order of forward_offsets(R): (0, 1) ... (0, R), then dy = 1 ... R with
// dx = -R ... R.
constexpr int forward_count(int R) { return 2 * R * (R + 1); }
constexpr int forward_dy(int R, int j) { return j < R ? 0 : 1 + (j - R) / (2 * R + 1); }
constexpr int forward_dx(int R, int j) { return j < R ? j + 1 : (j - R) % (2 * R + 1) - R; }

// f(std::integral_constant<int, i>) for i = 0 ... N - 1, unrolled at compile time.
template <typename F, int... I>
inline void unroll_each(const F& f, std::integer_sequence<int, I...>) {
    (f(std::integral_constant<int, I>{}), ...);
}
template <int N, typename F>
inline void unroll(const F& f) {
    unroll_each(f, std::make_integer_sequence<int, N>{});
}

// One output row's pointers: prepared rows u - R ... u + R and the g slots of rows u, u - 1, ..., u - R, each
// at image column x0 (g slot d: offset j's row at + j * pair_stride(R)).
template <int R>
struct PairRow {
    const float* row[2 * R + 1];
    float* g[R + 1];
    const float* s;  // spatial weight per forward offset
};

template <int CC>
struct PairSums {
    vf den, num[CC];
};

// One block of kLanes pixels of a pair path row, prepared in registers (the same values as prepare_row, plus
// the split exponent of depth / sigma_depth with AVX-512), from input planes `plane` floats apart, into the
// fields of `row` (S apart) at its column.
template <int CC, int64_t S>
inline void prepare_pair_block(float* row, const float* dep, const float* nor, const float* rad, int64_t plane,
                               float inv_sd) {
    const vf dv = load(dep), a = load(nor), bb = load(nor + plane), cc = load(nor + 2 * plane);
    const auto d_ok = dv - dv == 0.0f, n_ok = (a - a) + (bb - bb) + (cc - cc) == 0.0f;
    const vf a0 = n_ok ? a : vf{}, a1 = n_ok ? bb : vf{}, a2 = n_ok ? cc : vf{};
    const vf len2 = a0 * a0 + a1 * a1 + a2 * a2;
    const vf inv = 1.0f / sqrt_of(len2 > 1e-12f ? len2 : splat(1e-12f));  // bilateral.NORMAL_EPS ** 2
    const vf d = d_ok ? dv * inv_sd : vf{};
    store(row + kPN0 * S, a0 * inv);
    store(row + kPN1 * S, a1 * inv);
    store(row + kPN2 * S, a2 * inv);
    const auto geom = d_ok & n_ok;
    vf x[CC], probe{};
    for (int ch = 0; ch < CC; ++ch) {
        x[ch] = load(rad + ch * plane);
        probe += x[ch] * 0.0f;  // 0 where every channel is finite, NaN otherwise
    }
    const auto x_ok = probe == 0.0f, gate = x_ok & geom;
    const vf one = splat(1.0f);
    store(row + kPGeom * S, geom ? one : vf{});
    store(row + kPGate * S, gate ? one : vf{});
    for (int ch = 0; ch < CC; ++ch) {
        const vf v = x_ok ? x[ch] : vf{};
        store(row + (kPRadiance + ch) * S, v);
        store(row + (pair_gated(CC) + ch) * S, gate ? v : vf{});
    }
#if defined(__AVX512F__)
    vf n, P, Q;
    split_exponent(d, n, P, Q);
    store(row + kPN * S, n);
    store(row + kPP * S, P);
    store(row + kPQ * S, Q);
#else
    store(row + kPN * S, d);
#endif
}

// prepare_row for the pair path: image row y into `row` (its padded column 0), Wp padded columns from image
// column x0 - r, blocks of kLanes (the last one overlapping its neighbour; rows narrower than kLanes through
// a zero-padded copy), then the clamped columns.
template <int CC, int64_t S>
void prepare_pair_row(const Params<float>& p, int64_t b, int64_t y, int64_t x0, float* row, int64_t Wp) {
    const int64_t W = p.W, HW = p.H * W, lo = x0 - p.r;
    const int64_t i0 = std::max<int64_t>(0, -lo), i1 = std::min<int64_t>(Wp, W - lo), n = i1 - i0;
    const float* dep = p.depth + b * HW + y * W + lo;
    const float* nor = p.normal + b * 3 * HW + y * W + lo;
    const float* rad = p.x + b * CC * HW + y * W + lo;
    if (n >= kLanes) {
        for (int64_t i = i0;; i += kLanes) {
            const int64_t c = std::min(i, i1 - kLanes);
            prepare_pair_block<CC, S>(row + c, dep + c, nor + c, rad + c, HW, p.inv_sigma_depth);
            if (c == i1 - kLanes) break;
        }
    } else {
        float copy[(4 + CC) * kLanes] = {};
        for (int64_t i = 0; i < n; ++i) {
            copy[i] = dep[i0 + i];
            for (int k = 0; k < 3; ++k) copy[(1 + k) * kLanes + i] = nor[k * HW + i0 + i];
            for (int ch = 0; ch < CC; ++ch) copy[(4 + ch) * kLanes + i] = rad[ch * HW + i0 + i];
        }
        prepare_pair_block<CC, S>(row + i0, copy, copy + kLanes, copy + 4 * kLanes, kLanes, p.inv_sigma_depth);
    }
    for (int64_t f = 0; f < pair_fields(CC); ++f) replicate_edges(row + f * S, i0, i1, Wp);
}

// The guides of the pixels p of a block, in registers: the split exponent of depth / sigma_depth in powers
// of 2 with AVX-512 (vscalefps), else depth / sigma_depth; the unit normal.
struct PairGuides {
#if defined(__AVX512F__)
    vf n, P, Q;
#else
    vf d;
#endif
    vf n0, n1, n2;
};

template <int64_t S>
inline PairGuides pair_guides(const float* p) {
#if defined(__AVX512F__)
    return {load(p + kPN * S), load(p + kPP * S), load(p + kPQ * S), load(p + kPN0 * S), load(p + kPN1 * S),
            load(p + kPN2 * S)};
#else
    return {load(p + kPN * S), load(p + kPN0 * S), load(p + kPN1 * S), load(p + kPN2 * S)};
#endif
}

// max(n_a . n_b, 0)^(2^sq) (sq >= 0), as common.h normal_power, max in one instruction.
inline vf pair_normal_term(vf a0, vf a1, vf a2, vf b0, vf b1, vf b2, int sq) {
    vf c = max0(a0 * b0 + a1 * b1 + a2 * b2);
    for (int j = 0; j < sq; ++j) c *= c;
    return c;
}

// The seed's weight of the pair (p, q), s * exp(-|d_p - d_q|) * max(n_p . n_q, 0)^(2^sq) (sq = -1: no normal
// term): p's guides in registers, q's prepared row at its column. exp is common.h's split exponent with
// AVX-512, else exp_approx.
template <int64_t S>
inline vf pair_weight(const PairGuides& a, const float* q, float s, int sq) {
#if defined(__AVX512F__)
    const vf nb = load(q + kPN * S);
    // The smaller of the two candidates (min_of keeps its first argument when either is NaN).
    vf w = s * min_of(scale_pow2(a.P * load(q + kPQ * S), a.n - nb), scale_pow2(a.Q * load(q + kPP * S), nb - a.n));
#else
    vf w = s * exp_approx(neg_abs(load(q + kPN * S) - a.d));
#endif
    if (sq >= 0) w *= pair_normal_term(a.n0, a.n1, a.n2, load(q + kPN0 * S), load(q + kPN1 * S), load(q + kPN2 * S), sq);
    return w;
}

// sums += w * (gate, gated radiance) of the prepared row at q.
template <int CC, int64_t S>
inline void add_tap(PairSums<CC>& sums, vf w, const float* q) {
    sums.den += w * load(q + kPGate * S);
    for (int ch = 0; ch < CC; ++ch) sums.num[ch] += w * load(q + (pair_gated(CC) + ch) * S);
}

// g_o(u) of the block of kLanes pixels at column xs of row u, for forward offset j (stored).
template <int R, int j>
inline vf pair_g(const PairRow<R>& rw, const PairGuides& a, int64_t xs, int sq) {
    constexpr int64_t S = pair_stride(R);
    constexpr int dy = forward_dy(R, j), dx = forward_dx(R, j);
    const vf g = pair_weight<S>(a, rw.row[R + dy] + xs + dx, rw.s[j], sq);
    store(rw.g[0] + j * S + xs, g);
    return g;
}

// The block of kLanes pixels at column xs of row u: its g_o(u) for every forward offset (stored) and its sums
// over the whole window. The taps -o of dy = 0 read this row's g back at column x - dx, partly stored by this
// very block: they come last, so that the stores have left the store buffer.
template <int R, int CC>
inline void pair_block(const PairRow<R>& rw, int64_t xs, int sq, float sc, PairSums<CC>& sums) {
    constexpr int64_t S = pair_stride(R);
    const float* P = rw.row[R] + xs;
    const PairGuides a = pair_guides<S>(P);
    // the centre tap: its depth term is exactly 1
    const vf w = sq >= 0 ? sc * pair_normal_term(a.n0, a.n1, a.n2, a.n0, a.n1, a.n2, sq) : splat(sc);
    sums.den = w * load(P + kPGate * S);
    for (int ch = 0; ch < CC; ++ch) sums.num[ch] = w * load(P + (pair_gated(CC) + ch) * S);
    unroll<forward_count(R)>([&](auto jc) {
        constexpr int j = jc, dy = forward_dy(R, j), dx = forward_dx(R, j);
        add_tap<CC, S>(sums, pair_g<R, j>(rw, a, xs, sq), rw.row[R + dy] + xs + dx);  // tap +o
        if constexpr (dy > 0)  // tap -o: g_o(u - dy) at column x - dx
            add_tap<CC, S>(sums, load(rw.g[dy] + j * S + xs - dx), rw.row[R - dy] + xs - dx);
    });
    unroll<R>([&](auto jc) {  // the taps -o of dy = 0: offset j = dx - 1
        constexpr int j = jc, dx = j + 1;
        add_tap<CC, S>(sums, load(rw.g[0] + j * S + xs - dx), rw.row[R] + xs - dx);
    });
}

// The g rows of row u alone (the rows before a band's first, which its taps -o read): blocks [0, Wv) and the
// columns outside them that taps -o read, [-dx, 0) for dx > 0 and [Wv, Wv - dx) for dx < 0, as one block
// each (its columns inside [0, Wv) are stored again by the blocks, with the same bits). With `blocks` false
// only the latter (pair_block stores the former).
template <int R>
__attribute__((noinline)) void pair_g_row(const PairRow<R>& rw, int64_t Wv, int sq, bool blocks) {
    constexpr int64_t S = pair_stride(R);
    unroll<forward_count(R)>([&](auto jc) {
        constexpr int j = jc, dx = forward_dx(R, j);
        if constexpr (dx != 0) {
            const int64_t xs = dx > 0 ? -dx : Wv - dx - kLanes;
            pair_g<R, j>(rw, pair_guides<S>(rw.row[R] + xs), xs, sq);
        }
    });
    if (blocks)
        for (int64_t xs = 0; xs < Wv; xs += kLanes) {
            const PairGuides a = pair_guides<S>(rw.row[R] + xs);
            unroll<forward_count(R)>([&](auto jc) { pair_g<R, jc>(rw, a, xs, sq); });
        }
}

// Output rows [y0, y1) and columns [x0, x0 + W) of image b. Blocks cover [0, Wv), W rounded up to kLanes
// (the columns past W are computed from the halo and not written).
template <int R, int CC>
void pair_band(const Params<float>& p, Workspace<float>& ws, int64_t b, int64_t y0, int64_t y1, int64_t x0,
               int64_t W) {
    constexpr int k = 2 * R + 1, J = forward_count(R);
    constexpr int64_t S = pair_stride(R);
    const int64_t Wv = (W + kLanes - 1) / kLanes * kLanes, C = p.C, HW = p.H * p.W;
    float* ring = ws.ring.data();
    const auto slot = [&](int64_t u) { return ring + ring_slot(u, k) * pair_fields(CC) * S + kPairOrigin; };
    const auto prepare = [&](int64_t u) { prepare_pair_row<CC, S>(p, b, clamp_index(u, p.H), x0, slot(u) - R, Wv + 2 * R); };
    const float tiny = std::numeric_limits<float>::min(), sc = p.spatial[R * k + R];
    const int sq = squarings(p.sigma_normal);
    const int64_t u0 = y0 - R;  // rows u < y0 only fill the g rows that output rows >= y0 read back
    for (int64_t u = u0 - R; u < u0 + R; ++u) prepare(u);
    for (int64_t u = u0; u < y1; ++u) {
        prepare(u + R);
        PairRow<R> rw;
        for (int dy = -R; dy <= R; ++dy) rw.row[R + dy] = slot(u + dy);
        for (int d = 0; d <= R; ++d) rw.g[d] = ws.g.data() + ring_slot(u - d, R + 1) * J * S + kPairOrigin;
        rw.s = ws.spatial.data();
        pair_g_row<R>(rw, Wv, sq, u < y0);
        // The input row prepared next, a block's columns per block into L2: rows are a stride apart, which the
        // hardware prefetchers do not follow.
        const int64_t next = b * HW + clamp_index(u + R + 1, p.H) * p.W + x0;
        const float* ahead[4 + CC];
        ahead[0] = p.depth + next;
        for (int k3 = 0; k3 < 3; ++k3) ahead[1 + k3] = p.normal + 2 * b * HW + next + k3 * HW;
        for (int ch = 0; ch < CC; ++ch) ahead[4 + ch] = p.x + (CC - 1) * b * HW + next + ch * HW;
        const auto prefetch_ahead = [&](int64_t xs) {
            for (const float* a : ahead) __builtin_prefetch(a + xs, 0, 1);
        };
        if (u < y0) continue;
        for (int64_t xs = 0; xs < Wv; xs += kLanes) {
            prefetch_ahead(xs);
            PairSums<CC> sums;
            pair_block<R, CC>(rw, xs, sq, sc, sums);
            // num / den where the pixel has geometry and den does not underflow, else the centre value.
            const float* P = rw.row[R] + xs;
            const auto ok = (load(P + kPGeom * S) > 0.0f) & (sums.den >= tiny);
            const vf safe = ok ? sums.den : splat(1.0f);
            const int64_t n = std::min<int64_t>(kLanes, W - xs);  // the last block's columns past W
            for (int ch = 0; ch < CC; ++ch) {
                const vf o = ok ? sums.num[ch] / safe : load(P + (kPRadiance + ch) * S);
                float* dst = p.out + (b * C + ch) * HW + u * p.W + x0 + xs;
                if (n == kLanes)
                    store(dst, o);
                else
                    store_first(dst, o, n);
            }
        }
    }
}

// ---- dispatch and threads -------------------------------------------------------------------------------

template <typename T>
using BandFn = void (*)(const Params<T>&, Workspace<T>&, int64_t, int64_t, int64_t, int64_t, int64_t);

template <int CC>
BandFn<float> pick_radius(int r) {
    switch (r) {
        case 1: return pair_band<1, CC>;
        case 2: return pair_band<2, CC>;
        case 3: return pair_band<3, CC>;
        case 4: return pair_band<4, CC>;
        default: return general_band<float>;
    }
}

// The pair path where it is specialised (float; C = 1, 3 or 4; sigma_normal 0 or a power of two up to
// 1024; r <= kMaxPairRadius), else the general one.
template <typename T>
BandFn<T> pick_band(const Params<T>& p) {
    if constexpr (std::is_same_v<T, float>) {
        if (squarings(p.sigma_normal) >= -1) {
            switch (p.C) {
                case 1: return pick_radius<1>(p.r);
                case 3: return pick_radius<3>(p.r);
                case 4: return pick_radius<4>(p.r);
                default: break;
            }
        }
    }
    return general_band<T>;
}

template <typename T>
void run(const Params<T>& p, int threads) {
    const int64_t bands = band_count(threads, p.H);
    const BandFn<T> band = pick_band(p);
    const bool pairs = band != general_band<T>;
    const int64_t columns = pairs ? pair_columns(p.r) : kStripColumns;
    const int64_t strips = (p.W + columns - 1) / columns, widest = (p.W + strips - 1) / strips;
    std::vector<Workspace<T>> spaces;
    for (int64_t t = 0; t < bands; ++t) spaces.emplace_back(p, pairs, widest);
    run_bands(bands, [&](int64_t t) {
        const int64_t y0 = band_start(t, bands, p.H), y1 = band_start(t + 1, bands, p.H);
        for (int64_t b = 0; b < p.B; ++b)
            for (int64_t i = 0; i < strips; ++i) {
                const int64_t x0 = p.W * i / strips, x1 = p.W * (i + 1) / strips;
                band(p, spaces[t], b, y0, y1, x0, x1 - x0);
            }
    });
}

template <typename T>
int entry(const T* x, const T* depth, const T* normal, T* out, int64_t B, int64_t C, int64_t H, int64_t W, int r,
          const T* spatial, T inv_sigma_depth, T sigma_normal, int threads) {
    if (B < 1 || C < 1 || H < 1 || W < 1 || r < 0 || threads < 1) return 1;
    advise_huge_pages(out, static_cast<size_t>(B * C * H * W) * sizeof(T));
    return guarded(
        [&] { run(Params<T>{x, depth, normal, out, B, C, H, W, r, spatial, inv_sigma_depth, sigma_normal}, threads); });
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
