// The accumulated layers over the background (thesis eq. 2.2), straight alpha, clamped
// to [0, 1]: what finish.wgsl and onepass.wgsl end with. Rust mirror:
// composite::Accum::over_background.

// `Params` in finish.wgsl, `Composite` in onepass.wgsl (uniforms::FinishUniform).
struct Composite {
    width: u32,
    height: u32,
    // Layers the one-pass composite shades (finish.wgsl ignores it).
    budget: u32,
    _pad: u32,
    background: vec4<f32>,
}

fn over_background(acc: vec4<f32>, bg: vec4<f32>) -> vec4<f32> {
    let t = 1.0 - acc.a;
    let alpha = acc.a + t * bg.a;
    var c = vec4<f32>(0.0);
    if alpha > 0.0 {
        c = vec4<f32>(clamp((acc.rgb + t * bg.a * bg.rgb) / alpha, vec3<f32>(0.0), vec3<f32>(1.0)), clamp(alpha, 0.0, 1.0));
    }
    return c;
}
