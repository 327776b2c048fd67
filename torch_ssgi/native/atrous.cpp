// CPU kernel of torch_ssgi.atrous_filter(strategy="native"): the quality preset's whole spatial stage in one
// call, with the formula and hard-case policy of torch_ssgi/atrous.py (see its module docstring): pass 0's
// variance (the spatial estimate, i.e. the seed blur of the luminance moments (l, l^2) over a vks x vks
// window; or a given variance, sanitised; or, per pixel, the temporal moments' max(m2 - m1^2, 0) divided by
// min(max(history, 1), max_frames) where the history holds min_frames, the spatial estimate elsewhere: the
// moments blur then runs only on the rows that hold such a pixel, on the blocks from r columns before the
// first to r after the last, each pair row's blocks written once), then every a-trous pass (step 2^i, the seed weight times the luminance term
// exp(-|l(q) - l(p)| / (sigma_l sqrt(g3(var)(p)) + eps)), the variance propagated as
// sum w^2 var / (sum w)^2).
//
// The formula options (torch_ssgi/atrous.py): depth_step_power p, pass i's depth differences times
// 2^(-i p) (a float per pass from the caller; the passes whose factor is 1, pass 0 and every pass for p = 0,
// run the instantiation without the multiply: the same instructions and bits as before the option; the
// moments blur keeps 1); prefilter_luminance, pass 0 compares the luminance guide (the gated 3x3 mean of the
// luminance, guide_row) instead of the luminance, at the centre and every tap: one more field of the input
// rows, written for row u once input row u + 1 is in, so the input rows run one row further ahead (and each
// band starts one row further back) where the moments blur does not read that far already.
//
// Rows stream through a chain of rings, so no stage writes a frame it does not need: each thread owns a band
// of output rows and advances every stage one row per tick, stage j computing row t + F_j (F_j: the rows that
// the later stages read ahead of it). A pass of step s reads the rows of its input within +-s r (the
// prefiltered variance +-1), so its input ring holds 2 max(s r, 1) + 1 rows; the guides (depth, normals,
// geometry: prepared once, shared by every stage) hold F_in + max reach + 1 rows. Only the last pass writes
// the output frame (and the variance, when asked for).
//
// Each pass sums its taps on blocks of kLanes pixels (one vector register), all taps per block, accumulators
// in registers, as the blur's pair path does. The symmetric part of a tap's weight, for the pair
// (u, u + s o) of a forward offset o, is computed once and read twice (tap +o of row u, tap -o of row
// u + s dy at column shift -s dx): -|d(u + so) - d(u)|, spatial * normal term, and |l(u + so) - l(u)| (the
// luminance scale differs between the two taps, so each tap runs one exp). Without the luminance term (the
// moments blur, sigma_luminance None) the whole weight is symmetric: one exp per pair. The exps are in base 2
// (common.h exp2_nonpositive): the depths are prepared in units of sigma_depth / log2(e) and the luminance
// scale carries log2(e), so every exponent is already log2(e) times the formula's, at no cost per tap.
//
// Pixels kept out (an exclusion byte plane) are read in the row preparation as pixels without geometry
// (depth 0, gate 0: what a non-finite depth gives), so the caller copies no depth; the temporal moments and
// history are read with their batch stride (views of a B-image history, no copy).
// Measured on the quality frame (benchmarks/compare_quality_frame.py --lamp, 1080p, 1 thread, process_time,
// median of per-round ratios against the build before, loaded VM, same bits): the exclusion plane and the
// batch strides 0.96-0.98 of the filter alone with a segment (B = 1), 0.86-0.93 of a B = 2 frame; the moments
// blur on the blocks around the short histories 0.95-0.97 of the filter with the pipeline's histories (0.02%
// short, in ~1 row of 4), 0.98-1.04 with 16% short in every row (its pair rows first rewritten whole when a
// row's range grew: 1.02-1.04; only the missing blocks: 0.98-1.01). Both: 0.958 of main's frame, 0.945 of
// its filter alone (21 rounds).
// The formula options (benchmarks/bench_atrous.py --baseline, the pre-option kernel, the quality call with
// temporal moments, 41-61 rounds): off, 1.003 of the kernel before them (same bits); depth_step_power 2,
// 0.986-0.995 of off (a multiply per pair: within the noise); prefilter_luminance,
// 1.017-1.020; both, 1.006-1.010 (the VM's noise is ~2%).
//
// Measured (single thread, time.process_time, 1920x1080 float32 C = 3 with the quality preset's settings,
// each build against main's interleaved round-robin in one process, 30 rounds, median of the per-round
// ratios, on the project's loaded 2-core AVX-512 VM; all builds give the same bits):
//   1.000  (~104 ms) main: 21 pointers per forward offset (TapPtrs), reloaded from memory in every block
//   0.976  5 row pointers per offset, the fields at multiples of the row stride shared by every offset (and
//          the 3x3 window's 4 offsets unrolled at compile time: later dropped, 1-2% slower with the rest)
//   0.960  the rows before a band (g rows only) in their own instantiation: the accumulators and the exp's
//          constants no longer fenced by a branch inside the offset loop
//   0.926  -|d| and |dl| as one sign-bit operation each (abs_of's compare and select), the weights' exp
//          without the upper clamp (their exponents are never positive)
//   same   the offset loop no longer unrolled (0.99-1.01 of the unrolled build in three runs; half the
//          instantiations). Runs of 25-30 rounds put this build at 0.88-0.94 of main's.
// Tried and dropped (no change beyond the VM's ~4% noise): column strips of 512-2048 columns with a
// compile-time field stride (a stride of exactly 1024 floats ran 1.17x slower: 4K aliasing between the
// fields), one fused loop for sanitise_row, vmaxps for the normal term's max(c, 0), a compiler barrier
// between offsets (fewer spills, no faster), prefer-vector-width=512 for the row loops. What is left per
// block of 16 pixels and pass (C = 3, with the variance): ~270 vector operations (two exps per forward
// offset, ~14 operations each, are 40% of them), ~70 register spills and ~100 pointer loads: the pass loop
// is arithmetic- and load-port bound; the passes are ~70% of a call, the row preparation (input_row,
// sanitise_row) ~15%, the moments blur ~8%, inverse_scale_row ~5% (perf).
// Then (bench_atrous.py --baseline, the build before, 15 rounds): the weights' exp in base 2, 0.912 (nine
// operations per exp instead of fourteen: vreduceps for the fraction, vscalefps applying 2^floor(y) itself,
// no multiply by log2(e) and no two-part ln 2; the outputs move within float32 rounding, 1.7e-6 at most on the
// bench's frame). Tried: vrndscaleps for floor(y) (two uops on port 0): 0.983; a degree-5 polynomial (2.3
// ulp, 2^0 no longer exact): 0.898, not worth its precision.
// Then: finite rows (common.h all_finite, an integer OR-reduction) copied in input_row and left as they are
// in sanitise_row, without the probe's sweeps and selects: 0.969 (15 rounds, the same bits). Tried: the
// accumulators as named registers instead of an array (GCC keeps a 3-vector array in memory, three stores
// per offset): 0.995, the same bits, not kept.
// Then: the luminance scale computed per block inside the pass loop instead of a row loop of its own:
// 0.935 of the exp2 build with the finite rows (0.969 without it; the same bits).
//
// float32 only (float16/bfloat16 are accumulated in float32 by the caller); C = 1..4; sigma_normal 0 or a
// power of two up to 1024. Built by build.py with the host compiler; the C entry point at the end takes
// contiguous NCHW arrays (moments and history: each image's planes contiguous, any batch stride), and the
// exclusion mask as a byte plane.

