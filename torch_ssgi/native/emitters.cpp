// The emitter search of torch_ssgi/emitters.py (find_emitters) on the CPU, float32, 3 channels: the same bool
// mask, bit for bit, as its torch path.
//
// Per image of the batch:
//   level  the median (the lower middle value, as torch.median) of the luminance over the valid pixels of
//          the strided subsample (every s-th row and column), the median of its positive values if that
//          is <= 0, 0 when there is none;
//   pass 1 (row bands, threads): the luminance of every pixel, fma(b, x2, fma(g, x1, r * x0)) as torch's
//          mul then add(alpha=) kernels compute it, and bright = lum > ratio * level (level > 0) && valid,
//          written to the output;
//   pass 2 (row bands): at the bright pixels only, the count of bright 8-neighbours q (inside the image)
//          with |lum(q) - lum(p)| <= lum(p) * tolerance (the luminance recomputed there); the bright pixels
//          with fewer than min_neighbours are cleared once every band has read the flags.
// valid: every channel of radiance, depth and normal finite. Nothing here depends on the number of bands.

#include "common.h"

namespace {

using namespace ssgi;

struct Params {
    const float* x;
    const float* depth;
    const float* normal;
    uint8_t* out;
    int64_t B, H, W, stride;
    float ratio, tolerance;
    int min_neighbours;
    bool fused;  // torch's add(alpha=) rounds once (fmadd), as ATen's vector kernels do; else twice
    float luma[3];
};

inline bool valid_at(const Params& p, int64_t b, int64_t i) {
    const int64_t HW = p.H * p.W;
    const float* x = p.x + b * 3 * HW + i;
    const float* n = p.normal + b * 3 * HW + i;
    const float d = p.depth[b * HW + i];
    return is_finite(x[0]) && is_finite(x[HW]) && is_finite(x[2 * HW]) && is_finite(d) && is_finite(n[0]) &&
           is_finite(n[HW]) && is_finite(n[2 * HW]);
}

// a + b * c rounded twice: never contracted into an fma (GCC contracts across statements at -O3 otherwise).
__attribute__((noinline, optimize("fp-contract=off"))) float add_product(float a, float b, float c) {
    return a + b * c;
}

inline float lum_at(const Params& p, const float* x, int64_t HW) {
    // torch: mul(x0, r), add_(x1, alpha=g), add_(x2, alpha=b); ATen's vector add is fmadd(b, alpha, a).
    if (p.fused) return std::fma(x[2 * HW], p.luma[2], std::fma(x[HW], p.luma[1], x[0] * p.luma[0]));
    return add_product(add_product(x[0] * p.luma[0], x[HW], p.luma[1]), x[2 * HW], p.luma[2]);
}

// The level of image b (see the header comment).
float level_of(const Params& p, int64_t b) {
    const int64_t HW = p.H * p.W;
    std::vector<float> values;
    values.reserve(((p.H + p.stride - 1) / p.stride) * ((p.W + p.stride - 1) / p.stride));
    for (int64_t y = 0; y < p.H; y += p.stride)
        for (int64_t x = 0; x < p.W; x += p.stride) {
            const int64_t i = y * p.W + x;
            if (valid_at(p, b, i)) values.push_back(lum_at(p, p.x + b * 3 * HW + i, HW));
        }
    auto median = [](std::vector<float>& v) {
        auto mid = v.begin() + (v.size() - 1) / 2;
        std::nth_element(v.begin(), mid, v.end());
        return *mid;
    };
    if (values.empty()) return 0.0f;
    float level = median(values);
    if (level <= 0.0f) {
        std::vector<float> positive;
        for (float v : values)
            if (v > 0.0f) positive.push_back(v);
        if (!positive.empty()) level = median(positive);
    }
    return level;
}

void run(const Params& p, int threads) {
    const int64_t HW = p.H * p.W;
    for (int64_t b = 0; b < p.B; ++b) {
        const float level = level_of(p, b);
        const float threshold = level > 0.0f ? p.ratio * level : INFINITY;
        uint8_t* ob = p.out + b * HW;
        const float* xb = p.x + b * 3 * HW;
        const int64_t bands = band_count(threads, p.H);
        // Pass 1: bright flags in out (the luminance test vectorises; validity only where it passes).
        run_bands(bands, [&](int64_t t) {
            const int64_t i0 = band_start(t, bands, p.H) * p.W, i1 = band_start(t + 1, bands, p.H) * p.W;
            for (int64_t i = i0; i < i1; ++i) ob[i] = lum_at(p, xb + i, HW) > threshold;
            for (int64_t i = i0; i < i1; ++i)
                if (ob[i] && !valid_at(p, b, i)) ob[i] = 0;
        });
        if (p.min_neighbours == 0) continue;
        // Pass 2: the neighbour test at the bright pixels; the ones that fail are cleared after every band
        // has read the flags.
        std::vector<std::vector<int64_t>> drop(bands);
        run_bands(bands, [&](int64_t t) {
            const int64_t y0 = band_start(t, bands, p.H), y1 = band_start(t + 1, bands, p.H);
            for (int64_t y = y0; y < y1; ++y)
                for (int64_t x = 0; x < p.W; ++x) {
                    const int64_t i = y * p.W + x;
                    if (!ob[i]) continue;
                    const float lp = lum_at(p, xb + i, HW), tol = lp * p.tolerance;
                    int count = 0;
                    for (int64_t dy = -1; dy <= 1; ++dy) {
                        const int64_t qy = y + dy;
                        if (qy < 0 || qy >= p.H) continue;
                        for (int64_t dx = -1; dx <= 1; ++dx) {
                            const int64_t qx = x + dx;
                            if ((dy == 0 && dx == 0) || qx < 0 || qx >= p.W) continue;
                            const int64_t q = qy * p.W + qx;
                            count += ob[q] && std::fabs(lum_at(p, xb + q, HW) - lp) <= tol;
                        }
                    }
                    if (count < p.min_neighbours) drop[t].push_back(i);
                }
        });
        for (const auto& band : drop)
            for (int64_t i : band) ob[i] = 0;
    }
}

}  // namespace

extern "C" {

// Returns 0 on success, 1 for invalid sizes or options, 2 when memory or threads could not be had.
// fused: torch's add(alpha=) rounds once (see torch_ssgi/native/emitters_op.py).
int ssgi_emitters_f32(const float* x, const float* depth, const float* normal, uint8_t* out, int64_t B,
                      int64_t H, int64_t W, int64_t stride, float ratio, int min_neighbours, float tolerance,
                      const float* luma, int fused, int threads) {
    if (B < 1 || H < 1 || W < 1 || stride < 1 || min_neighbours < 0 || min_neighbours > 8 || threads < 1)
        return 1;
    const Params p{x,         depth,          normal,     out, B, H, W, stride, ratio, tolerance,
                   min_neighbours, fused != 0, {luma[0], luma[1], luma[2]}};
    return guarded([&] { run(p, threads); });
}

}  // extern "C"
