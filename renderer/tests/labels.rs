//! Text labels peeled with the model: both renderers, and what the study methods need
//! of them (readable on top of a transparent object, hidden behind an opaque one).

mod common;

use common::*;
use diaphane_renderer::Capture;

/// The bunny with two labels: "front" well in front of it, "inside" at its centre, so
/// that the surface cuts through the label.
fn scene_json(extra: &str) -> String {
    let base = r#"{"model": "models/bunny.obj", "size": [160, 128], "camera": {"yaw_deg": 30, "pitch_deg": 15}, "layers": {"max": 32},
            "labels": [
              {"text": "front", "position": [1.0, 6.5, 6.0], "height": 1.5, "colour": [0.8, 0.1, 0.1]},
              {"text": "inside α", "position": [0.0, 3.0, 0.0], "height": 1.5, "colour": [0.1, 0.1, 0.8], "opacity": 0.9}
            ]}"#;
    merged(base, extra)
}

#[test]
fn labels_peel_with_the_model_in_both_renderers() {
    for extra in [
        "",
        r#", "method": "ghosting""#,
        r#", "method": "labels-over", "layers": {}"#,
        r#", "camera": {"projection": "perspective", "yaw_deg": -20}"#,
    ] {
        let scene = scene(&scene_json(extra));
        assert_eq!(scene.labels.len(), 2);
        let (g, r) = render_both(&scene);
        let tol = if scene.effects.needs_neighbours() {
            &NEIGHBOURLY
        } else {
            &STRICT
        };
        assert_layers_agree(&format!("labels {extra}"), &scene, &g, &r, tol);
        assert_composites_agree(&format!("labels {extra}"), &g, &r, 2.0 / 255.0, 0.99);
        // Both labels left samples (mesh ids after the bunny's one mesh).
        let stack = g.stack.as_ref().unwrap();
        for id in [2, 3] {
            assert!(
                stack.layers.iter().any(|l| l.mesh.contains(&id)),
                "label mesh {id} missing ({extra})"
            );
        }
    }
}

#[test]
fn a_label_inside_the_model_is_cut_by_its_surface() {
    let scene = scene(&scene_json(""));
    let (g, _) = render_both(&scene);
    let stack = g.stack.unwrap();
    // The "inside" label (mesh 3) is never the first sample: the bunny's front surface
    // lies in front of it; the "front" label (mesh 2) is the first sample where it has ink.
    assert!(!stack.layers[0].mesh.contains(&3));
    assert!(stack.layers[0].mesh.contains(&2));
    assert!(stack.layers[1..].iter().any(|l| l.mesh.contains(&3)));
    // Where a label has ink its colour is its own, unshaded, and its opacity is at most
    // its own.
    for l in &stack.layers {
        for (m, c) in l.mesh.iter().zip(&l.rgba) {
            if *m == 3 {
                assert_eq!([c[0], c[1], c[2]], [0.1, 0.1, 0.8]);
                assert!(c[3] > 0.0 && c[3] <= 0.9 + 1e-6);
            }
        }
    }
}