#include <limits>
#include <utility>
#include <vector>

#include "common.h"

namespace {

using namespace ssgi;

constexpr int kMaxChannels = 4;

struct Params {
    const float *x, *depth, *normal, *variance;  // (B, C, H, W), (B, 1, H, W), (B, 3, H, W); variance or null
    // Instead of a variance: temporal luminance moments (m1, m2) (B, 2, H, W) and the history length
    // (B, 1, H, W) they hold, trusted from min_frames on (else the spatial estimate), divided by
    // min(max(history, 1), max_frames); or null.
    const float *moments, *history;
    int64_t moments_bs, history_bs;  // their batch strides (each image's planes contiguous)
    float min_frames, max_frames;
    const uint8_t* exclude;  // (B, 1, H, W) 0/1, or null: 1 marks a pixel kept out (as one without geometry)
    float *out, *var_out;                         // (B, C, H, W); (B, 1, H, W) or null
    int64_t B, C, H, W;
    int passes, r, rv;                   // pass window radius (taps), moments window radius
    const float *spatial, *spatial_v;    // (2r + 1)^2 and (2rv + 1)^2 spatial weights, row-major
    float depth_unit, sigma_normal;  // depth_unit: log2(e) / sigma_depth (the weights' exponents in base 2)
    float sigma_luminance, eps;  // sigma_luminance <= 0: no luminance term (and no variance)
    const float* luma;           // the 3 luminance weights for C = 3
    // Per pass, the factor of its depth differences (2^(-i depth_step_power)), or null: 1 for every pass.
    const float* depth_scales;
    // Pass 0's luminance term compares the luminance guide (guide_row) instead of the luminance.
    bool prefilter;
};

// Whether the filter estimates the variance itself (the moments blur stage runs): no variance given, or
// temporal moments whose history may be too short (checked per row).
inline bool spatial_estimate(const Params& p) { return p.sigma_luminance > 0.0f && p.variance == nullptr; }
// The history row v of image b (p.history non-null).
inline const float* history_row(const Params& p, int64_t b, int64_t v) {
    return p.history + b * p.history_bs + v * p.W;
}
// Columns [lo, hi) of pixels.
struct Span {
    int64_t lo = 0, hi = 0;
};
// The columns from the first to the last pixel of row v of image b that takes the spatial estimate (empty:
// none, and the moments blur skips the row).
Span row_estimates(const Params& p, int64_t b, int64_t v, int64_t W) {
    if (p.history == nullptr) return {0, W};
    const float* h = history_row(p, b, v);
    const float mf = p.min_frames;
    int64_t lo = 0, hi = W;
    // Whole blocks first (a loop without an early exit vectorises: most rows hold no such pixel).
    constexpr int64_t kBlock = 64;
    for (; lo + kBlock <= W; lo += kBlock) {
        int any = 0;
        for (int64_t i = 0; i < kBlock; ++i) any |= !(h[lo + i] >= mf);
        if (any) break;
    }
    while (lo < W && h[lo] >= mf) ++lo;
    if (lo == W) return {};
    while (h[hi - 1] >= mf) --hi;
    return {lo, hi};
}

// d = m2 - m1^2 over [0, n) with m1^2 rounded before the subtraction, as torch's moments_variance computes
// it. A fused multiply-add (what -O3 -march=native makes of it) leaves the rounding residual of l^2 where a
// pixel kept its own moments (l, l^2) (no geometry, excluded): a variance the torch path's exact 0 does not
// have, which the luminance term's 3x3 prefilter then spreads to the neighbours (an HDR light's rim moved by
// 0.7% between the paths).
#if defined(__clang__)
#define SSGI_NO_CONTRACT
#else
#define SSGI_NO_CONTRACT __attribute__((optimize("fp-contract=off")))
#endif
SSGI_NO_CONTRACT void spread_row(float* __restrict d, const float* __restrict m1, const float* __restrict m2,
                                 int64_t n) {
#if defined(__clang__)
#pragma clang fp contract(off)
#endif
    for (int64_t i = 0; i < n; ++i) d[i] = m2[i] - m1[i] * m1[i];
}

// The luminance the edge-stopping term reads (torch_ssgi.variance.luminance): Rec.709 weights for C = 3,
// else the channel mean. The one place that defines the transform.
void luminance_row(float* __restrict l, const float* __restrict x, int64_t C, int64_t stride, int64_t n,
                   const float* luma) {
    if (C == 3) {
        const float a = luma[0], b = luma[1], c = luma[2];
        for (int64_t i = 0; i < n; ++i) l[i] = (x[i] * a + x[stride + i] * b) + x[2 * stride + i] * c;
        return;
    }
    for (int64_t i = 0; i < n; ++i) l[i] = x[i];
    for (int64_t ch = 1; ch < C; ++ch)
        for (int64_t i = 0; i < n; ++i) l[i] += x[ch * stride + i];
    if (C > 1)
        for (int64_t i = 0; i < n; ++i) l[i] /= static_cast<float>(C);
}

// Rows of `fields` fields of padded width Wp in a ring; row pointers are at image column 0 of field 0 (field
// f at + f * Wp; the padding, `pad` columns each side, replicates the border columns).
struct Ring {
    std::vector<float> data;
    int64_t rows = 1, fields = 0, Wp = 0, pad = 0;
    void init(int64_t rows_, int64_t fields_, int64_t Wp_, int64_t pad_) {
        rows = rows_, fields = fields_, Wp = Wp_, pad = pad_;
        data.assign(rows * fields * Wp, 0.0f);
    }
    float* row(int64_t u) { return data.data() + ring_slot(u, rows) * fields * Wp + pad; }
};

// Fields of a guides row, and of the rows a pass reads (the input ring, then each pass's output ring): the C
// sanitised channels (non-finite pixels: 0), the 0/1 sample gate (finite radiance and geometry), the
// luminance of the sanitised channels, the variance going into the pass. Input rows also hold the moments
// blur's inputs: (l, l^2) of the radiance, sanitised, and their gate; with prefilter_luminance, last, the
// luminance guide that pass 0 compares.
enum Guide : int64_t { kD = 0, kN0, kN1, kN2, kGeom, kGuideFields };
inline int64_t f_gate(int64_t C) { return C; }
inline int64_t f_lum(int64_t C) { return C + 1; }
inline int64_t f_var(int64_t C) { return C + 2; }
inline int64_t f_m(int64_t C) { return C + 3; }  // l, then l^2
inline int64_t f_mgate(int64_t C) { return C + 5; }
inline int64_t f_guide(int64_t C) { return C + 6; }
inline int64_t pass_fields(int64_t C) { return C + 3; }
inline int64_t input_fields(int64_t C, bool guide) { return C + 6 + (guide ? 1 : 0); }

// One forward offset's rows for the current row, at image column 0 plus its column shift: the guides and
// input rows at +s o, the input row at -s o, its g row here (written) and s dy rows back (read at -s dx).
// Five pointers per offset, the fields at multiples of the row stride from them (the stride's multiples are
// loop invariants shared by every offset, where 21 pointers per offset did not fit the registers).
struct TapPtrs {
    const float *q, *qi, *r, *gb;
    float* gh;
    float s;
};

// One filter stage (a pass, or the moments blur): what it reads, its pair rows and per-row lookups.
struct Stage {
    int64_t cc = 1;                 // channels filtered
    int64_t s = 1;                  // step in pixels
    int r = 1;                      // window radius in taps
    bool lum = false, var = false;  // luminance term; propagate the variance
    int64_t reach = 1;              // input rows read on each side: max(s r, 1)
    int64_t F = 0;                  // rows the later stages read ahead of this one
    int64_t start = 0, end = 0;     // this band's rows of the stage
    int64_t done = 0;               // the last row whose pair rows (g) are written
    Ring* in = nullptr;             // its input rows, with the fields:
    int64_t fx = 0, fg = 0, fl = -1, fv = -1;  // first channel, gate, luminance, variance (-1: none)
    std::vector<std::pair<int, int>> offsets;  // forward offsets (dy > 0, or dy = 0 and dx > 0), in taps
    std::vector<float> spatial_fwd;            // their spatial weights
    int64_t gf = 1;  // pair fields per offset in g: 3 (a, h, dl) with the luminance term, else 1 (w)
    Ring g;          // per forward offset, the last s r + 1 rows of its pair fields
    std::vector<TapPtrs> taps;  // per forward offset, for the current row
    // The factor of its depth differences (pass i: 2^(-i p)); last, so that the fields the row functions
    // read keep their offsets (the pass loop of depth_step_power 0 is the same code as before the option).
    float depth_scale = 1.0f;
};

// Pair parts of (P, Q), depth already in units of sigma_depth / log2(e), for a float or a vf:
// a = -|d_Q - d_P| (times the pass's depth scale ds where kScaled: a pass of depth_step_power > 0 after the
// first; else no multiply, as before the option), h = spatial * max(n_P . n_Q, 0)^(2^sq), dl = |l_Q - l_P|.
// -|v| and |v| as one bitwise operation on the sign (common.h abs_of is a compare and a select; the two differ
// only in the sign of a zero, which no exp below tells apart).
template <typename V>
inline V neg_abs(V v) {
    return from_bits(bits_of(v) | std::numeric_limits<int32_t>::min());
}
template <typename V>
inline V abs_bits(V v) {
    return from_bits(bits_of(v) & std::numeric_limits<int32_t>::max());
}

template <bool kScaled, typename V>
inline void pair_parts(V pd, V pn0, V pn1, V pn2, V pl, V qd, V qn0, V qn1, V qn2, V ql, float s, float ds, int sq,
                       V& a, V& h, V& dl) {
    a = neg_abs(qd - pd);
    if (kScaled) a = a * ds;
    h = sq >= 0 ? s * normal_power(pn0, pn1, pn2, qn0, qn1, qn2, sq) : V{} + s;
    dl = abs_bits(ql - pl);
}

// The luminance term's log2(e) / (sigma_l sqrt(g3(var)) + eps) at column i, for a float or a vf (the weights'
// exponents are in base 2, common.h exp2_nonpositive): g3 is the 3x3 [1, 2, 1]^2 / 16 blur of the variance
// rows above, at and below (clamped; padded columns), summed along rows first as prefilter_variance does.
// Computed per block inside the pass loop, where its square root and division overlap the taps' arithmetic
// (a row loop of its own waited on them).
template <typename V>
inline V inverse_scale(const float* up, const float* mid, const float* down, int64_t i, float sl, float eps) {
    using L = Lanes<V>;
    const V a = (L::load(up + i - 1) + L::load(up + i + 1)) + 2.0f * L::load(up + i);
    const V b = (L::load(mid + i - 1) + L::load(mid + i + 1)) + 2.0f * L::load(mid + i);
    const V c = (L::load(down + i - 1) + L::load(down + i + 1)) + 2.0f * L::load(down + i);
    const V g3 = ((a + c) + 2.0f * b) * (1.0f / 16.0f);
    return kLog2e / (sqrt_of(g3) * sl + eps);
}

// Output pointers of one stage row: CC channels and the variance (null: not wanted), columns [0, W); the
// blocks run over columns [x0, x1) (x0 a multiple of kLanes): the whole row [0, Wv) but in the moments blur,
// which needs only the columns around the pixels that take its estimate.
template <int CC>
struct RowOut {
    float* x[CC];
    float* var;
    int64_t x0, x1;
};

// Row u of a filter stage: its pair rows g(u) always, its output when `output` (u in the image and in the
// band's rows of the stage; the g rows of u < start only feed the taps -o of later rows).
// kSq: the normal term's squarings as a constant (the default sigma_normal = 16: 4), or kAnySq (at run time).
// kScaled: the depth differences take the stage's depth scale (not 1).
constexpr int kAnySq = -3;

template <int CC, bool kLum, bool kVar, int kSq, bool kScaled, bool output>
void stage_row(const Params& p, Stage& st, Ring& guides, int64_t u, const RowOut<CC>& o) {
    const int64_t H = p.H, W = p.W, Wv = std::max<int64_t>(W, kLanes), Wp = guides.Wp, s = st.s;
    const int sq = kSq == kAnySq ? squarings(p.sigma_normal) : kSq;
    const float ds = st.depth_scale;
    const size_t J = st.offsets.size();
    const float* P = guides.row(clamp_index(u, H));
    const float* I = st.in->row(clamp_index(u, H));
    const float* pl = kLum ? I + st.fl * Wp : nullptr;
    // The input fields' offsets from a row pointer: first channel, gate, luminance, variance.
    const int64_t fx = st.fx * Wp, fg = st.fg * Wp, fl = kLum ? st.fl * Wp : 0, fv = kVar ? st.fv * Wp : 0;
    for (size_t j = 0; j < J; ++j) {  // once per row, not per block: the ring lookups divide
        const auto [dy, dx] = st.offsets[j];
        const int64_t sdx = s * dx;
        const float* Q = guides.row(clamp_index(u + s * dy, H));
        const float* QI = st.in->row(clamp_index(u + s * dy, H));
        const float* R = st.in->row(clamp_index(u - s * dy, H));
        float* gh = st.g.row(u) + j * st.gf * Wp;
        const float* gb = st.g.row(u - s * dy) + j * st.gf * Wp - sdx;
        TapPtrs& t = st.taps[j];
        t.q = Q + sdx, t.qi = QI + sdx, t.r = R - sdx, t.gh = gh, t.gb = gb;
        t.s = st.spatial_fwd[j];
        // The columns of g_o(u) outside [0, Wv) that tap -o reads: [-s dx, 0) for dx > 0, [Wv, Wv - s dx)
        // for dx < 0, one pixel at a time with the same arithmetic as the blocks.
        const int64_t c0 = dx > 0 ? -sdx : Wv, c1 = dx > 0 ? 0 : Wv - sdx;
        for (int64_t c = c0; c < c1; ++c) {
            float a, h, dl;
            pair_parts<kScaled>(P[kD * Wp + c], P[kN0 * Wp + c], P[kN1 * Wp + c], P[kN2 * Wp + c],
                                kLum ? pl[c] : 0.0f, t.q[kD * Wp + c], t.q[kN0 * Wp + c], t.q[kN1 * Wp + c],
                                t.q[kN2 * Wp + c], kLum ? t.qi[fl + c] : 0.0f, t.s, ds, sq, a, h, dl);
            if (kLum) {
                gh[c] = a, gh[Wp + c] = h, gh[2 * Wp + c] = dl;
            } else {
                gh[c] = exp2_nonpositive(a) * h;
            }
        }
    }
    const float tiny = std::numeric_limits<float>::min();
    // The variance rows of the luminance scale (inverse_scale): above, at and below.
    const float* vu = kLum && output ? st.in->row(clamp_index(u - 1, H)) + st.fv * Wp : nullptr;
    const float* vm = kLum && output ? I + st.fv * Wp : nullptr;
    const float* vd = kLum && output ? st.in->row(clamp_index(u + 1, H)) + st.fv * Wp : nullptr;
    const int64_t x0 = o.x0, x1 = o.x1;  // locals: the stores below may not alias them
    for (int64_t xb = x0; xb < x1; xb += kLanes) {
        const int64_t xs = std::min<int64_t>(xb, Wv - kLanes);  // the last block overlaps its neighbour
        const vf pd = load(P + kD * Wp + xs), pn0 = load(P + kN0 * Wp + xs), pn1 = load(P + kN1 * Wp + xs),
                 pn2 = load(P + kN2 * Wp + xs);
        const vf plv = kLum ? load(pl + xs) : vf{};
        vf inv{}, den{}, vacc{}, num[CC];
        for (int ch = 0; ch < CC; ++ch) num[ch] = vf{};
        if (output) {
            if (kLum) inv = inverse_scale<vf>(vu, vm, vd, xs, p.sigma_luminance, p.eps);
            // The centre tap: depth and luminance differences are exactly 0, so its weight is the normal term
            // of n(p) with itself.
            const vf self = sq >= 0 ? normal_power(pn0, pn1, pn2, pn0, pn1, pn2, sq) : splat(1.0f);
            const vf wg = self * load(I + st.fg * Wp + xs);
            den = wg;
            for (int ch = 0; ch < CC; ++ch) num[ch] = wg * load(I + (st.fx + ch) * Wp + xs);
            if (kVar) vacc = (wg * self) * load(I + st.fv * Wp + xs);
        }
        for (size_t j = 0; j < J; ++j) {
            const TapPtrs& t = st.taps[j];
            const float *q = t.q + xs, *qi = t.qi + xs, *rr = t.r + xs, *gb = t.gb + xs;
            float* gh = t.gh + xs;
            vf a, h, dl, w;
            pair_parts<kScaled>(pd, pn0, pn1, pn2, plv, load(q + kD * Wp), load(q + kN0 * Wp), load(q + kN1 * Wp),
                                load(q + kN2 * Wp), kLum ? load(qi + fl) : vf{}, t.s, ds, sq, a, h, dl);
            if (kLum) {
                store(gh, a), store(gh + Wp, h), store(gh + 2 * Wp, dl);
            } else {
                w = exp2_nonpositive(a) * h;
                store(gh, w);
            }
            if (!output) continue;
            // tap +o
            if (kLum) w = exp2_nonpositive(a - dl * inv) * h;
            vf wg = w * load(qi + fg);
            den += wg;
            for (int ch = 0; ch < CC; ++ch) num[ch] += wg * load(qi + fx + ch * Wp);
            if (kVar) vacc += (wg * w) * load(qi + fv);
            // tap -o: g_o(u - s dy) at column x - s dx (for dy = 0 stored by this block or the ones before)
            w = kLum ? exp2_nonpositive(load(gb) - load(gb + 2 * Wp) * inv) * load(gb + Wp) : load(gb);
            wg = w * load(rr + fg);
            den += wg;
            for (int ch = 0; ch < CC; ++ch) num[ch] += wg * load(rr + fx + ch * Wp);
            if (kVar) vacc += (wg * w) * load(rr + fv);
        }
        if (!output) continue;
        // num / den where the pixel has geometry and den does not underflow, else the centre value.
        // One division per block: x * (1 / den) is within an ulp of x / den. The variance takes two factors of
        // 1 / den (den^2 underflows for den < 1e-19, 1 / den <= 1 / FLT_MIN does not overflow).
        const auto ok = (load(P + kGeom * Wp + xs) > 0.0f) & (den >= tiny);
        const vf rcp = 1.0f / (ok ? den : splat(1.0f));
        const int64_t n = std::min<int64_t>(kLanes, W - xs);  // rows narrower than kLanes
        for (int ch = 0; ch < CC; ++ch)
            store_first(o.x[ch] + xs, ok ? num[ch] * rcp : load(I + (st.fx + ch) * Wp + xs), n);
        if (kVar && o.var != nullptr)
            store_first(o.var + xs, ok ? (vacc * rcp) * rcp : load(I + st.fv * Wp + xs), n);
    }
}

using RowFn = void (*)(const Params&, Stage&, Ring&, int64_t, bool, const RowOut<kMaxChannels>&);

template <int CC, bool kLum, bool kVar, int kSq, bool kScaled>
void stage_row_any(const Params& p, Stage& st, Ring& guides, int64_t u, bool output, const RowOut<kMaxChannels>& o) {
    RowOut<CC> oc;
    for (int ch = 0; ch < CC; ++ch) oc.x[ch] = o.x[ch];
    oc.var = o.var;
    oc.x0 = o.x0, oc.x1 = o.x1;
    if (output)
        stage_row<CC, kLum, kVar, kSq, kScaled, true>(p, st, guides, u, oc);
    else
        stage_row<CC, kLum, kVar, kSq, kScaled, false>(p, st, guides, u, oc);
}

// The row function of a stage of C channels, with or without the luminance term and the variance.
template <int CC, int kSq, bool kScaled>
RowFn pick_row(bool lum, bool var) {
    if (!lum) return stage_row_any<CC, false, false, kSq, kScaled>;
    return var ? stage_row_any<CC, true, true, kSq, kScaled> : stage_row_any<CC, true, false, kSq, kScaled>;
}

template <int kSq, bool kScaled>
RowFn pick_row(int64_t C, bool lum, bool var) {
    switch (C) {
        case 1: return pick_row<1, kSq, kScaled>(lum, var);
        case 2: return pick_row<2, kSq, kScaled>(lum, var);
        case 3: return pick_row<3, kSq, kScaled>(lum, var);
        default: return pick_row<4, kSq, kScaled>(lum, var);
    }
}

// The default sigma_normal = 16 with its squarings unrolled at compile time (a tenth of a pass's
// instructions were the run-time count's compares and branches); any other exponent at run time. A stage
// whose depth scale is 1 (the moments blur, pass 0, depth_step_power 0) runs without the multiply: the
// same instructions as before the option.
RowFn pick_row(const Stage& st, float sigma_normal) {
    const bool scaled = st.depth_scale != 1.0f;
    if (squarings(sigma_normal) == 4)
        return scaled ? pick_row<4, true>(st.cc, st.lum, st.var) : pick_row<4, false>(st.cc, st.lum, st.var);
    return scaled ? pick_row<kAnySq, true>(st.cc, st.lum, st.var) : pick_row<kAnySq, false>(st.cc, st.lum, st.var);
}

struct Workspace {
    Ring guides, input;
    int64_t in_F = 0;      // input rows read ahead of the last stage's row
    bool guide = false;    // the input rows hold pass 0's luminance guide (prefilter_luminance)
    std::vector<Ring> outs;     // the output rings of the passes but the last (outs[j]: stage j's)
    std::vector<Stage> stages;  // [the moments blur], the passes
    std::vector<RowFn> fns;     // each stage's row function
    std::vector<float> probe, m1, m2, spread;  // spread: m2 - m1^2 of a row (spread_row)
    std::vector<Span> estimates;  // per image row: where the moments blur runs there (row_estimates)
    // Per slot of the moments blur's g ring: the row whose pair rows it holds, on the block columns [lo, hi).
    std::vector<std::pair<int64_t, Span>> g_cols;
};

// ---- the input stage: guides, sanitised radiance, its luminance and moments, the given variance ----------

void replicate_row(float* row, int64_t fields, int64_t Wp, int64_t pad, int64_t W) {
    for (int64_t f = 0; f < fields; ++f) replicate_edges(row - pad + f * Wp, pad, pad + W, Wp);
}

void input_row(const Params& p, Workspace& ws, int64_t b, int64_t u, bool moments) {
    const int64_t C = p.C, W = p.W, HW = p.H * W, Wp = ws.guides.Wp, pad = ws.guides.pad;
    float* G = ws.guides.row(u);
    float* I = ws.input.row(u);
    float* probe = ws.probe.data();
    const float* rad = p.x + b * C * HW + u * W;
    const float* nor = p.normal + b * 3 * HW + u * W;
    prepare_guides(G + kD * Wp, G + kN0 * Wp, G + kN1 * Wp, G + kN2 * Wp, G + kGeom * Wp, p.depth + b * HW + u * W,
                   nor, nor + HW, nor + 2 * HW, p.depth_unit, W);
    if (p.exclude != nullptr) {  // excluded: what a non-finite depth gives (depth 0, no geometry)
        const uint8_t* __restrict ex = p.exclude + b * HW + u * W;
        float* __restrict d = G + kD * Wp;
        float* __restrict geom = G + kGeom * Wp;
        for (int64_t i = 0; i < W; ++i) {
            d[i] = ex[i] != 0 ? 0.0f : d[i];
            geom[i] = ex[i] != 0 ? 0.0f : geom[i];
        }
    }
    const float* geom = G + kGeom * Wp;
    float* gate = I + f_gate(C) * Wp;
    // A finite row (nearly all: all_finite) is copied as it is; else each pixel with a non-finite channel is
    // zeroed. The same values either way.
    const bool finite = all_finite(rad, C, HW, W);
    if (finite) {
        for (int64_t ch = 0; ch < C; ++ch) std::memcpy(I + ch * Wp, rad + ch * HW, W * sizeof(float));
        for (int64_t i = 0; i < W; ++i) gate[i] = geom[i] > 0.0f ? 1.0f : 0.0f;
    } else {
        nonfinite_probe(probe, rad, C, HW, W);
        for (int64_t ch = 0; ch < C; ++ch) {
            const float* __restrict src = rad + ch * HW;
            float* __restrict x0 = I + ch * Wp;
            for (int64_t i = 0; i < W; ++i) x0[i] = probe[i] == 0.0f ? src[i] : 0.0f;
        }
        for (int64_t i = 0; i < W; ++i) gate[i] = probe[i] == 0.0f && geom[i] > 0.0f ? 1.0f : 0.0f;
    }
    luminance_row(I + f_lum(C) * Wp, I, C, Wp, W, p.luma);
    if (moments) {  // (l, l^2) of the radiance as given, sanitised as a 2-channel signal of its own
        float *l = I + f_m(C) * Wp, *l2 = l + Wp, *mg = I + f_mgate(C) * Wp;
        if (finite)  // the luminance of the radiance as given is that of its copy
            std::memcpy(l, I + f_lum(C) * Wp, W * sizeof(float));
        else
            luminance_row(l, rad, C, HW, W, p.luma);
        for (int64_t i = 0; i < W; ++i) {
            const float v = l[i], v2 = v * v;
            const bool ok = is_finite(v) && is_finite(v2);
            l[i] = ok ? v : 0.0f;
            l2[i] = ok ? v2 : 0.0f;
            mg[i] = ok && geom[i] > 0.0f ? 1.0f : 0.0f;
        }
    }
    float* __restrict var = I + f_var(C) * Wp;
    if (p.history != nullptr) {  // max(m2 - m1^2, 0) / min(max(history, 1), max_frames); non-finite: 0
        const float *m1 = p.moments + b * p.moments_bs + u * W, *m2 = m1 + HW, *h = history_row(p, b, u);
        const float lo = 1.0f, hi = p.max_frames;
        float* __restrict d = ws.spread.data();
        spread_row(d, m1, m2, W);
        for (int64_t i = 0; i < W; ++i) {
            const float v = d[i] / std::min(std::max(h[i], lo), hi);
            var[i] = is_finite(v) && v > 0.0f ? v : 0.0f;
        }
    } else if (p.variance != nullptr) {  // non-finite or negative counts as 0
        const float* __restrict v = p.variance + b * HW + u * W;
        for (int64_t i = 0; i < W; ++i) var[i] = is_finite(v[i]) && v[i] > 0.0f ? v[i] : 0.0f;
    }
    replicate_row(G, kGuideFields, Wp, pad, W);
    replicate_row(I, input_fields(C, false), Wp, pad, W);  // the guide, last, follows in guide_row
}

// The luminance guide of input row u, which pass 0 compares with prefilter_luminance: the luminance's mean
// over the 3x3 [1, 2, 1]^2 window weighted by the sample gate, sum k gate l / sum k gate (coordinates
// clamped: rows u - 1 and u + 1 clamped, the padded columns), l itself where no pixel of the window has a
// gate. Summed along rows first, then columns, as prefilter_variance sums, the weights 1/16 applied to the
// luminance first: the partial sums of a mean never exceed max |l| (the sum of the unweighted ones
// overflows for |l| > FLT_MAX / 16), and a power of two scales exactly, so the bits are those of the sums
// scaled after (prefilter_variance) wherever those neither overflow nor underflow. One division (the gate's sum, an integer
// up to 16, times 1/16: exact). Needs input rows u - 1 .. u + 1 (clamped) prepared.
void guide_row(const Params& p, Workspace& ws, int64_t u) {
    const int64_t C = p.C, W = p.W, H = p.H, Wp = ws.input.Wp;
    const int64_t fg = f_gate(C) * Wp, fl = f_lum(C) * Wp;
    const float* __restrict up = ws.input.row(clamp_index(u - 1, H));
    const float* __restrict mid = ws.input.row(u);
    const float* __restrict down = ws.input.row(clamp_index(u + 1, H));
    float* __restrict out = ws.input.row(u) + f_guide(C) * Wp;
    // Each row's [1, 2, 1] sums of gate * l / 16 and of the gate at column i.
    constexpr float k = 1.0f / 16.0f;
    auto sums = [fg, fl](const float* __restrict r, int64_t i, float& num, float& den) {
        const float* g = r + fg;
        const float* l = r + fl;
        num = (k * (g[i - 1] * l[i - 1]) + k * (g[i + 1] * l[i + 1])) + (2.0f * k) * (g[i] * l[i]);
        den = (g[i - 1] + g[i + 1]) + 2.0f * g[i];
    };
    for (int64_t i = 0; i < W; ++i) {
        float na, da, nb, db, nc, dc;
        sums(up, i, na, da);
        sums(mid, i, nb, db);
        sums(down, i, nc, dc);
        const float num = (na + nc) + 2.0f * nb, den = (da + dc) + 2.0f * db;
        out[i] = den > 0.0f ? num / (den * k) : mid[fl + i];
    }
    replicate_edges(out - ws.input.pad, ws.input.pad, ws.input.pad + W, Wp);
}

// A pass's output row in its ring becomes the next pass's input: sanitised (an overflowed weighted sum is
// non-finite), gated, its luminance.
void sanitise_row(const Params& p, Workspace& ws, float* row, const float* geom) {
    const int64_t C = p.C, W = p.W, Wp = ws.guides.Wp;
    float* gate = row + f_gate(C) * Wp;
    if (all_finite(row, C, Wp, W)) {  // nearly every row: nothing to zero
        for (int64_t i = 0; i < W; ++i) gate[i] = geom[i] > 0.0f ? 1.0f : 0.0f;
    } else {
        float* probe = ws.probe.data();
        nonfinite_probe(probe, row, C, Wp, W);
        for (int64_t ch = 0; ch < C; ++ch) {
            float* __restrict x = row + ch * Wp;
            for (int64_t i = 0; i < W; ++i) x[i] = probe[i] == 0.0f ? x[i] : 0.0f;
        }
        for (int64_t i = 0; i < W; ++i) gate[i] = probe[i] == 0.0f && geom[i] > 0.0f ? 1.0f : 0.0f;
    }
    luminance_row(row + f_lum(C) * Wp, row, C, Wp, W, p.luma);
    replicate_row(row, pass_fields(C), Wp, ws.guides.pad, W);
}

// ---- the chain ---------------------------------------------------------------------------------------------

std::vector<std::pair<int, int>> forward_offsets(int r) {
    std::vector<std::pair<int, int>> offsets;
    for (int dy = 0; dy <= r; ++dy)
        for (int dx = -r; dx <= r; ++dx)
            if (dy > 0 || dx > 0) offsets.emplace_back(dy, dx);
    return offsets;
}

// Builds a band's stages and rings (before any thread starts: threads never allocate).
void build_workspace(const Params& p, Workspace& ws) {
    const bool lum = p.sigma_luminance > 0.0f, moments = spatial_estimate(p);
    const int64_t C = p.C, Wv = std::max<int64_t>(p.W, kLanes);
    if (moments) {
        Stage m;
        m.cc = 2, m.s = 1, m.r = p.rv, m.reach = std::max(p.rv, 1);
        m.fx = f_m(C), m.fg = f_mgate(C);
        m.offsets = forward_offsets(p.rv);
        for (auto [dy, dx] : m.offsets) m.spatial_fwd.push_back(p.spatial_v[(dy + p.rv) * (2 * p.rv + 1) + dx + p.rv]);
        ws.stages.push_back(std::move(m));
    }
    for (int i = 0; i < p.passes; ++i) {
        Stage st;
        st.cc = C, st.s = int64_t(1) << i, st.r = p.r, st.lum = lum;
        st.var = lum && (i + 1 < p.passes || p.var_out != nullptr);
        st.reach = std::max<int64_t>(st.s * p.r, 1);
        st.fx = 0, st.fg = f_gate(C), st.fl = lum ? f_lum(C) : -1, st.fv = lum ? f_var(C) : -1;
        if (lum && i == 0 && p.prefilter) st.fl = f_guide(C);  // the luminance guide of its input
        if (p.depth_scales != nullptr) st.depth_scale = p.depth_scales[i];
        st.offsets = forward_offsets(p.r);
        for (auto [dy, dx] : st.offsets) st.spatial_fwd.push_back(p.spatial[(dy + p.r) * (2 * p.r + 1) + dx + p.r]);
        ws.stages.push_back(std::move(st));
    }
    // Rows read ahead: F of the last stage is 0, each earlier one adds its successor's reach.
    const size_t S = ws.stages.size();
    int64_t max_reach = 1;
    for (size_t j = S; j-- > 0;) {
        ws.stages[j].F = j + 1 < S ? ws.stages[j + 1].F + ws.stages[j + 1].reach : 0;
        max_reach = std::max(max_reach, ws.stages[j].reach);
    }
    const size_t first_pass = moments ? 1 : 0;
    // The input rows are read by the first stage (within +-reach of row t + F_0) and, after the moments blur,
    // by pass 0 (within +-reach of row t + F_1): from the lower of t + F_j - reach_j up to t + F_in. Pass 0's
    // luminance guide of row u needs input row u + 1: one row more ahead, where the moments blur does not
    // read that far already (guide_row runs on row t + F_in - 1).
    ws.guide = lum && p.prefilter;
    const Stage& p0 = ws.stages[first_pass];
    int64_t F_in = ws.stages[0].F + ws.stages[0].reach;
    if (ws.guide) F_in = std::max(F_in, p0.F + p0.reach + 1);
    ws.in_F = F_in;
    const int64_t pad = max_reach, Wp = Wv + 2 * pad;
    ws.guides.init(F_in + max_reach + 1, kGuideFields, Wp, pad);
    int64_t lowest = std::min(ws.stages[0].F - ws.stages[0].reach, p0.F - p0.reach);
    if (ws.guide) lowest = std::min(lowest, F_in - 2);
    ws.input.init(F_in - lowest + 1, input_fields(C, ws.guide), Wp, pad);
    ws.outs.resize(S);
    for (size_t j = 0; j < S; ++j) {
        Stage& st = ws.stages[j];
        const size_t J = st.offsets.size();
        st.gf = st.lum ? 3 : 1;
        st.g.init(st.s * st.r + 1, J * st.gf, Wp, pad);
        st.taps.resize(J);
        if (j <= first_pass) {
            st.in = &ws.input;
        } else {  // the previous pass's output ring
            ws.outs[j - 1].init(2 * st.reach + 1, pass_fields(C), Wp, pad);
            st.in = &ws.outs[j - 1];
        }
    }
    ws.probe.resize(Wp);
    if (moments) {
        ws.estimates.resize(p.H);
        ws.g_cols.resize(ws.stages[0].g.rows);
    }
    ws.m1.resize(Wv);
    ws.m2.resize(Wv);
    ws.spread.resize(Wv);
}

void run_band(const Params& p, Workspace& ws, int64_t b, int64_t y0, int64_t y1) {
    const bool lum = p.sigma_luminance > 0.0f, moments = spatial_estimate(p);
    const int64_t H = p.H, W = p.W, C = p.C, HW = H * W;
    const size_t S = ws.stages.size();
    // Rows of each stage in this band: the later stages' reaches behind y0, F_j ahead of y1.
    int64_t back = 0;
    for (size_t j = S; j-- > 0;) {
        Stage& st = ws.stages[j];
        st.start = std::max<int64_t>(0, y0 - back);
        st.end = std::min<int64_t>(H, y1 + st.F);
        back += st.reach;
    }
    const int64_t in_F = ws.in_F;
    // The first input row: the first stage's reach behind its first row; with the guide, one row behind the
    // first row pass 0 reads (its guide reads the row before).
    int64_t in_start = y0 - back;
    const Stage& p0 = ws.stages[moments ? 1 : 0];
    if (ws.guide) in_start = std::min(in_start, p0.start - p0.reach - 1);
    in_start = std::max<int64_t>(0, in_start);
    const int64_t in_end = std::min<int64_t>(H, y1 + in_F);
    std::vector<RowFn>& fns = ws.fns;
    const int64_t Wv = std::max<int64_t>(W, kLanes);
    if (moments) {
        for (int64_t v = ws.stages[0].start; v < ws.stages[0].end; ++v)
            ws.estimates[v] = row_estimates(p, b, v, W);
        for (auto& slot : ws.g_cols) slot = {std::numeric_limits<int64_t>::min(), Span{}};
    }
    int64_t t0 = in_start - in_F;
    for (size_t j = 0; j < S; ++j) t0 = std::min(t0, ws.stages[j].start - ws.stages[j].F);
    for (int64_t t = t0; t < y1; ++t) {
        const int64_t u_in = t + in_F;
        if (u_in >= in_start && u_in < in_end) {
            // The moments blur's inputs only where a row within its reach runs it.
            bool read = false;
            if (moments) {
                const Stage& m = ws.stages[0];
                const int64_t lo = std::max(u_in - m.reach, m.start), hi = std::min(u_in + m.reach + 1, m.end);
                for (int64_t v = lo; v < hi && !read; ++v) read = ws.estimates[v].lo < ws.estimates[v].hi;
            }
            input_row(p, ws, b, u_in, read);
            if (ws.guide) {  // the guide of the row before, whose rows on both sides are now in (or clamped)
                const int64_t g = u_in - 1;
                if (g >= 0 && (g == 0 || g - 1 >= in_start)) guide_row(p, ws, g);
                if (u_in == H - 1) guide_row(p, ws, u_in);
            }
        }
        for (size_t j = 0; j < S; ++j) {
            Stage& st = ws.stages[j];
            const int64_t v = t + st.F;
            if (v < st.start || v >= st.end) continue;
            RowOut<kMaxChannels> o{};
            o.x0 = 0, o.x1 = Wv;
            const bool is_moments = moments && j == 0, last = j + 1 == S;
            if (v == st.start) st.done = v - st.s * st.r - 1;
            if (is_moments) {
                // A row without a pixel that takes the spatial estimate keeps its given variance: the moments
                // blur skips it. The others run on the blocks from r columns before their first such pixel to
                // r after their last (the outputs between them read pair rows of those columns only).
                const Span e = ws.estimates[v];
                if (e.lo >= e.hi) continue;
                // Whole blocks (rows whose ranges differ by a few columns share them).
                o.x0 = std::max<int64_t>(e.lo - st.r, 0) / kLanes * kLanes;
                o.x1 = std::min<int64_t>((e.hi + st.r + kLanes - 1) / kLanes * kLanes, Wv);
                // The g rows that the taps -o of this row read back, where no earlier call wrote them on
                // these columns (the first rows of the band, after skipped rows, or narrower ones): only the
                // missing blocks (g alone has no dependence between blocks).
                for (int64_t u = v - st.s * st.r; u < v; ++u) {
                    auto& [row, cols] = ws.g_cols[ring_slot(u, st.g.rows)];
                    RowOut<kMaxChannels> g = o;
                    if (row != u || o.x1 < cols.lo || o.x0 > cols.hi) {  // none, or not adjoining: anew
                        fns[j](p, st, ws.guides, u, false, g);
                        row = u, cols = {o.x0, o.x1};
                        continue;
                    }
                    if (o.x0 < cols.lo) {
                        g.x0 = o.x0, g.x1 = cols.lo;
                        fns[j](p, st, ws.guides, u, false, g);
                        cols.lo = o.x0;
                    }
                    if (o.x1 > cols.hi) {
                        g.x0 = cols.hi, g.x1 = o.x1;
                        fns[j](p, st, ws.guides, u, false, g);
                        cols.hi = o.x1;
                    }
                }
                ws.g_cols[ring_slot(v, st.g.rows)] = {v, Span{o.x0, o.x1}};
            } else {
                // The g rows that the taps -o of this row read back, where no earlier call wrote them (the
                // first rows of the band).
                for (int64_t u = std::max(st.done + 1, v - st.s * st.r); u < v; ++u)
                    fns[j](p, st, ws.guides, u, false, o);
            }
            float* next = nullptr;
            if (is_moments) {
                o.x[0] = ws.m1.data(), o.x[1] = ws.m2.data();
            } else if (last) {
                for (int64_t ch = 0; ch < C; ++ch) o.x[ch] = p.out + (b * C + ch) * HW + v * W;
                o.var = p.var_out != nullptr ? p.var_out + b * HW + v * W : nullptr;
            } else {
                next = ws.outs[j].row(v);
                for (int64_t ch = 0; ch < C; ++ch) o.x[ch] = next + ch * ws.guides.Wp;
                o.var = next + f_var(C) * ws.guides.Wp;
            }
            fns[j](p, st, ws.guides, v, true, o);
            st.done = v;
            if (is_moments) {  // var = max(m2 - m1^2, 0), non-finite: 0, into the input row's variance
                float* var = ws.input.row(v) + f_var(C) * ws.input.Wp;
                const float* __restrict d = ws.spread.data();
                spread_row(ws.spread.data(), ws.m1.data(), ws.m2.data(), W);
                if (p.history == nullptr) {
                    for (int64_t i = 0; i < W; ++i) var[i] = is_finite(d[i]) && d[i] > 0.0f ? d[i] : 0.0f;
                } else {  // the pixels that take the estimate; the others keep the given variance
                    // A select, not a branch: short histories lie at random under a jittered camera.
                    const float* __restrict h = history_row(p, b, v);
                    const float lo = p.min_frames;
                    for (int64_t i = 0; i < W; ++i) {
                        const float own = is_finite(d[i]) && d[i] > 0.0f ? d[i] : 0.0f;
                        var[i] = h[i] >= lo ? var[i] : own;
                    }
                }
                replicate_edges(var - ws.input.pad, ws.input.pad, ws.input.pad + W, ws.input.Wp);
            } else if (next != nullptr) {
                sanitise_row(p, ws, next, ws.guides.row(v) + kGeom * ws.guides.Wp);
            }
        }
    }
}

void run(const Params& p, int threads) {
    const int64_t bands = band_count(threads, p.H);
    std::vector<Workspace> spaces(bands);
    for (auto& ws : spaces) {
        build_workspace(p, ws);
        for (const Stage& st : ws.stages) ws.fns.push_back(pick_row(st, p.sigma_normal));
    }
    run_bands(bands, [&](int64_t t) {
        const int64_t y0 = band_start(t, bands, p.H), y1 = band_start(t + 1, bands, p.H);
        for (int64_t b = 0; b < p.B; ++b) run_band(p, spaces[t], b, y0, y1);
    });
}

}  // namespace

