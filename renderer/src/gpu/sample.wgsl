// Shading one sample: what the per-layer shade pass (shade.wgsl) and the one-pass
// composite (onepass.wgsl) share, so that both compute every sample, and the under
// operator, with the same code.
//
// This is part of a template: `gpu::shader` keeps the `// #if FLAG` … `// #endif` blocks
// of the effects a scene enables, drops the others, and fills in the library and the
// generated code (see effects/plan.rs).
// Rust mirrors: effects::plan::EffectPlan::sample and composite::Accum::under.

// `Light` is defined in the library (effects.wgsl).
struct Params {
    width: u32,
    height: u32,
    // Where the light count and the projection were: they are pipeline constants now
    // (LIGHTS, PERSPECTIVE below). Kept as padding so that the Rust mirror's repr(C)
    // layout (gpu::uniforms::ShadeUniform) still matches this one field for field.
    unused: vec2<u32>,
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

// What the scene's structure fixes beyond its effects (gpu::shader::SceneConstants): the
// number of lights, the projection, whether there are labels. Pipeline constants rather
// than the uniform's fields, so that the compiler drops what a scene does not have:
// llvmpipe runs every `if` body under a mask, and every loop once more after its last
// lane has left, so a branch not taken and a light not there would still cost their
// arithmetic.
override LIGHTS: u32;
override PERSPECTIVE: bool;
override LABELS: bool;

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> materials: array<Material>;

//{{LIBRARY}}

//{{SAMPLE_ALPHA}}

fn view_position(pixel: vec2<u32>, d: f32) -> vec3<f32> {
    let ndc = vec2<f32>(
        2.0 * (f32(pixel.x) + 0.5) / f32(params.width) - 1.0,
        1.0 - 2.0 * (f32(pixel.y) + 0.5) / f32(params.height),
    );
    let view_depth = params.near + d * (params.far - params.near);
    let scale = select(1.0, view_depth, PERSPECTIVE);
    return vec3<f32>(ndc * params.half_extent * scale, -view_depth);
}

fn to_eye(p: vec3<f32>) -> vec3<f32> {
    if PERSPECTIVE {
        return normalize_or(-p, vec3<f32>(0.0, 0.0, 1.0));
    }
    return vec3<f32>(0.0, 0.0, 1.0);
}

// The shaded colour and opacity of the sample of mesh id `mesh` (1-based) at `pixel`:
// its depth `d`, its surface (normal, glyph coverage), the distance to the next sample
// along the ray (−1: none, or not read), the opacity accumulated in front of it, and
// its neighbourhood's curvature measures (0 where no cue reads them).
fn shade_sample(pixel: vec2<u32>, mesh: u32, d: f32, surface: vec4<f32>, next: f32, accumulated: f32,
                curv_normals: f32, laplacian: f32) -> vec4<f32> {
    let m = materials[mesh - 1u];
    var c: Ctx;
    c.normal = surface.xyz;
    c.eye = to_eye(view_position(pixel, d));
    c.key = params.lights[0].direction.xyz;
    c.fill = params.lights[1].direction.xyz;
    c.rim = params.lights[2].direction.xyz;
    c.depth = d;
    c.next = next;
    c.accumulated = accumulated;
    c.curv_normals = curv_normals;
    c.laplacian = laplacian;
    c.opacity = m.colour.a;
    c.importance = m.extra.x;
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
    if LABELS && m.extra.z != 0.0 {
        // A label: its colour as is, its opacity times the glyphs' coverage. Nothing
        // from here on may read the normal: a label's slot holds no normal (pack_slot
        // in list_nodes.wgsl), so the result must not depend on it.
        rgb = m.colour.rgb;
        a = m.colour.a * surface.w;
    }
    rgb = clamp(rgb, vec3<f32>(0.0), vec3<f32>(1.0));
    a = unit(a);
    return vec4<f32>(rgb, a);
}

// Under operator: C += T·a·c, A += T·a with T = 1 − A.
fn under(acc: vec4<f32>, sample: vec4<f32>) -> vec4<f32> {
    let t = 1.0 - acc.a;
    return vec4<f32>(acc.rgb + t * sample.a * sample.rgb, acc.a + t * sample.a);
}
