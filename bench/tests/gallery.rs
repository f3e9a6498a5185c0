//! The effect gallery's cards show what they are about: Fig. 4.5's dP = 0 row shows the
//! model (and says why), and the `importance` card differs from `base`. Every check on an
//! image first checks that the image shows the model, so an empty image never passes.
//!
//! Rendered with the exact CPU reference (always there, deterministic), and also on the
//! GPU where an adapter starts (lavapipe on a machine without one).

use std::path::{Path, PathBuf};

use diaphane_bench::gallery::{self, CardPlan, CardSource, SectionPlan};
use diaphane_renderer::modelgen::Catalogue;
use diaphane_renderer::{AdapterChoice, Capture, Engine, GpuRenderer, ModelRoot, Scene, SceneSpec};
use serde_json::Value;

const SIZE: u32 = 48;

fn workspace() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap().to_path_buf()
}

fn catalogue() -> Catalogue {
    Catalogue::load(&workspace().join("models/catalogue.json")).unwrap()
}

fn sections(only: &[&str]) -> (ModelRoot, Vec<SectionPlan>) {
    let root = ModelRoot::new(workspace());
    let only: Vec<String> = only.iter().map(|s| s.to_string()).collect();
    let sections = gallery::effect_sections(&catalogue(), &root, &only, SIZE).unwrap();
    (root, sections)
}

fn section<'a>(sections: &'a [SectionPlan], id: &str) -> &'a SectionPlan {
    sections
        .iter()
        .find(|s| s.id == id)
        .unwrap_or_else(|| panic!("no section {id}"))
}

fn spec_of(card: &CardPlan) -> &str {
    match &card.source {
        CardSource::Spec(s) => s,
        CardSource::File(p) => panic!("{}: a file card", p.display()),
    }
}

/// The reference, and the GPU where one starts.
fn engines() -> Vec<(&'static str, Engine)> {
    let mut engines = vec![("reference", Engine::Reference)];
    match GpuRenderer::new(&AdapterChoice::from_env()) {
        Ok(r) => engines.push(("gpu", Engine::gpu(r))),
        Err(e) => eprintln!("no GPU adapter, reference only: {e:#}"),
    }
    engines
}

struct Image {
    rgba: Vec<u8>,
}

impl Image {
    /// Share of pixels that are not the white background.
    fn shown(&self) -> f64 {
        let px = self.rgba.chunks_exact(4);
        let n = px.len();
        px.filter(|p| p[..3].iter().any(|&c| c < 255 - 8)).count() as f64 / n as f64
    }

    /// Mean absolute difference per colour channel, in 0–255.
    fn mean_diff(&self, other: &Image) -> f64 {
        assert_eq!(self.rgba.len(), other.rgba.len());
        let (sum, n) = self
            .rgba
            .chunks_exact(4)
            .zip(other.rgba.chunks_exact(4))
            .flat_map(|(a, b)| (0..3).map(move |k| (a[k] as f64 - b[k] as f64).abs()))
            .fold((0.0, 0usize), |(s, n), d| (s + d, n + 1));
        sum / n as f64
    }

    fn max_diff(&self, other: &Image) -> u8 {
        self.rgba
            .iter()
            .zip(&other.rgba)
            .map(|(a, b)| a.abs_diff(*b))
            .max()
            .unwrap_or(0)
    }
}

/// Renders `spec`, checking that every layer's colour and opacity and the unquantised
/// composite are finite and in [0, 1].
fn render(engine: &Engine, root: &ModelRoot, spec: &str) -> Image {
    let scene = Scene::resolve(SceneSpec::from_json(spec).unwrap(), root).unwrap();
    let r = engine.render(&scene, Capture::EVERYTHING).unwrap();
    let stack = r.stack.as_ref().expect("layers captured");
    for (k, layer) in stack.layers.iter().enumerate() {
        for (i, v) in layer.rgba.iter().enumerate() {
            assert!(
                v.iter().all(|c| c.is_finite() && (0.0..=1.0).contains(c)),
                "{spec}: layer {k} pixel {i} is {v:?}"
            );
        }
    }
    for v in r.composite.as_ref().expect("composite captured") {
        assert!(
            v.iter().all(|c| c.is_finite() && (0.0..=1.0).contains(c)),
            "{spec}: composite {v:?}"
        );
    }
    Image {
        rgba: r.composite_rgba8,
    }
}

fn with_opacity(spec: &str, opacity: &str) -> String {
    let mut v: Value = serde_json::from_str(spec).unwrap();
    v["opacity"] = Value::String(opacity.into());
    v.to_string()
}

