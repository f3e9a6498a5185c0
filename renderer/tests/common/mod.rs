//! Shared by the renderer's integration tests: one GPU renderer per test binary, the
//! shipped models, and comparisons with stated tolerances (after wgpu's
//! `tests/src/image.rs`: never byte equality between different renderers).
#![allow(dead_code)]

use std::path::PathBuf;
use std::sync::{Arc, Mutex, OnceLock};

use diaphane_renderer::layers::{self, StackAgreement, compare};
use diaphane_renderer::modelgen::Catalogue;
use diaphane_renderer::reference::ReferenceImage;
use diaphane_renderer::*;

pub fn repo_root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// The GPU renderer (DIAPHANE_ADAPTER applies). A missing adapter fails the test with
/// the renderer's own message, which says how to install lavapipe.
pub fn gpu() -> &'static GpuRenderer {
    static GPU: OnceLock<GpuRenderer> = OnceLock::new();
    GPU.get_or_init(|| GpuRenderer::new(&AdapterChoice::from_env()).unwrap_or_else(|e| panic!("{e}")))
}

pub fn models() -> &'static ModelRoot {
    static ROOT: OnceLock<ModelRoot> = OnceLock::new();
    ROOT.get_or_init(|| ModelRoot::new(repo_root()))
}

pub fn catalogue() -> Catalogue {
    Catalogue::load(&repo_root().join("models/catalogue.json")).unwrap()
}

/// Makes sure generated models exist (what `make models` does), so that `cargo test`
/// alone works on a fresh checkout.
pub fn ensure_models() {
    static DONE: Mutex<bool> = Mutex::new(false);
    let mut done = DONE.lock().unwrap();
    if *done {
        return;
    }
    catalogue().ensure_generated(&repo_root().join("models")).unwrap();
    *done = true;
}

/// The JSON object `base` with the top-level fields of `extra` (an object's members,
/// optionally with a leading comma) replacing its own.
pub fn merged(base: &str, extra: &str) -> String {
    let mut b: serde_json::Map<String, serde_json::Value> = serde_json::from_str(base).unwrap();
    let e: serde_json::Map<String, serde_json::Value> =
        serde_json::from_str(&format!("{{{}}}", extra.trim_start().trim_start_matches(','))).unwrap();
    b.extend(e);
    serde_json::Value::Object(b).to_string()
}

pub fn scene(json: &str) -> Scene {
    ensure_models();
    let spec = SceneSpec::from_json(json).unwrap_or_else(|e| panic!("{e}: {json}"));
    Scene::resolve(spec, models()).unwrap_or_else(|e| panic!("{e}"))
}

pub fn scene_with(model: Arc<geometry::Model>, json: &str) -> Scene {
    Scene::with_model(SceneSpec::from_json(json).unwrap(), model).unwrap()
}

/// Renders `scene` on the GPU with the strategy its spec asks for and on the reference.
/// Where the adapter has fragment lists, the scene is also rendered with the other GPU
/// strategy, and the two must give the same layers and composite bit for bit: they see
/// the same fragments and merge them by the same rules, so any difference is a bug.
/// And where the scene allows the one-pass path, its composite (rendered without
/// capturing layers, as a stimulus is) must be the captured stack's, bit for bit.
pub fn render_both(scene: &Scene) -> (GpuImage, ReferenceImage) {
    let g = render_gpu(scene);
    assert_one_pass_agrees(scene, &g);
    if gpu().has_fragment_lists() {
        use diaphane_renderer::spec::LayerStrategy;
        let other = match g.strategy {
            LayerStrategy::FragmentList => LayerStrategy::DepthPeeling,
            _ => LayerStrategy::FragmentList,
        };
        let mut spec = scene.spec.clone();
        spec.layers.strategy = other;
        let twin = Scene::with_model(spec, scene.model.clone()).unwrap_or_else(|e| panic!("{e}"));
        // A scene beyond the lists' bounds is peeled under `auto`; nothing to compare.
        if let Ok(o) = gpu().render(&twin, FULL_CAPTURE) {
            assert_strategies_agree(&g, &o);
        }
    }
    let r = Reference::new(scene).render().unwrap_or_else(|e| panic!("{e}"));
    (g, r)
}

