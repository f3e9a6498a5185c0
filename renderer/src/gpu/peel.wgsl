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
// Depth here is normalised view depth, (−z_view − near) / (far − near), from the
// perspective-correctly interpolated view position: linear for both projections, so EPS
// means the same distance everywhere in the view. (Intersecting the pixel's ray with the
// triangle's plane instead was measured to be less accurate in f32 at grazing angles.)

struct Frame {
    model_view: mat4x4<f32>,
    normal_matrix: mat4x4<f32>,
    projection: mat4x4<f32>,
    near: f32,
    far: f32,
    eps: f32,
    vanished_normal_len2: f32,
    // Meshes from this id on are labels: their fragments exist where the glyph atlas has ink.
    first_label: u32,
    _pad: u32,
    atlas_size: vec2<f32>,
}

@group(0) @binding(0) var<uniform> frame: Frame;
// Layer k−1 (never read when FIRST_LAYER).
@group(0) @binding(1) var prev_depth: texture_depth_2d;
// The labels' glyph coverage (see labels.rs).
@group(0) @binding(2) var atlas: texture_2d<f32>;
// Layer k, from pass 1 (resolve pass only).
@group(1) @binding(0) var layer_depth: texture_depth_2d;

override FIRST_LAYER: bool = false;

struct VsOut {
    // Invariant so that both passes rasterise exactly the same fragments.
    @builtin(position) @invariant clip: vec4<f32>,
    @location(0) view_pos: vec3<f32>,
    @location(1) view_normal: vec3<f32>,
    @location(2) @interpolate(flat) mesh: u32,
    @location(3) uv: vec2<f32>,
}

fn normalize_or(v: vec3<f32>, fallback: vec3<f32>) -> vec3<f32> {
    let len2 = dot(v, v);
    if len2 > 1e-30 {
        return v * inverseSqrt(len2);
    }
    return fallback;
}

@vertex
fn vs_main(
    @location(0) position: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) uv: vec2<f32>,
    @builtin(instance_index) mesh: u32,
) -> VsOut {
    let view = frame.model_view * vec4<f32>(position, 1.0);
    var out: VsOut;
    out.clip = frame.projection * view;
    out.view_pos = view.xyz;
    out.view_normal = normalize_or((frame.normal_matrix * vec4<f32>(normal, 0.0)).xyz, vec3<f32>(0.0, 0.0, 1.0));
    out.mesh = mesh;
    out.uv = uv;
    return out;
}

// Glyph coverage of a fragment: the nearest atlas texel on a label (as labels.rs reads
// it on the CPU), 1 on the model.
fn coverage(in: VsOut) -> f32 {
    if in.mesh < frame.first_label {
        return 1.0;
    }
    let size = vec2<i32>(frame.atlas_size);
    let texel = clamp(vec2<i32>(floor(in.uv * frame.atlas_size)), vec2<i32>(0), size - vec2<i32>(1));
    return textureLoad(atlas, texel, 0).r;
}

fn normalized_depth(view_pos: vec3<f32>) -> f32 {
    return clamp((-view_pos.z - frame.near) / (frame.far - frame.near), 0.0, 1.0);
}

fn peeled(pixel: vec2<i32>, d: f32) -> bool {
    if FIRST_LAYER {
        return false;
    }
    return d <= textureLoad(prev_depth, pixel, 0) + frame.eps;
}

@fragment
fn fs_peel(in: VsOut) -> @builtin(frag_depth) f32 {
    let d = normalized_depth(in.view_pos);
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
    let d = normalized_depth(in.view_pos);
    let cov = coverage(in);
    if peeled(pixel, d) || d > textureLoad(layer_depth, pixel, 0) + frame.eps || !(cov > 0.0) {
        discard;
    }
    var n = in.view_normal;
    if dot(n, n) < frame.vanished_normal_len2 {
        // Opposite vertex normals cancelled: use the winding normal (front = CCW).
        n = select(-towards_eye, towards_eye, front);
    }
    var out: Resolved;
    // The glyph coverage rides along in the normal's spare component.
    out.normal = vec4<f32>(normalize_or(n, vec3<f32>(0.0, 0.0, 1.0)), cov);
    out.mesh = in.mesh + 1u;
    out.priority = f32(in.mesh) * (1.0 / 65536.0);
    return out;
}
