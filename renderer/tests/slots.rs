//! The one-pass composite reads a pixel's fragments from its slots or from the pool's
//! lists (onepass.wgsl's two variants). Which one runs depends on the scene's depth, the
//! size and the adapter's memory, never on what the image should be: both must give the
//! same bits, and a scene that needs more slots than a render had renders again.

mod common;

use common::*;
use diaphane_renderer::{AdapterChoice, Capture, GpuImage, GpuRenderer, RenderPath, Scene};

const STIMULUS: Capture = Capture::COMPOSITE_F32;

/// A renderer of its own: the slots per pixel are set on it, and tests run in parallel.
fn own_renderer() -> Option<GpuRenderer> {
    let gpu = GpuRenderer::new(&AdapterChoice::from_env()).unwrap();
    if !gpu.has_fragment_lists() {
        eprintln!("skipped: {} has no fragment lists", gpu.adapter().label());
        return None;
    }
    Some(gpu)
}

/// Renders `scene` as a stimulus, starting with `slots` slots per pixel (0: lists only).
fn render_from(gpu: &GpuRenderer, scene: &Scene, slots: u32) -> GpuImage {
    gpu.set_slots_per_pixel(slots);
    let img = gpu.render(scene, STIMULUS).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(img.path, RenderPath::OnePass, "{}", img.path_reason);
    img
}

fn slots_used(img: &GpuImage) -> u32 {
    img.lists.expect("a one-pass render has lists").slots
}

fn assert_same_bits(what: &str, a: &GpuImage, b: &GpuImage) {
    assert_eq!(a.stats, b.stats, "{what}: layer stats");
    assert_same_composite(what, a, b);
}

/// Slots and lists agree on `scene`, which must fit the slots.
fn slots_agree_with_lists(gpu: &GpuRenderer, what: &str, scene: &Scene) -> GpuImage {
    let lists = render_from(gpu, scene, 0);
    assert_eq!(slots_used(&lists), 0, "{what}: forced to the lists");
    let slots = render_from(gpu, scene, 8);
    assert_eq!(slots_used(&slots), 8, "{what}: took the slots");
    // Four where a pixel has at most four fragments (one vector of depths), else eight.
    let four = render_from(gpu, scene, 4);
    let longest = lists.lists.unwrap().longest;
    assert_eq!(
        slots_used(&four),
        if longest <= 4 { 4 } else { 8 },
        "{what}: {longest} deep"
    );
    assert_same_bits(what, &four, &lists);
    assert_eq!(slots.lists.unwrap().beyond_slots, 0);
    assert_same_bits(what, &slots, &lists);
    slots
}

