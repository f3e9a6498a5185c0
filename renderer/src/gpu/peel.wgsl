// Depth peeling, two passes per layer (see docs/peeling.md).
//
// Pass 1, `fs_peel` (depth only): among fragments deeper than the previous layer by more
// than EPS, the depth test keeps the nearest. Its occlusion query counts them, so the
// host knows when a layer comes out empty.
// Pass 2, `fs_resolve`: among fragments within EPS of that nearest depth (coincident
// surfaces), the one with the lowest mesh index wins, through a second depth buffer
// that holds `mesh / 65536`; ties within a mesh go to the first primitive drawn, which
// the rasteriser's primitive order guarantees. It writes the layer's normal and mesh.
//
// raster.wgsl is prepended.

// Layer k, from pass 1 (resolve pass only).
@group(1) @binding(0) var layer_depth: texture_depth_2d;

override FIRST_LAYER: bool = false;

fn peeled(pixel: vec2<i32>, d: f32) -> bool {
    if FIRST_LAYER {
        return false;
    }
    return d <= textureLoad(prev_depth, pixel, 0) + frame.eps;
}

@fragment
fn fs_peel(in: VsOut) -> @builtin(frag_depth) f32 {
    let d = fragment_depth(in);
    if peeled(vec2<i32>(in.clip.xy), d) || !(coverage(in) > 0.0) {
        discard;
    }
    return d;
}

struct Resolved {
    @location(0) normal: vec4<f32>,
    @location(1) mesh: u32,
    @builtin(frag_depth) priority: f32,
}

@fragment
fn fs_resolve(in: VsOut, @builtin(front_facing) front: bool) -> Resolved {
    // The triangle's own normal, oriented towards the eye; derivatives must be taken
    // before any branch that depends on the fragment.
    let towards_eye = -cross(dpdx(in.view_pos), dpdy(in.view_pos));
    let pixel = vec2<i32>(in.clip.xy);
    let d = fragment_depth(in);
    let cov = coverage(in);
    if peeled(pixel, d) || d > textureLoad(layer_depth, pixel, 0) + frame.eps || !(cov > 0.0) {
        discard;
    }
    var out: Resolved;
    // The glyph coverage rides along in the normal's spare component.
    out.normal = vec4<f32>(surface_normal(in.view_normal, towards_eye, front), cov);
    out.mesh = in.mesh + 1u;
    out.priority = f32(in.mesh) * (1.0 / 65536.0);
    return out;
}
