//! The GPU harness: every formula of `effects.wgsl`, run in a compute pass over a grid
//! of inputs that includes 0, 1, the boundaries and extreme parameters, against its Rust
//! mirror (`effects::{ops, cues}`, `shading`). They must agree within 1e-5.

mod common;

use diaphane_renderer::effects::cues::{self, Neighbours};
use diaphane_renderer::effects::{LIBRARY_WGSL, ops};
use diaphane_renderer::scene::Light;
use diaphane_renderer::shading;
use diaphane_renderer::spec::ShadingSpec;
use glam::DVec3;

const SLOTS: usize = 12;

/// One case: the formula's code and up to 7 vec4 of arguments.
#[derive(Clone)]
struct Case {
    kind: u32,
    args: Vec<[f32; 4]>,
    expect: [f64; 3],
    what: String,
}

const KERNEL: &str = r#"
@group(0) @binding(0) var<storage, read> cases: array<vec4<f32>>;
@group(0) @binding(1) var<storage, read_write> results: array<vec4<f32>>;

fn arg(i: u32, k: u32) -> vec4<f32> { return cases[i * 12u + 1u + k]; }

// The lights of the library's `lit()`, set per case.
var<private> harness_lights: array<Light, 8>;
fn scene_light(i: u32) -> Light { return harness_lights[i]; }

@compute @workgroup_size(64)
fn run(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x;
    if i >= arrayLength(&results) { return; }
    let kind = u32(cases[i * 12u].x);
    let a = arg(i, 0u);
    let b = arg(i, 1u);
    let c = arg(i, 2u);
    let d = arg(i, 3u);
    let e = arg(i, 4u);
    let f = arg(i, 5u);
    var r = vec3<f32>(0.0);
    switch kind {
        case 0u: { r.x = op_probsum(a.x, a.y); }
        case 1u: { r.x = op_max(a.x, a.y); }
        case 2u: { r.x = op_min(a.x, a.y); }
        case 3u: { r.x = op_einstein(a.x, a.y); }
        case 4u: { r.x = op_bounded(a.x, a.y); }
        case 5u: { r.x = op_dubois_prade(a.x, a.y, a.z); }
        case 6u: { r.x = op_weighted_finish(a.x * unit(a.y) + a.z * unit(a.w), a.x + a.z); }
        case 7u: { r.x = curvature_normals(a.xyz, b.xyz, c.xyz, d.xyz, e.xyz); }
        case 8u: { r.x = cue_curvature_measure(a.x, a.y, a.z); }
        case 9u: { r.x = light_shape(a.xyz, b.xyz); }
        case 10u: { r.x = three_point_shape(a.xyz, b.xyz, c.xyz, d.xyz); }
        case 11u: { r.x = cue_shape(a.x, a.y); }
        case 12u: { r.x = cue_distance(a.x, a.y); }
        case 13u: { r.x = cue_fog(a.x, a.y); }
        case 14u: { r.x = cue_bruckner(a.x, b.xyz, c.xyz, a.y, a.z, a.w, b.w); }
        case 15u: { r.x = edge_factor(a.x, a.y); }
        case 16u: { r = colour_chromadepth(a.xyz, b.xyz, c.x, c.y, c.z, c.w, a.w); }
        case 17u: { r = colour_attention(a.xyz, a.w); }
        case 18u: { r = shade_gooch(a.xyz, b.xyz, c.xyz, d.x, d.y, d.z, d.w); }
        case 19u: { r = shade_npr(a.xyz, b.xyz, c.xyz, d.xyz, d.www, e.xyz, e.www, f.xyz, f.www, a.w, b.w > 0.5, c.w); }
        case 20u: { r.x = blinn_phong(a.xyz, b.xyz, c.xyz, a.w); }
        case 21u: { r.x = pow0(a.x, a.y); }
        case 22u: {
            harness_lights[0] = Light(e, f);
            harness_lights[1] = Light(arg(i, 6u), arg(i, 7u));
            harness_lights[2] = Light(arg(i, 8u), arg(i, 9u));
            r = lit(a.xyz, b.xyz, c.xyz, u32(a.w), d.x, d.y, d.z, d.w);
        }
        default: { r = vec3<f32>(-7.0); }
    }
    results[i] = vec4<f32>(r, 0.0);
}
"#;

