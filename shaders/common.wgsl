// Shared constants and helpers of the torch_ssgi passes.
//
// Composition: torch_ssgi/wgpu/_shaders.py prepends this file to every pass (bilateral_blur.wgsl,
// temporal_accum.wgsl) before compiling, so a pass may use everything declared here. Nothing in this
// file declares a binding.

// Largest finite float16. Every store to an rgba16float texture is clamped to [-F16_MAX, F16_MAX] first,
// so a value beyond the float16 range is written as +-65504, never as +-inf.
const F16_MAX: f32 = 65504.0;

// Smallest normal float32 (torch.finfo(torch.float32).tiny): a weight sum below it falls back to the
// centre value, as the torch core does.
const F32_MIN_NORMAL: f32 = 1.17549435e-38;

// Exponent field of an IEEE-754 binary32; all ones means +-inf or NaN.
const F32_EXP_MASK: u32 = 0x7f800000u;

// A quiet NaN: marks an empty history pixel (see temporal_accum.wgsl).
const F32_QUIET_NAN_BITS: u32 = 0x7fc00000u;

// Non-finite tests work on the bit pattern. WGSL has no isnan/isinf builtins, and a compiler that
// assumes fast-math may fold `x != x` to false, so comparisons cannot be trusted for NaN.
fn is_finite(x: f32) -> bool {
    return (bitcast<u32>(x) & F32_EXP_MASK) != F32_EXP_MASK;
}

fn all_finite3(v: vec3<f32>) -> bool {
    return all((bitcast<vec3<u32>>(v) & vec3<u32>(F32_EXP_MASK)) != vec3<u32>(F32_EXP_MASK));
}

fn all_finite4(v: vec4<f32>) -> bool {
    return all((bitcast<vec4<u32>>(v) & vec4<u32>(F32_EXP_MASK)) != vec4<u32>(F32_EXP_MASK));
}

// NaN: exponent all ones and a non-zero mantissa (the sign bit masked off).
fn is_nan4(v: vec4<f32>) -> vec4<bool> {
    return (bitcast<vec4<u32>>(v) & vec4<u32>(0x7fffffffu)) > vec4<u32>(F32_EXP_MASK);
}

fn quiet_nan4() -> vec4<f32> {
    return vec4<f32>(bitcast<f32>(F32_QUIET_NAN_BITS));
}

// Smallest normal float16, 2^-14, and the float16 subnormal quantum 2^-24 (and its inverse).
const F16_MIN_NORMAL: f32 = 6.103515625e-05;
const F16_SUBNORMAL_STEP: f32 = 5.9604644775390625e-08;
const F16_INV_SUBNORMAL_STEP: f32 = 16777216.0;

// What every rgba16float store goes through (the input must not be NaN):
// 1. saturate to [-65504, 65504], so a value beyond the float16 range is stored as +-65504, never inf;
// 2. round to the nearest float16, ties to even, in float32 arithmetic. The result is exactly
//    representable in float16, so the store's own conversion (whose rounding WGSL leaves to the
//    implementation: lavapipe rounds toward zero) cannot change it, and outputs match torch's
//    `.to(torch.float16)` on every driver.
fn to_f16_store(v: vec4<f32>) -> vec4<f32> {
    let c = clamp(v, vec4<f32>(-F16_MAX), vec4<f32>(F16_MAX));
    // Normal range: drop the 13 low mantissa bits with round-half-to-even on the bit pattern (a carry
    // into the exponent is the correct rounding up; 65504 has no such carry).
    let bits = bitcast<vec4<u32>>(c);
    let lsb = (bits >> vec4<u32>(13u)) & vec4<u32>(1u);
    let normal = bitcast<vec4<f32>>((bits + vec4<u32>(0x0fffu) + lsb) & vec4<u32>(0xffffe000u));
    // Subnormal range: a fixed quantum of 2^-24; the scalings by powers of two are exact.
    let subnormal = round(c * F16_INV_SUBNORMAL_STEP) * F16_SUBNORMAL_STEP;
    return select(normal, subnormal, abs(c) < vec4<f32>(F16_MIN_NORMAL));
}

// Clamps a texel coordinate into the image [0, size - 1]^2, as the torch core's replicate padding does.
fn clamp_coord(p: vec2<i32>, size: vec2<u32>) -> vec2<i32> {
    return clamp(p, vec2<i32>(0), vec2<i32>(size) - vec2<i32>(1));
}

// Rec.709 luminance weights (torch_ssgi.variance.LUMA_WEIGHTS).
const LUMA: vec3<f32> = vec3<f32>(0.2126, 0.7152, 0.0722);

// The luminance of torch_ssgi.variance.luminance: Rec.709 for 3 channels, else the mean of the first
// `channels` (1..4; the texture's unused channels are 0, as torch_ssgi/wgpu/_transfer.py packs them).
fn luminance_of(x: vec4<f32>, channels: u32) -> f32 {
    if (channels == 3u) {
        return dot(x.xyz, LUMA);
    }
    return dot(x, vec4<f32>(1.0)) / f32(channels);
}
