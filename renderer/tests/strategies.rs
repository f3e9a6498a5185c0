//! The GPU's two layer strategies at the edges of fragment lists' bounds: a pixel deeper
//! than one sort can hold, and a node pool smaller than the scene. Everywhere else
//! `common::render_both` holds the two strategies to each other bit for bit.

mod common;

use std::path::Path;
use std::sync::Arc;

use common::*;
use diaphane_renderer::geometry::load_obj_bytes;
use diaphane_renderer::spec::LayerStrategy;
use diaphane_renderer::{AdapterChoice, Capture, GpuRenderer, MAX_FRAGMENTS_PER_PIXEL};

/// `n` parallel squares, 2 × 2 around the origin at z = 0, −0.01, −0.02, …: every pixel
/// of a head-on view has `n` samples (zoom 2 puts the squares across the whole image).
fn stacked_squares(n: usize) -> Arc<diaphane_renderer::geometry::Model> {
    let mut obj = String::new();
    for i in 0..n {
        let z = -0.01 * i as f64;
        for (x, y) in [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)] {
            obj.push_str(&format!("v {x} {y} {z}\n"));
        }
        let b = 4 * i + 1;
        obj.push_str(&format!("f {} {} {}\nf {} {} {}\n", b, b + 1, b + 2, b, b + 2, b + 3));
    }
    Arc::new(load_obj_bytes(obj.as_bytes(), Path::new("stacked.obj")).unwrap())
}

fn squares_scene(n: usize, strategy: &str) -> diaphane_renderer::Scene {
    scene_with(
        stacked_squares(n),
        &format!(
            r#"{{"model": "stacked.obj", "size": [48, 40], "camera": {{"zoom": 2.0}},
                "layers": {{"max": 128, "strategy": "{strategy}"}}}}"#
        ),
    )
}

#[test]
fn a_pixel_deeper_than_the_sort_holds_is_an_error_or_under_auto_peeled() {
    if !gpu().has_fragment_lists() {
        eprintln!("skipped: {} has no primitive_index", gpu().adapter().label());
        return;
    }
    let n = MAX_FRAGMENTS_PER_PIXEL as usize + 6;
    let err = gpu()
        .render(&squares_scene(n, "fragment-list"), Capture::default())
        .err()
        .expect("an overflowing pixel must not render");
    let msg = err.to_string();
    assert!(
        msg.contains("more than 64 fragments") && msg.contains(&format!("the most: {n}")),
        "{msg}"
    );
    assert!(msg.contains("depth-peeling"), "the error says what to do: {msg}");

    let auto = gpu().render(&squares_scene(n, "auto"), Capture::default()).unwrap();
    assert_eq!(auto.strategy, LayerStrategy::DepthPeeling);
    let note = auto.strategy_note.as_deref().unwrap_or_default();
    assert!(note.contains("more than 64 fragments"), "{note}");
    assert_eq!((auto.stats.rendered, auto.stats.needed), (n as u32, Some(n as u32)));
    // Peeling is what was asked for explicitly, too.
    let peeled = gpu()
        .render(&squares_scene(n, "depth-peeling"), Capture::default())
        .unwrap();
    assert_eq!(peeled.composite_rgba8, auto.composite_rgba8);
    assert_eq!(peeled.strategy_note, None);
}

#[test]
fn exactly_as_deep_as_the_sort_holds_is_still_exact() {
    if !gpu().has_fragment_lists() {
        return;
    }
    let n = MAX_FRAGMENTS_PER_PIXEL as usize;
    let lists = render_gpu(&squares_scene(n, "fragment-list"));
    let peeled = render_gpu(&squares_scene(n, "depth-peeling"));
    assert_eq!(lists.stats.needed, Some(n as u32));
    assert_strategies_agree(&lists, &peeled);
}

#[test]
fn a_pool_smaller_than_the_scene_grows_once_and_stays_exact() {
    // A renderer of its own, so that its pool starts at the first guess (four fragments
    // per pixel) whatever other tests rendered before.
    let gpu = GpuRenderer::new(&AdapterChoice::from_env()).unwrap();
    if !gpu.has_fragment_lists() {
        return;
    }
    let capture = Capture {
        layers: true,
        composite_f32: false,
    };
    let deep = squares_scene(12, "fragment-list");
    let lists = gpu.render(&deep, capture).unwrap();
    assert_eq!(lists.strategy, LayerStrategy::FragmentList);
    let summary = lists.lists.unwrap();
    let pixels = 48 * 40;
    assert!(
        summary.offered as u64 > 4 * pixels,
        "the scene must exceed the first guess: {summary:?}"
    );
    assert_eq!((summary.longest, summary.layers, summary.overflowed), (12, 12, 0));
    let peeled = gpu.render(&squares_scene(12, "depth-peeling"), capture).unwrap();
    assert_strategies_agree(&lists, &peeled);
    // The grown pool is kept: a second render needs no retry and gives the same bytes.
    let again = gpu.render(&deep, capture).unwrap();
    assert_eq!(again.composite_rgba8, lists.composite_rgba8);
}

#[test]
fn fragment_lists_take_one_geometry_pass_whatever_the_depth() {
    if !gpu().has_fragment_lists() {
        return;
    }
    for n in [1, 5, 20] {
        let lists = gpu()
            .render(&squares_scene(n, "fragment-list"), Capture::default())
            .unwrap();
        let peeled = gpu()
            .render(&squares_scene(n, "depth-peeling"), Capture::default())
            .unwrap();
        assert_eq!(lists.timings.geometry_passes, 1);
        // Peel 0, then resolve k and peel k + 1 per layer.
        assert_eq!(peeled.timings.geometry_passes, 1 + 2 * n as u32);
        assert_eq!(lists.composite_rgba8, peeled.composite_rgba8, "{n} squares");
    }
}
