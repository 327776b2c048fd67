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
    normal_power: u32,      // offset 12: sigma_normal as an integer exponent (1..1024) or NO_INT_POWER
    sigma_spatial: f32,     // offset 16
    inv_sigma_depth: f32,   // offset 20: 1 / sigma_depth, rounded to float32 once on the host as torch does
    sigma_normal: f32,      // offset 24
    _pad: u32,              // offset 28: pads the struct to 32 bytes (two 16-byte rows)
}

// normal_power when sigma_normal is not an integer in [1, 1024]: the term goes through pow().
const NO_INT_POWER: u32 = 0xffffffffu;
// |n| is clamped below at 1e-6 (torch_ssgi.bilateral.NORMAL_EPS), i.e. |n|^2 at 1e-12.
const NORMAL_EPS_SQ: f32 = 1e-12;

@group(0) @binding(0) var input_tex: texture_2d<f32>;
@group(0) @binding(1) var depth_tex: texture_2d<f32>;
@group(0) @binding(2) var normal_tex: texture_2d<f32>;
@group(0) @binding(3) var output_tex: texture_storage_2d<rgba16float, write>;
@group(0) @binding(4) var<uniform> params: BlurParams;

struct Guide {
    depth: f32,        // depth / sigma_depth, 0 where the depth is not finite
    normal: vec3<f32>, // normalised normal, 0 where any component is not finite
    geometry: bool,    // finite depth and finite normal
}

fn load_guide(p: vec2<i32>) -> Guide {
    let d_raw = textureLoad(depth_tex, p, 0).x;
    let n_raw = textureLoad(normal_tex, p, 0).xyz;
    let d_ok = is_finite(d_raw);
    let n_ok = all_finite3(n_raw);
    let n = select(vec3<f32>(0.0), n_raw, n_ok);
    var g: Guide;
    g.depth = select(0.0, d_raw, d_ok) * params.inv_sigma_depth;
    g.normal = n * inverseSqrt(max(dot(n, n), NORMAL_EPS_SQ));
    g.geometry = d_ok && n_ok;
    return g;
}

// max(c, 0)^sigma_normal with the torch core's special cases and its evaluation order.
fn normal_term(c: f32) -> f32 {
    if (params.sigma_normal == 0.0) {
        return 1.0;
    }
    if (c <= 0.0) {
        return 0.0;
    }
    if (params.normal_power == NO_INT_POWER) {
        return pow(c, params.sigma_normal);
    }
    // Repeated squaring, the same multiplies in the same order as torch_ssgi.bilateral._int_power.
    var e = params.normal_power;
    var base = c;
    var result = 1.0;
    loop {
        if ((e & 1u) != 0u) {
            result = result * base;
        }
        e = e >> 1u;
        if (e == 0u) {
            break;
        }
        base = base * base;
    }
    return result;
}

@compute @workgroup_size(16, 16)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let size = params.size;
    if (gid.x >= size.x || gid.y >= size.y) {
        return;
    }
    let p = vec2<i32>(gid.xy);
    let x_p = textureLoad(input_tex, p, 0);
    // The fallback value: the centre radiance, 0 where any channel is not finite.
    var result = select(vec4<f32>(0.0), x_p, all_finite4(x_p));
    let centre = load_guide(p);
    if (centre.geometry) {
        let r = i32(params.radius);
        let inv_two_s2 = 1.0 / (2.0 * params.sigma_spatial * params.sigma_spatial);
        var num = vec4<f32>(0.0);
        var den = 0.0;
        for (var dy = -r; dy <= r; dy = dy + 1) {
            for (var dx = -r; dx <= r; dx = dx + 1) {
                let q = clamp_coord(p + vec2<i32>(dx, dy), size);
                let x_q = textureLoad(input_tex, q, 0);
                let g = load_guide(q);
                if (!(g.geometry && all_finite4(x_q))) {
                    continue;
                }
                let spatial = exp(-f32(dx * dx + dy * dy) * inv_two_s2);
                let w = spatial * exp(-abs(g.depth - centre.depth)) * normal_term(dot(centre.normal, g.normal));
                num = num + x_q * w;
                den = den + w;
            }
        }
        if (den >= F32_MIN_NORMAL) {
            result = num / den;
        }
    }
    textureStore(output_tex, p, to_f16_store(result));
}
