//! `diaphane bench render`: milliseconds per stimulus by model, size, layer strategy
//! and stage.
//!
//! A benchmark, not a test: it asserts nothing about time. Each case is rendered once
//! to warm up (shader compilation, geometry upload), then `repeat` times; the table
//! shows medians. GPU stage times come from timestamp queries where the adapter has
//! them; wall times are always shown and labelled as such.

use std::path::Path;
use std::sync::Arc;
use std::time::Instant;

use anyhow::Result;
use diaphane_renderer::accuracy::median;
use diaphane_renderer::export::png_bytes;
use diaphane_renderer::geometry::Model;
use diaphane_renderer::spec::LayerStrategy;
use diaphane_renderer::{Capture, GpuRenderer, ModelRoot, Reference, Scene, SceneSpec};
use serde::Serialize;

#[derive(Clone, Debug, Serialize)]
pub struct RenderCase {
    pub model: String,
    pub triangles: usize,
    pub size: u32,
    /// `gpu-depth-peeling` or `gpu-fragment-list`.
    pub strategy: String,
    /// `one-pass` or `per-layer` (RenderPath).
    pub path: String,
    /// Fragment slots per pixel the one-pass composite read (0: the pool's lists), on
    /// the fragment-list strategy.
    pub slots: Option<u32>,
    /// Geometry passes of one render (peeling: 1 + 2 per layer; lists: 1).
    pub geometry_passes: u32,
    pub layers: u32,
    pub complete: bool,
    /// Wall time of the whole render (median), PNG encoding excluded.
    pub total_ms: f64,
    /// Wall time of the per-layer loop (peel, resolve, shade, sync).
    pub layers_wall_ms: f64,
    /// Wall time of the background blend and quantisation.
    pub finish_ms: f64,
    /// Wall time of copying the RGBA8 composite to the host.
    pub readback_ms: f64,
    /// Host time of reading a full layer capture (what `diaphane render` adds for the
    /// 2.5D export), from one extra render with capture.
    pub capture_readback_ms: f64,
    pub gpu_peel_ms: Option<f64>,
    pub gpu_resolve_ms: Option<f64>,
    pub gpu_shade_composite_ms: Option<f64>,
    pub gpu_finish_ms: Option<f64>,
    /// Fragment lists only: their geometry pass, and their sort (GPU time).
    pub gpu_collect_ms: Option<f64>,
    pub gpu_sort_ms: Option<f64>,
    /// One-pass path only: its compute pass (sort, group, shade, composite, pack).
    pub gpu_one_pass_ms: Option<f64>,
    /// Fragment lists only: GPU memory per pixel that the fragments took (the nodes
    /// they filled plus the per-pixel list heads; the pool itself is sized to the
    /// largest scene seen, see list.rs).
    pub fragment_bytes_per_pixel: Option<f64>,
    pub png_encode_ms: f64,
    pub png_bytes: usize,
    /// First render of the model: geometry upload and pipeline compilation included.
    pub cold_ms: f64,
    /// CPU reference (exact ray casting, BVH build included) wall time, median of 3
    /// (on the first strategy's row of a model and size only).
    pub reference_ms: Option<f64>,
}

/// The scene every benchmark case uses: the thesis's classic transparency (opacity
/// 0.5) at a three-quarter view, with a budget high enough to be exact.
pub fn bench_spec(model: &str, size: u32, max_layers: u32) -> Result<SceneSpec> {
    Ok(SceneSpec::from_json(&format!(
        r#"{{"model": {model:?}, "size": [{size}, {size}],
            "camera": {{"projection": "orthographic", "yaw_deg": 30, "pitch_deg": 15}},
            "layers": {{"max": {max_layers}}}}}"#
    ))?)
}

