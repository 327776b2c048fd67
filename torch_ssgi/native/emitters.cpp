// The emitter search of torch_ssgi/emitters.py (find_emitters) on the CPU, float32, 3 channels: the same bool
// mask, bit for bit, as its torch path.
//
// Per image of the batch:
//   level  the median (the lower middle value, as torch.median) of the luminance over the valid pixels of
//          the strided subsample (every s-th row and column), the median of its positive values if that
//          is <= 0, 0 when there is none (a radix selection: linear in the samples);
//   pass 1 (row bands, threads): the luminance of every pixel, fma(b, x2, fma(g, x1, r * x0)) as torch's
//          mul then add(alpha=) kernels compute it, and bright = lum > ratio * level (level > 0) && valid,
//          written to the output;
//   pass 2 (row bands): at the bright pixels only, the count of bright 8-neighbours q (inside the image)
//          with |lum(q) - lum(p)| <= lum(p) * tolerance (the luminance recomputed there); the bright pixels
//          with fewer than min_neighbours are cleared once every band has read the flags (the flags are
//          scanned 8 at a time: a light is ~1% of a frame).
// valid: every channel of radiance, depth and normal finite.
//
// With a segment output (torch_ssgi/emitter_rim.py, find_segment), per image, on the box R of the mask grown
// by rim (clipped to the image: everything below is zero outside it):
//   ring   = the mask dilated by rim (a square, clipped to the image), less the mask;
//   near   = (ring & bright) dilated by reach, bright the pass-1 flags (a bright ring pixel is a bright
//            pixel that the neighbour test dropped);
//   segment = mask | (ring & near),
// the dilations separable, bytes OR-ed over the window (rows, then columns); and the segment's bounding box
// over the batch. Nothing here depends on the number of bands.

#include "common.h"

