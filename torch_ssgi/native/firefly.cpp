// CPU kernel of torch_ssgi.firefly_clamp(strategy="native"): the rule and hard-case policy of
// torch_ssgi/firefly.py (its module docstring), in the same order of operations, so the same bits.
//
// Each thread owns a band of the B * H output rows. The input rows its window reads are prepared once into a
// ring of k slots: the validity v (finite radiance and geometry: 1 / 0), the luminance l of the valid
// pixels (0 elsewhere) and l * l, with r replicated columns each side (clamped coordinates). An output row
// then sums the k * k - 1 taps other than the centre in row-major order (the torch path's order, the first
// tap assigned), one tap at a time over the whole row (the loop vectorises across pixels; the three sums
// stay in three row buffers in L1), and finishes each pixel: mean and population variance of the
// neighbours' luminance, bound = mean + k_sigma sd, and the colour scaled by max(bound, 0) / l where the
// pixel is valid, has MIN_NEIGHBOURS valid neighbours and l > max(bound, 0); every other pixel keeps its bits.
//
// Floating-point contraction is off (each operation rounds as torch's separate kernels do); the luminance of
// C = 3 is torch's mul then add(alpha=) chain, one fused multiply-add per add where ATen's vector kernels fuse
// them (the caller says which: torch_ssgi/native/emitters_op.py torch_add_fuses), else the channel mean
// (sum in channel order, then / C, as torch.mean of a few channels). float32 (the caller converts float16 and
// bfloat16, as the torch path accumulates them in float32). Built by build.py with the host compiler; the C
// entry point at the end takes contiguous NCHW arrays.

#if defined(__clang__)
#pragma clang fp contract(off)
#elif defined(__GNUC__)
#pragma GCC optimize("fp-contract=off")
#endif

#include <cmath>
#include <cstdint>
#include <limits>
#include <vector>

#include "common.h"

