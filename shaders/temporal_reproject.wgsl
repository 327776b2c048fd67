// Temporal accumulation under motion (the "moving mode"): the WGSL twin of torch_ssgi/temporal.py
// (_accumulate_moving), torch_ssgi/reprojection.py (reproject) and torch_ssgi/clamping.py (clip_box,
// clip_history). Composed after common.wgsl (see that file). Host: torch_ssgi/wgpu/reproject.py; binding
// indices are declared once in torch_ssgi/wgpu/_bindings.py and tests/test_wgpu_bindings.py checks this
// file against it.
//
// Per pixel p (centre p + 0.5), with m = motion(p) (backward motion in pixels, prev_pixel = pixel + m):
// 1. Current sample: valid when all four channels are finite (the host pads C < 4 with zeros); an invalid
//    sample reads as 0. Current normal n = n_raw / max(|n_raw|, 1e-6) (a non-finite normal is the zero
//    vector); the pixel has geometry when its depth d is finite and |n|^2 > 0.25 (sky has none).
// 2. Reprojection (skipped on the first frame, history_empty = 1): u = p + m (float32, exactly torch's
//    xs + motion), taps floor(u) + {0,1}^2 in the order (0,0) (1,0) (0,1) (1,1), bilinear weights
//    (1 - f or f) products. A tap is accepted when
//      motion is finite (both components), the tap lies in [0, W-1] x [0, H-1] (no clamping),
//      its history is filled (not NaN), and
//      geometry here:    the tap had geometry, |d_prev - d| <= depth_threshold * |d|, dot(n_prev, n) >= normal_threshold
//      no geometry here: the tap had no geometry either (no depth / normal test).
//    Accepted weights are renormalised over radiance and history length; below MIN_ACCEPTED_WEIGHT (0.01)
//    the pixel is disoccluded: history empty (NaN), length 0.
// 3. start = reprojected history, or the current sample where there is none.
// 4. Clamping (clamp_history = 1): the box mean -+ clamp_gamma * std over the valid samples of the 3x3
//    neighbourhood (coordinates clamped: replicate borders), computed as torch's avg_pool2d: sums in
//    row-major order divided by 9, mean = sum(x v) / 9 / max(sum(v) / 9, 1e-6), E[x^2] likewise,
//    std = sqrt(max(E[x^2] - mean^2, 0) + 1e-12), widened to contain the current sample (the mean where the
//    sample is invalid). In YCoCg when ycocg = 1 and channels == 3, else per channel. start is clipped into
//    the box in that space and converted back.
// 5. alpha = max(blend_factor, 1 / (n + 1)) with the reprojected length n (history_length = 1), else
//    blend_factor; blended = lerp(start, current, alpha) in torch's CPU form (see lerp_fma).
// 6. valid sample:   new history = blended, new length = min(n + 1, max_history);
//    invalid sample: new history = the reprojected history (NaN if none), new length = n.
//    New aux = (d where the pixel has geometry else NaN, n). Output = new history with NaN -> 0, rounded
//    to float16 after clamping to +-65504 (to_f16_store).
//
// Textures: every history texture is float32 (rgba32float / r32float), as the torch history, so the two
// agree to float32 rounding; the host ping-pongs two sets (prev_* read, *_out written). Only output_tex
// is rgba16float. History layout: prev_history_tex = radiance (C <= 4 channels, NaN in every channel =
// empty), prev_aux_tex = (depth, normal.xyz) of the previous frame, prev_length_tex.r = history length.

// Uniform layout (48 bytes, three 16-byte rows; host packing: _bindings.py REPROJECT_PARAMS).
struct ReprojectParams {
    size: vec2<u32>,          // offset  0: image width, height (the bounds test, the taps, the clamp box)
    blend_factor: f32,        // offset  8: weight of the current frame, in [0, 1]
    history_empty: u32,       // offset 12: 1 on the first frame after construction / reset: no history read
    history_length: u32,      // offset 16: 1: alpha = max(blend_factor, 1 / (n + 1))
    max_history: f32,         // offset 20: cap of the history length, >= 1
    clamp_history: u32,       // offset 24: 1: clip the history to the current neighbourhood
    clamp_gamma: f32,         // offset 28: half-width of the clip box in standard deviations, > 0
    ycocg: u32,               // offset 32: 1: clip in YCoCg (applied only when channels == 3)
    depth_threshold: f32,     // offset 36: relative depth tolerance of a tap, > 0
    normal_threshold: f32,    // offset 40: minimum cosine between a tap's normal and the current one
    channels: u32,            // offset 44: C, 1..4 (the rest of the texel is zero padding)
}

