// Blends the accumulated layers over the background (thesis eq. 2.2) and packs the
// straight-alpha result to RGBA8. Rust mirror: composite::Accum::over_background.

struct Params {
    width: u32,
    height: u32,
    _pad: vec2<u32>,
    background: vec4<f32>,
}

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> accum: array<vec4<f32>>;
@group(0) @binding(2) var<storage, read_write> out_rgba8: array<u32>;
@group(0) @binding(3) var<storage, read_write> out_f32: array<vec4<f32>>;

// Also keep the unquantised result (for exact comparisons).
override CAPTURE: bool = false;

@compute @workgroup_size(8, 8)
fn finish(@builtin(global_invocation_id) gid: vec3<u32>) {
    if gid.x >= params.width || gid.y >= params.height {
        return;
    }
    let i = gid.y * params.width + gid.x;
    let acc = accum[i];
    let t = 1.0 - acc.a;
    let bg = params.background;
    let alpha = acc.a + t * bg.a;
    var c = vec4<f32>(0.0);
    if alpha > 0.0 {
        c = vec4<f32>(clamp((acc.rgb + t * bg.a * bg.rgb) / alpha, vec3<f32>(0.0), vec3<f32>(1.0)), clamp(alpha, 0.0, 1.0));
    }
    out_rgba8[i] = pack4x8unorm(c);
    if CAPTURE {
        out_f32[i] = c;
    }
}
