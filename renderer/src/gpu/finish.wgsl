// Blends the accumulated layers over the background and packs the straight-alpha
// result to RGBA8 (the per-layer path's last pass). background.wgsl is prepended.

@group(0) @binding(0) var<uniform> params: Composite;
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
    let c = over_background(accum[i], params.background);
    out_rgba8[i] = pack4x8unorm(c);
    if CAPTURE {
        out_f32[i] = c;
    }
}
