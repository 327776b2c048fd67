// Edge-aware (cross) bilateral blur guided by depth and normals: the WGSL twin of torch_ssgi/bilateral.py.
// Composed after common.wgsl (see that file). Host: torch_ssgi/wgpu/bilateral.py; binding indices are
// declared once in torch_ssgi/wgpu/_bindings.py and tests/test_wgpu_bindings.py checks this file against it.
//
// For pixel p and every q of the (2r+1)^2 window (coordinates clamped to the image):
//   w(p, q) = exp(-|q - p|^2 / (2 sigma_spatial^2)) * exp(-|d(q) - d(p)| / sigma_depth)
//             * max(dot(n(p), n(q)), 0)^sigma_normal
//   out(p)  = sum_q w(p, q) x(q) / sum_q w(p, q)
// Hard cases, exactly as the torch module docstring states them:
//   * normals are normalised as n / max(|n|, 1e-6); a zero normal stays zero (dot 0 -> no weight when
//     sigma_normal > 0). sigma_normal == 0: the normal term is exactly 1; cos <= 0: the term is exactly 0
//     (WGSL pow(0, y) is undefined, so neither case goes through pow).
//   * non-finite depth or normal: the pixel has no geometry, gives no weight, and outputs its own radiance.
//   * non-finite radiance (any channel): the sample gives no weight; its own output is filtered from its
//     neighbours.
//   * a weight sum below the smallest normal float32 falls back to the centre value (non-finite -> 0).
//   * the output is clamped to +-65504 before the rgba16float store, never written as inf.

// Uniform layout (32 bytes). Uniform buffers bind in 16-byte rows: the struct is padded to a multiple of
// 16 bytes, and every member is a 4-byte scalar or an 8-byte vec2 at an 8-aligned offset, so the host's
// packing (torch_ssgi/wgpu/_bindings.py BLUR_PARAMS) has no implicit gaps.
struct BlurParams {
    size: vec2<u32>,        // offset  0: image width, height (the bounds test and the clamp box)
    radius: u32,            // offset  8: kernel_size / 2
    _pad0: u32,             // offset 12: keeps sigma_spatial at 16 (unused)
    sigma_spatial: f32,     // offset 16
    inv_sigma_depth: f32,   // offset 20: 1 / sigma_depth, rounded to float32 once on the host as torch does
    sigma_normal: f32,      // offset 24
    _pad1: u32,             // offset 28: pads the struct to 32 bytes (two 16-byte rows)
}

// How the normal term max(c, 0)^sigma_normal is evaluated, fixed when the pipeline is created (a
// pipeline-overridable constant; the host compiles one pipeline per mode and caches it):
//   0                : sigma_normal == 0, the term is exactly 1 (normals ignored);
//   1 ..= 1024       : sigma_normal is this integer: repeated squaring, resolved at pipeline creation
//                      into the same multiplies as torch_ssgi.bilateral._int_power (a runtime loop over
//                      the exponent's bits cost ~40% of the pass on lavapipe);
//   NORMAL_POW_FLOAT : any other sigma_normal: pow() with params.sigma_normal.
override NORMAL_POWER: u32 = 16u;
// The kernel radius, kernel_size / 2, fixed when the pipeline is created (one pipeline per radius, cached
// like NORMAL_POWER) so that the window loops have constant bounds. params.radius holds the same value.
override RADIUS: i32 = 2;
const NORMAL_POW_FLOAT: u32 = 0xffffffffu;
// |n| is clamped below at 1e-6 (torch_ssgi.bilateral.NORMAL_EPS), i.e. |n|^2 at 1e-12.
const NORMAL_EPS_SQ: f32 = 1e-12;

@group(0) @binding(0) var input_tex: texture_2d<f32>;
@group(0) @binding(1) var depth_tex: texture_2d<f32>;
@group(0) @binding(2) var normal_tex: texture_2d<f32>;
@group(0) @binding(3) var output_tex: texture_storage_2d<rgba16float, write>;
@group(0) @binding(4) var<uniform> params: BlurParams;

