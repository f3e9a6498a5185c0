//! The GPU's depth-peeled layers against the exact ray-cast reference, on every
//! shipped model, two views each.

mod common;

use common::*;

const VIEWS: [&str; 2] = [
    r#""camera": {"projection": "orthographic", "yaw_deg": 30, "pitch_deg": 15}"#,
    r#""camera": {"projection": "perspective", "yaw_deg": -70, "pitch_deg": 35, "roll_deg": 10, "zoom": 1.3, "fov_y_deg": 40}"#,
];

#[test]
fn every_shipped_model_matches_the_reference() {
    ensure_models();
    let cat = catalogue();
    assert!(cat.models.len() >= 5, "at least five shipped models");
    for entry in &cat.models {
        for (v, view) in VIEWS.iter().enumerate() {
            let json = format!(
                r#"{{"model": "models/{}", "size": [161, 119], {view}, "layers": {{"max": 64}}}}"#,
                entry.file
            );
            let scene = scene(&json);
            assert_eq!(
                scene.model.triangle_count(),
                entry.triangles,
                "catalogue triangle count of {}",
                entry.name
            );
            let names: Vec<_> = scene.model.meshes.iter().map(|m| m.name.clone()).collect();
            assert_eq!(names, entry.meshes, "catalogue meshes of {}", entry.name);
            let (g, r) = render_both(&scene);
            let name = format!("{} view {v}", entry.name);
            assert!(
                g.stats.complete && r.stats.complete,
                "{name}: {:?} {:?}",
                g.stats,
                r.stats
            );
            assert_eq!(g.stats.rendered, r.stats.rendered, "{name}: depth complexity");
            let report = assert_layers_agree(&name, &scene, &g, &r, &STRICT);
            let worst = report.layers.iter().map(|a| a.max_depth_error).fold(0.0, f32::max);
            eprintln!(
                "{name}: {} layers, worst depth error {worst:.2e}, {} of {} pixels inconsistent",
                g.stats.rendered, report.inconsistent_pixels, report.covered_pixels
            );
            assert_composites_agree(&name, &g, &r, 2.0 / 255.0, 0.995);
        }
    }
}

#[test]
fn the_issue_minimal_spec_renders_the_bunny() {
    let scene = scene(
        r#"{"model": "models/bunny.obj", "size": [512, 512],
            "camera": {"projection": "orthographic", "yaw_deg": 30, "pitch_deg": 15},
            "layers": {"max": 16}}"#,
    );
    let g = gpu().render(&scene, diaphane_renderer::Capture::default()).unwrap();
    assert_eq!(g.composite_rgba8.len(), 512 * 512 * 4);
    assert!(g.stats.complete);
    // White background in the corner, a darker (grey, half transparent) bunny in the middle.
    assert_eq!(&g.composite_rgba8[0..4], &[255, 255, 255, 255]);
    let centre = 4 * (256 * 512 + 256);
    assert!(
        g.composite_rgba8[centre] < 250,
        "{:?}",
        &g.composite_rgba8[centre..centre + 4]
    );
}
