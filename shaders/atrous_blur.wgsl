// One pass of the variance-guided edge-aware a-trous filter: the WGSL twin of torch_ssgi/atrous.py.
// Composed after common.wgsl. Host: torch_ssgi/wgpu/atrous.py; bindings declared once in
// torch_ssgi/wgpu/_bindings.py (ATROUS_BINDINGS, ATROUS_PARAMS), checked by tests/test_wgpu_bindings.py.
//
// For pixel p and every tap q = p + step * o, o in [-r, r]^2 (coordinates clamped to the image):
//   w(p, q) = exp(-|o|^2 / (2 sigma_spatial^2) - |d(q) - d(p)| / sigma_depth * depth_scale
//                 - |l(q) - l(p)| / (sigma_luminance * sqrt(g3(var)(p)) + LUMINANCE_EPS))
//             * max(dot(n(p), n(q)), 0)^sigma_normal
//   out(p)  = sum w x(q) / sum w;   var_out(p) = sum w^2 var(q) / (sum w)^2
// g3 is the 3x3 [1, 2, 1]^2 / 16 blur of the variance. use_luminance == 0 drops the luminance term.
// depth_scale: 2^(-i depth_step_power) for pass i, float32 from the host (torch_ssgi.atrous.depth_scales);
// 1 leaves today's bits (x * 1 is exact, fused or not). use_guide != 0 (pass 0 with prefilter_luminance):
// l is read from guide_tex, the luminance guide that luminance_guide.wgsl wrote, at the centre and at
// every tap; otherwise guide_tex is bound but never read.
// Hard cases as torch_ssgi/bilateral.py (and this pass's torch twin): a sample with non-finite radiance or no
// geometry gives no weight; a pixel without geometry, or whose weight sum is below the smallest normal
// float32, keeps its own value (0 where non-finite) and its own variance. Outputs are float32 (rgba32float,
// r32float): passes chain at full precision.

struct AtrousParams {
    size: vec2<u32>,         // offset  0
    radius: u32,             // offset  8: kernel_size / 2
    step: u32,               // offset 12: 2^pass
    sigma_spatial: f32,      // offset 16
    inv_sigma_depth: f32,    // offset 20: float32(1 / sigma_depth), as the torch core
    sigma_normal: f32,       // offset 24
    sigma_luminance: f32,    // offset 28
    channels: u32,           // offset 32: C (1..4): luminance is Rec.709 for 3, else the channel mean
    use_luminance: u32,      // offset 36
    depth_scale: f32,        // offset 40: the factor of this pass's depth differences
    use_guide: u32,          // offset 44: 48 bytes
}

const LUMINANCE_EPS: f32 = 1e-6;
const ATROUS_NORMAL_EPS_SQ: f32 = 1e-12;

@group(0) @binding(0) var input_tex: texture_2d<f32>;
@group(0) @binding(1) var depth_tex: texture_2d<f32>;
@group(0) @binding(2) var normal_tex: texture_2d<f32>;
@group(0) @binding(3) var variance_tex: texture_2d<f32>;
@group(0) @binding(4) var output_tex: texture_storage_2d<rgba32float, write>;
@group(0) @binding(5) var variance_out: texture_storage_2d<r32float, write>;
@group(0) @binding(6) var<uniform> params: AtrousParams;
@group(0) @binding(7) var guide_tex: texture_2d<f32>;

struct Tap {
    radiance: vec4<f32>, // 0 where not finite
    depth: f32,          // depth / sigma_depth, 0 where not finite
    normal: vec3<f32>,   // normalised, 0 where not finite
    lum: f32,            // the luminance the luminance term compares (the guide's with use_guide)
    geometry: bool,
    gate: f32,
}

fn load_tap(p: vec2<i32>) -> Tap {
    let x = textureLoad(input_tex, p, 0);
    let d_raw = textureLoad(depth_tex, p, 0).x;
    let n_raw = textureLoad(normal_tex, p, 0).xyz;
    let x_ok = all_finite4(x);
    let d_ok = is_finite(d_raw);
    let n_ok = all_finite3(n_raw);
    let n = select(vec3<f32>(0.0), n_raw, n_ok);
    var t: Tap;
    t.radiance = select(vec4<f32>(0.0), x, x_ok);
    t.depth = select(0.0, d_raw, d_ok) * params.inv_sigma_depth;
    t.normal = n * inverseSqrt(max(dot(n, n), ATROUS_NORMAL_EPS_SQ));
    if (params.use_guide != 0u) {
        t.lum = textureLoad(guide_tex, p, 0).x;
    } else {
        t.lum = luminance_of(t.radiance, params.channels);
    }
    t.geometry = d_ok && n_ok;
    t.gate = select(0.0, 1.0, t.geometry && x_ok);
    return t;
}

fn normal_weight(c: f32) -> f32 {
    if (params.sigma_normal == 0.0) {
        return 1.0;
    }
    return select(0.0, pow(max(c, F32_MIN_NORMAL), params.sigma_normal), c > 0.0);
}

@compute @workgroup_size(16, 16)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let size = params.size;
    if (gid.x >= size.x || gid.y >= size.y) {
        return;
    }
    let p = vec2<i32>(gid.xy);
    let centre = load_tap(p);
    let own_var = textureLoad(variance_tex, p, 0).x;
    var result = centre.radiance;
    var var_result = own_var;
    if (centre.geometry) {
        var inv_scale = 0.0;
        if (params.use_luminance != 0u) {
            var g = 0.0;
            for (var dy = -1; dy <= 1; dy = dy + 1) {
                for (var dx = -1; dx <= 1; dx = dx + 1) {
                    let k = f32((2 - abs(dy)) * (2 - abs(dx))) / 16.0;
                    g = g + k * textureLoad(variance_tex, clamp_coord(p + vec2<i32>(dx, dy), size), 0).x;
                }
            }
            let sd = select(0.0, sqrt(g), g > 0.0);
            inv_scale = 1.0 / (params.sigma_luminance * sd + LUMINANCE_EPS);
        }
        let r = i32(params.radius);
        let s = i32(params.step);
        let inv_two_s2 = 1.0 / (2.0 * params.sigma_spatial * params.sigma_spatial);
        var num = vec4<f32>(0.0);
        var den = 0.0;
        var vacc = 0.0;
        for (var oy = -r; oy <= r; oy = oy + 1) {
            for (var ox = -r; ox <= r; ox = ox + 1) {
                let q = clamp_coord(p + vec2<i32>(ox, oy) * s, size);
                let t = load_tap(q);
                let logw = -f32(ox * ox + oy * oy) * inv_two_s2
                    - abs(t.depth - centre.depth) * params.depth_scale
                    - abs(t.lum - centre.lum) * inv_scale;
                let w = exp(logw) * normal_weight(dot(centre.normal, t.normal)) * t.gate;
                num = num + t.radiance * w;
                den = den + w;
                vacc = vacc + w * w * textureLoad(variance_tex, q, 0).x;
            }
        }
        if (den >= F32_MIN_NORMAL) {
            result = num / den;
            // Two divisions: den * den underflows to 0 for den < 1e-19, which gave 0 / 0.
            var_result = vacc / den / den;
        }
    }
    textureStore(output_tex, p, result);
    textureStore(variance_out, p, vec4<f32>(var_result, 0.0, 0.0, 0.0));
}