/// Renders `scene` as a stimulus is rendered (no layer captured) and, where that took
/// the one-pass path, holds its composite to `captured`'s (a per-layer render of the
/// same scene) bit for bit, in RGBA8 and in f32, with the same layer statistics.
pub fn assert_one_pass_agrees(scene: &Scene, captured: &GpuImage) {
    if !gpu().has_fragment_lists() || scene.spec.layers.strategy == spec::LayerStrategy::DepthPeeling {
        return;
    }
    let Ok(one) = gpu().render(scene, Capture::COMPOSITE_F32) else {
        // Beyond the lists' bounds: the per-layer render fell back to peeling as well.
        return;
    };
    if one.path != RenderPath::OnePass {
        assert!(
            scene.effects.neighbour_reason().is_some() || one.strategy != spec::LayerStrategy::FragmentList,
            "a scene without neighbour reads took {:?}: {}",
            one.path,
            one.path_reason
        );
        return;
    }
    assert_eq!(one.timings.geometry_passes, 1, "one-pass: geometry passes");
    let what = format!("one-pass vs {:?} per-layer", captured.strategy);
    let unmeasured = |i: &GpuImage| LayerStats {
        needed: None,
        ..i.stats
    };
    assert_eq!(unmeasured(&one), unmeasured(captured), "{what}: layer stats");
    if let Some(n) = captured.stats.needed {
        assert_eq!(one.stats.needed, Some(n), "{what}: depth complexity");
    }
    assert_same_composite(&what, &one, captured);
}

/// The hard-case fixtures (tests/fixtures) every exactness test renders.
pub const HARD_CASES: [&str; 6] = [
    "shared-face.obj",
    "duplicated-faces.obj",
    "degenerate-triangles.obj",
    "nested-boxes.obj",
    "plane.obj",
    "triangle.obj",
];

/// `a`'s composite is `b`'s bit for bit, in RGBA8 and (where both kept it) in f32.
pub fn assert_same_composite(what: &str, a: &GpuImage, b: &GpuImage) {
    if let Some(i) = (0..a.composite_rgba8.len()).find(|&i| a.composite_rgba8[i] != b.composite_rgba8[i]) {
        panic!(
            "{what}: RGBA8 composite differs at byte {i} (pixel {}): {} vs {}",
            i / 4,
            a.composite_rgba8[i],
            b.composite_rgba8[i]
        );
    }
    let (fa, fb) = (a.composite.as_ref().unwrap(), b.composite.as_ref().unwrap());
    if let Some(i) = (0..fa.len()).find(|&i| fa[i].map(f32::to_bits) != fb[i].map(f32::to_bits)) {
        panic!("{what}: f32 composite differs at pixel {i}: {:?} vs {:?}", fa[i], fb[i]);
    }
}

const FULL_CAPTURE: Capture = Capture::EVERYTHING;

pub fn render_gpu(scene: &Scene) -> GpuImage {
    gpu().render(scene, FULL_CAPTURE).unwrap_or_else(|e| panic!("{e}"))
}

/// Depth peeling and fragment lists agree exactly: stats, every layer, the composite.
pub fn assert_strategies_agree(a: &GpuImage, b: &GpuImage) {
    let what = format!("{:?} vs {:?}", a.strategy, b.strategy);
    // Depth complexity may be unmeasured by peeling (`measure_depth_complexity` off);
    // fragment lists always know it.
    let unmeasured = |i: &GpuImage| LayerStats {
        needed: None,
        ..i.stats
    };
    if a.stats.needed.is_none() || b.stats.needed.is_none() {
        assert_eq!(unmeasured(a), unmeasured(b), "{what}: layer stats");
    } else {
        assert_eq!(a.stats, b.stats, "{what}: layer stats");
    }
    assert_eq!(a.composite_rgba8, b.composite_rgba8, "{what}: composite");
    let (sa, sb) = (a.stack.as_ref().unwrap(), b.stack.as_ref().unwrap());
    assert_eq!(sa.layers.len(), sb.layers.len(), "{what}: layer count");
    for (k, (la, lb)) in sa.layers.iter().zip(&sb.layers).enumerate() {
        let first = |name: &str, differs: &dyn Fn(usize) -> bool| {
            if let Some(i) = (0..la.mesh.len()).find(|&i| differs(i)) {
                panic!(
                    "{what}: layer {k} {name} differs at pixel {i}: depth {} / {}, mesh {} / {}, normal {:?} / {:?}",
                    la.depth[i], lb.depth[i], la.mesh[i], lb.mesh[i], la.normal[i], lb.normal[i]
                );
            }
        };
        first("mesh", &|i| la.mesh[i] != lb.mesh[i]);
        first("depth", &|i| la.depth[i].to_bits() != lb.depth[i].to_bits());
        first("normal", &|i| la.normal[i] != lb.normal[i]);
        first("next distance", &|i| la.next[i].to_bits() != lb.next[i].to_bits());
        first("colour", &|i| la.rgba[i] != lb.rgba[i]);
    }
}