// A prepared sample: what the torch core's _prepare makes of one pixel.
struct Sample {
    radiance: vec4<f32>, // the radiance, 0 where any channel is not finite (the fallback value x0)
    guide: vec4<f32>,    // (depth / sigma_depth, normalised normal); 0 where depth / normal is not finite
    geometry: bool,      // finite depth and finite normal
    gate: f32,           // 1 when the sample gives weight (geometry and finite radiance), else 0
}

fn load_sample(p: vec2<i32>) -> Sample {
    let x = textureLoad(input_tex, p, 0);
    let d_raw = textureLoad(depth_tex, p, 0).x;
    let n_raw = textureLoad(normal_tex, p, 0).xyz;
    let x_ok = all_finite4(x);
    let d_ok = is_finite(d_raw);
    let n_ok = all_finite3(n_raw);
    let n = select(vec3<f32>(0.0), n_raw, n_ok);
    var s: Sample;
    s.radiance = select(vec4<f32>(0.0), x, x_ok);
    s.guide = vec4<f32>(
        select(0.0, d_raw, d_ok) * params.inv_sigma_depth,
        n * inverseSqrt(max(dot(n, n), NORMAL_EPS_SQ)),
    );
    s.geometry = d_ok && n_ok;
    s.gate = select(0.0, 1.0, s.geometry && x_ok);
    return s;
}

// max(c, 0)^sigma_normal with the torch core's special cases (see NORMAL_POWER). No branch depends on
// the pixel: WGSL pow(0, y) is undefined, so c <= 0 is selected to 0 rather than passed to pow().
fn normal_term(c: f32) -> f32 {
    if (NORMAL_POWER == 0u) {
        return 1.0;
    }
    if (NORMAL_POWER == NORMAL_POW_FLOAT) {
        return select(0.0, pow(max(c, F32_MIN_NORMAL), params.sigma_normal), c > 0.0);
    }
    // Repeated squaring over the bits of NORMAL_POWER, written out: every condition is a constant, so
    // only the multiplies the exponent needs are compiled (the shader compiler did not unroll a loop).
    // 0^e = 0 for e >= 1, so max(c, 0) needs no special case here.
    var base = max(c, 0.0);
    var result = 1.0;
    if ((NORMAL_POWER & 1u) != 0u) { result = result * base; }
    if (NORMAL_POWER >= 2u) { base = base * base; if ((NORMAL_POWER & 2u) != 0u) { result = result * base; } }
    if (NORMAL_POWER >= 4u) { base = base * base; if ((NORMAL_POWER & 4u) != 0u) { result = result * base; } }
    if (NORMAL_POWER >= 8u) { base = base * base; if ((NORMAL_POWER & 8u) != 0u) { result = result * base; } }
    if (NORMAL_POWER >= 16u) { base = base * base; if ((NORMAL_POWER & 16u) != 0u) { result = result * base; } }
    if (NORMAL_POWER >= 32u) { base = base * base; if ((NORMAL_POWER & 32u) != 0u) { result = result * base; } }
    if (NORMAL_POWER >= 64u) { base = base * base; if ((NORMAL_POWER & 64u) != 0u) { result = result * base; } }
    if (NORMAL_POWER >= 128u) { base = base * base; if ((NORMAL_POWER & 128u) != 0u) { result = result * base; } }
    if (NORMAL_POWER >= 256u) { base = base * base; if ((NORMAL_POWER & 256u) != 0u) { result = result * base; } }
    if (NORMAL_POWER >= 512u) { base = base * base; if ((NORMAL_POWER & 512u) != 0u) { result = result * base; } }
    if (NORMAL_POWER >= 1024u) { base = base * base; if ((NORMAL_POWER & 1024u) != 0u) { result = result * base; } }
    return result;
}

