// Temporal accumulation: the WGSL twin of torch_ssgi/temporal.py (TemporalAccumulation).
// Composed after common.wgsl (see that file). Host: torch_ssgi/wgpu/temporal.py; binding indices are
// declared once in torch_ssgi/wgpu/_bindings.py and tests/test_wgpu_bindings.py checks this file against it.
//
// out = mix(history, current, blend_factor), per pixel, with the torch module's policy table:
//   current valid  + history filled -> blended            ; new history = output
//   current valid  + history empty  -> current (seeds it) ; new history = output
//   current invalid + history filled -> history           ; new history unchanged
//   current invalid + history empty  -> 0                 ; new history stays empty
// A sample is valid when all four channels are finite. An empty history pixel is NaN in every channel.
//
// Precision: the history lives in rgba32float (history_tex is read, new_history_tex written; the host
// ping-pongs two such textures), because a float16 history stalls at alpha = 0.1. Only the user-facing
// output_tex is rgba16float, and its values are clamped to +-65504 before the store, never inf.

// Uniform layout (16 bytes, one 16-byte uniform row; host packing: _bindings.py TEMPORAL_PARAMS).
struct TemporalParams {
    size: vec2<u32>,      // offset  0: image width, height (the bounds test)
    blend_factor: f32,    // offset  8: weight of the current frame, in [0, 1]
    history_empty: u32,   // offset 12: 1 after construction or reset(): history_tex is not read at all
}

@group(0) @binding(0) var current_tex: texture_2d<f32>;
@group(0) @binding(1) var history_tex: texture_2d<f32>;
@group(0) @binding(2) var output_tex: texture_storage_2d<rgba16float, write>;
@group(0) @binding(3) var<uniform> params: TemporalParams;
@group(0) @binding(4) var new_history_tex: texture_storage_2d<rgba32float, write>;

// torch.lerp's two-sided formula (exact at weight 0 and 1).
fn lerp_like_torch(a: vec4<f32>, b: vec4<f32>, w: f32) -> vec4<f32> {
    if (w < 0.5) {
        return a + w * (b - a);
    }
    return b - (b - a) * (1.0 - w);
}

@compute @workgroup_size(16, 16)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let size = params.size;
    if (gid.x >= size.x || gid.y >= size.y) {
        return;
    }
    let p = clamp_coord(vec2<i32>(gid.xy), size);
    let cur_raw = textureLoad(current_tex, p, 0);
    let valid = all_finite4(cur_raw);
    let cur = select(vec4<f32>(0.0), cur_raw, valid);
    var history = quiet_nan4();
    if (params.history_empty == 0u) {
        history = textureLoad(history_tex, p, 0);
    }
    let filled = !is_nan4(history).x;
    var new_history = history;
    if (valid) {
        new_history = lerp_like_torch(select(cur, history, filled), cur, params.blend_factor);
    }
    textureStore(new_history_tex, p, new_history);
    // nan_to_num: an empty pixel outputs 0.
    let out = select(new_history, vec4<f32>(0.0), is_nan4(new_history));
    textureStore(output_tex, p, to_f16_store(out));
}