namespace {

using namespace ssgi;

struct Params {
    const float* x;
    const float* depth;
    const float* normal;
    uint8_t* out;
    uint8_t* segment;  // null: no segment
    int64_t* box;      // the segment's (y0, y1, x0, x1) over the batch, (0, 0, 0, 0) when empty
    int64_t rim, reach;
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

// ob[i] = lum(i) > threshold for i in [i0, i1): restrict pointers and the constants in registers, so that
// the loop vectorises (through the byte stores the compiler otherwise reloads every field of p).
void bright_flags(const Params& p, const float* xb, uint8_t* __restrict ob, int64_t i0, int64_t i1,
                  float threshold) {
    const int64_t HW = p.H * p.W;
    if (!p.fused) {
        for (int64_t i = i0; i < i1; ++i) ob[i] = lum_at(p, xb + i, HW) > threshold;
        return;
    }
    const float* __restrict x0 = xb;
    const float* __restrict x1 = xb + HW;
    const float* __restrict x2 = xb + 2 * HW;
    const float r = p.luma[0], g = p.luma[1], bl = p.luma[2];
    for (int64_t i = i0; i < i1; ++i) ob[i] = std::fma(x2[i], bl, std::fma(x1[i], g, x0[i] * r)) > threshold;
}

// The first i in [i, end) with flags[i] set, else end: 8 flags at a time across the runs of zeros (a
// light is ~1% of a frame).
inline int64_t next_set(const uint8_t* flags, int64_t i, int64_t end) {
    for (; i + 8 <= end; i += 8) {
        uint64_t word;
        std::memcpy(&word, flags + i, 8);
        if (word != 0) break;
    }
    while (i < end && !flags[i]) ++i;
    return i;
}

// A float's bits as an unsigned key in the order of the values (-0 just below +0; no NaN here) and back.
inline uint32_t order_key(float v) {
    const uint32_t b = static_cast<uint32_t>(bits_of(v));
    return (b & 0x80000000u) ? ~b : (b | 0x80000000u);
}
inline float from_key(uint32_t k) {
    return from_bits(static_cast<int32_t>((k & 0x80000000u) ? (k & 0x7fffffffu) : ~k));
}

// The k-th smallest (0-based) of keys[0, n) by radix selection (11, 11 and 10 bits; keys unchanged): the
// value std::nth_element would place at k (the same bits, but for the sign of a zero), in linear time.
float kth_smallest(const uint32_t* keys, int64_t n, int64_t k) {
    std::vector<int64_t> counts(2048);
    std::vector<uint32_t> kept(keys, keys + n);  // the keys whose digits so far are the k-th's
    for (int shift : {21, 10, 0}) {
        const uint32_t m = shift == 0 ? 1023u : 2047u;
        std::fill(counts.begin(), counts.end(), 0);
        for (int64_t i = 0; i < n; ++i) ++counts[(kept[i] >> shift) & m];
        uint32_t digit = 0;
        while (k >= counts[digit]) k -= counts[digit++];
        int64_t j = 0;
        for (int64_t i = 0; i < n; ++i) {  // branch-free compaction (j <= i)
            const uint32_t key = kept[i];
            kept[j] = key;
            j += ((key >> shift) & m) == digit;
        }
        n = j;
    }
    return from_key(kept[0]);
}

// The level of image b (see the header comment): the lower median, as torch.median, of the valid samples'
// luminance (a sign of zero aside, which no threshold reads: a level <= 0 takes the positive median).
float level_of(const Params& p, int64_t b, int threads) {
    const int64_t HW = p.H * p.W;
    const float* xb = p.x + b * 3 * HW;
    const float *db = p.depth + b * HW, *nb = p.normal + b * 3 * HW;
    const int64_t rows = (p.H + p.stride - 1) / p.stride, cols = (p.W + p.stride - 1) / p.stride;
    std::vector<uint32_t> keys(rows * cols);
    // The samples' keys, gathered on bands of sampled rows (strided reads of 7 planes: memory-bound), each
    // band's valid ones packed at the start of its rows' part; the selection does not read their order.
    const int64_t bands = rows * cols >= (int64_t(1) << 14) ? band_count(threads, rows) : 1;
    std::vector<int64_t> counts(bands);
    run_bands(bands, [&](int64_t t) {
        const int64_t r0 = band_start(t, bands, rows), r1 = band_start(t + 1, bands, rows);
        uint32_t* out = keys.data() + r0 * cols;
        int64_t n = 0;
        for (int64_t y = r0 * p.stride; y < r1 * p.stride && y < p.H; y += p.stride)
            for (int64_t x = 0; x < p.W; x += p.stride) {
                const int64_t i = y * p.W + x;
                const float* xi = xb + i;
                const float* ni = nb + i;
                // valid_at without branches: the sum of v - v over the channels is 0 exactly when all are
                // finite.
                const float px = (xi[0] - xi[0]) + (xi[HW] - xi[HW]) + (xi[2 * HW] - xi[2 * HW]);
                const float pg =
                    (db[i] - db[i]) + (ni[0] - ni[0]) + (ni[HW] - ni[HW]) + (ni[2 * HW] - ni[2 * HW]);
                out[n] = order_key(lum_at(p, xi, HW));
                n += px + pg == 0.0f;
            }
        counts[t] = n;
    });
    int64_t n = counts[0];
    for (int64_t t = 1; t < bands; ++t) {
        const uint32_t* from = keys.data() + band_start(t, bands, rows) * cols;
        std::memmove(keys.data() + n, from, counts[t] * sizeof(uint32_t));
        n += counts[t];
    }
    if (n == 0) return 0.0f;
    float level = kth_smallest(keys.data(), n, (n - 1) / 2);
    if (level <= 0.0f) {
        // Again over the positive samples (keys above +0's).
        const uint32_t zero = order_key(0.0f);
        int64_t m = 0;
        for (int64_t i = 0; i < n; ++i) {
            keys[m] = keys[i];
            m += keys[i] > zero;
        }
        if (m > 0) level = kth_smallest(keys.data(), m, (m - 1) / 2);
    }
    return level;
}

// Rows [y0, y1) x columns [x0, x1) of an image: a box (empty when y0 >= y1).
struct Box {
    int64_t y0 = INT64_MAX, y1 = INT64_MIN, x0 = INT64_MAX, x1 = INT64_MIN;
    bool empty() const { return y0 >= y1; }
    void add(int64_t y, int64_t x) {
        y0 = std::min(y0, y), y1 = std::max(y1, y + 1), x0 = std::min(x0, x), x1 = std::max(x1, x + 1);
    }
    void merge(const Box& o) {
        if (o.empty()) return;
        y0 = std::min(y0, o.y0), y1 = std::max(y1, o.y1), x0 = std::min(x0, o.x0), x1 = std::max(x1, o.x1);
    }
};

// out[x] = OR of in[x + o] over |o| <= r inside [0, w): one row's dilation (vectorises: bytes OR-ed).
void dilate_row(uint8_t* __restrict out, const uint8_t* __restrict in, int64_t w, int64_t r) {
    std::memcpy(out, in, w);
    for (int64_t o = 1; o <= r && o < w; ++o) {
        for (int64_t x = 0; x < w - o; ++x) out[x] |= in[x + o];
        for (int64_t x = o; x < w; ++x) out[x] |= in[x - o];
    }
}

// out = OR of the rows y - r .. y + r of in (row stride w) inside [0, h): a row of a column dilation.
void dilate_column(uint8_t* __restrict out, const uint8_t* __restrict in, int64_t y, int64_t h, int64_t w,
                   int64_t r) {
    const int64_t a = std::max<int64_t>(0, y - r), b = std::min<int64_t>(h - 1, y + r);
    std::memcpy(out, in + a * w, w);
    for (int64_t yy = a + 1; yy <= b; ++yy) {
        const uint8_t* row = in + yy * w;
        for (int64_t x = 0; x < w; ++x) out[x] |= row[x];
    }
}

// The segment of image b (header comment) into sb, given the mask (ob, final), the pass-1 bright flags on
// the region R (bright, row stride R's width) and R. Returns the segment's box in image coordinates.
Box segment_of(const Params& p, const uint8_t* ob, const uint8_t* bright, const Box& R, uint8_t* sb,
               int threads) {
    const int64_t h = R.y1 - R.y0, w = R.x1 - R.x0, W = p.W;
    std::vector<uint8_t> grown(h * w), ring(h * w), evidence(h * w);
    // Small regions (a light or two) run on one band: starting threads costs more than they save.
    const int64_t bands = h * w >= (int64_t(1) << 16) ? band_count(threads, h) : 1;
    auto rows_of = [&](int64_t t, int64_t& y0, int64_t& y1) {
        y0 = band_start(t, bands, h), y1 = band_start(t + 1, bands, h);
    };
    // grown = the mask's rows dilated by rim.
    run_bands(bands, [&](int64_t t) {
        int64_t y0, y1;
        rows_of(t, y0, y1);
        for (int64_t y = y0; y < y1; ++y) dilate_row(&grown[y * w], ob + (R.y0 + y) * W + R.x0, w, p.rim);
    });
    // ring = grown's columns dilated by rim, less the mask; evidence = (ring & bright)'s rows dilated by
    // reach.
    run_bands(bands, [&](int64_t t) {
        int64_t y0, y1;
        rows_of(t, y0, y1);
        std::vector<uint8_t> hit(w);
        for (int64_t y = y0; y < y1; ++y) {
            uint8_t* rr = &ring[y * w];
            const uint8_t* m = ob + (R.y0 + y) * W + R.x0;
            const uint8_t* br = bright + y * w;
            dilate_column(rr, grown.data(), y, h, w, p.rim);
            for (int64_t x = 0; x < w; ++x) {
                rr[x] &= m[x] ^ 1;
                hit[x] = rr[x] & br[x];
            }
            dilate_row(&evidence[y * w], hit.data(), w, p.reach);
        }
    });
    // segment = mask | (ring & near), near = evidence's columns dilated by reach; and its box.
    std::vector<Box> boxes(bands);
    run_bands(bands, [&](int64_t t) {
        int64_t y0, y1;
        rows_of(t, y0, y1);
        std::vector<uint8_t> near(w);
        for (int64_t y = y0; y < y1; ++y) {
            dilate_column(near.data(), evidence.data(), y, h, w, p.reach);
            const uint8_t* m = ob + (R.y0 + y) * W + R.x0;
            const uint8_t* rr = &ring[y * w];
            uint8_t* s = sb + (R.y0 + y) * W + R.x0;
            uint8_t any = 0;
            for (int64_t x = 0; x < w; ++x) {
                s[x] = m[x] | (rr[x] & near[x]);
                any |= s[x];
            }
            if (!any) continue;
            int64_t first = 0, last = w - 1;
            while (!s[first]) ++first;
            while (!s[last]) --last;
            boxes[t].add(R.y0 + y, R.x0 + first);
            boxes[t].add(R.y0 + y, R.x0 + last);
        }
    });
    Box out;
    for (const Box& b : boxes) out.merge(b);
    return out;
}

void run(const Params& p, int threads) {
    const int64_t HW = p.H * p.W;
    Box seg_box;
    for (int64_t b = 0; b < p.B; ++b) {
        const float level = level_of(p, b, threads);
        const float threshold = level > 0.0f ? p.ratio * level : INFINITY;
        uint8_t* ob = p.out + b * HW;
        const float* xb = p.x + b * 3 * HW;
        const int64_t bands = band_count(threads, p.H);
        // Pass 1: bright flags in out (the luminance test vectorises; validity only where it passes).
        run_bands(bands, [&](int64_t t) {
            const int64_t i0 = band_start(t, bands, p.H) * p.W, i1 = band_start(t + 1, bands, p.H) * p.W;
            bright_flags(p, xb, ob, i0, i1, threshold);
            for (int64_t i = next_set(ob, i0, i1); i < i1; i = next_set(ob, i + 1, i1))
                if (!valid_at(p, b, i)) ob[i] = 0;
        });
        if (p.min_neighbours == 0 && p.segment == nullptr) continue;
        // Pass 2: the neighbour test at the bright pixels; the ones that fail are cleared after every band
        // has read the flags. The mask's box: where the segment can be.
        std::vector<std::vector<int64_t>> drop(bands);
        std::vector<Box> boxes(bands);
        run_bands(bands, [&](int64_t t) {
            const int64_t y0 = band_start(t, bands, p.H), y1 = band_start(t + 1, bands, p.H);
            for (int64_t y = y0; y < y1; ++y) {
                const uint8_t* row = ob + y * p.W;
                for (int64_t x = next_set(row, 0, p.W); x < p.W; x = next_set(row, x + 1, p.W)) {
                    const int64_t i = y * p.W + x;
                    int count = 0;
                    if (p.min_neighbours > 0) {
                        const float lp = lum_at(p, xb + i, HW), tol = lp * p.tolerance;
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
                    }
                    if (count < p.min_neighbours)
                        drop[t].push_back(i);
                    else
                        boxes[t].add(y, x);
                }
            }
        });
        Box mask_box;
        for (const Box& bx : boxes) mask_box.merge(bx);
        std::vector<uint8_t> bright;  // the pass-1 flags on R, before the drops
        Box R;
        if (p.segment != nullptr && !mask_box.empty()) {
            R.y0 = std::max<int64_t>(0, mask_box.y0 - p.rim);
            R.y1 = std::min<int64_t>(p.H, mask_box.y1 + p.rim);
            R.x0 = std::max<int64_t>(0, mask_box.x0 - p.rim);
            R.x1 = std::min<int64_t>(p.W, mask_box.x1 + p.rim);
            const int64_t w = R.x1 - R.x0;
            bright.resize((R.y1 - R.y0) * w);
            for (int64_t y = R.y0; y < R.y1; ++y)
                std::memcpy(&bright[(y - R.y0) * w], ob + y * p.W + R.x0, w);
        }
        for (const auto& band : drop)
            for (int64_t i : band) ob[i] = 0;
        if (p.segment == nullptr) continue;
        // Outside R the segment is empty (R holds the mask and its ring).
        uint8_t* sb = p.segment + b * HW;
        std::memset(sb, 0, HW);
        if (!mask_box.empty()) seg_box.merge(segment_of(p, ob, bright.data(), R, sb, threads));
    }
    if (p.box != nullptr) {
        const bool none = seg_box.empty();
        p.box[0] = none ? 0 : seg_box.y0, p.box[1] = none ? 0 : seg_box.y1;
        p.box[2] = none ? 0 : seg_box.x0, p.box[3] = none ? 0 : seg_box.x1;
    }
}

}  // namespace

extern "C" {

// Returns 0 on success, 1 for invalid sizes or options, 2 when memory or threads could not be had.
// fused: torch's add(alpha=) rounds once (see torch_ssgi/native/emitters_op.py). segment (may be null: the
// mask only) and box (4 int64, with segment): the segment of rim and reach (header comment).
int ssgi_emitters_f32(const float* x, const float* depth, const float* normal, uint8_t* out, int64_t B,
                      int64_t H, int64_t W, int64_t stride, float ratio, int min_neighbours, float tolerance,
                      const float* luma, int fused, int threads, uint8_t* segment, int64_t* box, int64_t rim,
                      int64_t reach) {
    if (B < 1 || H < 1 || W < 1 || stride < 1 || min_neighbours < 0 || min_neighbours > 8 || threads < 1)
        return 1;
    if (segment != nullptr && (box == nullptr || rim < 0 || reach < 0)) return 1;
    const Params p{x, depth, normal, out, segment, box, rim, reach, B, H, W, stride, ratio, tolerance,
                   min_neighbours, fused != 0, {luma[0], luma[1], luma[2]}};
    return guarded([&] { run(p, threads); });
}

}  // extern "C"
