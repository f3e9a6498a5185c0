// Shades one peeled layer and composites it under the accumulated image.
// Rust mirrors: shading::shade and composite::Accum::under.

struct Light {
    direction: vec4<f32>,
    radiance: vec4<f32>,
}

struct Params {
    width: u32,
    height: u32,
    light_count: u32,
    perspective: u32,
    ambient: f32,
    diffuse: f32,
    specular: f32,
    shininess: f32,
    near: f32,
    far: f32,
    half_extent: vec2<f32>,
    lights: array<Light, 8>,
}

struct Material {
    // rgb = base colour, a = opacity
    colour: vec4<f32>,
    // x = importance
    extra: vec4<f32>,
}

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

// 0 = unlit, 1 = Lambert, 2 = Phong (Blinn–Phong highlight).
override SHADING: u32 = 2u;
// Write each layer's colour and opacity for export; off, the store is compiled out.
override CAPTURE: bool = false;
// Write each sample's distance to the next sample (export); off, nothing reads layer k + 1.
override NEXT_DISTANCE: bool = false;

fn normalize_or(v: vec3<f32>, fallback: vec3<f32>) -> vec3<f32> {
    let len2 = dot(v, v);
    if len2 > 1e-30 {
        return v * inverseSqrt(len2);
    }
    return fallback;
}

// x^e for x > 0, else 0: WGSL leaves pow undefined for x <= 0.
fn positive_pow(x: f32, e: f32) -> f32 {
    if x > 0.0 {
        return pow(x, e);
    }
    return 0.0;
}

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

// Normalised distance from this layer's sample at `pixel` (depth `d`) to the next
// sample along the ray, or −1 if there is none. An empty pixel of layer k + 1 holds the
// depth clear value 1, which no sample can have (the depth test is `Less` against it).
fn next_distance(pixel: vec2<i32>, d: f32) -> f32 {
    let n = textureLoad(next_depth, pixel, 0);
    if n < 1.0 {
        return n - d;
    }
    return -1.0;
}

fn shade_colour(base: vec3<f32>, normal: vec3<f32>, eye: vec3<f32>) -> vec3<f32> {
    if SHADING == 0u {
        return clamp(base, vec3<f32>(0.0), vec3<f32>(1.0));
    }
    // Two-sided: a surface seen from behind is lit as if it faced the viewer.
    let n = select(normal, -normal, dot(normal, eye) < 0.0);
    var diffuse = vec3<f32>(0.0);
    var specular = vec3<f32>(0.0);
    for (var i = 0u; i < params.light_count; i++) {
        let l = params.lights[i];
        diffuse += l.radiance.rgb * max(dot(n, l.direction.xyz), 0.0);
        if SHADING == 2u {
            let h = normalize_or(l.direction.xyz + eye, vec3<f32>(0.0));
            specular += l.radiance.rgb * positive_pow(dot(n, h), params.shininess);
        }
    }
    let c = base * (params.ambient + params.diffuse * diffuse) + params.specular * specular;
    return clamp(c, vec3<f32>(0.0), vec3<f32>(1.0));
}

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
        if NEXT_DISTANCE {
            next = next_distance(pixel, d);
        }
        let p = view_position(gid.xy, d);
        let c = shade_colour(m.colour.rgb, textureLoad(g_normal, pixel, 0).xyz, to_eye(p));
        let a = m.colour.a;
        sample = vec4<f32>(c, a);
        // Under operator: C += T·a·c, A += T·a with T = 1 − A.
        let i = gid.y * params.width + gid.x;
        let acc = accum[i];
        let t = 1.0 - acc.a;
        accum[i] = vec4<f32>(acc.rgb + t * a * c, acc.a + t * a);
    }
    if CAPTURE {
        textureStore(layer_out, pixel, sample);
    }
    if NEXT_DISTANCE {
        textureStore(next_out, pixel, vec4<f32>(next, 0.0, 0.0, 0.0));
    }
}