/// Strategies to compare: both where the adapter has fragment lists.
pub fn strategies(gpu: &GpuRenderer) -> Vec<LayerStrategy> {
    let mut v = vec![LayerStrategy::DepthPeeling];
    if gpu.has_fragment_lists() {
        v.push(LayerStrategy::FragmentList);
    }
    v
}

/// What `bench render` renders: every model at every size with every strategy, at one
/// layer budget.
pub struct BenchCases<'a> {
    pub model_files: &'a [String],
    pub sizes: &'a [u32],
    pub strategies: &'a [LayerStrategy],
    pub max_layers: u32,
}

pub fn bench_render(
    gpu: &GpuRenderer,
    models: &ModelRoot,
    what: &BenchCases<'_>,
    repeat: usize,
    with_reference: bool,
) -> Result<Vec<RenderCase>> {
    let mut cases = Vec::new();
    for file in what.model_files {
        let model: Arc<Model> = models.load(file)?;
        for &size in what.sizes {
            for (nth, &strategy) in what.strategies.iter().enumerate() {
                let mut spec = bench_spec(file, size, what.max_layers)?;
                spec.layers.strategy = strategy;
                let scene = Scene::with_model(spec, model.clone())?;
                let cold = Instant::now();
                gpu.render(&scene, Capture::default())?;
                let cold_ms = cold.elapsed().as_secs_f64() * 1e3;
                let mut totals = Vec::new();
                let mut layers = Vec::new();
                let mut finish = Vec::new();
                let mut readback = Vec::new();
                let (mut peel, mut resolve, mut shade, mut fin) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
                let (mut collect, mut sort, mut one_pass) = (Vec::new(), Vec::new(), Vec::new());
                let mut encode = Vec::new();
                let mut last = None;
                for _ in 0..repeat.max(1) {
                    let start = Instant::now();
                    let img = gpu.render(&scene, Capture::default())?;
                    totals.push(start.elapsed().as_secs_f64() * 1e3);
                    layers.push(img.timings.layers_ms);
                    finish.push(img.timings.finish_ms);
                    readback.push(img.timings.readback_ms);
                    if let Some(g) = &img.timings.gpu {
                        peel.push(g.peel_ms);
                        resolve.push(g.resolve_ms);
                        shade.push(g.shade_ms);
                        fin.push(g.finish_ms);
                        if img.lists.is_some() {
                            collect.push(g.collect_ms);
                            sort.push(g.sort_ms);
                        }
                        if img.path == diaphane_renderer::RenderPath::OnePass {
                            one_pass.push(g.one_pass_ms);
                        }
                    }
                    let start = Instant::now();
                    let png = png_bytes(&img.composite_rgba8, size, size)?;
                    encode.push(start.elapsed().as_secs_f64() * 1e3);
                    last = Some((
                        img.stats,
                        png.len(),
                        img.strategy,
                        img.timings.geometry_passes,
                        img.path,
                        img.lists,
                    ));
                }
                let (stats, png_len, used, geometry_passes, path, lists) = last.expect("at least one repeat");
                let pixels = size as f64 * size as f64;
                let fragment_bytes_per_pixel = lists.map(|l| l.memory_bytes(pixels as u64) as f64 / pixels);
                let captured = gpu.render(
                    &scene,
                    Capture {
                        layers: true,
                        composite_f32: false,
                    },
                )?;
                let opt = |v: Vec<f64>| (!v.is_empty()).then(|| median(v));
                // The reference is slower to repeat; three runs (BVH build included) suffice
                // for a stable median.
                let reference_ms = if with_reference && nth == 0 {
                    let mut t = Vec::new();
                    for _ in 0..3 {
                        let start = Instant::now();
                        Reference::new(&scene).render()?;
                        t.push(start.elapsed().as_secs_f64() * 1e3);
                    }
                    Some(median(t))
                } else {
                    None
                };
                let case = RenderCase {
                    model: file.clone(),
                    triangles: model.triangle_count(),
                    size,
                    strategy: diaphane_renderer::export::strategy_name(used).into(),
                    path: path.name().into(),
                    slots: lists.map(|l| l.slots),
                    geometry_passes,
                    layers: stats.rendered,
                    complete: stats.complete,
                    total_ms: median(totals),
                    layers_wall_ms: median(layers),
                    finish_ms: median(finish),
                    readback_ms: median(readback),
                    capture_readback_ms: captured.timings.capture_ms,
                    gpu_peel_ms: opt(peel),
                    gpu_resolve_ms: opt(resolve),
                    gpu_shade_composite_ms: opt(shade),
                    gpu_finish_ms: opt(fin),
                    gpu_collect_ms: opt(collect),
                    gpu_sort_ms: opt(sort),
                    gpu_one_pass_ms: opt(one_pass),
                    fragment_bytes_per_pixel,
                    png_encode_ms: median(encode),
                    png_bytes: png_len,
                    cold_ms,
                    reference_ms,
                };
                eprintln!(
                    "{} {}² {} {}: {:.1} ms ({} layers)",
                    case.model, case.size, case.strategy, case.path, case.total_ms, case.layers
                );
                cases.push(case);
            }
        }
    }
    Ok(cases)
}