fn v3(x: [f32; 4]) -> DVec3 {
    DVec3::new(x[0] as f64, x[1] as f64, x[2] as f64)
}

fn unitv(x: f32, y: f32, z: f32) -> [f32; 3] {
    let l = (x * x + y * y + z * z).sqrt();
    [x / l, y / l, z / l]
}

fn with_w(v: [f32; 3], w: f32) -> [f32; 4] {
    [v[0], v[1], v[2], w]
}

/// Scalars that exercise the edges: 0, 1, tiny, nearly 1, and out of range.
const EDGE: [f32; 9] = [0.0, 1.0, 1e-7, 0.9999999, 0.5, 0.25, 0.75, -0.5, 1.5];

fn cases() -> Vec<Case> {
    let mut out = Vec::new();
    let mut push = |kind: u32, args: Vec<[f32; 4]>, expect: [f64; 3], what: String| {
        out.push(Case {
            kind,
            args,
            expect,
            what,
        })
    };
    let f = |x: f32| x as f64;
    for &a in &EDGE {
        for &b in &EDGE {
            let s = format!("({a}, {b})");
            push(
                0,
                vec![[a, b, 0.0, 0.0]],
                [ops::probsum(f(a), f(b)), 0.0, 0.0],
                format!("probsum{s}"),
            );
            push(
                1,
                vec![[a, b, 0.0, 0.0]],
                [ops::max(f(a), f(b)), 0.0, 0.0],
                format!("max{s}"),
            );
            push(
                2,
                vec![[a, b, 0.0, 0.0]],
                [ops::min(f(a), f(b)), 0.0, 0.0],
                format!("min{s}"),
            );
            push(
                3,
                vec![[a, b, 0.0, 0.0]],
                [ops::einstein(f(a), f(b)), 0.0, 0.0],
                format!("einstein{s}"),
            );
            push(
                4,
                vec![[a, b, 0.0, 0.0]],
                [ops::bounded(f(a), f(b)), 0.0, 0.0],
                format!("bounded{s}"),
            );
            for alpha in [0.0f32, 0.3, 1.0] {
                push(
                    5,
                    vec![[a, b, alpha, 0.0]],
                    [ops::dubois_prade(f(a), f(b), f(alpha)), 0.0, 0.0],
                    format!("dubois_prade{s} α={alpha}"),
                );
            }
            for (wa, wb) in [(0.0f32, 0.0f32), (1.0, 0.0), (2.0, 3.0), (1e-6, 1e6)] {
                push(
                    6,
                    vec![[wa, a, wb, b]],
                    [ops::weighted(&[f(a), f(b)], &[f(wa), f(wb)]), 0.0, 0.0],
                    format!("weighted{s} w=({wa}, {wb})"),
                );
            }
            for p in [0.0f32, 0.25, 1.0, 2.5, 100.0] {
                push(
                    11,
                    vec![[a, p, 0.0, 0.0]],
                    [cues::shape_power(f(a), f(p)), 0.0, 0.0],
                    format!("shape({a}, sP={p})"),
                );
                // pow0 is only ever applied to values in [0, 1] (and guards those below).
                if a <= 1.0 {
                    push(
                        21,
                        vec![[a, p, 0.0, 0.0]],
                        [cues::pow0(f(a), f(p)), 0.0, 0.0],
                        format!("pow0({a}, {p})"),
                    );
                }
            }
            push(
                15,
                vec![[a, b, 0.0, 0.0]],
                [cues::edge_factor(f(a), f(b)), 0.0, 0.0],
                format!("edge{s}"),
            );
        }
        for d in [0.0f32, 1.0, 5.0, 25.0, 1000.0] {
            for next in [-1.0f32, 0.0, 1e-6, 0.01, 0.5, 1.0, 2.0] {
                push(
                    12,
                    vec![[next, d, 0.0, 0.0]],
                    [cues::distance_linear(f(next), f(d)), 0.0, 0.0],
                    format!("distance({next}, dP={d})"),
                );
                push(
                    13,
                    vec![[next, d, 0.0, 0.0]],
                    [cues::fog(f(next), f(d)), 0.0, 0.0],
                    format!("fog({next}, dP={d})"),
                );
            }
        }
        for gain in [0.0f32, 10.0, 1000.0] {
            for lap in [-0.5f32, 0.0, 1e-4, 0.2] {
                push(
                    8,
                    vec![[a, lap, gain, 0.0]],
                    [ops::probsum(f(a), ops::unit(f(gain) * f(lap).abs())), 0.0, 0.0],
                    format!("curvature measure({a}, {lap}, gain {gain})"),
                );
            }
        }
    }
    let dirs = [
        unitv(0.0, 0.0, 1.0),
        unitv(1.0, 0.0, 0.0),
        unitv(-0.4, 0.6, 1.0),
        unitv(0.0, 0.0, -1.0),
        unitv(1.0, 1e-6, 0.0),
        unitv(0.3, -0.9, 0.2),
    ];
    for &n in &dirs {
        for &l in &dirs {
            let (nv, lv) = (v3(with_w(n, 0.0)), v3(with_w(l, 0.0)));
            push(
                9,
                vec![with_w(n, 0.0), with_w(l, 0.0)],
                [cues::light_shape(nv, lv), 0.0, 0.0],
                format!("light {n:?} {l:?}"),
            );
            for &e in &dirs[..3] {
                let ev = v3(with_w(e, 0.0));
                push(
                    10,
                    vec![with_w(n, 0.0), with_w(l, 0.0), with_w(e, 0.0), with_w(dirs[3], 0.0)],
                    [cues::three_point_shape(nv, lv, ev, v3(with_w(dirs[3], 0.0))), 0.0, 0.0],
                    format!("three point {n:?}"),
                );
                for shininess in [1.0f32, 32.0, 4096.0] {
                    push(
                        20,
                        vec![with_w(n, shininess), with_w(l, 0.0), with_w(e, 0.0)],
                        [shading::blinn_phong(nv, lv, ev, f(shininess)), 0.0, 0.0],
                        format!("blinn-phong {n:?} {l:?} {e:?} {shininess}"),
                    );
                }
            }
            for (imp, depth, acc, dp, sp) in [
                (0.0f32, 0.5f32, 0.0f32, 0.0f32, 2.5f32),
                (0.0, 0.5, 0.0, 2.0, 2.5),
                (0.5, 0.2, 0.3, 2.0, 2.5),
                (0.9, 1.0, 0.0, 3.0, 0.0),
                (0.5, 0.0, 1.0, 1000.0, 100.0),
                (1.0, 0.3, 0.3, 1.0, 1.0),
                // Exponents beyond f32: (1000 |n·l|)^100 overflows; importance 1 and 0.5.
                (1.0, 0.0, 0.0, 1000.0, 100.0),
                (0.5, 0.0, 0.0, 1000.0, 100.0),
                (0.999999, 0.0, 0.0, 10.0, 40.0),
                (0.3, 0.0, 0.0, 1.5, 100.0),
            ] {
                push(
                    14,
                    vec![[imp, depth, acc, dp], with_w(n, sp), with_w(l, 0.0)],
                    [cues::bruckner(f(imp), nv, lv, f(depth), f(acc), f(dp), f(sp)), 0.0, 0.0],
                    format!("bruckner imp={imp} d={depth} acc={acc} dP={dp} sP={sp}"),
                );
            }
            let gooch = [0.25f32, 0.5, 0.4, 0.4];
            let base = [0.8f32, 0.3, 0.1];
            let want = shading::shade(
                base.map(f),
                nv,
                nv,
                &[Light {
                    direction: l.map(f),
                    radiance: [1.0; 3],
                }],
                &ShadingSpec::Gooch {
                    alpha: 0.25,
                    beta: 0.5,
                    blue: 0.4,
                    yellow: 0.4,
                },
            );
            // The CPU mirror flips the normal to face the eye; pass the eye = n so it does not.
            push(
                18,
                vec![with_w(base, 0.0), with_w(n, 0.0), with_w(l, 0.0), gooch],
                want,
                format!("gooch {n:?} {l:?}"),
            );
            for specular in [false, true] {
                let lights = [
                    Light {
                        direction: l.map(f),
                        radiance: [1.0; 3],
                    },
                    Light {
                        direction: dirs[1].map(f),
                        radiance: [0.5; 3],
                    },
                    Light {
                        direction: dirs[3].map(f),
                        radiance: [0.6; 3],
                    },
                ];
                let eye = dirs[2];
                let want = shading::shade(
                    base.map(f),
                    if nv.dot(v3(with_w(eye, 0.0))) < 0.0 { -nv } else { nv },
                    v3(with_w(eye, 0.0)),
                    &lights,
                    &ShadingSpec::Npr {
                        ambient: 0.3,
                        specular,
                        specular_power: 16.0,
                    },
                );
                // The shader receives the normal already facing the eye.
                let nf = if nv.dot(v3(with_w(eye, 0.0))) < 0.0 {
                    n.map(|c| -c)
                } else {
                    n
                };
                push(
                    19,
                    vec![
                        with_w(base, 0.3),
                        with_w(nf, if specular { 1.0 } else { 0.0 }),
                        with_w(eye, 16.0),
                        with_w(l, 1.0),
                        with_w(dirs[1], 0.5),
                        with_w(dirs[3], 0.6),
                    ],
                    want,
                    format!("npr {n:?} {l:?} specular={specular}"),
                );
            }
        }
    }
    // Lambert and Phong over up to three lights, strong lights included (clamped).
    for &n in &dirs {
        for count in [0u32, 1, 3] {
            for (amb, diff, spec, shin, rad) in [
                (0.25f32, 0.75f32, 0.0f32, 1.0f32, 1.0f32),
                (0.25, 0.75, 0.2, 32.0, 1.0),
                (0.1, 0.9, 1.0, 4096.0, 1.0),
                (0.25, 0.75, 0.2, 32.0, 100.0),
            ] {
                let base = [0.7f32, 0.4, 0.2];
                let eye = dirs[2];
                let light_dirs = [dirs[0], dirs[1], dirs[5]];
                let lights: Vec<Light> = (0..count as usize)
                    .map(|k| Light {
                        direction: light_dirs[k].map(f),
                        radiance: [f(rad) * 0.8, f(rad) * 0.9, f(rad)],
                    })
                    .collect();
                let spec_model = if spec > 0.0 {
                    ShadingSpec::Phong {
                        ambient: f(amb),
                        diffuse: f(diff),
                        specular: f(spec),
                        shininess: f(shin),
                    }
                } else {
                    ShadingSpec::Lambert {
                        ambient: f(amb),
                        diffuse: f(diff),
                    }
                };
                // The shader receives the normal already facing the eye.
                let nv = v3(with_w(n, 0.0));
                let ev = v3(with_w(eye, 0.0));
                let nf = if nv.dot(ev) < 0.0 { n.map(|c| -c) } else { n };
                let want = shading::shade(base.map(f), v3(with_w(nf, 0.0)), ev, &lights, &spec_model);
                let mut args = vec![
                    with_w(base, count as f32),
                    with_w(nf, 0.0),
                    with_w(eye, 0.0),
                    [amb, diff, spec, shin],
                ];
                for k in 0..3 {
                    let r = [rad * 0.8, rad * 0.9, rad, 0.0];
                    args.push(with_w(light_dirs[k], 0.0));
                    args.push(r);
                }
                push(
                    22,
                    args,
                    want,
                    format!("lit {n:?} lights={count} spec={spec} shin={shin} rad={rad}"),
                );
            }
        }
    }
    // Curvature from four neighbours, including identical, opposite and perpendicular ones.
    for (k, nb) in [
        [dirs[0]; 4],
        [dirs[1]; 4],
        [dirs[3]; 4],
        [dirs[0], dirs[1], dirs[2], dirs[5]],
    ]
    .iter()
    .enumerate()
    {
        let n = dirs[0];
        let nbs = Neighbours {
            normal: nb.map(|m| v3(with_w(m, 0.0))),
            depth: [0.0; 4],
        };
        push(
            7,
            vec![
                with_w(n, 0.0),
                with_w(nb[0], 0.0),
                with_w(nb[1], 0.0),
                with_w(nb[2], 0.0),
                with_w(nb[3], 0.0),
            ],
            [cues::curvature_normals(v3(with_w(n, 0.0)), &nbs), 0.0, 0.0],
            format!("curvature normals {k}"),
        );
    }
    for (z, next, curv, wd, wc) in [
        (0.0f32, -1.0f32, 0.0f32, 0.0f32, 0.0f32),
        (1.0, 0.5, 1.0, 1.0, 1.0),
        (0.3, 0.1, 0.4, 0.5, 0.2),
    ] {
        let (near, far) = ([1.0f32, 0.85, 0.1], [0.1f32, 0.3, 1.0]);
        let c = cues::chromadepth(
            v3(with_w(near, 0.0)),
            v3(with_w(far, 0.0)),
            f(z),
            f(next),
            f(curv),
            f(wd),
            f(wc),
        );
        push(
            16,
            vec![with_w(near, wc), with_w(far, 0.0), [z, next, curv, wd]],
            c.to_array(),
            format!("chromadepth z={z}"),
        );
    }
    for imp in [0.0f32, 0.5, 1.0] {
        let col = [0.9f32, 0.2, 0.4];
        let c = cues::attention(v3(with_w(col, 0.0)), f(imp));
        push(17, vec![with_w(col, imp)], c.to_array(), format!("attention {imp}"));
    }
    out
}

