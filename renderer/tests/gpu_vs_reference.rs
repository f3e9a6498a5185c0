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

/// A failed comparison leaves what wgpu's image tests leave: the actual, expected and
/// difference images, where the difference shows the pixels that failed in red.
#[test]
fn a_failed_comparison_saves_actual_expected_and_difference_images() {
    ensure_models();
    let scene = scene(
        r#"{"model": "models/bunny.obj", "size": [64, 48], "camera": {"projection": "orthographic"}, "layers": {"max": 8}}"#,
    );
    let (g, mut r) = render_both(&scene);
    // The reference's left half made black: those pixels fail, the rest pass.
    for (i, px) in r.composite.iter_mut().enumerate() {
        if (i as u32 % g.width) < g.width / 2 {
            *px = [0.0, 0.0, 0.0, 1.0];
        }
    }
    let name = "saved failure (test)";
    let failed = std::panic::catch_unwind(|| assert_composites_agree(name, &g, &r, 2.0 / 255.0, 0.995));
    let message = *failed.unwrap_err().downcast::<String>().unwrap();
    assert!(message.contains("test-failures"), "{message}");
    let dir = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../target/test-failures");
    let open = |suffix: &str| {
        image::open(dir.join(format!("saved_failure__test_-{suffix}.png")))
            .unwrap()
            .to_rgba8()
    };
    let (actual, expected) = (open("actual"), open("expected"));
    assert_eq!(actual.dimensions(), (g.width, g.height));
    // The expected image is the changed reference: black on its left half.
    assert!(
        expected
            .enumerate_pixels()
            .all(|(x, _, p)| x >= g.width / 2 || p.0 == [0, 0, 0, 255])
    );
    assert_ne!(actual, expected);
    let diff = image::open(dir.join("saved_failure__test_-difference.png"))
        .unwrap()
        .to_rgba8();
    let red = |x: u32, y: u32| {
        let p = diff.get_pixel(x, y).0;
        p[0] > 0 && p[1] == 0 && p[2] == 0
    };
    let (w, h) = (g.width, g.height);
    // Where the reference was changed and the GPU drew something other than black, red;
    // on the right half, untouched, no pixel is red.
    assert!((0..h).any(|y| (0..w / 2).any(|x| red(x, y))));
    assert!((0..h).all(|y| (w / 2..w).all(|x| !red(x, y))));
}