// w(p, q) of two prepared guides at squared pixel distance r2. The spatial and depth factors share one
// exp: exp(-a) * exp(-b) = exp(-(a + b)), equal to the torch product within float32 rounding.
fn pair_weight(centre: vec4<f32>, q: vec4<f32>, r2: f32, inv_two_s2: f32) -> f32 {
    return exp(-(r2 * inv_two_s2) - abs(q.x - centre.x)) * normal_term(dot(centre.yzw, q.yzw));
}

// Each invocation blurs a block of COLS x ROWS pixels, (x0 .. x0 + COLS - 1, y0 .. y0 + ROWS - 1), and
// slides the window over it: the (COLS + 2r) x (ROWS + 2r) samples the block needs are loaded and
// prepared once each, not once per pixel (2 x 4, r = 2: 48 samples for 8 pixels instead of 200; on
// lavapipe the texture loads were most of the pass). A pixel's sum still runs over dy, then dx,
// ascending, so its result is bit for bit that of one invocation per pixel. The host dispatches
// ceil(width / (16 COLS)) x ceil(height / (16 ROWS)) workgroups of 16 x 16 invocations
// (torch_ssgi/wgpu/bilateral.py BLOCK, checked against these constants by the tests).
const COLS: i32 = 2;
const ROWS: i32 = 4;
const BLOCK: i32 = COLS * ROWS;

@compute @workgroup_size(16, 16)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let size = vec2<i32>(params.size);
    let x0 = i32(gid.x) * COLS;
    let y0 = i32(gid.y) * ROWS;
    if (x0 >= size.x || y0 >= size.y) {
        return;
    }
    let inv_two_s2 = 1.0 / (2.0 * params.sigma_spatial * params.sigma_spatial);
    // The block's centre pixels (index i = row * COLS + column), hoisted out of the window loops: their
    // guides, fallback values and geometry flags, and the running sums.
    var guide: array<vec4<f32>, BLOCK>;
    var fallback: array<vec4<f32>, BLOCK>;
    var geometry: array<bool, BLOCK>;
    var num: array<vec4<f32>, BLOCK>;
    var den: array<f32, BLOCK>;
    for (var i = 0; i < BLOCK; i = i + 1) {
        let c = load_sample(clamp_coord(vec2<i32>(x0 + i % COLS, y0 + i / COLS), params.size));
        guide[i] = c.guide;
        fallback[i] = c.radiance; // the centre value, 0 where it is not finite
        geometry[i] = c.geometry;
        num[i] = vec4<f32>(0.0);
        den[i] = 0.0;
    }
    // RADIUS, COLS and ROWS are constants when the pipeline is created: the loop over the block has a
    // constant trip count and is unrolled, so the per-pixel arrays are indexed by constants (registers,
    // not memory). Every test below depends on the loop counters only, never on the pixel's data.
    for (var ry = -RADIUS; ry < ROWS + RADIUS; ry = ry + 1) {
        for (var rx = -RADIUS; rx < COLS + RADIUS; rx = rx + 1) {
            let s = load_sample(clamp_coord(vec2<i32>(x0 + rx, y0 + ry), params.size));
            for (var i = 0; i < BLOCK; i = i + 1) {
                let dx = rx - i % COLS;
                let dy = ry - i / COLS;
                if (abs(dx) > RADIUS || abs(dy) > RADIUS) {
                    continue;
                }
                // A gated-out sample has finite, sanitised values, so w * 0 adds exactly 0 (no branch).
                let w = pair_weight(guide[i], s.guide, f32(dx * dx + dy * dy), inv_two_s2) * s.gate;
                num[i] = num[i] + s.radiance * w;
                den[i] = den[i] + w;
            }
        }
    }
    for (var i = 0; i < BLOCK; i = i + 1) {
        let q = vec2<i32>(x0 + i % COLS, y0 + i / COLS);
        if (q.x < size.x && q.y < size.y) {
            // No geometry keeps the centre value, and so does a weight sum that underflowed or got no
            // weight (never 0 / 0: the quotient is computed but not selected then).
            let ok = geometry[i] && den[i] >= F32_MIN_NORMAL;
            textureStore(output_tex, q, to_f16_store(select(fallback[i], num[i] / den[i], ok)));
        }
    }
}