#[test]
fn every_wgsl_formula_matches_its_rust_mirror() {
    let gpu = common::gpu();
    let cases = cases();
    let mut data = vec![[0.0f32; 4]; cases.len() * SLOTS];
    for (i, c) in cases.iter().enumerate() {
        data[i * SLOTS][0] = c.kind as f32;
        assert!(c.args.len() < SLOTS);
        for (k, a) in c.args.iter().enumerate() {
            data[i * SLOTS + 1 + k] = *a;
        }
    }
    let source = format!("{LIBRARY_WGSL}\n{KERNEL}");
    let results = gpu
        .run_compute_for_tests(
            &source,
            "run",
            bytemuck::cast_slice(&data),
            cases.len() * 16,
            cases.len() as u32,
        )
        .unwrap();
    let results: Vec<[f32; 4]> = bytemuck::pod_collect_to_vec(&results);
    let mut worst = 0.0f64;
    for (c, r) in cases.iter().zip(&results) {
        for k in 0..3 {
            let e = (r[k] as f64 - c.expect[k]).abs();
            assert!(r[k].is_finite(), "{}: non-finite {r:?}", c.what);
            assert!(e <= 1e-5, "{}: GPU {:?} vs Rust {:?}", c.what, r, c.expect);
            worst = worst.max(e);
        }
    }
    eprintln!("{} cases, worst difference {worst:.2e}", cases.len());
    assert!(cases.len() > 1000);
}

