//! Models far from the origin, or very large or small, render as the model at the origin
//! does (the loader reads f64 and recentres before rounding to f32), and where even f64
//! cannot hold the model's detail it is refused with the figures, never rendered flat.
//! Property-tested over offsets 0 to 10^12, scales 10^-9 to 10^9 and quarter turns.

mod common;

use std::path::Path;
use std::sync::Arc;

use common::*;
use diaphane_renderer::geometry::{MIN_STEPS_ACROSS, Model, load_obj_bytes};
use diaphane_renderer::{Capture, GpuImage};
use proptest::prelude::*;

/// The bunny's vertices, as written in its file.
fn bunny() -> (Vec<[f64; 3]>, String) {
    let text = std::fs::read_to_string(repo_root().join("models/bunny.obj")).unwrap();
    let mut vertices = Vec::new();
    let mut faces = String::new();
    for line in text.lines() {
        let mut it = line.split_whitespace();
        match it.next() {
            Some("v") => {
                let v: Vec<f64> = it.map(|x| x.parse().unwrap()).collect();
                vertices.push([v[0], v[1], v[2]]);
            }
            Some("f") => {
                faces += line;
                faces.push('\n');
            }
            _ => {}
        }
    }
    (vertices, faces)
}

/// The bunny's largest extent along an axis, in its file's units.
fn bunny_extent() -> f64 {
    let (v, _) = bunny();
    (0..3)
        .map(|k| {
            let (lo, hi) = v.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| {
                (a.min(p[k]), b.max(p[k]))
            });
            hi - lo
        })
        .fold(0.0, f64::max)
}

/// The bunny scaled by `scale`, turned by `quarter_turns` × 90° about +Y and moved by
/// `offset`, as OBJ text with every digit f64 has (`{:e}` prints the shortest exact form).
fn transformed(scale: f64, quarter_turns: u32, offset: [f64; 3]) -> Vec<u8> {
    let (vertices, faces) = bunny();
    let mut out = String::new();
    for [x, y, z] in vertices {
        let (x, y, z) = (x * scale, y * scale, z * scale);
        let (x, z) = match quarter_turns % 4 {
            0 => (x, z),
            1 => (z, -x),
            2 => (-x, -z),
            _ => (-z, x),
        };
        out += &format!("v {:e} {:e} {:e}\n", x + offset[0], y + offset[1], z + offset[2]);
    }
    out += &faces;
    out.into_bytes()
}

/// The composite of `model` seen with the camera turned by the model's quarter turns
/// (a turn of the model about +Y is undone by the same yaw).
fn render(model: Model, quarter_turns: u32) -> GpuImage {
    let yaw = 30.0 + 90.0 * quarter_turns as f64;
    let spec = format!(
        r#"{{"model": "bunny.obj", "size": [96, 96], "camera": {{"yaw_deg": {yaw}, "pitch_deg": 15}}, "layers": {{"max": 16}}}}"#
    );
    let scene = scene_with(Arc::new(model), &spec);
    gpu()
        .render(&scene, Capture::default())
        .unwrap_or_else(|e| panic!("{e}"))
}

/// Pixels whose channels differ by more than 8/255: silhouette pixels may flip when a
/// vertex moves by f32's last bit, nothing else should.
fn differing(a: &GpuImage, b: &GpuImage) -> usize {
    a.composite_rgba8
        .chunks(4)
        .zip(b.composite_rgba8.chunks(4))
        .filter(|(p, q)| p.iter().zip(q.iter()).any(|(x, y)| x.abs_diff(*y) > 8))
        .count()
}

/// At most 1 % of the pixels (the failure this guards against changed 14 %).
const MOST_DIFFERING: usize = 96 * 96 / 100;

fn original() -> &'static GpuImage {
    static ORIGINAL: std::sync::OnceLock<GpuImage> = std::sync::OnceLock::new();
    ORIGINAL.get_or_init(|| {
        render(
            load_obj_bytes(&transformed(1.0, 0, [0.0; 3]), Path::new("bunny.obj")).unwrap(),
            0,
        )
    })
}

#[test]
fn the_bunny_moved_by_1e8_renders_as_the_bunny() {
    // Before f64 loading: a flat grey quad of one layer.
    let far = load_obj_bytes(&transformed(1.0, 0, [1e8, -1e8, 1e8]), Path::new("bunny.obj")).unwrap();
    let img = render(far, 0);
    assert_eq!(img.stats, original().stats);
    assert!(
        differing(&img, original()) <= MOST_DIFFERING,
        "{} pixels differ",
        differing(&img, original())
    );
}

#[test]
fn a_model_whose_detail_f64_cannot_hold_is_refused_with_the_figures() {
    // The bunny is about 10 across; scaled by 1e-9 and moved by 1e12 it is 1e-8 across
    // at 1e12, where f64's spacing is 2.2e-4: not one distinct position.
    let err = load_obj_bytes(&transformed(1e-9, 0, [1e12, 0.0, 0.0]), Path::new("tiny-far.obj")).unwrap_err();
    let msg = err.to_string();
    assert!(msg.contains("tiny-far.obj") && msg.contains("from the origin"), "{msg}");
    assert!(msg.contains("move it nearer the origin"), "{msg}");
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 24, .. ProptestConfig::default() })]
    #[test]
    fn far_large_small_and_turned_models_render_as_the_original(
        offset_exp in 0.0f64..12.0,
        direction in prop::array::uniform3(-1.0f64..1.0),
        scale_exp in -9.0f64..9.0,
        quarter_turns in 0u32..4,
    ) {
        let offset = direction.map(|d| d * 10f64.powf(offset_exp));
        let scale = 10f64.powf(scale_exp);
        let bytes = transformed(scale, quarter_turns, offset);
        let extent = bunny_extent() * scale;
        let farthest = offset.iter().fold(0.0f64, |m, o| m.max(o.abs())) + extent;
        // Distinct f64 positions across the model at its distance: what the file itself
        // can say (this test computes it in f64 too, so below MIN_STEPS_ACROSS the file
        // already lacks the detail, down to every vertex in one point).
        let steps = extent / (farthest * f64::EPSILON);
        match load_obj_bytes(&bytes, Path::new("moved.obj")) {
            Ok(model) => {
                let img = render(model, quarter_turns);
                if steps >= MIN_STEPS_ACROSS / 4.0 {
                    prop_assert_eq!(img.stats, original().stats);
                    let n = differing(&img, original());
                    prop_assert!(n <= MOST_DIFFERING, "offset {:?}, scale {}: {} pixels differ", offset, scale, n);
                } else {
                    // Accepted with fewer steps only where the file's vertices all
                    // coincide: a point, which renders nothing (and no NaN).
                    prop_assert_eq!(img.stats.rendered, 0, "a coarse model was accepted: {} steps", steps);
                }
            }
            Err(e) => {
                // Refused only where f64 truly holds too few positions across the model
                // (with a factor 4 of margin: the loader measures the transformed file).
                prop_assert!(steps < 4.0 * MIN_STEPS_ACROSS, "refused with {} steps across: {}", steps, e);
                prop_assert!(e.to_string().contains("from the origin"), "{}", e);
            }
        }
    }
}