#[test]
fn opaque_hides_the_label_inside_and_labels_over_shows_it_over_the_object() {
    let blue = |rgba8: &[u8]| rgba8.chunks(4).filter(|p| p[2] > 150 && p[0] < 100).count();
    let render = |extra: &str| {
        let s = scene(&scene_json(extra));
        gpu().render(&s, Capture::default()).unwrap()
    };
    let opaque = render(r#", "method": "opaque", "layers": {}"#);
    let over = render(r#", "method": "labels-over", "layers": {}"#);
    // The labels alone, on white: the bunny hidden.
    let alone = render(r#", "meshes": {"bunny": {"visible": false}}"#);
    assert_eq!(
        blue(&opaque.composite_rgba8),
        0,
        "the inside label is hidden by the opaque bunny"
    );
    assert!(blue(&alone.composite_rgba8) > 20);
    // In full: as many of its pixels are blue over the bunny as on white (a few
    // anti-aliased edge pixels blend with grey instead of white).
    assert!(
        blue(&over.composite_rgba8) * 10 >= blue(&alone.composite_rgba8) * 9,
        "labels-over shows the inside label in full: {} of {}",
        blue(&over.composite_rgba8),
        blue(&alone.composite_rgba8)
    );
    let red = |rgba8: &[u8]| rgba8.chunks(4).filter(|p| p[0] > 150 && p[2] < 100).count();
    assert!(red(&opaque.composite_rgba8) > 20, "the front label stays visible");
    // Where no label has ink, labels-over is the opaque image; where a label has full
    // ink at opacity 1 ("front"), it is the label's colour: the surface never shows
    // through or in front of it.
    let pixels = |v: &[u8]| v.chunks(4).map(|p| [p[0], p[1], p[2], p[3]]).collect::<Vec<_>>();
    let (o, l, a) = (
        pixels(&opaque.composite_rgba8),
        pixels(&over.composite_rgba8),
        pixels(&alone.composite_rgba8),
    );
    let front = [204, 26, 26, 255];
    let (mut bare, mut inked) = (0, 0);
    for i in 0..o.len() {
        if a[i] == [255, 255, 255, 255] {
            assert_eq!(l[i], o[i], "pixel {i} without a label");
            bare += 1;
        } else if a[i] == front {
            assert_eq!(l[i], front, "pixel {i} under the front label's ink");
            inked += 1;
        }
    }
    assert!(bare > 1000 && inked > 20, "{bare} bare and {inked} inked pixels");
}

#[test]
fn labels_on_top_put_every_label_sample_first() {
    let s = scene(&scene_json(r#", "method": "labels-over", "layers": {}"#));
    assert_eq!(s.layer_budget(), 3, "one layer for the object and one per label");
    let (g, r) = render_both(&s);
    for stack in [g.stack.as_ref().unwrap(), &r.stack] {
        for (k, layer) in stack.layers.iter().enumerate() {
            for (i, m) in layer.mesh.iter().enumerate() {
                if *m >= 2 {
                    assert_eq!(k, 0, "a label sample in layer {k} at pixel {i}");
                    assert_eq!(layer.depth[i], 0.0, "labels on top lie at depth 0");
                }
            }
        }
    }
    // Without a method the same spec keeps its depth test, unless it asks.
    assert!(!scene(&scene_json("")).labels_on_top());
    assert!(scene(&scene_json(r#", "labels_on_top": true"#)).labels_on_top());
    assert!(!scene(&scene_json(r#", "method": "labels-over", "labels_on_top": false"#)).labels_on_top());
}

#[test]
fn the_manifest_describes_every_label() {
    let scene = scene(&scene_json(""));
    let l = &scene.labels[0];
    assert_eq!(l.text, "front");
    // 1.5 model units of a bunny whose bounding radius is about 7.9 is ~ 19 % of the
    // half view height of 64 pixels: about 12 pixels.
    assert!(
        l.screen_height_px > 8.0 && l.screen_height_px < 40.0,
        "{}",
        l.screen_height_px
    );
    let [x0, y0, x1, y1] = l.bbox.expect("in front of the camera");
    assert!(
        x0 < x1 && y0 < y1 && x1 - x0 > 1.5 * (y1 - y0),
        "a wide word: {:?}",
        l.bbox
    );
    assert!(
        x0 > 0.0 && x1 < 160.0 && y0 > 0.0 && y1 < 128.0,
        "inside the image: {:?}",
        l.bbox
    );
}

#[test]
fn label_edge_cases_render_without_errors_or_nan() {
    let long = "w".repeat(64);
    for labels in [
        format!(r#"[{{"text": "{long}", "position": [0, 5, 5], "height": 0.3}}]"#),
        r#"[{"text": "tiny", "position": [0, 5, 5], "height": 1e-6}]"#.to_string(),
        r#"[{"text": "far away", "position": [500, 500, 500], "height": 1}]"#.to_string(),
        r#"[{"text": "edge-on", "position": [0, 5, 0], "height": 1, "normal": [1, 0, 0], "up": [0, 1, 0]}]"#
            .to_string(),
        r#"[{"text": "clear", "position": [0, 5, 5], "height": 1, "opacity": 0}]"#.to_string(),
    ] {
        let scene = scene(&format!(
            r#"{{"model": "models/bunny.obj", "size": [96, 80], "camera": {{"yaw_deg": 0}}, "labels": {labels}}}"#
        ));
        let (g, r) = render_both(&scene);
        assert_layers_agree(&labels, &scene, &g, &r, &STRICT);
        assert_composites_agree(&labels, &g, &r, 2.0 / 255.0, 0.99);
    }
}

#[test]
fn a_clicked_point_is_on_the_surface_under_it_and_labels_are_looked_through() {
    use diaphane_renderer::Reference;
    for projection in ["orthographic", "perspective"] {
        let scene = scene(&scene_json(&format!(
            r#", "camera": {{"projection": "{projection}", "yaw_deg": 30, "pitch_deg": 15}}"#
        )));
        let reference = Reference::new(&scene);
        let (x, y) = (80.5, 64.5);
        let hit = reference.surface_at(x, y).expect("the bunny is under the centre");
        // The point projects back onto the pixel clicked, at the depth of the first
        // model sample there (the "front" label in front of it is looked through).
        let cam = &scene.camera;
        let view = cam.model_view().transform_point3(glam::DVec3::from(hit.position));
        let [px, py, _] = cam.project_view(view).unwrap();
        assert!(
            (px - x).abs() < 1e-6 && (py - y).abs() < 1e-6,
            "{projection}: ({px}, {py})"
        );
        let first_model = reference
            .samples(x, y)
            .into_iter()
            .find(|s| !scene.is_label(s.mesh))
            .unwrap();
        assert!((first_model.view_pos - view).length() < 1e-9, "{projection}");
        // The normal is a unit vector facing the camera (a front face).
        let n = glam::DVec3::from(hit.normal);
        assert!((n.length() - 1.0).abs() < 1e-9);
        let towards_eye = cam.normal_matrix() * n;
        assert!(towards_eye.z > 0.0, "{projection}: {towards_eye:?}");
        assert!(hit.model_units_per_pixel.is_finite() && hit.model_units_per_pixel > 0.0);
        // Where a label's ink is the first sample, the point is the model's behind it.
        let (lx, ly, behind) = (0..128)
            .flat_map(|py| (0..160).map(move |px| (px as f64 + 0.5, py as f64 + 0.5)))
            .find_map(|(px, py)| {
                let s = reference.samples(px, py);
                let behind = s.iter().find(|s| !scene.is_label(s.mesh))?;
                scene.is_label(s[0].mesh).then_some((px, py, behind.view_pos))
            })
            .expect("a label over the model somewhere");
        let under = reference.surface_at(lx, ly).unwrap();
        let under_view = cam.model_view().transform_point3(glam::DVec3::from(under.position));
        assert!((under_view - behind).length() < 1e-9, "{projection}: at ({lx}, {ly})");
        // Off the model, outside the image, or not a number: no point.
        assert_eq!(
            reference.surface_at(0.5, 0.5),
            None,
            "{projection}: a corner is background"
        );
        for (bx, by) in [(-1.0, 10.0), (10.0, 129.0), (f64::NAN, 3.0), (3.0, f64::INFINITY)] {
            assert_eq!(reference.surface_at(bx, by), None, "{projection}: ({bx}, {by})");
        }
    }
}