/// The generated opacity expression of a plan (`EffectPlan::wgsl_opacity`), on the GPU
/// over a grid of sample inputs, against `EffectPlan::eval_opacity`.
#[test]
fn generated_opacity_expressions_match_the_cpu_evaluation() {
    use diaphane_renderer::SceneSpec;
    use diaphane_renderer::effects::plan::{EffectPlan, SampleInputs};
    let gpu = common::gpu();
    let expressions = [
        "base",
        "importance",
        "0.37",
        "curvature(sP=0.25, depth_gain=10)",
        "curvature(sP=0, depth_gain=1000)",
        "light(sP=2)",
        "three_point(sP=0.5)",
        "distance(dP=7)",
        "fog(dP=1000)",
        "bruckner(dP=1000, sP=100)",
        "bruckner(dP=2, sP=2.5)",
        "probsum(curvature, fog, importance)",
        "max(probsum(curvature(sP=0.25), fog(dP=25)), importance)",
        "min(light, 0.8, base)",
        "weighted(curvature, fog, importance, weights=[2, 0, 1e-6])",
        "weighted(base, fog, weights=[0, 0])",
        "einstein(bounded(light, distance), base)",
        "dubois_prade(curvature, fog, alpha=0)",
        "dubois_prade(max(base, importance), bruckner, alpha=0.7)",
    ];
    let dirs = [
        unitv(0.0, 0.0, 1.0),
        unitv(-0.4, 0.6, 1.0),
        unitv(1.0, 1e-6, 0.0),
        unitv(0.3, -0.9, 0.2),
    ];
    let lights: Vec<Light> = [unitv(-0.4, 0.6, 1.0), unitv(0.7, -0.2, 0.6), unitv(0.0, 0.4, -1.0)]
        .iter()
        .map(|d| Light {
            direction: d.map(|c| c as f64),
            radiance: [1.0; 3],
        })
        .collect();
    let mut worst = 0.0f64;
    let mut total = 0;
    for expr in expressions {
        let spec = SceneSpec::from_json(&format!(r#"{{"model": "m.obj", "opacity": "{expr}"}}"#)).unwrap();
        let plan = EffectPlan::resolve(&spec);
        let kernel = format!(
            r#"
struct Params {{ slots: array<vec4<f32>, 16> }}
var<private> params: Params;
// Opacity expressions never light anything; the library's `lit()` needs the function.
fn scene_light(i: u32) -> Light {{ return Light(vec4<f32>(0.0), vec4<f32>(0.0)); }}
{}
@group(0) @binding(0) var<storage, read> cases: array<vec4<f32>>;
@group(0) @binding(1) var<storage, read_write> results: array<vec4<f32>>;
@compute @workgroup_size(64)
fn run(@builtin(global_invocation_id) gid: vec3<u32>) {{
    let i = gid.x;
    if i >= arrayLength(&results) {{ return; }}
    for (var k = 0u; k < 16u; k++) {{ params.slots[k] = cases[k]; }}
    let b = 16u + i * 5u;
    var c: Ctx;
    c.normal = cases[b].xyz;
    c.depth = cases[b].w;
    c.key = cases[b + 1u].xyz;
    c.next = cases[b + 1u].w;
    c.fill = cases[b + 2u].xyz;
    c.accumulated = cases[b + 2u].w;
    c.rim = cases[b + 3u].xyz;
    c.curv_normals = cases[b + 3u].w;
    c.laplacian = cases[b + 4u].x;
    c.opacity = cases[b + 4u].y;
    c.importance = cases[b + 4u].z;
    c.eye = vec3<f32>(0.0, 0.0, 1.0);
    results[i] = vec4<f32>(sample_alpha(c), 0.0, 0.0, 0.0);
}}
"#,
            plan.wgsl_opacity()
        );
        let mut data = vec![[0.0f32; 4]; 16];
        for (k, v) in plan.slots().iter().enumerate() {
            data[k / 4][k % 4] = *v;
        }
        let mut expect = Vec::new();
        for &n in &dirs {
            for depth in [0.0f32, 0.3, 1.0] {
                for next in [-1.0f32, 0.0, 0.05, 1.0] {
                    for acc in [0.0f32, 0.5, 1.0] {
                        for curv in [0.0f32, 0.3, 1.0] {
                            for lap in [0.0f32, 0.01, -0.2] {
                                for importance in [0.0f32, 0.6, 1.0] {
                                    let opacity = 0.5f32;
                                    let l = &lights;
                                    let lw = |k: usize, w: f32| {
                                        [
                                            l[k].direction[0] as f32,
                                            l[k].direction[1] as f32,
                                            l[k].direction[2] as f32,
                                            w,
                                        ]
                                    };
                                    data.push(with_w(n, depth));
                                    data.push(lw(0, next));
                                    data.push(lw(1, acc));
                                    data.push(lw(2, curv));
                                    data.push([lap, opacity, importance, 0.0]);
                                    let s = SampleInputs {
                                        normal: v3(with_w(n, 0.0)),
                                        eye: DVec3::Z,
                                        depth: depth as f64,
                                        next: next as f64,
                                        accumulated: acc as f64,
                                        curv_normals: curv as f64,
                                        laplacian: lap as f64,
                                        colour: [0.5; 3],
                                        opacity: opacity as f64,
                                        importance: importance as f64,
                                        fixed_opacity: false,
                                        label_coverage: None,
                                    };
                                    expect.push(plan.eval_opacity(&s, &lights));
                                }
                            }
                        }
                    }
                }
            }
        }
        let source = format!("{LIBRARY_WGSL}\n{kernel}");
        let out = gpu
            .run_compute_for_tests(
                &source,
                "run",
                bytemuck::cast_slice(&data),
                expect.len() * 16,
                expect.len() as u32,
            )
            .unwrap_or_else(|e| panic!("{expr}: {e}"));
        let out: Vec<[f32; 4]> = bytemuck::pod_collect_to_vec(&out);
        for (k, (g, c)) in out.iter().zip(&expect).enumerate() {
            let e = (g[0] as f64 - c).abs();
            assert!(
                g[0].is_finite() && e <= 1e-5,
                "{expr} case {k}: GPU {} vs Rust {c}",
                g[0]
            );
            worst = worst.max(e);
        }
        total += expect.len();
    }
    eprintln!("{total} expression cases, worst difference {worst:.2e}");
}