#[test]
fn fig_4_5_at_dp_0_shows_the_model_as_the_thesis_does_and_says_why() {
    let (root, sections) = sections(&["adk"]);
    let fig = section(&sections, "fig45");
    assert_eq!(fig.cards.len(), 6, "fog alone and with NPR, at three dP");
    assert!(fig.caption.contains("dP = 0"), "{}", fig.caption);
    let at_zero: Vec<&CardPlan> = fig.cards.iter().filter(|c| spec_of(c).contains("dP=0)")).collect();
    assert_eq!(at_zero.len(), 2, "the dP = 0 row: fog alone, then NPR");
    for card in &at_zero {
        assert!(card.params.contains("dP = 0 is no fog"), "{}", card.params);
    }
    for (name, engine) in engines() {
        for card in &fig.cards {
            let img = render(&engine, &root, spec_of(card));
            assert!(
                img.shown() > 0.1,
                "{name}: {} shows only {:.1} % of the image",
                card.params,
                img.shown() * 100.0
            );
        }
        // dP = 0 adds no fog: the model's own opacity, the same image as classic
        // transparency with the same shading.
        for card in &at_zero {
            let spec = spec_of(card);
            let img = render(&engine, &root, spec);
            let classic = render(&engine, &root, &with_opacity(spec, "base"));
            assert!(classic.shown() > 0.1);
            assert!(
                img.max_diff(&classic) <= 1,
                "{name}: dP = 0 differs from classic by {}",
                img.max_diff(&classic)
            );
            // And more fog makes it different (more opaque), so the row is a sweep.
            let fogged = render(&engine, &root, &spec.replace("dP=0)", "dP=7)"));
            eprintln!(
                "{name}: dP 0 vs classic: max {}; dP 7 vs 0: mean {:.2} / 255",
                img.max_diff(&classic),
                fogged.mean_diff(&img)
            );
            assert!(
                fogged.mean_diff(&img) > 2.0,
                "{name}: dP 7 vs 0: {}",
                fogged.mean_diff(&img)
            );
        }
    }
}

#[test]
fn the_importance_card_differs_from_base_on_every_model() {
    let (root, sections) = sections(&["bunny", "adk"]);
    let cues = section(&sections, "cues");
    let importance: Vec<&CardPlan> = cues.cards.iter().filter(|c| c.title.contains("importance")).collect();
    assert_eq!(importance.len(), 2, "one per model");
    let bunny = importance.iter().find(|c| c.title.starts_with("bunny")).unwrap();
    assert!(
        bunny.title.contains("on adk") && bunny.params.contains("one mesh"),
        "a single-mesh model's card says where the cue is shown: {} / {}",
        bunny.title,
        bunny.params
    );
    for card in &importance {
        let spec: Value = serde_json::from_str(spec_of(card)).unwrap();
        let meshes = spec["meshes"]
            .as_object()
            .expect("per-mesh importance in the card's spec");
        let values: Vec<f64> = meshes.values().filter_map(|m| m["importance"].as_f64()).collect();
        assert!(
            values.len() >= 2 && values.iter().any(|v| *v != values[0]),
            "{}: the meshes' importances differ: {meshes:?}",
            card.title
        );
    }
    for (name, engine) in engines() {
        for card in &importance {
            let spec = spec_of(card);
            let img = render(&engine, &root, spec);
            let base = render(&engine, &root, &with_opacity(spec, "base"));
            for (what, i) in [("importance", &img), ("base", &base)] {
                assert!(
                    i.shown() > 0.1,
                    "{name}: {} ({what}) shows only {:.1} %",
                    card.title,
                    i.shown() * 100.0
                );
            }
            let d = img.mean_diff(&base);
            eprintln!("{name}: {} vs base: mean difference {d:.2} / 255", card.title);
            assert!(d > 3.0, "{name}: {} differs from base by only {d:.2} / 255", card.title);
        }
    }
}

#[test]
fn zero_powers_and_extreme_parameters_stay_finite() {
    let (root, sections) = sections(&["adk"]);
    let base = spec_of(&section(&sections, "cues").cards[0]).to_string();
    let engines = engines();
    for opacity in [
        "fog(dP=0)",
        "distance(dP=0)",
        "probsum(base, fog(dP=0))",
        "bruckner(dP=0, sP=0)",
        "bruckner(dP=0, sP=2.5)",
        "curvature(sP=0)",
        "light(sP=0)",
        "fog(dP=1000)",
        "bruckner(dP=1000, sP=100)",
        "probsum(curvature(sP=0), fog(dP=0))",
    ] {
        let spec = with_opacity(&base, opacity);
        for (_, engine) in &engines {
            render(engine, &root, &spec);
        }
    }
    // Importance 0 everywhere with dP = 0: 0^(0^sP) = 0^0 = 1, opaque, not NaN.
    let mut v: Value = serde_json::from_str(&base).unwrap();
    v["material"]["importance"] = 0.0.into();
    v["meshes"] = serde_json::json!({});
    v["opacity"] = "bruckner(dP=0, sP=2.5)".into();
    v["shading"] = serde_json::json!({"model": "npr"});
    for (name, engine) in &engines {
        let img = render(engine, &root, &v.to_string());
        assert!(img.shown() > 0.1, "{name}: opaque, so shown");
    }
}
