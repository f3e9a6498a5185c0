//! The one-pass path (one geometry pass, one compute pass, nothing per layer): which
//! scenes take it, and that its composite is the per-layer stack's bit for bit on every
//! shipped model, every effect that reads no neighbouring pixel, and the hard cases.

mod common;

use common::*;
use diaphane_renderer::{Capture, GpuImage, RenderPath, Scene};

const STIMULUS: Capture = Capture::COMPOSITE_F32;

/// Renders `scene` per layer (capturing) and as a stimulus; the stimulus must take the
/// one-pass path and agree bit for bit.
fn one_pass_agrees(scene: &Scene) -> GpuImage {
    let captured = render_gpu(scene);
    assert_eq!(captured.path, RenderPath::PerLayer, "a captured render is per layer");
    assert!(captured.path_reason.contains("captured"), "{}", captured.path_reason);
    let one = gpu().render(scene, STIMULUS).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(one.path, RenderPath::OnePass, "{}", one.path_reason);
    assert_one_pass_agrees(scene, &captured);
    one
}

fn lists_or_skip() -> bool {
    if !gpu().has_fragment_lists() {
        eprintln!("skipped: {} has no fragment lists", gpu().adapter().label());
        return false;
    }
    true
}

#[test]
fn every_shipped_model_in_one_pass_is_the_stack_composite() {
    if !lists_or_skip() {
        return;
    }
    for model in catalogue().models {
        if !model.committed && !repo_root().join("models").join(&model.file).exists() {
            continue;
        }
        let s = scene(&format!(
            r#"{{"model": "models/{}", "size": [160, 120], "camera": {{"yaw_deg": 30, "pitch_deg": 15}}, "layers": {{"max": 64}}}}"#,
            model.file
        ));
        let one = one_pass_agrees(&s);
        assert!(one.stats.rendered > 1, "{}: a transparent model has layers", model.file);
        assert!(
            one.composite_rgba8
                .chunks(4)
                .any(|p| p != one.composite_rgba8[..4].as_ref()),
            "{}: the image is not uniform",
            model.file
        );
    }
}

#[test]
fn effects_without_neighbour_reads_take_one_pass_and_agree() {
    if !lists_or_skip() {
        return;
    }
    let base = r#"{"model": "models/adk.obj", "size": [128, 96], "camera": {"yaw_deg": 30, "pitch_deg": 15}}"#;
    for extra in [
        r#""method": "classic""#,
        r#""method": "opaque""#,
        r#""method": "labels-over", "labels": [{"text": "LID", "position": [0, 30, 20], "height": 7}, {"text": "CORE", "position": [5, 0, 0], "height": 5}]"#,
        r#""opacity": "fog""#,
        r#""opacity": "distance(dP=5)""#,
        r#""opacity": "light""#,
        r#""opacity": "three_point""#,
        r#""opacity": "bruckner""#,
        r#""opacity": "max(fog, importance)", "meshes": {"backbone": {"importance": 1.0}}"#,
        r#""selective_transparency": true"#,
        r#""colour": {"mode": "chromadepth", "curvature_weight": 0}"#,
        r#""colour": {"mode": "attention"}, "meshes": {"backbone": {"importance": 1.0}}"#,
        r#""shading": {"model": "gooch"}"#,
        r#""shading": {"model": "npr", "specular": true}"#,
        r#""shading": {"model": "lambert"}, "camera": {"projection": "perspective", "yaw_deg": 10}"#,
        r#""layers": {"max": 3}"#,
    ] {
        let s = scene(&merged(base, extra));
        let one = one_pass_agrees(&s);
        assert_eq!(one.timings.geometry_passes, 1, "{extra}");
    }
}

