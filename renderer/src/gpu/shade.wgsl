// Shades one peeled layer and composites it under the accumulated image.
//
// This is a template: `gpu::shade_source` keeps the `// #if FLAG` … `// #endif` blocks of
// the effects a scene enables, drops the others, and fills in the library and the
// generated code (see effects/plan.rs). A scene without curvature never reads a
// neighbouring pixel; one without depth cues never reads the next layer.
// Rust mirrors: effects::plan::EffectPlan::sample and composite::Accum::under.

// `Light` is defined in the library (effects.wgsl).
struct Params {
    width: u32,
    height: u32,
    light_count: u32,
    perspective: u32,
    near: f32,
    far: f32,
    half_extent: vec2<f32>,
    // The shading model's parameters (see uniforms.rs).
    shading: vec4<f32>,
    // threshold, depth gain, opaque (0 or 1), unused
    edge: vec4<f32>,
    edge_colour: vec4<f32>,
    // rgb, distance weight / rgb, curvature weight
    chroma_near: vec4<f32>,
    chroma_far: vec4<f32>,
    lights: array<Light, 8>,
    // Parameters of the opacity expression, in the order effects::plan assigns them.
    slots: array<vec4<f32>, 16>,
}

// The lights of the library's `lit()`.
fn scene_light(i: u32) -> Light {
    return params.lights[i];
}

struct Material {
    // rgb = base colour, a = opacity
    colour: vec4<f32>,
    // x = importance, y = 1 when the opacity is fixed (not the expression's),
    // z = 1 on a label
    extra: vec4<f32>,
}

// `Ctx`, what the opacity expression reads about a sample, is in the library.

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> materials: array<Material>;
@group(0) @binding(2) var layer_depth: texture_depth_2d;
@group(0) @binding(3) var g_normal: texture_2d<f32>;
@group(0) @binding(4) var g_mesh: texture_2d<u32>;
@group(0) @binding(5) var<storage, read_write> accum: array<vec4<f32>>;
@group(0) @binding(6) var layer_out: texture_storage_2d<rgba32float, write>;
// Layer k + 1's depth: peeled before layer k is shaded, so each sample knows the
// distance to the next one along its ray (thesis eq. 2.1).
@group(0) @binding(7) var next_depth: texture_depth_2d;
@group(0) @binding(8) var next_out: texture_storage_2d<r32float, write>;

//{{LIBRARY}}

//{{SAMPLE_ALPHA}}

fn view_position(pixel: vec2<u32>, d: f32) -> vec3<f32> {
    let ndc = vec2<f32>(
        2.0 * (f32(pixel.x) + 0.5) / f32(params.width) - 1.0,
        1.0 - 2.0 * (f32(pixel.y) + 0.5) / f32(params.height),
    );
    let view_depth = params.near + d * (params.far - params.near);
    let scale = select(1.0, view_depth, params.perspective != 0u);
    return vec3<f32>(ndc * params.half_extent * scale, -view_depth);
}

fn to_eye(p: vec3<f32>) -> vec3<f32> {
    if params.perspective != 0u {
        return normalize_or(-p, vec3<f32>(0.0, 0.0, 1.0));
    }
    return vec3<f32>(0.0, 0.0, 1.0);
}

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
        let m = materials[mesh - 1u];
        let d = textureLoad(layer_depth, pixel, 0);
        let i = gid.y * params.width + gid.x;
        let acc = accum[i];
        var c: Ctx;
        let g = textureLoad(g_normal, pixel, 0);
        c.normal = g.xyz;
        c.eye = to_eye(view_position(gid.xy, d));
        c.key = params.lights[0].direction.xyz;
        c.fill = params.lights[1].direction.xyz;
        c.rim = params.lights[2].direction.xyz;
        c.depth = d;
        c.next = -1.0;
        c.accumulated = acc.a;
        c.curv_normals = 0.0;
        c.laplacian = 0.0;
        c.opacity = m.colour.a;
        c.importance = m.extra.x;
// #if NEXT
        c.next = next_distance(pixel, d);
// #endif
// #if NEIGHBOURS
        let na = neighbour(pixel, vec2<i32>(-1, 0), c.normal);
        let nb = neighbour(pixel, vec2<i32>(1, 0), c.normal);
        let nc = neighbour(pixel, vec2<i32>(0, -1), c.normal);
        let nd = neighbour(pixel, vec2<i32>(0, 1), c.normal);
        c.curv_normals = curvature_normals(c.normal, na.xyz, nb.xyz, nc.xyz, nd.xyz);
        c.laplacian = 4.0 * d - (na.w + nb.w + nc.w + nd.w);
// #endif
        var base = m.colour.rgb;
// #if CHROMADEPTH
        base = colour_chromadepth(params.chroma_near.rgb, params.chroma_far.rgb, d, c.next,
            cue_curvature_measure(c.curv_normals, c.laplacian, 10.0), params.chroma_near.w, params.chroma_far.w);
// #endif
// #if ATTENTION
        base = colour_attention(base, c.importance);
// #endif
        // Two-sided: a surface seen from behind is lit as if it faced the viewer.
        let n = select(c.normal, -c.normal, dot(c.normal, c.eye) < 0.0);
        // Every shading function returns [0, 1] (edges below mix a clamped colour).
        var rgb = clamp(//{{SHADE_CALL}}, vec3<f32>(0.0), vec3<f32>(1.0));
        var a = m.colour.a;
        if m.extra.y == 0.0 {
            a = sample_alpha(c);
        }
// #if SELECTIVE
        if !(c.next >= 0.0) {
            a = 1.0;
        }
// #endif
// #if EDGES
        let e = edge_factor(cue_curvature_measure(c.curv_normals, c.laplacian, params.edge.y), params.edge.x);
        rgb = mix(rgb, params.edge_colour.rgb, e);
        if params.edge.z != 0.0 {
            a = max(a, e);
        }
// #endif
        if m.extra.z != 0.0 {
            // A label: its colour as is, its opacity times the glyphs' coverage.
            rgb = m.colour.rgb;
            a = m.colour.a * g.w;
        }
        rgb = clamp(rgb, vec3<f32>(0.0), vec3<f32>(1.0));
        a = unit(a);
        sample = vec4<f32>(rgb, a);
        next = c.next;
        // Under operator: C += T·a·c, A += T·a with T = 1 − A.
        let t = 1.0 - acc.a;
        accum[i] = vec4<f32>(acc.rgb + t * a * rgb, acc.a + t * a);
    }
// #if CAPTURE
    textureStore(layer_out, pixel, sample);
    textureStore(next_out, pixel, vec4<f32>(next, 0.0, 0.0, 0.0));
// #endif
}