extern "C" {

// Returns 0 on success, 1 for invalid sizes or options, 2 when memory or threads could not be had.
// At most one of variance and moments; history with moments (their batch strides in floats: each image's
// planes contiguous, so views of a larger batch need no copy); exclude: a 0/1 byte plane or null.
int ssgi_atrous_f32(const float* x, const float* depth, const float* normal, const float* variance,
                    const float* moments, const float* history, int64_t moments_bs, int64_t history_bs,
                    float min_frames, float max_frames, const uint8_t* exclude, float* out, float* var_out,
                    int64_t B, int64_t C, int64_t H, int64_t W,
                    int passes, int r, int rv, const float* spatial, const float* spatial_v, float inv_sigma_depth,
                    float sigma_normal, float sigma_luminance, float eps, const float* luma,
                    const float* depth_scales, int prefilter_luminance, int threads) {
    if (B < 1 || C < 1 || C > kMaxChannels || H < 1 || W < 1 || passes < 1 || passes > 16 || r < 0 || rv < 0 ||
        threads < 1 || squarings(sigma_normal) < -1 || (variance != nullptr && moments != nullptr) ||
        ((moments == nullptr) != (history == nullptr)) || !(max_frames >= 1.0f) ||
        (prefilter_luminance != 0 && !(sigma_luminance > 0.0f)))
        return 1;
    for (int i = 0; depth_scales != nullptr && i < passes; ++i)
        if (!(depth_scales[i] >= 0.0f && depth_scales[i] <= 1.0f)) return 1;
    const Params p{x,         depth,      normal,     variance,  moments,         history,      moments_bs,
                   history_bs, min_frames, max_frames, exclude,   out,             var_out,      B,
                   C,          H,          W,          passes,    r,               rv,           spatial,
                   spatial_v,  inv_sigma_depth * kLog2e, sigma_normal, sigma_luminance, eps,       luma,
                   depth_scales, prefilter_luminance != 0};
    advise_huge_pages(out, static_cast<size_t>(B * C * H * W) * sizeof(float));  // a fresh tensor
    return guarded([&] { run(p, threads); });
}

}  // extern "C"
