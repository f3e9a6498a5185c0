//! Hard cases of depth peeling, each against the exact reference and against what
//! the geometry says the answer must be. Fixtures: `tests/fixtures/` (made by
//! `tests/fixtures/make_fixtures.py`).

mod common;

use common::*;
use diaphane_renderer::layers::NO_SAMPLE;
use diaphane_renderer::{Capture, Reference};

fn fixture_scene(file: &str, extra: &str) -> diaphane_renderer::Scene {
    scene(&format!(
        r#"{{"model": "tests/fixtures/{file}", "size": [96, 80], "layers": {{"max": 32}}{extra}}}"#
    ))
}

/// Samples per pixel, as a histogram: `counts[n]` = pixels with n samples.
fn histogram(stack: &diaphane_renderer::LayerStack) -> Vec<usize> {
    let mut counts = vec![0; stack.layers.len() + 1];
    for n in stack.depth_complexity() {
        counts[n as usize] += 1;
    }
    counts
}

#[test]
fn a_face_shared_by_two_meshes_is_one_sample_of_the_lower_mesh() {
    let scene = fixture_scene("shared-face.obj", r#", "camera": {"yaw_deg": 55, "pitch_deg": 20}"#);
    let (g, r) = render_both(&scene);
    assert_layers_agree("shared face", &scene, &g, &r, &STRICT);
    // Through both boxes a ray meets: left's front face, the shared face (two hits,
    // one sample), right's back face. Never 4 samples (duplicated) and, where it crosses
    // x = 0, never only 2 (dropped).
    let stack = g.stack.as_ref().unwrap();
    assert_eq!(stack.layers.len(), 3, "{:?}", histogram(stack));
    let reference = Reference::new(&scene);
    let mut shared = 0;
    for y in 0..80 {
        for x in 0..96 {
            let s = reference.samples(x as f64 + 0.5, y as f64 + 0.5);
            assert!(s.len() <= 3);
            for sample in s.iter().filter(|s| s.hits == 2) {
                shared += 1;
                assert_eq!(sample.mesh, 0, "the lower mesh index (left) represents the shared face");
                let k = s.iter().position(|t| t.depth == sample.depth).unwrap();
                let i = y * 96 + x;
                if g.stack.as_ref().unwrap().layers[k].mesh[i] != NO_SAMPLE {
                    assert_eq!(stack.layers[k].mesh[i], 1, "GPU: mesh 0 (stored as 1) at {x},{y}");
                }
            }
        }
    }
    assert!(
        shared > 500,
        "the shared face is visible across much of the image: {shared}"
    );
}

#[test]
fn duplicated_faces_count_once_whatever_their_winding() {
    let scene = fixture_scene(
        "duplicated-faces.obj",
        r#", "camera": {"yaw_deg": 20, "pitch_deg": 25}"#,
    );
    let (g, r) = render_both(&scene);
    assert_layers_agree("duplicated faces", &scene, &g, &r, &STRICT);
    // Each box is convex: two samples per ray through it, never four.
    let stack = g.stack.as_ref().unwrap();
    assert_eq!(stack.layers.len(), 2, "{:?}", histogram(stack));
    let reference = Reference::new(&scene);
    let s = reference.samples(30.5, 40.5);
    assert!(s.iter().all(|s| s.hits == 2), "{s:?}");
}

#[test]
fn degenerate_triangles_produce_nothing_and_no_nan() {
    let scene = fixture_scene(
        "degenerate-triangles.obj",
        r#", "camera": {"yaw_deg": 30, "pitch_deg": 30}"#,
    );
    assert_eq!(scene.model.meshes[0].degenerate_triangles(), 5);
    let (g, r) = render_both(&scene);
    assert_layers_agree("degenerate", &scene, &g, &r, &STRICT);
    assert_eq!(g.stack.as_ref().unwrap().layers.len(), 2);
    for n in &scene.model.meshes[0].normals {
        assert!(n.iter().all(|c| c.is_finite()));
    }
}

#[test]
fn a_plane_at_grazing_angles_matches_the_reference() {
    // The view direction is 80°, 87° and 88.5° from the plane's normal: the plane covers
    // a band a few pixels high in which depth changes fast from row to row.
    for pitch in [10.0, 3.0, 1.5] {
        for projection in ["orthographic", "perspective"] {
            let scene = scene(&format!(
                r#"{{"model": "tests/fixtures/plane.obj", "size": [120, 400], "camera": {{"projection": "{projection}", "yaw_deg": 10, "pitch_deg": {pitch}}}}}"#
            ));
            let (g, r) = render_both(&scene);
            let name = format!("plane at {pitch}° {projection}");
            let report = assert_layers_agree(&name, &scene, &g, &r, &STRICT);
            assert!(
                report.layers[0].both > 100,
                "{name}: the plane must be visible: {report:?}"
            );
            assert_composites_agree(&name, &g, &r, 2.0 / 255.0, 0.995);
        }
    }
}

#[test]
fn geometry_crossing_the_near_plane_is_clipped_like_the_reference() {
    // The orthographic camera sits 3 units from the centre; a near plane at 3 cuts the
    // fitted model through its middle.
    for model in ["models/bunny.obj", "tests/fixtures/nested-boxes.obj"] {
        let scene = scene(&format!(
            r#"{{"model": "{model}", "size": [120, 100], "camera": {{"yaw_deg": 30, "pitch_deg": 15, "near": 3.0}}, "layers": {{"max": 32}}}}"#
        ));
        let (g, r) = render_both(&scene);
        assert_layers_agree(&format!("near plane {model}"), &scene, &g, &r, &STRICT);
        assert_composites_agree(model, &g, &r, 2.0 / 255.0, 0.995);
    }
    // Head-on at the nested boxes, a near plane at view depth 3 (the fitted centre)
    // removes the shell's and the core's front faces: two samples remain, the core's
    // back face first, at (3 + 0.4/√3 − 3) / (4.04 − 3) of the depth range.
    let head_on = fixture_scene("nested-boxes.obj", r#", "camera": {"near": 3.0}"#);
    let (g, r) = render_both(&head_on);
    assert_layers_agree("near plane head-on", &head_on, &g, &r, &STRICT);
    let i = 40 * 96 + 48;
    for stack in [g.stack.as_ref().unwrap(), &r.stack] {
        assert_eq!(stack.layers.len(), 2);
        let d = (0.4 / 3f64.sqrt() / (4.04 - 3.0)) as f32;
        assert!(
            (stack.layers[0].depth[i] - d).abs() < 2e-6,
            "{} vs {d}",
            stack.layers[0].depth[i]
        );
        assert_eq!(stack.layers[0].mesh[i], 2, "the core");
    }
    // Perspective, with the near plane inside the model.
    let scene = scene(
        r#"{"model": "models/suzanne.obj", "size": [120, 100], "camera": {"projection": "perspective", "yaw_deg": 200, "near": 3.6}, "layers": {"max": 32}}"#,
    );
    let (g, r) = render_both(&scene);
    assert_layers_agree("near plane perspective", &scene, &g, &r, &STRICT);
}

#[test]
fn a_single_triangle() {
    let scene = fixture_scene("triangle.obj", r#", "camera": {"yaw_deg": 40, "pitch_deg": -20}"#);
    let (g, r) = render_both(&scene);
    assert_layers_agree("triangle", &scene, &g, &r, &STRICT);
    assert_eq!(g.stats.rendered, 1);
    assert!(g.stats.complete);
    assert_composites_agree("triangle", &g, &r, 2.0 / 255.0, 0.995);
}

#[test]
fn an_empty_scene_is_the_background() {
    // All meshes hidden, or everything clipped away: zero layers, background only.
    for extra in [
        r##", "meshes": {"shell": {"visible": false}, "core": {"visible": false}}, "background": "#336699""##,
        r##", "camera": {"near": 10, "far": 11}, "background": "#336699""##,
    ] {
        let scene = fixture_scene("nested-boxes.obj", extra);
        let (g, r) = render_both(&scene);
        assert_eq!(g.stats.rendered, 0);
        assert_eq!(r.stats.rendered, 0);
        assert!(g.stats.complete);
        assert_eq!(g.stats.needed, Some(0));
        assert!(
            g.composite_rgba8.chunks(4).all(|p| p == [0x33, 0x66, 0x99, 255]),
            "{extra}"
        );
        assert_eq!(g.composite_rgba8, r.composite_rgba8);
    }
}

#[test]
fn nested_meshes_keep_their_order_and_ids() {
    let scene = fixture_scene("nested-boxes.obj", r#", "camera": {"yaw_deg": 30, "pitch_deg": 20}"#);
    let (g, r) = render_both(&scene);
    assert_layers_agree("nested", &scene, &g, &r, &STRICT);
    let stack = g.stack.as_ref().unwrap();
    assert_eq!(stack.layers.len(), 4);
    // At the centre: shell, core, core, shell.
    let i = 40 * 96 + 48;
    let meshes: Vec<u32> = stack.layers.iter().map(|l| l.mesh[i]).collect();
    assert_eq!(meshes, [1, 2, 2, 1]);
    let d: Vec<f32> = stack.layers.iter().map(|l| l.depth[i]).collect();
    assert!(d.windows(2).all(|w| w[0] < w[1]), "front to back: {d:?}");
}

#[test]
fn the_budget_cuts_layers_off_and_says_so() {
    let base = r#", "camera": {"yaw_deg": 30, "pitch_deg": 20}"#;
    let scene2 = scene(&format!(
        r#"{{"model": "tests/fixtures/nested-boxes.obj", "size": [96, 80], "layers": {{"max": 2}}{base}}}"#
    ));
    let (g, r) = render_both(&scene2);
    assert_eq!(g.stats.rendered, 2);
    assert!(!g.stats.complete);
    assert_eq!(g.stats.needed, Some(4), "measured by default");
    assert_eq!(r.stats.needed, Some(4));
    // The last budgeted layer still knows its distance to the next (unrendered) sample.
    let i = 40 * 96 + 48;
    let (gn, rn) = (
        g.stack.as_ref().unwrap().next_distance(1, i),
        r.stack.next_distance(1, i),
    );
    assert!(
        gn.is_some() && (gn.unwrap() - rn.unwrap()).abs() < 2e-4,
        "{gn:?} {rn:?}"
    );
    assert_eq!(r.stats.rendered, 2);
    assert!(!r.stats.complete);
    // The budgeted composites agree with each other, and differ from the exact one.
    assert_composites_agree("budget 2", &g, &r, 2.0 / 255.0, 0.995);
    let exact = gpu()
        .render(&fixture_scene("nested-boxes.obj", base), Capture::default())
        .unwrap();
    assert_ne!(exact.composite_rgba8, g.composite_rgba8);

    // Depth peeling measures only when asked (a pass per extra layer); fragment lists
    // count every pixel's layers in their sort anyway, so they always know.
    let unmeasured = scene(&format!(
        r#"{{"model": "tests/fixtures/nested-boxes.obj", "size": [96, 80], "layers": {{"max": 1, "measure_depth_complexity": false, "strategy": "depth-peeling"}}{base}}}"#
    ));
    let m = gpu().render(&unmeasured, Capture::default()).unwrap();
    assert_eq!(m.stats.rendered, 1);
    assert!(!m.stats.complete);
    assert_eq!(m.stats.needed, None, "not measured when turned off");
    assert_eq!(m.timings.geometry_passes, 3, "peel 0, resolve 0, peel 1");
    if gpu().has_fragment_lists() {
        let lists = scene(&format!(
            r#"{{"model": "tests/fixtures/nested-boxes.obj", "size": [96, 80], "layers": {{"max": 1, "measure_depth_complexity": false, "strategy": "fragment-list"}}{base}}}"#
        ));
        let l = gpu().render(&lists, Capture::default()).unwrap();
        assert_eq!(
            (l.stats.rendered, l.stats.complete, l.stats.needed),
            (1, false, Some(4))
        );
        assert_eq!(l.timings.geometry_passes, 1);
        assert_eq!(l.composite_rgba8, m.composite_rgba8);
    }
    // Exactly at the budget: complete, nothing cut.
    let four = scene(&format!(
        r#"{{"model": "tests/fixtures/nested-boxes.obj", "size": [96, 80], "layers": {{"max": 4}}{base}}}"#
    ));
    let f = gpu().render(&four, Capture::default()).unwrap();
    assert_eq!((f.stats.rendered, f.stats.complete, f.stats.needed), (4, true, Some(4)));
}

#[test]
fn opaque_front_layers_hide_the_rest_and_renders_are_deterministic() {
    let scene = fixture_scene(
        "nested-boxes.obj",
        r#", "camera": {"yaw_deg": 30, "pitch_deg": 20}, "material": {"opacity": 1.0}, "shading": {"model": "unlit"}"#,
    );
    let (g, r) = render_both(&scene);
    // Unlit, opaque: every covered pixel is exactly the shell's palette colour.
    let shell = diaphane_renderer::scene::PALETTE[0].map(diaphane_renderer::composite::quantize);
    let stack = g.stack.as_ref().unwrap();
    for (i, px) in g.composite_rgba8.chunks(4).enumerate() {
        if stack.layers[0].covered(i) {
            assert_eq!(px, [shell[0], shell[1], shell[2], 255]);
        }
    }
    assert_composites_agree("opaque", &g, &r, 1.0 / 255.0, 1.0);
    let again = gpu().render(&scene, Capture::EVERYTHING).unwrap();
    assert_eq!(
        again.composite_rgba8, g.composite_rgba8,
        "the same scene renders the same bytes"
    );
}

#[test]
fn odd_sizes_read_back_without_row_padding_artifacts() {
    // 131 × 67: rows of 524 (RGBA8) and 2096 (RGBA32F) bytes, neither a multiple of 256.
    let scene = scene(r#"{"model": "models/bunny.obj", "size": [131, 67], "camera": {"yaw_deg": 30}}"#);
    let (g, r) = render_both(&scene);
    assert_layers_agree("131x67", &scene, &g, &r, &STRICT);
    assert_composites_agree("131x67", &g, &r, 2.0 / 255.0, 0.995);
    let one = scene_with(scene.model.clone(), r#"{"model": "models/bunny.obj", "size": [1, 1]}"#);
    let (g, r) = render_both(&one);
    assert_composites_agree("1x1", &g, &r, 2.0 / 255.0, 1.0);
}

#[test]
fn distances_to_the_next_sample_match_the_geometry() {
    // Looking straight down −Z at the nested boxes: faces at z = 1, 0.4, −0.4, −1 (model
    // units). The fit scales by 1/√3 (the box's corner radius) and the orthographic
    // camera sits 3 units away, so the clip planes are 0.99·2 and 1.01·4.
    let scene = fixture_scene("nested-boxes.obj", "");
    let (g, r) = render_both(&scene);
    let range = 4.04 - 1.98;
    let expect = |dz: f64| (dz / 3f64.sqrt() / range) as f32;
    for stack in [g.stack.as_ref().unwrap(), &r.stack] {
        let i = 40 * 96 + 48;
        for (k, dz) in [(0, 0.6), (1, 0.8), (2, 0.6)] {
            let d = stack.next_distance(k, i).expect("a next sample");
            assert!((d - expect(dz)).abs() < 2e-6, "layer {k}: {d} vs {}", expect(dz));
        }
        assert_eq!(stack.next_distance(3, i), None, "the last sample has no next one");
        // And the first sample's absolute depth: view depth 3 − 1/√3.
        let d0 = ((3.0 - 1.0 / 3f64.sqrt() - 1.98) / range) as f32;
        assert!((stack.layers[0].depth[i] - d0).abs() < 2e-6);
    }
}

/// A window of the reference's composite is exactly those pixels of the whole render:
/// inside the image, along its borders and corners, with the cues that read neighbours
/// (the window renders a one-pixel ring for them) and without, with labels and without.
#[test]
fn a_reference_window_is_the_same_pixels_as_the_whole_render() {
    use diaphane_renderer::PixelRect;
    for extra in [
        r#", "method": "classic""#,
        r#", "opacity": "probsum(curvature(sP=0.25), fog(dP=5))""#,
        r#", "method": "labels-over", "layers": {}"#,
    ] {
        let s = scene(&merged(
            r#"{"model": "models/bunny.obj", "size": [64, 48], "camera": {"yaw_deg": 30, "pitch_deg": 15}, "layers": {"max": 16},
                "labels": [{"text": "win", "position": [0.0, 3.0, 0.0], "height": 2.5}]}"#,
            extra,
        ));
        let reference = Reference::new(&s);
        let whole = reference.render().unwrap().composite;
        for rect in [
            PixelRect {
                x0: 10,
                y0: 8,
                x1: 40,
                y1: 30,
            },
            PixelRect {
                x0: 0,
                y0: 0,
                x1: 7,
                y1: 5,
            },
            PixelRect {
                x0: 50,
                y0: 40,
                x1: 64,
                y1: 48,
            },
            PixelRect {
                x0: 0,
                y0: 20,
                x1: 64,
                y1: 21,
            },
            PixelRect {
                x0: 30,
                y0: 30,
                x1: 31,
                y1: 31,
            },
        ] {
            let window = reference.composite_window(rect, true).unwrap();
            assert_eq!(window.len(), rect.width() * rect.height());
            for (i, px) in window.iter().enumerate() {
                let (x, y) = (rect.x0 as usize + i % rect.width(), rect.y0 as usize + i / rect.width());
                assert_eq!(*px, whole[y * 64 + x], "{extra}: pixel ({x}, {y}) of {rect:?}");
            }
        }
        // Without labels: the render of the same scene with none.
        let mut plain = s.spec.clone();
        plain.labels.clear();
        let plain = diaphane_renderer::Scene::with_model(plain, s.model.clone()).unwrap();
        let bare = Reference::new(&plain).render().unwrap().composite;
        let full = PixelRect {
            x0: 0,
            y0: 0,
            x1: 64,
            y1: 48,
        };
        assert_eq!(reference.composite_window(full, false).unwrap(), bare, "{extra}");
        // A rectangle beyond the image is clipped to it, and an empty one is empty.
        let beyond = PixelRect {
            x0: 60,
            y0: 44,
            x1: 200,
            y1: 200,
        };
        assert_eq!(reference.composite_window(beyond, true).unwrap().len(), 4 * 4);
        let empty = PixelRect {
            x0: 5,
            y0: 5,
            x1: 5,
            y1: 9,
        };
        assert!(reference.composite_window(empty, true).unwrap().is_empty());
    }
}

/// A reference made from another's model geometry renders what a fresh one renders, for
/// another method and other labels of the view; a scene of another view is refused.
#[test]
fn model_geometry_is_reused_within_a_view_and_refused_for_another() {
    let base = r#"{"model": "models/bunny.obj", "size": [48, 40], "camera": {"yaw_deg": 30, "pitch_deg": 15}}"#;
    let view = scene(base);
    let geometry = Reference::new(&view).model_geometry();
    for extra in [
        r#", "method": "ghosting""#,
        r#", "method": "opaque", "labels": [{"text": "new", "position": [0.0, 3.0, 2.0], "height": 2.0}]"#,
    ] {
        let other = scene(&merged(base, extra));
        let reused = Reference::with_model_geometry(&other, &geometry)
            .unwrap()
            .render()
            .unwrap();
        let fresh = Reference::new(&other).render().unwrap();
        assert_eq!(reused.composite, fresh.composite, "{extra}");
        assert_eq!(reused.stats, fresh.stats, "{extra}");
    }
    for extra in [
        r#", "camera": {"yaw_deg": 31, "pitch_deg": 15}"#,
        r#", "size": [48, 41]"#,
        r#", "meshes": {"bunny": {"visible": false}}"#,
    ] {
        let other = scene(&merged(base, extra));
        assert!(Reference::with_model_geometry(&other, &geometry).is_err(), "{extra}");
    }
}
