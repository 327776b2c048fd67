// CPU kernel of torch_ssgi.bilateral_blur(strategy="native"): the seed's formula with the hard-case policy of
// torch_ssgi/bilateral.py (see its module docstring), streamed one output row at a time.
//
// Each thread owns a band of output rows, processed in column strips of at most 1024 (so that its buffers
// stay in its L2 cache at any width). The k input rows around the current output row are prepared once
// (sanitised, depth divided by sigma_depth, normals normalised, the strip's columns plus an r-column halo,
// clamped by replication at the image border) in a ring of k slots, so every input row is prepared once per
// band and strip. Two paths then sum the window:
//
// * the pair path (float; C = 1, 3 or 4; sigma_normal 0 or a power of two up to 1024; the defaults are
//   C = 3, sigma_normal = 16): w(p, p + o) = w(p + o, p), so each forward offset o = (dy, dx) (dy > 0, or dy = 0
//   and dx > 0) has one pair weight row g_o(u) = w(u, u + o), spatial weight included, computed once and
//   read twice: by output row u (tap +o) and by output row u + dy (tap -o, at column shift -dx). Replicated
//   columns make g_o on the padded grid the exact clamped-coordinate weight. Each forward offset keeps its
//   last r + 1 rows of g_o in a ring. The sums run on blocks of kLanes pixels, one vector register (16 with
//   AVX-512, 8 with AVX, 4 otherwise; GCC/Clang vector extensions), all window offsets per block, so the
//   accumulators never leave registers: the kernel is bound by the arithmetic of the weights, half of which
//   the pairs save.
// * the general path (any C, any sigma_normal, double): every tap computes its weight, one loop per sum.
//
// exp is the inline polynomial of common.h (no library call), so that both paths vectorise; the vector type,
// the guides' sanitising, the normal term and the thread bands are common.h's too. Built by
// torch_ssgi/native/build.py with the host compiler (-O3 -march=native) and loaded with ctypes; the C entry
// points at the end take contiguous NCHW arrays.

#include <limits>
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

inline int64_t gated(int64_t C) { return kRadiance + C; }
inline int64_t row_fields(int64_t C) { return kRadiance + 2 * C; }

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

// Prepares image row y into `row`: padded columns i in [0, Wp) hold image column x0 - r + i, clamped into
// [0, W). The image columns run in vectorisable loops (selects, no branches); the clamped ones then repeat
// the first and last prepared column, which is the same as preparing the clamped pixel. `ok`: Wp scratch.
template <typename T>
void prepare_row(const Params<T>& p, int64_t b, int64_t y, int64_t x0, T* __restrict row, int64_t Wp,
                 T* __restrict ok) {
    const int64_t W = p.W, HW = p.H * W, C = p.C, lo = x0 - p.r;
    const int64_t i0 = std::max<int64_t>(0, -lo), i1 = std::min<int64_t>(Wp, W - lo), n = i1 - i0;
    const T* __restrict dep = p.depth + b * HW + y * W + lo + i0;
    const T* __restrict nor = p.normal + b * 3 * HW + y * W + lo + i0;
    const T* __restrict rad = p.x + b * C * HW + y * W + lo + i0;
    nonfinite_probe(ok, rad, C, HW, n);
    T* gate = row + kGate * Wp + i0;
    prepare_guides(row + kDepth * Wp + i0, row + kN0 * Wp + i0, row + kN1 * Wp + i0, row + kN2 * Wp + i0,
                   row + kGeom * Wp + i0, dep, nor, nor + HW, nor + 2 * HW, p.inv_sigma_depth, n);
    gate_loop(gate, ok, row + kGeom * Wp + i0, n);
    for (int64_t ch = 0; ch < C; ++ch) {
        const T* __restrict src = rad + ch * HW;
        T *x0v = row + (kRadiance + ch) * Wp + i0, *xg = row + (gated(C) + ch) * Wp + i0;
        for (int64_t i = 0; i < n; ++i) {
            const T v = ok[i] > T(0) ? src[i] : T(0);
            x0v[i] = v;
            xg[i] = gate[i] > T(0) ? v : T(0);
        }
    }
    for (int64_t f = 0; f < row_fields(C); ++f) replicate_edges(row + f * Wp, i0, i1, Wp);
}

// Rows of image b stream through a ring of k slots: slot u mod k holds row u (clamped into the image),
// padded columns from image column x0 - r.
template <typename T>
struct RowRing {
    const Params<T>& p;
    T* data;
    int64_t b, x0, k, Wp;
    T* scratch;  // Wp values
    T* slot(int64_t u) const { return data + ring_slot(u, k) * row_fields(p.C) * Wp; }
    void prepare(int64_t u) const {
        prepare_row(p, b, clamp_index(u, p.H), x0, slot(u), Wp, scratch);
    }
};

