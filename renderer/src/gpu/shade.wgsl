// Shades one layer and composites it under the accumulated image: the per-layer path,
// for scenes whose cues read a layer's neighbouring pixels or whose layers are captured.
//
// sample.wgsl (the shared sample shading) is prepended, and the whole is a template
// (see gpu::shader): a scene without curvature never reads a neighbouring pixel; one
// without depth cues never reads the next layer.

@group(0) @binding(2) var layer_depth: texture_depth_2d;
@group(0) @binding(3) var g_normal: texture_2d<f32>;
@group(0) @binding(4) var g_mesh: texture_2d<u32>;
@group(0) @binding(5) var<storage, read_write> accum: array<vec4<f32>>;
@group(0) @binding(6) var layer_out: texture_storage_2d<rgba32float, write>;
// Layer k + 1's depth: peeled before layer k is shaded, so each sample knows the
// distance to the next one along its ray (thesis eq. 2.1).
@group(0) @binding(7) var next_depth: texture_depth_2d;
@group(0) @binding(8) var next_out: texture_storage_2d<r32float, write>;

// #if NEXT
// Distance from this layer's sample at `pixel` (depth `d`) to the next sample along the
// ray, or −1 if there is none. An empty pixel of layer k + 1 holds the depth clear value
// 1, which no sample can have (the depth test is `Less` against it).
fn next_distance(pixel: vec2<i32>, d: f32) -> f32 {
    let n = textureLoad(next_depth, pixel, 0);
    if n < 1.0 {
        return n - d;
    }
    return -1.0;
}
// #endif

// #if NEIGHBOURS
// A neighbour's normal and depth in this layer: clamped to the image; a hole (no sample)
// has the centre's normal and the far depth 1, as an empty depth buffer does.
fn neighbour(pixel: vec2<i32>, offset: vec2<i32>, centre: vec3<f32>) -> vec4<f32> {
    let size = vec2<i32>(i32(params.width), i32(params.height));
    let q = clamp(pixel + offset, vec2<i32>(0), size - vec2<i32>(1));
    if textureLoad(g_mesh, q, 0).x == 0u {
        return vec4<f32>(centre, 1.0);
    }
    return vec4<f32>(textureLoad(g_normal, q, 0).xyz, textureLoad(layer_depth, q, 0));
}
// #endif

@compute @workgroup_size(8, 8)
fn shade_layer(@builtin(global_invocation_id) gid: vec3<u32>) {
    if gid.x >= params.width || gid.y >= params.height {
        return;
    }
    let pixel = vec2<i32>(gid.xy);
    let mesh = textureLoad(g_mesh, pixel, 0).x;
    var sample = vec4<f32>(0.0);
    var next = -1.0;
    if mesh != 0u {
        let d = textureLoad(layer_depth, pixel, 0);
        let i = gid.y * params.width + gid.x;
        let acc = accum[i];
        let g = textureLoad(g_normal, pixel, 0);
// #if NEXT
        next = next_distance(pixel, d);
// #endif
        var curv_normals = 0.0;
        var laplacian = 0.0;
// #if NEIGHBOURS
        let na = neighbour(pixel, vec2<i32>(-1, 0), g.xyz);
        let nb = neighbour(pixel, vec2<i32>(1, 0), g.xyz);
        let nc = neighbour(pixel, vec2<i32>(0, -1), g.xyz);
        let nd = neighbour(pixel, vec2<i32>(0, 1), g.xyz);
        curv_normals = curvature_normals(g.xyz, na.xyz, nb.xyz, nc.xyz, nd.xyz);
        laplacian = 4.0 * d - (na.w + nb.w + nc.w + nd.w);
// #endif
        sample = shade_sample(gid.xy, mesh, d, g, next, acc.a, curv_normals, laplacian);
        accum[i] = under(acc, sample);
    }
// #if CAPTURE
    textureStore(layer_out, pixel, sample);
    textureStore(next_out, pixel, vec4<f32>(next, 0.0, 0.0, 0.0));
// #endif
}