/// A markdown table of the cases.
pub fn markdown(cases: &[RenderCase], adapter: &str, timestamps: bool) -> String {
    let f = |v: Option<f64>| v.map(|v| format!("{v:.1}")).unwrap_or_else(|| "–".into());
    let mut s = format!(
        "Adapter: {adapter}. GPU stage times: {}.\n\n\
         Fragment lists' \"peel\" and \"resolve\" are their full-screen reads of a layer; \"collect + sort\" is their one geometry pass and per-pixel sort. \
         On the one-pass path \"collect + sort\" is that geometry pass (with slots, and the listing of the tiles that have fragments) and \"one-pass\" the compute pass that sorts, groups, shades and composites every pixel. \
         \"B/px\" is the fragment memory per pixel: in slots, a counter and the slots every pixel has; in lists, a head and the nodes filled.\n\n\
         | model | triangles | size | strategy | path | geometry passes | layers | total ms (wall) | peel ms (GPU) | resolve ms (GPU) | collect + sort ms (GPU) | shade + composite ms (GPU) | one-pass ms (GPU) | finish ms (wall) | readback ms (wall) | B/px | PNG encode ms | PNG KiB | layer capture ms | cold ms | CPU reference ms |\n\
         |---|---:|---:|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n",
        if timestamps {
            "timestamp queries"
        } else {
            "not available on this adapter (wall time only)"
        }
    );
    for c in cases {
        s += &format!(
            "| {} | {} | {}² | {} | {} | {} | {}{} | {:.1} | {} | {} | {} | {} | {} | {:.1} | {:.1} | {} | {:.1} | {:.0} | {:.1} | {:.0} | {} |\n",
            Path::new(&c.model)
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_default(),
            c.triangles,
            c.size,
            c.strategy.trim_start_matches("gpu-"),
            match c.slots {
                Some(n) if n > 0 => format!("{}, {n} slots", c.path),
                Some(_) if c.path == "one-pass" => format!("{}, lists", c.path),
                _ => c.path.clone(),
            },
            c.geometry_passes,
            c.layers,
            if c.complete { "" } else { "+" },
            c.total_ms,
            f(c.gpu_peel_ms),
            f(c.gpu_resolve_ms),
            f(c.gpu_collect_ms.zip(c.gpu_sort_ms).map(|(a, b)| a + b)),
            f(c.gpu_shade_composite_ms),
            f(c.gpu_one_pass_ms),
            c.finish_ms,
            c.readback_ms,
            f(c.fragment_bytes_per_pixel),
            c.png_encode_ms,
            c.png_bytes as f64 / 1024.0,
            c.capture_readback_ms,
            c.cold_ms,
            f(c.reference_ms),
        );
    }
    s
}