// Forward offsets of the pair path, in the order their g rings are stored.
inline std::vector<std::pair<int, int>> forward_offsets(int r) {
    std::vector<std::pair<int, int>> offsets;
    for (int dy = 0; dy <= r; ++dy)
        for (int dx = -r; dx <= r; ++dx)
            if (dy > 0 || dx > 0) offsets.emplace_back(dy, dx);
    return offsets;
}

// One thread's buffers, allocated before any thread starts (so that the threads never allocate or throw):
// the ring of k prepared rows of padded width Wp, the general path's accumulator and scratch rows, the pair
// path's g rings ((r + 1) rows of Wp per forward offset).
template <typename T>
struct Workspace {
    int64_t Wp;
    std::vector<T> ring, ok, den, num, w, cosv, g;
    // The pair path's per-row lookups, one per forward offset: its (dy, dx) and spatial weight, the rows
    // u + dy and u - dy, the g rows u and u - dy.
    std::vector<std::pair<int, int>> offsets;
    std::vector<T> spatial;
    std::vector<const T*> below, above, g_back;
    std::vector<T*> g_here;
    Workspace(const Params<T>& p, bool pairs, int64_t strip)
        // The pair path's blocks are kLanes wide: narrower strips get replicated columns up to kLanes.
        : Wp((pairs ? std::max<int64_t>(strip, kLanes) : strip) + 2 * p.r) {
        ring.resize((2 * p.r + 1) * row_fields(p.C) * Wp);
        ok.resize(Wp);
        if (pairs) {
            offsets = forward_offsets(p.r);
            const size_t J = offsets.size();
            g.resize(J * (p.r + 1) * Wp);
            spatial.resize(J);
            for (size_t j = 0; j < J; ++j)
                spatial[j] = p.spatial[(offsets[j].first + p.r) * (2 * p.r + 1) + offsets[j].second + p.r];
            below.resize(J);
            above.resize(J);
            g_back.resize(J);
            g_here.resize(J);
        } else {
            den.resize(strip);
            num.resize(p.C * strip);
            w.resize(strip);
            cosv.resize(strip);
        }
    }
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
    const RowRing<T> rows{p, ws.ring.data(), b, x0, k, Wp, ws.ok.data()};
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

// Pointers into one prepared row at a padded column.
struct RowAt {
    const float *d, *n0, *n1, *n2, *gate, *xg;
    RowAt(const float* row, int64_t Wp, int64_t C, int64_t col)
        : d(row + kDepth * Wp + col),
          n0(row + kN0 * Wp + col),
          n1(row + kN1 * Wp + col),
          n2(row + kN2 * Wp + col),
          gate(row + kGate * Wp + col),
          xg(row + gated(C) * Wp + col) {}
};

inline vf pair_weight_at(const RowAt& a, const RowAt& b, float s, int sq) {
    return seed_weight(load(a.d), load(a.n0), load(a.n1), load(a.n2), load(b.d), load(b.n0), load(b.n1),
                       load(b.n2), s, sq);
}

// Output rows [y0, y1) and columns [x0, x0 + W) of image b; blocks cover [0, Wv), Wv = max(W, kLanes).
template <int CC>
void pair_band(const Params<float>& p, Workspace<float>& ws, int64_t b, int64_t y0, int64_t y1, int64_t x0,
               int64_t W) {
    const int r = p.r, k = 2 * r + 1;
    const int64_t Wp = ws.Wp, Wv = std::max<int64_t>(W, kLanes), C = p.C, HW = p.H * p.W;
    const RowRing<float> rows{p, ws.ring.data(), b, x0, k, Wp, ws.ok.data()};
    const auto& offsets = ws.offsets;
    const float* s = ws.spatial.data();
    const float** below = ws.below.data();
    const float** above = ws.above.data();
    const float** g_back = ws.g_back.data();
    float** g_here = ws.g_here.data();
    auto g_row = [&](size_t j, int64_t u) {  // column 0 of g_o(u) for forward offset j
        return ws.g.data() + (j * (r + 1) + ring_slot(u, r + 1)) * Wp + r;
    };
    const float tiny = std::numeric_limits<float>::min();
    const int sq = squarings(p.sigma_normal);
    const size_t J = offsets.size();
    const int64_t u0 = y0 - r;  // iterations u < y0 only fill the g rows that output rows >= y0 read back
    for (int64_t u = u0 - r; u < u0 + r; ++u) rows.prepare(u);
    for (int64_t u = u0; u < y1; ++u) {
        rows.prepare(u + r);
        const float* centre = rows.slot(u);
        for (size_t j = 0; j < J; ++j) {  // once per row, not per block: the ring lookups divide
            const auto [dy, dx] = offsets[j];
            below[j] = rows.slot(u + dy);
            above[j] = rows.slot(u - dy);
            g_here[j] = g_row(j, u);
            g_back[j] = g_row(j, u - dy);
            // The columns of g_o(u) outside [0, Wv) that tap -o reads: [-dx, 0) for dx > 0, [Wv, Wv - dx)
            // for dx < 0, one pixel at a time with the same arithmetic as the blocks.
            const int64_t c0 = dx > 0 ? -dx : Wv, c1 = dx > 0 ? 0 : Wv - dx;
            for (int64_t c = c0; c < c1; ++c) {
                const RowAt a(centre, Wp, C, r + c), bq(below[j], Wp, C, r + c + dx);
                g_here[j][c] = seed_weight(*a.d, *a.n0, *a.n1, *a.n2, *bq.d, *bq.n0, *bq.n1, *bq.n2, s[j], sq);
            }
        }
        const bool output = u >= y0;
        for (int64_t xb = 0; xb < Wv; xb += kLanes) {
            const int64_t xs = std::min<int64_t>(xb, Wv - kLanes);  // the last block overlaps its neighbour
            const RowAt P(centre, Wp, C, r + xs);
            vf den = splat(0.0f), num[CC];
            for (int ch = 0; ch < CC; ++ch) num[ch] = splat(0.0f);
            if (output) {  // the centre tap
                const vf w = pair_weight_at(P, P, p.spatial[r * k + r], sq);
                den = w * load(P.gate);
                for (int ch = 0; ch < CC; ++ch) num[ch] = w * load(P.xg + ch * Wp);
            }
            for (size_t j = 0; j < J; ++j) {
                const int dx = offsets[j].second;
                const RowAt Q(below[j], Wp, C, r + xs + dx);
                const vf g = pair_weight_at(P, Q, s[j], sq);
                store(g_here[j] + xs, g);
                if (!output) continue;
                den += g * load(Q.gate);  // tap +o
                for (int ch = 0; ch < CC; ++ch) num[ch] += g * load(Q.xg + ch * Wp);
                // tap -o: g_o(u - dy) at column x - dx (for dy = 0 stored by this block or the ones before)
                const RowAt R(above[j], Wp, C, r + xs - dx);
                const vf gb = load(g_back[j] + xs - dx);
                den += gb * load(R.gate);
                for (int ch = 0; ch < CC; ++ch) num[ch] += gb * load(R.xg + ch * Wp);
            }
            if (!output) continue;
            // num / den where the pixel has geometry and den does not underflow, else the centre value.
            const vf geom = load(centre + kGeom * Wp + r + xs);
            const auto ok = (geom > 0.0f) & (den >= tiny);
            const vf safe = ok ? den : splat(1.0f);
            const int64_t n = std::min<int64_t>(kLanes, W - xs);  // strips narrower than kLanes
            for (int ch = 0; ch < CC; ++ch) {
                const vf o = ok ? num[ch] / safe : load(centre + (kRadiance + ch) * Wp + r + xs);
                std::memcpy(p.out + (b * C + ch) * HW + u * p.W + x0 + xs, &o, n * sizeof(float));
            }
        }
    }
}

// ---- dispatch and threads -------------------------------------------------------------------------------

template <typename T>
using BandFn = void (*)(const Params<T>&, Workspace<T>&, int64_t, int64_t, int64_t, int64_t, int64_t);

// The pair path where it is specialised (float; C = 1, 3 or 4; sigma_normal 0 or a power of two up to
// 1024), else the general one.
template <typename T>
BandFn<T> pick_band(const Params<T>& p) {
    if constexpr (std::is_same_v<T, float>) {
        if (squarings(p.sigma_normal) >= -1) {
            switch (p.C) {
                case 1: return pair_band<1>;
                case 3: return pair_band<3>;
                case 4: return pair_band<4>;
                default: break;
            }
        }
    }
    return general_band<T>;
}

// At 3840x2160 strips of 1024 columns ran 1.15x faster than whole rows (2 threads); at 1920 wide no change.
constexpr int64_t kStripColumns = 1024;

template <typename T>
void run(const Params<T>& p, int threads) {
    const int64_t bands = band_count(threads, p.H);
    const BandFn<T> band = pick_band(p);
    // Columns in strips of at most kStripColumns (nearly equal), so a thread's prepared rows and g rings
    // stay in its L2 cache at any width.
    const int64_t strips = (p.W + kStripColumns - 1) / kStripColumns, widest = (p.W + strips - 1) / strips;
    std::vector<Workspace<T>> spaces;
    for (int64_t t = 0; t < bands; ++t) spaces.emplace_back(p, band != general_band<T>, widest);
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
