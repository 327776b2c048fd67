// CPU kernels of the quality pipeline's albedo demodulation (torch_ssgi/albedo.py): the radiance divided by
// the albedo factor f = albedo where albedo > eps, else 1 (NaN, negative and tiny albedo: 1; +inf kept), and
// the filtered signal multiplied back by it, in place. The factor is computed on the fly from the albedo in
// both, so no factor frame is written and read back; the quotient and the product are single IEEE
// operations, the bits of torch's x / f and out * f. Both are streaming sweeps over the B * C * H * W values
// (x and albedo share their layout), split into one contiguous chunk per thread (common.h run_bands).
//
// Traffic at 1920x1080, C = 3: the torch ops make the factor frame (threshold, nan_to_num_: two sweeps and a
// fresh 24 MiB tensor), divide by it and multiply by it, ~240 MB; these two sweeps move ~144 MB. The quality
// frame with motion and albedo took 0.916 of its time with the torch ops (paired rounds in one process).
//
// float32 only (the caller takes the torch path for other dtypes). Built by build.py with the host compiler;
// the C entry points at the end take contiguous arrays.

#include <cstdint>

#include "common.h"

namespace {

using namespace ssgi;

inline float factor_of(float a, float eps) { return a > eps ? a : 1.0f; }  // NaN compares false

void divide(const float* __restrict x, const float* __restrict albedo, float* __restrict out, int64_t n,
            float eps) {
    for (int64_t i = 0; i < n; ++i) out[i] = x[i] / factor_of(albedo[i], eps);
}

void restore(float* __restrict out, const float* __restrict albedo, int64_t n, float eps) {
    for (int64_t i = 0; i < n; ++i) out[i] *= factor_of(albedo[i], eps);
}

// fn(begin, end) over [0, n) in one chunk per thread (chunks of whole cache lines but the last).
template <typename Fn>
void chunks(int64_t n, int threads, const Fn& fn) {
    constexpr int64_t kLine = 16;  // floats per cache line
    const int64_t lines = (n + kLine - 1) / kLine, bands = band_count(threads, lines);
    run_bands(bands, [&](int64_t t) {
        const int64_t lo = band_start(t, bands, lines) * kLine;
        const int64_t hi = std::min(n, band_start(t + 1, bands, lines) * kLine);
        if (lo < hi) fn(lo, hi);
    });
}

}  // namespace

extern "C" {

// out = x / f(albedo) over n values. Returns 0 on success, 1 for invalid sizes, 2 when threads could not be
// had.
int ssgi_albedo_divide_f32(const float* x, const float* albedo, float* out, int64_t n, float eps, int threads) {
    if (n < 0 || threads < 1) return 1;
    advise_huge_pages(out, static_cast<size_t>(n) * sizeof(float));  // a fresh tensor
    return guarded([&] {
        chunks(n, threads, [&](int64_t lo, int64_t hi) { divide(x + lo, albedo + lo, out + lo, hi - lo, eps); });
    });
}

// out *= f(albedo) over n values, in place.
int ssgi_albedo_restore_f32(float* out, const float* albedo, int64_t n, float eps, int threads) {
    if (n < 0 || threads < 1) return 1;
    return guarded([&] {
        chunks(n, threads, [&](int64_t lo, int64_t hi) { restore(out + lo, albedo + lo, hi - lo, eps); });
    });
}

}  // extern "C"
