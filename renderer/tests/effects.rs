//! Every cue, operator, shading model, colour mode and method preset, rendered on the
//! GPU and by the reference: the generated shader and the Rust pipeline must agree.

mod common;

use common::*;
use diaphane_renderer::Capture;

/// A model with two nested meshes, so that curvature, depth cues and per-mesh
/// importance all vary across the image.
const BASE: &str = r#"{"model": "models/adk.obj", "size": [120, 100], "camera": {"yaw_deg": 30, "pitch_deg": 15}, "layers": {"max": 32}, "meshes": {"backbone": {"importance": 1.0}}, "material": {"importance": 0.2}}"#;

fn spec(extra: &str) -> String {
    merged(BASE, extra)
}

fn check(name: &str, extra: &str) -> diaphane_renderer::GpuImage {
    let scene = scene(&spec(extra));
    let (g, r) = render_both(&scene);
    let tol = if scene.effects.needs_neighbours() {
        &NEIGHBOURLY
    } else {
        &STRICT
    };
    assert_layers_agree(name, &scene, &g, &r, tol);
    assert_composites_agree(name, &g, &r, 2.0 / 255.0, 0.99);
    g
}

#[test]
fn each_cue_alone() {
    for cue in [
        "base",
        "importance",
        "curvature",
        "curvature(sP=1, depth_gain=30)",
        "light",
        "three_point(sP=2)",
        "distance(dP=10)",
        "fog",
        "fog(dP=1000)",
        "bruckner",
        "bruckner(dP=1, sP=0)",
        "0.35",
    ] {
        check(cue, &format!(r#", "opacity": "{cue}""#));
    }
}

#[test]
fn each_operator_over_shape_and_depth() {
    for expr in [
        "probsum(curvature, fog)",
        "max(curvature, fog)",
        "min(curvature, fog, 0.8)",
        "weighted(curvature, fog, importance, weights=[2, 1, 0.5])",
        "weighted(curvature, fog, weights=[0, 0])",
        "einstein(light, distance(dP=5))",
        "bounded(curvature, fog)",
        "dubois_prade(curvature, fog, alpha=0.3)",
        "max(probsum(curvature(sP=0.25), fog(dP=25)), importance)",
    ] {
        check(expr, &format!(r#", "opacity": "{expr}""#));
    }
}

#[test]
fn each_shading_model_and_colour_mode() {
    for (name, extra) in [
        ("unlit", r#", "shading": {"model": "unlit"}"#),
        ("lambert", r#", "shading": {"model": "lambert", "ambient": 0.1}"#),
        ("phong", r#", "shading": {"model": "phong", "shininess": 4096}"#),
        ("gooch", r#", "shading": {"model": "gooch"}"#),
        ("npr", r#", "shading": {"model": "npr"}"#),
        (
            "npr specular",
            r#", "shading": {"model": "npr", "specular": true, "specular_power": 8}"#,
        ),
        ("edges", r#", "edges": {"threshold": 0.3}"#),
        (
            "edges not opaque",
            r#", "edges": {"threshold": 0.1, "opaque": false, "colour": [0.2, 0, 0]}"#,
        ),
        ("chromadepth", r#", "colour": {"mode": "chromadepth"}"#),
        (
            "chromadepth eq 2.4 terms",
            r#", "colour": {"mode": "chromadepth", "distance_weight": 1, "curvature_weight": 1}"#,
        ),
        ("attention", r#", "colour": {"mode": "attention"}"#),
        ("selective", r#", "selective_transparency": true, "opacity": "fog""#),
        (
            "perspective npr",
            r#", "camera": {"projection": "perspective", "yaw_deg": 30}, "shading": {"model": "npr", "specular": true}"#,
        ),
    ] {
        check(name, extra);
    }
}

#[test]
fn the_four_methods() {
    for method in ["labels-over", "classic", "ghosting", "opaque"] {
        check(method, &format!(r#", "method": "{method}""#));
    }
    // Ghosting keeps a mesh whose opacity is given fixed: an opaque backbone in a ghost.
    let g = check(
        "ghosting with an opaque inner mesh",
        r#", "method": "ghosting", "meshes": {"backbone": {"opacity": 1.0, "importance": 1.0}}"#,
    );
    let stack = g.stack.as_ref().unwrap();
    for l in &stack.layers {
        for (m, c) in l.mesh.iter().zip(&l.rgba) {
            if *m == 2 {
                assert_eq!(c[3], 1.0, "the backbone keeps opacity 1");
            }
        }
    }
}

#[test]
fn the_method_presets_do_what_the_study_needs() {
    let render = |m: &str| {
        let s = scene(&spec(&format!(r#", "method": "{m}", "layers": {{}}"#)));
        (
            s.clone(),
            gpu()
                .render(
                    &s,
                    Capture {
                        layers: true,
                        composite_f32: false,
                    },
                )
                .unwrap(),
        )
    };
    // opaque: one layer, depth-tested.
    let (s, opaque) = render("opaque");
    assert_eq!(s.layer_budget(), 1);
    assert_eq!(opaque.stats.rendered, 1);
    // labels-over draws the object exactly as opaque does (here without labels: the
    // same image, bit for bit), never an empty frame.
    let (over_scene, over) = render("labels-over");
    assert_eq!(over_scene.layer_budget(), 1);
    assert!(over_scene.labels_on_top());
    assert_eq!(over.composite_rgba8, opaque.composite_rgba8);
    let background = over
        .composite_rgba8
        .chunks(4)
        .filter(|p| *p == [255, 255, 255, 255])
        .count();
    assert!(
        background < over.composite_rgba8.len() / 4 * 3 / 4,
        "the object covers a good part of the image ({background} background pixels)"
    );
    assert!(
        opaque.stack.unwrap().layers[0]
            .rgba
            .iter()
            .all(|c| c[3] == 0.0 || c[3] == 1.0)
    );
    // ghosting: opacity varies with shape and depth, unlike classic's one value.
    let (_, ghost) = render("ghosting");
    let alphas: Vec<f32> = ghost.stack.unwrap().layers[0]
        .rgba
        .iter()
        .map(|c| c[3])
        .filter(|a| *a > 0.0)
        .collect();
    let lo = alphas.iter().cloned().fold(1.0, f32::min);
    let hi = alphas.iter().cloned().fold(0.0, f32::max);
    assert!(hi - lo > 0.3, "ghosting spans the opacity range: {lo}..{hi}");
}

#[test]
fn parameters_do_not_recompile_and_structures_do() {
    // A renderer of its own: other tests compile variants concurrently on the shared one.
    let gpu = diaphane_renderer::GpuRenderer::new(&diaphane_renderer::AdapterChoice::from_env()).unwrap();
    assert_eq!(gpu.compiled_shade_variants(), 0);
    let fog = |dp| scene(&spec(&format!(r#", "size": [32, 32], "opacity": "fog(dP={dp})""#)));
    gpu.render(&fog(1), Capture::default()).unwrap();
    // The first one-pass render of adk tries the slots (their composite and the empty
    // tiles' background, shared by every plan), finds adk deeper than they hold, and
    // renders from the lists (their composite); later renders of adk at this size go
    // straight to the lists.
    assert_eq!(gpu.compiled_shade_variants(), 3, "slots, background, lists");
    for dp in [7, 25, 300] {
        gpu.render(&fog(dp), Capture::default()).unwrap();
    }
    assert_eq!(gpu.compiled_shade_variants(), 3, "no variant for another fog value");
    let s = scene(&spec(r#", "size": [32, 32], "opacity": "distance(dP=7)""#));
    gpu.render(&s, Capture::default()).unwrap();
    assert_eq!(gpu.compiled_shade_variants(), 4, "a new structure compiles once");
    gpu.render(
        &s,
        Capture {
            layers: true,
            composite_f32: false,
        },
    )
    .unwrap();
    assert_eq!(gpu.compiled_shade_variants(), 5, "capturing is a variant of its own");
}

/// Neighbour-reading effects at the image border: zoomed in, the model crosses all four
/// edges, where the GPU's clamped loads and the reference's clamped indices must agree
/// (a neighbour outside the image is the sample itself, so the border is not a crease).
#[test]
fn curvature_and_edges_at_the_image_border() {
    let camera = r#", "camera": {"yaw_deg": 30, "pitch_deg": 15, "zoom": 3}"#;
    for (name, extra) in [
        (
            "curvature at the border",
            r#", "opacity": "curvature(sP=1, depth_gain=30)""#,
        ),
        ("edges at the border", r#", "edges": {"threshold": 0.3}"#),
        (
            "chromadepth curvature at the border",
            r#", "colour": {"mode": "chromadepth", "curvature_weight": 1}"#,
        ),
    ] {
        let g = check(name, &format!("{camera}{extra}"));
        let (w, h) = (120usize, 100usize);
        let first = &g.stack.as_ref().unwrap().layers[0];
        let covered = |x: usize, y: usize| first.rgba[y * w + x][3] > 0.0;
        // The case is a border case only if the model really reaches every edge.
        assert!(
            (0..w).any(|x| covered(x, 0)) && (0..w).any(|x| covered(x, h - 1)),
            "{name}"
        );
        assert!(
            (0..h).any(|y| covered(0, y)) && (0..h).any(|y| covered(w - 1, y)),
            "{name}"
        );
        assert!(first.rgba.iter().all(|c| c.iter().all(|v| v.is_finite())), "{name}");
    }
}
