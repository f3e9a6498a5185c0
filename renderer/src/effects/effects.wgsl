// The formulas of every effect, twins of renderer/src/effects/{ops,cues}.rs and
// renderer/src/shading.rs. Each function returns values in [0, 1] (colours per
// component) and guards its operations itself: WGSL has no reliable NaN test, so no
// NaN or infinity is ever produced for the compositing to meet.

fn unit(x: f32) -> f32 {
    // Written so that NaN (for which every comparison is false) becomes 0.
    if x > 0.0 {
        return min(x, 1.0);
    }
    return 0.0;
}

fn unit3(c: vec3<f32>) -> vec3<f32> {
    return vec3<f32>(unit(c.x), unit(c.y), unit(c.z));
}

fn normalize_or(v: vec3<f32>, fallback: vec3<f32>) -> vec3<f32> {
    let len2 = dot(v, v);
    if len2 > 1e-30 {
        return v * inverseSqrt(len2);
    }
    return fallback;
}

// x^e with pow's conventions made explicit: e = 0 gives 1 (0^0 = 1), x <= 0 gives 0.
fn pow0(x: f32, e: f32) -> f32 {
    if e == 0.0 {
        return 1.0;
    }
    if x > 0.0 {
        return pow(x, e);
    }
    return 0.0;
}

// ---- fuzzy operators (ops.rs) ----

fn op_probsum(a: f32, b: f32) -> f32 {
    let x = unit(a);
    let y = unit(b);
    return unit(x + y - x * y);
}

fn op_max(a: f32, b: f32) -> f32 {
    return max(unit(a), unit(b));
}

fn op_min(a: f32, b: f32) -> f32 {
    return min(unit(a), unit(b));
}

fn op_einstein(a: f32, b: f32) -> f32 {
    let x = unit(a);
    let y = unit(b);
    return unit((x + y) / (1.0 + x * y));
}

fn op_bounded(a: f32, b: f32) -> f32 {
    return unit(unit(a) + unit(b));
}

fn op_dubois_prade(a: f32, b: f32, alpha: f32) -> f32 {
    let x = unit(a);
    let y = unit(b);
    let d = max(max(1.0 - x, 1.0 - y), unit(alpha));
    if !(d > 0.0) {
        return 1.0;
    }
    return unit(1.0 - (1.0 - x) * (1.0 - y) / d);
}

// The weighted sum's last step: Σ wᵢ·unit(xᵢ) over Σ wᵢ, 0 when every weight is 0.
fn op_weighted_finish(num: f32, den: f32) -> f32 {
    if den > 0.0 {
        return unit(num / den);
    }
    return 0.0;
}

// ---- cues (cues.rs) ----

// Eq. 2.7 on four neighbours' unit normals.
fn curvature_normals(n: vec3<f32>, a: vec3<f32>, b: vec3<f32>, c: vec3<f32>, d: vec3<f32>) -> f32 {
    return unit((length(n - a) + length(n - b) + length(n - c) + length(n - d)) / 2.0);
}

// Eq. 2.7 and eq. 2.8 (with `lap` = 4 x_d − Σ neighbour depths) by probabilistic sum.
fn cue_curvature_measure(curv_n: f32, lap: f32, depth_gain: f32) -> f32 {
    return op_probsum(curv_n, unit(depth_gain * abs(lap)));
}

// Eq. 2.6.
fn light_shape(n: vec3<f32>, l: vec3<f32>) -> f32 {
    return unit(1.0 - abs(dot(n, l)));
}

// Listing 2.3.
fn three_point_shape(n: vec3<f32>, key: vec3<f32>, fill: vec3<f32>, rim: vec3<f32>) -> f32 {
    return unit(0.55 * light_shape(n, key) + 0.2 * light_shape(n, fill) + 0.15 * light_shape(n, rim));
}

// Shape power sP.
fn cue_shape(measure: f32, s_power: f32) -> f32 {
    return unit(pow0(unit(measure), s_power));
}

fn next_or_zero(next: f32) -> f32 {
    if next > 0.0 {
        return min(next, 1.0);
    }
    return 0.0;
}

// Eq. 2.1, linear and clamped.
fn cue_distance(next: f32, d_power: f32) -> f32 {
    return unit(d_power * next_or_zero(next));
}

