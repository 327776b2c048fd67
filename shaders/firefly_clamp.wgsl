// Firefly clamp: the WGSL twin of torch_ssgi/firefly.py. Composed after common.wgsl. Host:
// torch_ssgi/wgpu/atrous.py; bindings declared in torch_ssgi/wgpu/_bindings.py (FIREFLY_BINDINGS).
//
// Over the other valid pixels q of the (2r+1)^2 window (clamped coordinates; the centre left out):
//   t(p) = mean l(q) + k_sigma * std l(q);  out(p) = x(p) * t(p) / l(p) when l(p) > t(p) and l(p) > 0.
// Valid: finite radiance, finite depth and normal. Invalid pixels and pixels with fewer than 3 valid
// neighbours are written unchanged (NaN / Inf included). Output rgba32float (feeds the a-trous passes).

struct FireflyParams {
    size: vec2<u32>,   // offset  0
    radius: u32,       // offset  8
    channels: u32,     // offset 12
    k_sigma: f32,      // offset 16
    _pad0: u32,        // offset 20
    _pad1: u32,        // offset 24
    _pad2: u32,        // offset 28: 32 bytes
}

const FIREFLY_MIN_NEIGHBOURS: f32 = 3.0;
const FIREFLY_LUMA: vec3<f32> = vec3<f32>(0.2126, 0.7152, 0.0722);

@group(0) @binding(0) var input_tex: texture_2d<f32>;
@group(0) @binding(1) var depth_tex: texture_2d<f32>;
@group(0) @binding(2) var normal_tex: texture_2d<f32>;
@group(0) @binding(3) var output_tex: texture_storage_2d<rgba32float, write>;
@group(0) @binding(4) var<uniform> params: FireflyParams;

fn valid_at(p: vec2<i32>, x: vec4<f32>) -> bool {
    return all_finite4(x) && is_finite(textureLoad(depth_tex, p, 0).x)
        && all_finite3(textureLoad(normal_tex, p, 0).xyz);
}

fn firefly_lum(x: vec4<f32>) -> f32 {
    if (params.channels == 3u) {
        return dot(x.xyz, FIREFLY_LUMA);
    }
    return dot(x, vec4<f32>(1.0)) / f32(params.channels);
}

@compute @workgroup_size(16, 16)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let size = params.size;
    if (gid.x >= size.x || gid.y >= size.y) {
        return;
    }
    let p = vec2<i32>(gid.xy);
    let x = textureLoad(input_tex, p, 0);
    var result = x;
    if (valid_at(p, x)) {
        let r = i32(params.radius);
        var count = 0.0;
        var s1 = 0.0;
        var s2 = 0.0;
        for (var dy = -r; dy <= r; dy = dy + 1) {
            for (var dx = -r; dx <= r; dx = dx + 1) {
                if (dx == 0 && dy == 0) {
                    continue;
                }
                let q = clamp_coord(p + vec2<i32>(dx, dy), size);
                let xq = textureLoad(input_tex, q, 0);
                if (valid_at(q, xq)) {
                    let l = firefly_lum(xq);
                    count = count + 1.0;
                    s1 = s1 + l;
                    s2 = s2 + l * l;
                }
            }
        }
        let safe = max(count, 1.0);
        let mean = s1 / safe;
        let v = max(s2 / safe - mean * mean, 0.0);
        let bound = mean + params.k_sigma * select(0.0, sqrt(v), v > 0.0);
        let l = firefly_lum(x);
        if (count >= FIREFLY_MIN_NEIGHBOURS && l > bound && l > 0.0) {
            result = x * (max(bound, 0.0) / l);
        }
    }
    textureStore(output_tex, p, result);
}