#[test]
fn a_budget_below_the_depth_complexity_cuts_the_same_layers() {
    if !lists_or_skip() {
        return;
    }
    let s = scene(r#"{"model": "models/hiv-protease.obj", "size": [96, 96], "layers": {"max": 4}}"#);
    let one = one_pass_agrees(&s);
    assert_eq!(one.stats.rendered, 4);
    assert!(!one.stats.complete);
    assert!(one.stats.needed.unwrap() > 4, "{:?}", one.stats);
}

#[test]
fn hard_cases_in_one_pass_are_the_stack_composite() {
    if !lists_or_skip() {
        return;
    }
    for file in HARD_CASES {
        let s = scene(&format!(
            r#"{{"model": "tests/fixtures/{file}", "size": [97, 61], "camera": {{"yaw_deg": 20, "pitch_deg": 35}}}}"#
        ));
        let one = one_pass_agrees(&s);
        for v in one.composite.as_ref().unwrap() {
            assert!(v.iter().all(|c| c.is_finite()), "{file}: no NaN");
        }
    }
    // Nothing to render: the background, in one pass.
    let empty = scene(
        r##"{"model": "tests/fixtures/nested-boxes.obj", "size": [32, 32], "camera": {"near": 10, "far": 11}, "background": "#336699"}"##,
    );
    let one = one_pass_agrees(&empty);
    assert_eq!((one.stats.rendered, one.stats.needed), (0, Some(0)));
}

#[test]
fn neighbour_reads_and_captures_take_the_per_layer_path_and_say_why() {
    if !lists_or_skip() {
        return;
    }
    let base = r#"{"model": "models/bunny.obj", "size": [64, 64]}"#;
    for (extra, why) in [
        (r#""edges": {}"#, "edges"),
        (r#""opacity": "curvature""#, "curvature cue"),
        (r#""method": "ghosting""#, "curvature cue"),
        (
            r#""colour": {"mode": "chromadepth", "curvature_weight": 0.5}"#,
            "chromadepth",
        ),
    ] {
        let s = scene(&merged(base, extra));
        let img = gpu().render(&s, STIMULUS).unwrap();
        assert_eq!(img.path, RenderPath::PerLayer, "{extra}");
        assert!(img.path_reason.contains(why), "{extra}: {}", img.path_reason);
        assert!(img.path_reason.contains("neighbouring pixels"), "{}", img.path_reason);
    }
    let peeled = scene(&merged(base, r#""layers": {"strategy": "depth-peeling"}"#));
    let img = gpu().render(&peeled, STIMULUS).unwrap();
    assert_eq!(img.path, RenderPath::PerLayer);
    assert!(img.path_reason.contains("layers.strategy"), "{}", img.path_reason);
}

/// The scene's constants (lights, projection, labels: gpu::shader::SceneConstants) are
/// compiled into the shaders, so the stack and the one-pass composite would agree even
/// if one were wrong; the reference, which reads them from the scene, checks them. Each
/// case is compared on the pixels that its constant changes: where the reference of the
/// case differs from the reference of its twin without that feature (one light, an
/// orthographic camera, no label), the GPU must match the case's reference.
#[test]
fn scene_constants_compiled_into_the_shaders_are_the_scene_s() {
    if !lists_or_skip() {
        return;
    }
    // Shiny, so that the highlights move with the eye (perspective) and each light adds
    // its own.
    let base = r#"{"model": "models/bunny.obj", "size": [120, 100], "camera": {"yaw_deg": 30, "pitch_deg": 15},
        "shading": {"model": "phong", "specular": 0.8, "shininess": 8}}"#;
    let three_lights = r#""lights": [{"direction": [-0.4, 0.6, 1]}, {"direction": [0.8, -0.3, 0.5], "intensity": 0.6}, {"direction": [0, -1, 0.2], "intensity": 0.4}]"#;
    let one_light = r#""lights": [{"direction": [-0.4, 0.6, 1]}]"#;
    let label = r#""labels": [{"text": "EAR", "position": [-1, 6, 2], "height": 4, "colour": [0.9, 0.2, 0.1], "opacity": 0.6}]"#;
    let perspective = r#""camera": {"projection": "perspective", "yaw_deg": 30, "pitch_deg": 15, "fov_y_deg": 70}"#;
    for (what, case, twin) in [
        ("three lights", three_lights.to_string(), one_light.to_string()),
        ("perspective", perspective.to_string(), String::new()),
        ("a label", label.to_string(), String::new()),
        (
            "all three",
            format!("{perspective}, {label}, {three_lights}"),
            one_light.to_string(),
        ),
    ] {
        let s = scene(&merged(base, &case));
        let one = one_pass_agrees(&s);
        let reference = |s: &Scene| {
            diaphane_renderer::reference::Reference::new(s)
                .render()
                .unwrap()
                .composite
        };
        let r = reference(&s);
        let r_twin = reference(&scene(&merged(base, &twin)));
        let off = |a: &[f32; 4], b: &[f32; 4]| (0..4).map(|k| (a[k] - b[k]).abs()).fold(0.0, f32::max);
        let g = one.composite.as_ref().unwrap();
        let changed: Vec<usize> = (0..r.len()).filter(|&i| off(&r[i], &r_twin[i]) > 4.0 / 255.0).collect();
        assert!(changed.len() > 100, "{what}: only {} pixels show it", changed.len());
        let wrong = changed.iter().filter(|&&i| off(&g[i], &r[i]) > 2.0 / 255.0).count();
        assert!(
            wrong * 50 <= changed.len(),
            "{what}: {wrong} of the {} pixels it changes differ from the reference",
            changed.len()
        );
    }
}