// Eq. 2.3. The exponent is never positive, so exp cannot overflow.
fn cue_fog(next: f32, d_power: f32) -> f32 {
    return unit(1.0 - exp(-(d_power * next_or_zero(next))));
}

// Eq. 2.9–2.10.
fn cue_bruckner(importance: f32, n: vec3<f32>, l: vec3<f32>, depth: f32, acc: f32, d_power: f32, s_power: f32) -> f32 {
    let base = d_power * abs(dot(n, l)) * (1.0 - unit(depth)) * (1.0 - unit(acc));
    let exponent = pow0(max(base, 0.0), s_power);
    return unit(pow0(unit(importance), exponent));
}

fn edge_factor(curv: f32, threshold: f32) -> f32 {
    if !(threshold < 1.0) {
        return 0.0;
    }
    return unit((unit(curv) - threshold) / (1.0 - threshold));
}

fn colour_chromadepth(near: vec3<f32>, far: vec3<f32>, z: f32, next: f32, curv: f32, w_distance: f32, w_curvature: f32) -> vec3<f32> {
    let t = unit(z);
    let c = near * (1.0 - t) + far * t + far * (w_distance * next_or_zero(next)) - vec3<f32>(w_curvature * unit(curv));
    return clamp(c, vec3<f32>(0.0), vec3<f32>(1.0));
}

fn colour_attention(c: vec3<f32>, importance: f32) -> vec3<f32> {
    let grey = vec3<f32>(dot(c, vec3<f32>(0.2126, 0.7152, 0.0722)));
    return clamp(grey + (c - grey) * unit(importance), vec3<f32>(0.0), vec3<f32>(1.0));
}

// ---- shading (shading.rs); `n` faces the viewer, every vector is unit length ----

fn shade_lambert(base: vec3<f32>, n: vec3<f32>, l: vec3<f32>, radiance: vec3<f32>, ambient: f32, diffuse: f32) -> vec3<f32> {
    return base * (ambient + diffuse * radiance * max(dot(n, l), 0.0));
}

// One light's Blinn–Phong highlight; the half vector vanishes when the light is exactly
// opposite the eye, and then there is none.
fn blinn_phong(n: vec3<f32>, l: vec3<f32>, eye: vec3<f32>, shininess: f32) -> f32 {
    let h = normalize_or(l + eye, vec3<f32>(0.0));
    return pow0(unit(dot(n, h)), shininess);
}

// Eq. 2.5 / listing 2.1 with the key light, without the listing's final `* (1 − al)`
// (our colours are straight, not premultiplied; see docs/effects.md).
fn shade_gooch(base: vec3<f32>, n: vec3<f32>, l: vec3<f32>, alpha: f32, beta: f32, blue: f32, yellow: f32) -> vec3<f32> {
    let t = (1.0 + dot(n, l)) * 0.5;
    let cool = vec3<f32>(0.0, 0.0, blue) + alpha * base;
    let warm = vec3<f32>(yellow, yellow, 0.0) + beta * base;
    return clamp(mix(cool, warm, t), vec3<f32>(0.0), vec3<f32>(1.0));
}

// Listing 2.2: ambient, key and fill (clamped) and rim (signed, as in the listing),
// and a view-dependent Phong highlight from the key light.
fn shade_npr(base: vec3<f32>, n: vec3<f32>, eye: vec3<f32>,
             key: vec3<f32>, key_radiance: vec3<f32>, fill: vec3<f32>, fill_radiance: vec3<f32>,
             rim: vec3<f32>, rim_radiance: vec3<f32>, ambient: f32, specular: bool, specular_power: f32) -> vec3<f32> {
    let nl = dot(n, key);
    var c = base * ambient
        + base * key_radiance * max(nl, 0.0)
        + base * fill_radiance * max(dot(n, fill), 0.0)
        + base * rim_radiance * dot(n, rim);
    if specular && nl > 0.0 {
        let r = 2.0 * nl * n - key;
        c += key_radiance * 0.5 * pow0(unit(dot(r, eye)), specular_power);
    }
    return clamp(c, vec3<f32>(0.0), vec3<f32>(1.0));
}
