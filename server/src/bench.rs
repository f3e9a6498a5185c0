//! `diaphane bench render`: milliseconds per stimulus by model, size and stage.
//!
//! A benchmark, not a test: it asserts nothing about time. Each case is rendered once
//! to warm up (shader compilation, geometry upload), then `repeat` times; the table
//! shows medians. GPU stage times come from timestamp queries where the adapter has
//! them; wall times are always shown and labelled as such.

use std::path::Path;
use std::sync::Arc;
use std::time::Instant;

use anyhow::Result;
use diaphane_renderer::export::png_bytes;
use diaphane_renderer::geometry::Model;
use diaphane_renderer::{Capture, GpuRenderer, ModelRoot, Reference, Scene, SceneSpec};
use serde::Serialize;

#[derive(Clone, Debug, Serialize)]
pub struct RenderCase {
    pub model: String,
    pub triangles: usize,
    pub size: u32,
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
    pub png_encode_ms: f64,
    pub png_bytes: usize,
    /// First render of the model: geometry upload and pipeline compilation included.
    pub cold_ms: f64,
    /// CPU reference (exact ray casting, BVH build included) wall time, median of 3.
    pub reference_ms: Option<f64>,
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n == 0 {
        return f64::NAN;
    }
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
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

pub fn bench_render(
    gpu: &GpuRenderer,
    models: &ModelRoot,
    model_files: &[String],
    sizes: &[u32],
    repeat: usize,
    with_reference: bool,
) -> Result<Vec<RenderCase>> {
    let mut cases = Vec::new();
    for file in model_files {
        let model: Arc<Model> = models.load(file)?;
        for &size in sizes {
            let scene = Scene::with_model(bench_spec(file, size, 64)?, model.clone())?;
            let cold = Instant::now();
            gpu.render(&scene, Capture::default())?;
            let cold_ms = cold.elapsed().as_secs_f64() * 1e3;
            let mut totals = Vec::new();
            let mut layers = Vec::new();
            let mut finish = Vec::new();
            let mut readback = Vec::new();
            let (mut peel, mut resolve, mut shade, mut fin) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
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
                }
                let start = Instant::now();
                let png = png_bytes(&img.composite_rgba8, size, size)?;
                encode.push(start.elapsed().as_secs_f64() * 1e3);
                last = Some((img.stats, png.len()));
            }
            let (stats, png_len) = last.expect("at least one repeat");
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
            let reference_ms = if with_reference {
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
                png_encode_ms: median(encode),
                png_bytes: png_len,
                cold_ms,
                reference_ms,
            };
            eprintln!(
                "{} {}²: {:.1} ms ({} layers)",
                case.model, case.size, case.total_ms, case.layers
            );
            cases.push(case);
        }
    }
    Ok(cases)
}

/// A markdown table of the cases.
pub fn markdown(cases: &[RenderCase], adapter: &str, timestamps: bool) -> String {
    let f = |v: Option<f64>| v.map(|v| format!("{v:.1}")).unwrap_or_else(|| "–".into());
    let mut s = format!(
        "Adapter: {adapter}. GPU stage times: {}.\n\n\
         | model | triangles | size | layers | total ms (wall) | peel ms (GPU) | resolve ms (GPU) | shade + composite ms (GPU) | finish ms (wall) | readback ms (wall) | PNG encode ms | PNG KiB | layer capture ms | cold ms | CPU reference ms |\n\
         |---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n",
        if timestamps {
            "timestamp queries"
        } else {
            "not available on this adapter (wall time only)"
        }
    );
    for c in cases {
        s += &format!(
            "| {} | {} | {}² | {}{} | {:.1} | {} | {} | {} | {:.1} | {:.1} | {:.1} | {:.0} | {:.1} | {:.0} | {} |\n",
            Path::new(&c.model)
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_default(),
            c.triangles,
            c.size,
            c.layers,
            if c.complete { "" } else { "+" },
            c.total_ms,
            f(c.gpu_peel_ms),
            f(c.gpu_resolve_ms),
            f(c.gpu_shade_composite_ms),
            c.finish_ms,
            c.readback_ms,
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

    #[test]
    fn median_of_odd_even_and_empty() {
        assert_eq!(median(vec![3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(vec![4.0, 1.0, 2.0, 3.0]), 2.5);
        assert!(median(vec![]).is_nan());
    }
}