namespace {

using namespace ssgi;

constexpr float kVarTiny = 1e-30f;  // firefly._VAR_TINY
constexpr float kMinNeighbours = 3.0f;  // firefly.MIN_NEIGHBOURS

struct Params {
    const float *x, *depth, *normal;
    float* out;
    int64_t B, C, H, W;
    int k;
    float k_sigma;
    const float* luma;  // the 3 Rec.709 weights for C = 3
    bool fused;         // torch's add(alpha=) is one fused multiply-add
};

// One band's work buffers: the ring of prepared rows (fields v, l, l^2 of Wp = W + 2r floats each) and the
// three sums of an output row.
struct Band {
    std::vector<float> ring, sums, probe, scale;
    std::vector<int64_t> tag;  // per ring slot: the global row (b * H + y) it holds, -1: none
    int64_t Wp = 0, r = 0;
    float* slot(int64_t s) { return ring.data() + s * 3 * Wp + r; }
};

// v = 1 where every channel is finite (probe 0) and the pixel has geometry (finite depth and normal), else 0.
void validity(float* __restrict v, const float* __restrict probe, const float* __restrict d,
              const float* __restrict n0, const float* __restrict n1, const float* __restrict n2, int64_t W) {
    for (int64_t i = 0; i < W; ++i) {
        const bool geom = is_finite(d[i]) && is_finite(n0[i]) && is_finite(n1[i]) && is_finite(n2[i]);
        v[i] = probe[i] == 0.0f && geom ? 1.0f : 0.0f;
    }
}

// The luminance of the C channels (a plane stride HW apart), as torch_ssgi.variance.luminance computes it.
void luminance(float* __restrict l, const float* __restrict x, int64_t C, int64_t HW, int64_t W,
               const float* luma, bool fused) {
    if (C == 3) {
        const float a = luma[0], g = luma[1], c = luma[2];
        if (fused) {
            for (int64_t i = 0; i < W; ++i) l[i] = std::fma(x[2 * HW + i], c, std::fma(x[HW + i], g, x[i] * a));
        } else {
            for (int64_t i = 0; i < W; ++i) l[i] = (x[i] * a + x[HW + i] * g) + x[2 * HW + i] * c;
        }
        return;
    }
    for (int64_t i = 0; i < W; ++i) l[i] = x[i];
    for (int64_t ch = 1; ch < C; ++ch)
        for (int64_t i = 0; i < W; ++i) l[i] += x[ch * HW + i];
    for (int64_t i = 0; i < W; ++i) l[i] /= static_cast<float>(C);
}

// l kept where the pixel is valid (0 elsewhere), and its square.
void moments(float* __restrict l, float* __restrict l2, const float* __restrict v, int64_t W) {
    for (int64_t i = 0; i < W; ++i) {
        l[i] = v[i] != 0.0f ? l[i] : 0.0f;
        l2[i] = l[i] * l[i];
    }
}

// Input row y of image b into ring slot s: v, l, l^2 (padded columns replicated).
void prepare_row(const Params& p, Band& bd, int64_t b, int64_t y, float* dst) {
    const int64_t C = p.C, W = p.W, HW = p.H * W, Wp = bd.Wp;
    const float* x = p.x + b * C * HW + y * W;
    const float* d = p.depth + b * HW + y * W;
    const float* n = p.normal + b * 3 * HW + y * W;
    float* probe = bd.probe.data();
    nonfinite_probe(probe, x, C, HW, W);  // 0 where every channel is finite
    validity(dst, probe, d, n, n + HW, n + 2 * HW, W);
    luminance(dst + Wp, x, C, HW, W, p.luma, p.fused);
    moments(dst + Wp, dst + 2 * Wp, dst, W);
    for (int f = 0; f < 3; ++f) replicate_edges(dst - bd.r + f * Wp, bd.r, bd.r + W, Wp);
}

// The sums of one tap (fields v, l, l^2 of a ring row at the tap's column shift, a field Wp apart) over an
// output row: assigned for the first tap, added after. restrict parameters: what lets the loop vectorise.
void add_tap(float* __restrict sv, float* __restrict sl, float* __restrict sl2, const float* __restrict t,
             int64_t Wp, int64_t W, bool first) {
    const float* __restrict tl = t + Wp;
    const float* __restrict tl2 = t + 2 * Wp;
    if (first) {
        for (int64_t i = 0; i < W; ++i) sv[i] = t[i], sl[i] = tl[i], sl2[i] = tl2[i];
    } else {
        for (int64_t i = 0; i < W; ++i) sv[i] += t[i], sl[i] += tl[i], sl2[i] += tl2[i];
    }
}

// The same sums a block of kLanes pixels at a time, all taps per block with the three sums in registers
// (the same additions in the same order per pixel; the last block overlaps its neighbour). W >= kLanes.
void window_sums(float* __restrict sv, float* __restrict sl, float* __restrict sl2, const float* const* rows,
                 int64_t k, int64_t Wp, int64_t W) {
    const int64_t r = k / 2;
    for (int64_t xb = 0; xb < W; xb += kLanes) {
        const int64_t xs = std::min<int64_t>(xb, W - kLanes);
        vf a{}, b{}, c{};
        bool first = true;
        for (int64_t dy = 0; dy < k; ++dy) {
            const float* row = rows[dy] + xs - r;
            for (int64_t dx = 0; dx < k; ++dx) {
                if (dy == r && dx == r) continue;  // the centre is left out
                const vf tv = load(row + dx), tl = load(row + Wp + dx), tl2 = load(row + 2 * Wp + dx);
                if (first) {
                    a = tv, b = tl, c = tl2, first = false;
                } else {
                    a += tv, b += tl, c += tl2;
                }
            }
        }
        store(sv + xs, a), store(sl + xs, b), store(sl2 + xs, c);
    }
}

// Each pixel's factor from its neighbours' sums and its own validity v and luminance l: max(bound, 0) / l
// where it is clamped, NaN elsewhere (scale_channel then keeps the pixel's bits).
void scales(float* __restrict scale, const float* __restrict sv, const float* __restrict sl,
            const float* __restrict sl2, const float* __restrict v, const float* __restrict lum, int64_t W,
            float ks) {
    for (int64_t i = 0; i < W; ++i) {
        const float count = sv[i], safe = count < 1.0f ? 1.0f : count;
        const float mean = sl[i] / safe;
        const float spread = sl2[i] / safe - mean * mean;
        const float var = spread < 0.0f ? 0.0f : spread;  // NaN stays NaN, as clamp_min
        const float sd = var > 0.0f ? std::sqrt(var < kVarTiny ? kVarTiny : var) : 0.0f;
        const float bound = mean + ks * sd;
        const float l = lum[i];
        const bool clamp = v[i] != 0.0f && count >= kMinNeighbours && l > bound && l > 0.0f;
        scale[i] = clamp ? (bound < 0.0f ? 0.0f : bound) / l : std::numeric_limits<float>::quiet_NaN();
    }
}

// One channel of an output row: x * scale where the pixel is clamped (scale not NaN), x's bits elsewhere.
void scale_channel(float* __restrict out, const float* __restrict x, const float* __restrict scale, int64_t W) {
    for (int64_t i = 0; i < W; ++i) out[i] = scale[i] == scale[i] ? x[i] * scale[i] : x[i];
}

// Output row y of image b.
void clamp_row(const Params& p, Band& bd, int64_t b, int64_t y) {
    const int64_t C = p.C, W = p.W, H = p.H, HW = H * W, Wp = bd.Wp, r = bd.r, k = p.k;
    const float* rows[16];  // the window's ring rows, top to bottom (k <= 15)
    for (int64_t dy = 0; dy < k; ++dy) {
        const int64_t u = clamp_index(y + dy - r, H), g = b * H + u, s = ring_slot(u, k);
        if (bd.tag[s] != g) {
            prepare_row(p, bd, b, u, bd.slot(s));
            bd.tag[s] = g;
        }
        rows[dy] = bd.slot(s);
    }
    float* sv = bd.sums.data();
    if (W >= kLanes) {
        window_sums(sv, sv + W, sv + 2 * W, rows, k, Wp, W);
    } else {  // rows narrower than a vector: one tap at a time
        bool first = true;
        for (int64_t dy = 0; dy < k; ++dy) {
            for (int64_t dx = 0; dx < k; ++dx) {
                if (dy == r && dx == r) continue;  // the centre is left out
                add_tap(sv, sv + W, sv + 2 * W, rows[dy] + dx - r, Wp, W, first);
                first = false;
            }
        }
    }
    float* scale = bd.scale.data();
    scales(scale, sv, sv + W, sv + 2 * W, rows[r], rows[r] + Wp, W, p.k_sigma);
    const float* x = p.x + b * C * HW + y * W;
    float* out = p.out + b * C * HW + y * W;
    for (int64_t ch = 0; ch < C; ++ch) scale_channel(out + ch * HW, x + ch * HW, scale, W);
}

void run(const Params& p, int threads) {
    const int64_t rows = p.B * p.H, bands = band_count(threads, rows), r = p.k / 2;
    std::vector<Band> work(bands);
    for (Band& bd : work) {  // before any thread starts: threads never allocate
        bd.r = r, bd.Wp = p.W + 2 * r;
        bd.ring.assign(static_cast<size_t>(p.k) * 3 * bd.Wp, 0.0f);
        bd.sums.assign(3 * p.W, 0.0f);
        bd.probe.assign(p.W, 0.0f);
        bd.scale.assign(p.W, 0.0f);
        bd.tag.assign(p.k, -1);
    }
    run_bands(bands, [&](int64_t t) {
        for (int64_t g = band_start(t, bands, rows), end = band_start(t + 1, bands, rows); g < end; ++g)
            clamp_row(p, work[t], g / p.H, g % p.H);
    });
}

}  // namespace

extern "C" {

// Returns 0 on success, 1 for invalid sizes or options, 2 when memory or threads could not be had.
int ssgi_firefly_f32(const float* x, const float* depth, const float* normal, float* out, int64_t B, int64_t C,
                     int64_t H, int64_t W, int k, float k_sigma, const float* luma, int fused, int threads) {
    if (B < 1 || C < 1 || H < 1 || W < 1 || k < 3 || k > 15 || k % 2 == 0 || !(k_sigma > 0.0f) || threads < 1)
        return 1;
    const Params p{x, depth, normal, out, B, C, H, W, k, k_sigma, luma, fused != 0};
    advise_huge_pages(out, static_cast<size_t>(B * C * H * W) * sizeof(float));  // a fresh tensor
    return guarded([&] { run(p, threads); });
}

}  // extern "C"