#[test]
fn every_effect_without_neighbour_reads_gives_the_same_bits_from_slots_and_lists() {
    let Some(gpu) = own_renderer() else { return };
    // The bunny is at most 6 fragments deep: it fits the slots, and most of its pixels
    // have 2 (the register network's padding), some 4 and 6.
    let base = r#"{"model": "models/bunny.obj", "size": [120, 100], "camera": {"yaw_deg": 30, "pitch_deg": 15}}"#;
    let labels = r#""labels": [{"text": "EAR", "position": [-1, 8, 0], "height": 1.5}, {"text": "TAIL", "position": [2, 3, 0], "height": 1.2}]"#;
    let mut plain = None;
    for extra in [
        r#""method": "classic""#,
        r#""method": "opaque""#,
        &format!(r#""method": "labels-over", {labels}"#),
        &format!(r#""method": "classic", {labels}"#),
        r#""opacity": "fog""#,
        r#""opacity": "distance(dP=5)""#,
        r#""opacity": "light""#,
        r#""opacity": "three_point""#,
        r#""opacity": "bruckner""#,
        r#""selective_transparency": true"#,
        r#""colour": {"mode": "chromadepth", "curvature_weight": 0}"#,
        r#""colour": {"mode": "attention"}"#,
        r#""shading": {"model": "gooch"}"#,
        r#""shading": {"model": "npr", "specular": true}"#,
        r#""shading": {"model": "lambert"}, "camera": {"projection": "perspective", "yaw_deg": 10}"#,
        r#""layers": {"max": 3}"#,
    ] {
        let s = scene(&merged(base, extra));
        let img = slots_agree_with_lists(&gpu, extra, &s);
        if extra.contains("classic") {
            match &plain {
                None => plain = Some(img.composite_rgba8.clone()),
                // The labels are drawn: the test is not comparing two bunnies.
                Some(p) => {
                    let changed = p
                        .chunks(4)
                        .zip(img.composite_rgba8.chunks(4))
                        .filter(|(a, b)| a != b)
                        .count();
                    assert!(changed > 50, "{extra}: the labels change only {changed} pixels");
                }
            }
        }
    }
}

#[test]
fn hard_cases_give_the_same_bits_from_slots_and_lists() {
    let Some(gpu) = own_renderer() else { return };
    for file in HARD_CASES {
        let s = scene(&format!(
            r#"{{"model": "tests/fixtures/{file}", "size": [97, 61], "camera": {{"yaw_deg": 20, "pitch_deg": 35}}}}"#
        ));
        slots_agree_with_lists(&gpu, file, &s);
    }
    // Nothing to render: the background from the slots as from the lists.
    let empty = scene(
        r##"{"model": "tests/fixtures/nested-boxes.obj", "size": [32, 32], "camera": {"near": 10, "far": 11}, "background": "#336699"}"##,
    );
    let img = slots_agree_with_lists(&gpu, "empty", &empty);
    assert_eq!(img.stats.needed, Some(0));
}

#[test]
fn too_few_slots_render_again_with_as_many_as_the_deepest_pixel_needs() {
    let Some(gpu) = own_renderer() else { return };
    let bunny =
        scene(r#"{"model": "models/bunny.obj", "size": [120, 100], "camera": {"yaw_deg": 30, "pitch_deg": 15}}"#);
    let lists = render_from(&gpu, &bunny, 0);
    let longest = lists.lists.unwrap().longest;
    assert!(longest > 2 && longest <= 8, "the bunny's deepest pixel: {longest}");
    // Four slots: too few, so the render is repeated with eight.
    let retried = render_from(&gpu, &bunny, 1);
    assert!(longest > 4, "the bunny's deepest pixel: {longest}");
    assert_eq!(slots_used(&retried), 8);
    assert_same_bits("retried", &retried, &lists);
    // The next render of that model and size starts where the last one ended.
    let again = gpu.render(&bunny, STIMULUS).unwrap();
    assert_eq!(slots_used(&again), 8);
    assert_same_bits("again", &again, &lists);
}

#[test]
fn scenes_deeper_than_the_slots_take_the_lists() {
    let Some(gpu) = own_renderer() else { return };
    // Deeper than eight: the slots cannot hold it at any size.
    let deep = scene(r#"{"model": "models/hiv-protease.obj", "size": [64, 64]}"#);
    let lists = render_from(&gpu, &deep, 0);
    assert!(lists.lists.unwrap().longest > 8, "{:?}", lists.lists);
    let tried = render_from(&gpu, &deep, 8);
    assert_eq!(slots_used(&tried), 0, "fell back to the lists");
    assert_same_bits("hiv-protease", &tried, &lists);
    // A size whose slots would pass the memory bound: the lists, even for the bunny.
    let side = 1100u32;
    let pixels = side as u64 * side as u64;
    let fit = gpu.slots_that_fit(pixels);
    let big = scene(&format!(r#"{{"model": "models/bunny.obj", "size": [{side}, {side}]}}"#));
    let lists = render_from(&gpu, &big, 0);
    let longest = lists.lists.unwrap().longest;
    let img = render_from(&gpu, &big, 8);
    // Asked for 8, a render gets as many as fit, and the lists where its deepest pixel
    // needs more (lavapipe's 128 MiB storage bindings hold 4 per pixel at 1100²).
    let expected = if longest <= fit { fit } else { 0 };
    assert_eq!(slots_used(&img), expected, "fit {fit}, longest {longest}");
    assert_same_bits("bunny at 1100²", &img, &lists);
}