/// PNG encoder settings compared by `diaphane bench png`.
pub fn bench_png(files: &[std::path::PathBuf], repeat: usize) -> Result<String> {
    use image::codecs::png::{CompressionType, FilterType, PngEncoder};
    use image::{ExtendedColorType, ImageEncoder};
    let settings = [
        ("fast + Sub (used)", CompressionType::Fast, FilterType::Sub),
        ("fast + Adaptive", CompressionType::Fast, FilterType::Adaptive),
        ("fast + no filter", CompressionType::Fast, FilterType::NoFilter),
        ("default + Adaptive", CompressionType::Default, FilterType::Adaptive),
    ];
    let mut s = String::from("| image | size | setting | best ms | KiB |\n|---|---|---|---:|---:|\n");
    for path in files {
        let img = image::open(path)?.into_rgba8();
        let (w, h) = img.dimensions();
        for (name, compression, filter) in settings {
            let mut best = f64::INFINITY;
            let mut len = 0;
            for _ in 0..repeat.max(1) {
                let mut out = Vec::new();
                let start = Instant::now();
                PngEncoder::new_with_quality(&mut out, compression, filter).write_image(
                    img.as_raw(),
                    w,
                    h,
                    ExtendedColorType::Rgba8,
                )?;
                best = best.min(start.elapsed().as_secs_f64() * 1e3);
                len = out.len();
            }
            s += &format!(
                "| {} | {w}×{h} | {name} | {best:.2} | {} |\n",
                path.display(),
                len / 1024
            );
        }
    }
    Ok(s)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// What the bench's last column reports, checked without a GPU: every effect written
    /// out as off compiles to the baseline's shader and its budget, and every effect on
    /// compiles to something else (otherwise the row would measure nothing).
    #[test]
    fn effects_switched_off_compile_to_the_baseline() {
        let root = ModelRoot::new(Path::new(env!("CARGO_MANIFEST_DIR")).join(".."));
        let scenes = effect_scenes(&root, "models/bunny.obj", 64).unwrap();
        let key = scenes.baseline.effects.key();
        for ((v, on), off) in scenes.variants.iter().zip(&scenes.on).zip(&scenes.off) {
            assert_eq!(off.effects.key(), key, "{} off", v.name);
            assert_eq!(off.layer_budget(), scenes.baseline.layer_budget(), "{} off", v.name);
            assert!(off.labels.is_empty(), "{} off", v.name);
            // Labels change the geometry, not the shader.
            assert!(on.effects.key() != key || !on.labels.is_empty(), "{} on", v.name);
        }
    }
}

/// One row of `diaphane bench effects`.
#[derive(Clone, Debug, Serialize)]
pub struct EffectCase {
    pub effect: String,
    /// The fields that turn the effect on …
    pub spec: String,
    /// … and those that turn it off explicitly.
    pub off_spec: String,
    /// Median wall time of a render with the effect on (ms).
    pub on_ms: f64,
    /// Median GPU time of the shade passes with the effect on (timestamp queries).
    pub on_shade_ms: Option<f64>,
    /// The same scene with the effect switched off explicitly: median wall time (ms).
    pub off_ms: f64,
    /// … and the median GPU time of its shade passes.
    pub off_shade_ms: Option<f64>,
    /// Whether "off" compiles to the baseline's shader (no code of the effect at all).
    pub off_is_baseline_shader: bool,
}

/// One effect `bench effects` measures: spec fields over the classic baseline that
/// turn it on, and the fields a scene writes to turn it off explicitly.
pub struct EffectVariant {
    pub name: &'static str,
    pub on: serde_json::Value,
    pub off: serde_json::Value,
}

