// The luminance guide of the a-trous filter's first pass (prefilter_luminance): the WGSL twin of
// torch_ssgi.atrous.luminance_guide. Composed after common.wgsl. Host: torch_ssgi/wgpu/atrous.py; bindings
// declared once in torch_ssgi/wgpu/_bindings.py (GUIDE_BINDINGS, GUIDE_PARAMS).
//
// For pixel p, over the 3x3 offsets o with k = [1, 2, 1]^2 / 16 (coordinates clamped to the image):
//   lg(p) = sum_o k(o) gate(p + o) l(p + o) / sum_o k(o) gate(p + o),   lg(p) = l(p) where the sum is 0
// l: the luminance of the sanitised radiance (a pixel with a non-finite channel counts as 0 in every
// channel); gate: the a-trous pass's sample gate, finite radiance and finite depth and normal. Excluded
// pixels arrive with depth inf (see TensorATrousFilter), so they give no weight here either. The sums run
// separably in the torch op's order (the values / 16 first, exact, so 9 values below the float maximum never
// overflow; then rows (a + c) + 2 b, then columns), so the two agree to the rounding of the luminance itself. Output: r32float, read by atrous_blur.wgsl's pass 0 (guide_tex).

struct GuideParams {
    size: vec2<u32>,   // offset  0
    channels: u32,     // offset  8: C (1..4), as AtrousParams.channels
    _pad0: u32,        // offset 12: 16 bytes
}

@group(0) @binding(0) var input_tex: texture_2d<f32>;
@group(0) @binding(1) var depth_tex: texture_2d<f32>;
@group(0) @binding(2) var normal_tex: texture_2d<f32>;
@group(0) @binding(3) var guide_out: texture_storage_2d<r32float, write>;
@group(0) @binding(4) var<uniform> params: GuideParams;

// (gate * l, gate) / 16 of the pixel at p (p inside the image).
fn gated_luminance(p: vec2<i32>) -> vec2<f32> {
    let x = textureLoad(input_tex, p, 0);
    let x_ok = all_finite4(x);
    let d_ok = is_finite(textureLoad(depth_tex, p, 0).x);
    let geometry = d_ok && all_finite3(textureLoad(normal_tex, p, 0).xyz);
    let l = luminance_of(select(vec4<f32>(0.0), x, x_ok), params.channels);
    return select(vec2<f32>(0.0), vec2<f32>(l, 1.0) * (1.0 / 16.0), x_ok && geometry);
}

// The [1, 2, 1] sum of row p.y + dy around p.x: (left + right) + 2 centre.
fn row_sum(p: vec2<i32>, dy: i32) -> vec2<f32> {
    let size = params.size;
    let left = gated_luminance(clamp_coord(p + vec2<i32>(-1, dy), size));
    let right = gated_luminance(clamp_coord(p + vec2<i32>(1, dy), size));
    let centre = gated_luminance(clamp_coord(p + vec2<i32>(0, dy), size));
    return (left + right) + 2.0 * centre;
}

@compute @workgroup_size(16, 16)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let size = params.size;
    if (gid.x >= size.x || gid.y >= size.y) {
        return;
    }
    let p = vec2<i32>(gid.xy);
    let sums = (row_sum(p, -1) + row_sum(p, 1)) + 2.0 * row_sum(p, 0);
    var guide: f32;
    if (sums.y > 0.0) {
        guide = sums.x / sums.y;
    } else {
        let x = textureLoad(input_tex, p, 0);
        guide = luminance_of(select(vec4<f32>(0.0), x, all_finite4(x)), params.channels);
    }
    textureStore(guide_out, p, vec4<f32>(guide, 0.0, 0.0, 0.0));
}