/// Tolerances of GPU-vs-reference layer comparisons (issue 2's acceptance criteria,
/// and tighter ones for what the issue leaves open).
pub struct Tolerances {
    /// Fraction of pixels whose coverage must agree, per layer.
    pub coverage: f64,
    /// Samples closer than this correspond (see `StackAgreement`): ten times the depth
    /// tolerance, so that a depth error is caught rather than counted as a missing sample.
    pub align: f32,
    /// Depth error allowed for corresponding samples, as a fraction of the depth range.
    pub depth: f32,
    /// Fraction of the image's pixels that may be inconsistent (a sample only one
    /// renderer found; see `StackAgreement`).
    pub inconsistent: f64,
    /// Angle (radians) between the two normals of corresponding samples …
    pub normal_rad: f32,
    /// … exceeded on at most this fraction of them (grazing silhouettes, where the
    /// GPU's sub-pixel snapping moves the hit point along a curved surface).
    pub normal_outliers: f64,
    /// Colour and opacity of corresponding samples with agreeing normals …
    pub rgba: f32,
    /// … differ by more on at most this fraction of them. 0 for effects of the sample
    /// alone; effects that read neighbouring pixels (curvature) differ wherever a
    /// neighbour is an inconsistent pixel.
    pub rgba_outliers: f64,
}

pub const STRICT: Tolerances = Tolerances {
    coverage: 0.995,
    align: 1e-3,
    depth: 1e-4,
    inconsistent: 0.005,
    normal_rad: 0.5 * std::f32::consts::PI / 180.0,
    normal_outliers: 0.005,
    // The same shading formula on normals that agree within 0.5°: with the default
    // Blinn–Phong exponent 32 the colour moves by at most ~1.2 per radian of normal.
    rgba: 0.02,
    rgba_outliers: 0.0,
};

/// For effects that read the neighbouring pixels of a layer.
pub const NEIGHBOURLY: Tolerances = Tolerances {
    rgba_outliers: 0.02,
    ..STRICT
};

/// Sub-pixel distance (in pixels) by which the reference jitters a ray to decide whether
/// a depth difference comes from an edge passing the pixel centre. The GPU rasteriser
/// snaps vertices to 1/256 pixel, so its coverage decision can differ from the exact ray
/// within 1/512 pixel of an edge; 1/128 is a safe margin above that.
pub const EDGE_JITTER_PX: f64 = 1.0 / 128.0;

/// Whether layer `k`'s GPU depth `d` at pixel `i` is what the exact geometry gives
/// somewhere within `EDGE_JITTER_PX` of the pixel centre: then the two renderers saw
/// the two sides of an occluding edge, a coverage ambiguity, not a depth error.
fn explained_by_an_edge(scene: &Scene, reference: &Reference, i: usize, k: usize, d: f32, tol: f32) -> bool {
    let w = scene.width() as usize;
    let (x, y) = ((i % w) as f64 + 0.5, (i / w) as f64 + 0.5);
    let j = EDGE_JITTER_PX;
    let depths: Vec<f32> = [
        (0.0, 0.0),
        (-j, 0.0),
        (j, 0.0),
        (0.0, -j),
        (0.0, j),
        (-j, -j),
        (j, j),
        (-j, j),
        (j, -j),
    ]
    .iter()
    .filter_map(|(dx, dy)| reference.samples(x + dx, y + dy).get(k).map(|s| s.depth as f32))
    .collect();
    let lo = depths.iter().cloned().fold(f32::INFINITY, f32::min);
    let hi = depths.iter().cloned().fold(f32::NEG_INFINITY, f32::max);
    depths.len() > 1 && hi - lo > tol && d >= lo - tol && d <= hi + tol
}