/// The effects `bench effects` measures. "Off" is written out (`"edges": null`,
/// `"selective_transparency": false`, …) rather than left to the defaults, so the table
/// shows that a scene which names an effect and switches it off pays nothing for it.
pub fn effect_variants() -> Vec<EffectVariant> {
    use serde_json::json;
    let v = |name, on, off| EffectVariant { name, on, off };
    let base = || json!({"opacity": "base"});
    let phong = || json!({"shading": {"model": "phong"}});
    vec![
        v("curvature cue", json!({"opacity": "curvature"}), base()),
        v("light cue", json!({"opacity": "light"}), base()),
        v("three-point cue", json!({"opacity": "three_point"}), base()),
        v("linear distance cue", json!({"opacity": "distance(dP=5)"}), base()),
        v("fog cue", json!({"opacity": "fog"}), base()),
        v("Bruckner", json!({"opacity": "bruckner"}), base()),
        v(
            "ghosting expression",
            json!({"opacity": "max(probsum(curvature, fog), importance)"}),
            base(),
        ),
        v("Gooch shading", json!({"shading": {"model": "gooch"}}), phong()),
        v("NPR shading", json!({"shading": {"model": "npr"}}), phong()),
        v(
            "NPR + specular",
            json!({"shading": {"model": "npr", "specular": true}}),
            phong(),
        ),
        v("edges", json!({"edges": {}}), json!({"edges": null})),
        v(
            "chromadepth",
            json!({"colour": {"mode": "chromadepth"}}),
            json!({"colour": null}),
        ),
        v(
            "attention",
            json!({"colour": {"mode": "attention"}}),
            json!({"colour": null}),
        ),
        v(
            "selective transparency",
            json!({"selective_transparency": true}),
            json!({"selective_transparency": false}),
        ),
        // Placed at the model's centre and in front of it by `bench_effects`.
        v("two labels", json!({"labels": []}), json!({"labels": []})),
    ]
}

/// Measures each effect on and off against the classic baseline, renders interleaved so
/// that drift of the machine affects every variant alike.
/// Baseline figures of `bench effects`: median wall time, its median absolute deviation
/// (the noise), and the median GPU time of the shade passes.
#[derive(Clone, Debug, Serialize)]
pub struct EffectBaseline {
    pub ms: f64,
    pub mad_ms: f64,
    pub shade_ms: Option<f64>,
}

/// The scenes `bench effects` renders: the baseline, and each variant on and off.
pub struct EffectScenes {
    pub baseline: Scene,
    pub variants: Vec<EffectVariant>,
    pub on: Vec<Scene>,
    pub off: Vec<Scene>,
}

pub fn effect_scenes(models: &ModelRoot, model: &str, size: u32) -> Result<EffectScenes> {
    let base = bench_spec(model, size, 64)?;
    let base_json = serde_json::to_value(&base)?;
    let scene_of = |extra: &serde_json::Value| -> Result<Scene> {
        let mut v = base_json.clone();
        if let (Some(m), Some(e)) = (v.as_object_mut(), extra.as_object()) {
            m.extend(e.clone());
        }
        Ok(Scene::resolve(serde_json::from_value(v)?, models)?)
    };
    let baseline = scene_of(&serde_json::json!({}))?;
    let (c, r) = baseline.model.bounding_sphere();
    let mut variants = effect_variants();
    for variant in &mut variants {
        if variant.name == "two labels" {
            variant.on = serde_json::json!({"labels": [
                {"text": "front label", "position": [c[0], c[1], c[2] + 0.8 * r], "height": r / 6.0},
                {"text": "inside", "position": c, "height": r / 6.0}
            ]});
        }
    }
    let on = variants.iter().map(|v| scene_of(&v.on)).collect::<Result<_>>()?;
    let off = variants.iter().map(|v| scene_of(&v.off)).collect::<Result<_>>()?;
    Ok(EffectScenes {
        baseline,
        variants,
        on,
        off,
    })
}