@group(0) @binding(0) var current_tex: texture_2d<f32>;
@group(0) @binding(1) var motion_tex: texture_2d<f32>;
@group(0) @binding(2) var depth_tex: texture_2d<f32>;
@group(0) @binding(3) var normal_tex: texture_2d<f32>;
@group(0) @binding(4) var prev_history_tex: texture_2d<f32>;
@group(0) @binding(5) var prev_aux_tex: texture_2d<f32>;
@group(0) @binding(6) var prev_length_tex: texture_2d<f32>;
@group(0) @binding(7) var output_tex: texture_storage_2d<rgba16float, write>;
@group(0) @binding(8) var<uniform> params: ReprojectParams;
@group(0) @binding(9) var history_out: texture_storage_2d<rgba32float, write>;
@group(0) @binding(10) var aux_out: texture_storage_2d<rgba32float, write>;
@group(0) @binding(11) var length_out: texture_storage_2d<r32float, write>;

// torch_ssgi.reprojection.MIN_ACCEPTED_WEIGHT.
const MIN_ACCEPTED_WEIGHT: f32 = 0.01;
// |n| is clamped below at 1e-6 (torch_ssgi.bilateral.NORMAL_EPS), i.e. |n|^2 at 1e-12 (as bilateral_blur.wgsl).
const NORMAL_EPS_SQ: f32 = 1e-12;
// torch_ssgi.clamping.VARIANCE_EPS, and the floor of the valid fraction of the 3x3 box.
const VARIANCE_EPS: f32 = 1e-12;
const BOX_MIN_FRACTION: f32 = 1e-6;

// Explicit sums (torch sums the three products left to right; dot() leaves the order to the compiler).
fn dot3(a: vec3<f32>, b: vec3<f32>) -> f32 {
    return a.x * b.x + a.y * b.y + a.z * b.z;
}

// torch_ssgi.reprojection.unit_normals: n / max(|n|, 1e-6), a non-finite normal becomes the zero vector.
// 1 / sqrt as torch's rsqrt on the CPU (inverseSqrt may be an approximation).
fn unit_normal(n_raw: vec3<f32>) -> vec3<f32> {
    let n = select(vec3<f32>(0.0), n_raw, all_finite3(n_raw));
    return n * (1.0 / sqrt(max(dot3(n, n), NORMAL_EPS_SQ)));
}

// torch_ssgi.reprojection.geometry_mask: finite depth and a non-zero (normalised) normal.
fn has_geometry(d: f32, n: vec3<f32>) -> bool {
    return is_finite(d) && dot3(n, n) > 0.25;
}

// torch.lerp(a, b, w) as the vectorised CPU kernel computes it: fma(w, b - a, a) for |w| < 0.5, else
// fma(w - 1, b - a, b) (exact at w = 0 and w = 1).
fn lerp_fma(a: vec4<f32>, b: vec4<f32>, w: f32) -> vec4<f32> {
    if (abs(w) < 0.5) {
        return fma(vec4<f32>(w), b - a, a);
    }
    return fma(vec4<f32>(w - 1.0), b - a, b);
}

// torch_ssgi.clamping.rgb_to_ycocg / ycocg_to_rgb on xyz (w is padding and passes through), with torch's
// evaluation order.
fn rgb_to_ycocg(c: vec4<f32>) -> vec4<f32> {
    return vec4<f32>(
        0.25 * c.x + 0.5 * c.y + 0.25 * c.z,
        0.5 * (c.x - c.z),
        -0.25 * c.x + 0.5 * c.y - 0.25 * c.z,
        c.w,
    );
}

fn ycocg_to_rgb(c: vec4<f32>) -> vec4<f32> {
    return vec4<f32>(c.x + c.y - c.z, c.x + c.z, c.x - c.y - c.z, c.w);
}

fn to_space(c: vec4<f32>, ycocg: bool) -> vec4<f32> {
    return select(c, rgb_to_ycocg(c), ycocg);
}

fn from_space(c: vec4<f32>, ycocg: bool) -> vec4<f32> {
    return select(c, ycocg_to_rgb(c), ycocg);
}

// The reprojected history at p: radiance (NaN = none) and history length (0 = none).
struct Reprojected {
    radiance: vec4<f32>,
    length: f32,
}