pub fn assert_layers_agree(
    name: &str,
    scene: &Scene,
    g: &GpuImage,
    r: &ReferenceImage,
    tol: &Tolerances,
) -> StackAgreement {
    let stack = g.stack.as_ref().expect("captured");
    assert_eq!(g.stats.rendered as usize, stack.layers.len(), "{name}");
    let report = compare(
        stack,
        &r.stack,
        layers::Tolerances {
            align: tol.align,
            depth: tol.depth,
            normal_rad: tol.normal_rad,
            rgba: tol.rgba,
        },
    );
    // Every depth outlier must be a sample that sits on an occluding edge; those count
    // with the inconsistent pixels against the coverage allowance.
    let reference = Reference::new(scene);
    let mut at_edges = 0;
    for a in &report.layers {
        for &i in &a.depth_outlier_pixels {
            let d = stack.layers[a.layer].depth[i];
            assert!(
                explained_by_an_edge(scene, &reference, i, a.layer, d, tol.depth),
                "{name}: layer {}: pixel {i}: GPU depth {d} vs reference {} is not at an edge",
                a.layer,
                r.stack.layers[a.layer].depth[i]
            );
            at_edges += 1;
        }
        assert!(
            a.depth_outlier_pixels.len() == a.depth_outliers,
            "{name}: too many outliers to explain"
        );
    }
    let disagreeing = (report.inconsistent_pixels + at_edges) as f64 / report.pixels.max(1) as f64;
    assert!(
        disagreeing <= tol.inconsistent,
        "{name}: {} inconsistent and {at_edges} edge pixels of {} ({} covered)",
        report.inconsistent_pixels,
        report.pixels,
        report.covered_pixels
    );
    for a in &report.layers {
        let msg = format!("{name}: layer {}: {a:?}", a.layer);
        assert_eq!(a.non_finite, 0, "{msg}");
        assert!(a.coverage >= tol.coverage, "coverage: {msg}");
        assert_eq!(a.mesh_mismatches, 0, "mesh: {msg}");
        let allowed = (tol.normal_outliers * a.both as f64).ceil() as usize;
        assert!(a.normal_outliers <= allowed, "normals: {msg}");
        assert!(
            a.next_outliers <= a.depth_outliers + allowed,
            "next-sample distance: {msg}"
        );
        let colour_allowed = (tol.rgba_outliers * a.both as f64).ceil() as usize;
        assert!(a.rgba_outliers <= colour_allowed, "colour: {msg}");
    }
    report
}

/// Composite comparison: per channel within `tol` on at least `fraction` of pixels.
pub fn assert_composites_agree(name: &str, g: &GpuImage, r: &ReferenceImage, tol: f32, fraction: f64) {
    let gc = g.composite.as_ref().expect("captured");
    assert_eq!(gc.len(), r.composite.len());
    let mut bad = 0;
    let mut worst = 0.0f32;
    let mut out_of_range = None;
    for (a, b) in gc.iter().zip(&r.composite) {
        let e = (0..4).map(|k| (a[k] - b[k]).abs()).fold(0.0, f32::max);
        if out_of_range.is_none() && !a.iter().all(|v| v.is_finite() && (0.0..=1.0).contains(v)) {
            out_of_range = Some(*a);
        }
        worst = worst.max(e);
        if e > tol {
            bad += 1;
        }
    }
    let ok = 1.0 - bad as f64 / gc.len() as f64;
    if out_of_range.is_some() || ok < fraction {
        let saved = save_failure(name, g, r, tol);
        if let Some(a) = out_of_range {
            panic!("{name}: a GPU composite value out of [0, 1]: {a:?} ({saved})");
        }
        panic!("{name}: composite within {tol} on {ok} of pixels (worst {worst}) ({saved})");
    }
}

/// On a failed comparison, what wgpu's image tests keep: the actual (GPU), expected
/// (reference) and difference images, as PNGs in `target/test-failures/` (the
/// difference: each pixel's largest channel error, white where it passes `tol`, red
/// beyond it, brighter the larger). Returns where they are, for the panic's message.
pub fn save_failure(name: &str, g: &GpuImage, r: &ReferenceImage, tol: f32) -> String {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../target/test-failures");
    if let Err(e) = std::fs::create_dir_all(&dir) {
        return format!("no images saved: {e}");
    }
    let file: String = name
        .chars()
        .map(|c| if c.is_ascii_alphanumeric() || c == '-' { c } else { '_' })
        .collect();
    let gc = g.composite.as_ref().expect("captured");
    let diff: Vec<u8> = gc
        .iter()
        .zip(&r.composite)
        .flat_map(|(a, b)| {
            let e = (0..4).map(|k| (a[k] - b[k]).abs()).fold(0.0f32, f32::max);
            if !(e > tol) {
                [255, 255, 255, 255]
            } else {
                let v = (64.0 + 191.0 * e.min(1.0)).round() as u8;
                [v, 0, 0, 255]
            }
        })
        .collect();
    // What was compared: the f32 composites, to 8 bits.
    let to_rgba8 = |c: &[[f32; 4]]| -> Vec<u8> {
        c.iter()
            .flat_map(|p| p.map(|v| (v.clamp(0.0, 1.0) * 255.0).round() as u8))
            .collect()
    };
    for (suffix, rgba) in [
        ("actual", &to_rgba8(gc)),
        ("expected", &to_rgba8(&r.composite)),
        ("difference", &diff),
    ] {
        let path = dir.join(format!("{file}-{suffix}.png"));
        let written = diaphane_renderer::export::png_bytes(rgba, g.width, g.height)
            .map_err(|e| e.to_string())
            .and_then(|png| std::fs::write(&path, png).map_err(|e| e.to_string()));
        if let Err(e) = written {
            return format!("saving {}: {e}", path.display());
        }
    }
    format!("images in {}/{file}-{{actual,expected,difference}}.png", dir.display())
}