pub fn bench_effects(
    gpu: &GpuRenderer,
    models: &ModelRoot,
    model: &str,
    size: u32,
    repeat: usize,
) -> Result<(EffectBaseline, Vec<EffectCase>)> {
    let EffectScenes {
        baseline,
        variants,
        on,
        off,
    } = effect_scenes(models, model, size)?;
    let mut base_t = Vec::new();
    let mut on_t = vec![Vec::new(); variants.len()];
    let mut on_shade = vec![Vec::new(); variants.len()];
    let mut off_t = vec![Vec::new(); variants.len()];
    let mut off_shade = vec![Vec::new(); variants.len()];
    let mut base_shade = Vec::new();
    let time = |s: &Scene| -> Result<(f64, Option<f64>)> {
        let start = Instant::now();
        let img = gpu.render(s, Capture::default())?;
        Ok((start.elapsed().as_secs_f64() * 1e3, img.timings.gpu.map(|g| g.shade_ms)))
    };
    // Warm up every pipeline first.
    time(&baseline)?;
    for s in on.iter().chain(&off) {
        time(s)?;
    }
    let measure = |s: &Scene, t: &mut Vec<f64>, shade: &mut Vec<f64>| -> Result<()> {
        let (ms, sh) = time(s)?;
        t.push(ms);
        shade.extend(sh);
        Ok(())
    };
    for _ in 0..repeat.max(1) {
        measure(&baseline, &mut base_t, &mut base_shade)?;
        for i in 0..variants.len() {
            measure(&on[i], &mut on_t[i], &mut on_shade[i])?;
            measure(&off[i], &mut off_t[i], &mut off_shade[i])?;
            measure(&baseline, &mut base_t, &mut base_shade)?;
        }
    }
    let base_med = median(base_t.clone());
    // Noise: the median absolute deviation of the baseline's renders.
    let mad = median(base_t.iter().map(|t| (t - base_med).abs()).collect());
    let cases = variants
        .iter()
        .enumerate()
        .map(|(i, v)| EffectCase {
            effect: v.name.to_string(),
            spec: v.on.to_string(),
            off_spec: v.off.to_string(),
            on_ms: median(on_t[i].clone()),
            on_shade_ms: (!on_shade[i].is_empty()).then(|| median(on_shade[i].clone())),
            off_ms: median(off_t[i].clone()),
            off_shade_ms: (!off_shade[i].is_empty()).then(|| median(off_shade[i].clone())),
            off_is_baseline_shader: off[i].effects.key() == baseline.effects.key(),
        })
        .collect();
    let baseline = EffectBaseline {
        ms: base_med,
        mad_ms: mad,
        shade_ms: (!base_shade.is_empty()).then(|| median(base_shade)),
    };
    Ok((baseline, cases))
}

pub fn effects_markdown(b: &EffectBaseline, cases: &[EffectCase], adapter: &str) -> String {
    let f = |v: Option<f64>| v.map(|v| format!("{v:.1}")).unwrap_or_else(|| "–".into());
    let mut s = format!(
        "Adapter: {adapter}. Baseline (classic transparency, Phong): {:.1} ms per render (median absolute \
         deviation {:.1} ms), shade passes {} ms on the GPU.\n\n\
         | effect | on: ms | on − baseline | on: shade ms (GPU) | off, written as | off: ms | off − baseline | off: shade ms (GPU) | off compiles to the baseline shader |\n\
         |---|---:|---:|---:|---|---:|---:|---:|---|\n",
        b.ms,
        b.mad_ms,
        f(b.shade_ms)
    );
    for c in cases {
        s += &format!(
            "| {} | {:.1} | {:+.1} | {} | `{}` | {:.1} | {:+.1} | {} | {} |\n",
            c.effect,
            c.on_ms,
            c.on_ms - b.ms,
            f(c.on_shade_ms),
            c.off_spec,
            c.off_ms,
            c.off_ms - b.ms,
            f(c.off_shade_ms),
            if c.off_is_baseline_shader { "yes" } else { "NO" }
        );
    }
    s
}
