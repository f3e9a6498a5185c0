// What every pass that rasterises the scene shares: the frame uniform, the vertex shader
// and the per-fragment rules (depth, glyph coverage, normal). Prepended to peel.wgsl and
// list.wgsl, so that depth peeling and fragment lists see identical fragments.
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
    // 1: labels are drawn without a depth test (their fragments lie at depth 0).
    labels_on_top: u32,
    atlas_size: vec2<f32>,
}

// Whether the scene has labels (gpu::shader::SceneConstants): without them, no fragment
// reads the atlas. A pipeline constant rather than the uniform's `first_label`, because
// llvmpipe runs an `if` body for every fragment, under a mask, even when no lane takes
// it: the atlas read cost the bunny's collect pass a sixth of its time.
override LABELS: bool;

@group(0) @binding(0) var<uniform> frame: Frame;
// Layer k−1 (never read when FIRST_LAYER).
@group(0) @binding(1) var prev_depth: texture_depth_2d;
// The labels' glyph coverage (see labels.rs).
@group(0) @binding(2) var atlas: texture_2d<f32>;

struct VsOut {
    // Invariant so that every pass rasterises exactly the same fragments.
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
    if !LABELS || in.mesh < frame.first_label {
        return 1.0;
    }
    let size = vec2<i32>(frame.atlas_size);
    let texel = clamp(vec2<i32>(floor(in.uv * frame.atlas_size)), vec2<i32>(0), size - vec2<i32>(1));
    return textureLoad(atlas, texel, 0).r;
}

fn normalized_depth(view_pos: vec3<f32>) -> f32 {
    return clamp((-view_pos.z - frame.near) / (frame.far - frame.near), 0.0, 1.0);
}

// The depth a fragment is peeled and sorted by: its normalised depth, or 0 for a label
// drawn without a depth test, so that it comes before every surface (the reference
// gives such label samples depth 0 as well).
fn fragment_depth(in: VsOut) -> f32 {
    if LABELS && frame.labels_on_top != 0u && in.mesh >= frame.first_label {
        return 0.0;
    }
    return normalized_depth(in.view_pos);
}

// The layer's normal of a fragment: the interpolated vertex normal, or where opposite
// vertex normals cancelled, the winding normal (front = CCW). `towards_eye` is the
// triangle's own normal from screen-space derivatives, which the entry point must take
// before any branch that depends on the fragment.
fn surface_normal(interpolated: vec3<f32>, towards_eye: vec3<f32>, front: bool) -> vec3<f32> {
    var n = interpolated;
    if dot(n, n) < frame.vanished_normal_len2 {
        n = select(-towards_eye, towards_eye, front);
    }
    return normalize_or(n, vec3<f32>(0.0, 0.0, 1.0));
}