fn reproject(p: vec2<i32>, d: f32, n: vec3<f32>, geom: bool) -> Reprojected {
    var r: Reprojected;
    r.radiance = quiet_nan4();
    r.length = 0.0;
    let m_raw = textureLoad(motion_tex, p, 0).xy;
    if (!all((bitcast<vec2<u32>>(m_raw) & vec2<u32>(F32_EXP_MASK)) != vec2<u32>(F32_EXP_MASK))) {
        return r; // non-finite motion: all four taps rejected, never propagated
    }
    let u = vec2<f32>(p) + m_raw;
    let base = floor(u);
    let f = u - base;
    let last = vec2<f32>(params.size) - vec2<f32>(1.0);
    var acc = vec4<f32>(0.0);
    var acc_length = 0.0;
    var wsum = 0.0;
    for (var oy = 0; oy < 2; oy = oy + 1) {
        for (var ox = 0; ox < 2; ox = ox + 1) {
            let t = base + vec2<f32>(f32(ox), f32(oy));
            let w = select(1.0 - f.x, f.x, ox == 1) * select(1.0 - f.y, f.y, oy == 1);
            // Tested in float before any conversion, so a huge motion never reaches i32().
            if (any(t < vec2<f32>(0.0)) || any(t > last)) {
                continue; // off screen
            }
            let q = vec2<i32>(t);
            let prev = textureLoad(prev_history_tex, q, 0);
            if (is_nan4(prev).x) {
                continue; // empty
            }
            let aux = textureLoad(prev_aux_tex, q, 0);
            let prev_geom = has_geometry(aux.x, aux.yzw);
            var same_surface = !prev_geom;
            if (geom) {
                let depth_ok = abs(aux.x - d) <= params.depth_threshold * abs(d);
                let normal_ok = dot3(aux.yzw, n) >= params.normal_threshold;
                same_surface = prev_geom && depth_ok && normal_ok;
            }
            if (!same_surface) {
                continue;
            }
            acc = acc + w * prev;
            acc_length = acc_length + w * textureLoad(prev_length_tex, q, 0).x;
            wsum = wsum + w;
        }
    }
    if (wsum >= MIN_ACCEPTED_WEIGHT) {
        r.radiance = acc / wsum;
        r.length = acc_length / wsum;
    }
    return r;
}

// clamping.clip_box + clip_history: start clipped into the valid 3x3 box of the current frame.
fn clip_to_neighbourhood(start: vec4<f32>, p: vec2<i32>, cur: vec4<f32>, valid: bool, size: vec2<u32>) -> vec4<f32> {
    let ycocg = params.ycocg != 0u && params.channels == 3u;
    var sum_v = 0.0;
    var sum_x = vec4<f32>(0.0);
    var sum_xx = vec4<f32>(0.0);
    for (var dy = -1; dy <= 1; dy = dy + 1) {
        for (var dx = -1; dx <= 1; dx = dx + 1) {
            let s = textureLoad(current_tex, clamp_coord(p + vec2<i32>(dx, dy), size), 0);
            let ok = all_finite4(s);
            let v = select(0.0, 1.0, ok);
            let x = to_space(select(vec4<f32>(0.0), s, ok), ycocg);
            let xv = x * v;
            sum_v = sum_v + v;
            sum_x = sum_x + xv;
            sum_xx = sum_xx + x * xv;
        }
    }
    let safe = max(sum_v / 9.0, BOX_MIN_FRACTION);
    let mean = (sum_x / 9.0) / safe;
    let second = (sum_xx / 9.0) / safe;
    let sigma = sqrt(max(second - mean * mean, vec4<f32>(0.0)) + VARIANCE_EPS);
    let own = select(mean, to_space(cur, ycocg), valid);
    let low = min(mean - params.clamp_gamma * sigma, own);
    let high = max(mean + params.clamp_gamma * sigma, own);
    return from_space(min(max(to_space(start, ycocg), low), high), ycocg);
}

@compute @workgroup_size(16, 16)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let size = params.size;
    if (gid.x >= size.x || gid.y >= size.y) {
        return;
    }
    let p = vec2<i32>(gid.xy);
    let cur_raw = textureLoad(current_tex, p, 0);
    let valid = all_finite4(cur_raw);
    let cur = select(vec4<f32>(0.0), cur_raw, valid);
    let d = textureLoad(depth_tex, p, 0).x;
    let n = unit_normal(textureLoad(normal_tex, p, 0).xyz);
    let geom = has_geometry(d, n);

    var history: Reprojected;
    history.radiance = quiet_nan4();
    history.length = 0.0;
    if (params.history_empty == 0u) {
        history = reproject(p, d, n, geom);
    }
    let has_history = !is_nan4(history.radiance).x;
    var start = select(cur, history.radiance, has_history);
    if (params.clamp_history != 0u) {
        start = clip_to_neighbourhood(start, p, cur, valid, size);
    }
    var alpha = params.blend_factor;
    if (params.history_length != 0u) {
        alpha = max(1.0 / (history.length + 1.0), params.blend_factor);
    }
    var new_radiance = history.radiance;
    var new_length = history.length;
    if (valid) {
        new_radiance = lerp_fma(start, cur, alpha);
        new_length = min(history.length + 1.0, params.max_history);
    }
    textureStore(history_out, p, new_radiance);
    textureStore(length_out, p, vec4<f32>(new_length, 0.0, 0.0, 0.0));
    textureStore(aux_out, p, vec4<f32>(select(bitcast<f32>(F32_QUIET_NAN_BITS), d, geom), n));
    // nan_to_num: a pixel without history and without a valid sample outputs 0.
    let out = select(new_radiance, vec4<f32>(0.0), is_nan4(new_radiance));
    textureStore(output_tex, p, to_f16_store(out));
}
