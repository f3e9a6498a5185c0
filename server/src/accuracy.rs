//! `diaphane bench accuracy`: what a layer budget costs in accuracy and saves in time.
//!
//! For each scene (and method), the exact image is the GPU render with a budget that
//! covers the scene's depth complexity (complete: no sample left behind; the renderer
//! tests hold it to the CPU reference). Then every budget from 1 up to that depth
//! complexity is rendered and compared with it: mean absolute error, largest error, PSNR
//! and the share of pixels off by more than 1/255 in any channel, with the time of a
//! render (GPU timestamp queries where the adapter has them, wall time otherwise; each
//! figure says which). A benchmark: it reports, it asserts nothing about time.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result, bail};
use diaphane_renderer::layers::LayerStats;
use diaphane_renderer::spec::{LayerStrategy, MAX_LAYERS, Method};
use diaphane_renderer::{Capture, ModelRoot, Reference, Scene, SceneSpec};

use crate::render::Engine;
use serde::Serialize;

use crate::bench::median;

/// How two RGBA8 images differ, in units of the full range (1 = 255).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct ImageError {
    /// Mean over pixels and channels of |a − b|.
    pub mean_abs: f64,
    pub max_abs: f64,
    /// 10·log10(1 / MSE); none for identical images (infinite).
    pub psnr_db: Option<f64>,
    /// Percentage of pixels with some channel off by more than 1/255.
    pub pixels_off_pct: f64,
}

/// The difference of two images of the same size (RGBA8, any row order, the same for both).
pub fn image_error(a: &[u8], b: &[u8]) -> Result<ImageError> {
    if a.len() != b.len() || !a.len().is_multiple_of(4) || a.is_empty() {
        bail!("images of {} and {} bytes cannot be compared", a.len(), b.len());
    }
    let (mut sum, mut sq, mut max, mut off) = (0u64, 0u64, 0u8, 0u64);
    for (pa, pb) in a.chunks_exact(4).zip(b.chunks_exact(4)) {
        let mut pixel_off = false;
        for c in 0..4 {
            let d = pa[c].abs_diff(pb[c]);
            sum += u64::from(d);
            sq += u64::from(d) * u64::from(d);
            max = max.max(d);
            pixel_off |= d > 1;
        }
        off += u64::from(pixel_off);
    }
    let n = a.len() as f64;
    let mse = sq as f64 / n / (255.0 * 255.0);
    Ok(ImageError {
        mean_abs: sum as f64 / n / 255.0,
        max_abs: f64::from(max) / 255.0,
        psnr_db: (mse > 0.0).then(|| 10.0 * (1.0 / mse).log10()),
        pixels_off_pct: 100.0 * off as f64 / (a.len() / 4) as f64,
    })
}

/// One budget of one scene in one method.
#[derive(Clone, Debug, Serialize)]
pub struct AccuracyCase {
    pub scene: String,
    pub method: String,
    pub size: u32,
    pub budget: u32,
    pub layers: u32,
    pub complete: bool,
    /// Median time of a render at this budget.
    pub time_ms: f64,
    /// `gpu-timestamps` (sum of the GPU stages) or `wall` (the whole render, host side).
    pub timing: &'static str,
    /// `gpu-depth-peeling`, `gpu-fragment-list` or `cpu-reference`.
    pub strategy: &'static str,
    #[serde(flatten)]
    pub error: ImageError,
}

/// Per scene and method: its depth complexity, the exact render's time, and the smallest
/// budget whose mean error is below 1/255 with its share of the exact time.
#[derive(Clone, Debug, Serialize)]
pub struct AccuracySummary {
    pub scene: String,
    pub method: String,
    pub depth_complexity: u32,
    pub exact_ms: f64,
    pub timing: &'static str,
    pub strategy: &'static str,
    pub smallest_budget: u32,
    pub smallest_budget_ms: f64,
    /// smallest_budget_ms / exact_ms.
    pub relative_cost: f64,
}

/// The budgets measured for a depth complexity: every one up to 12, then about 1.4×
/// apart, and the depth complexity itself.
pub fn budgets(depth: u32) -> Vec<u32> {
    let mut b: Vec<u32> = (1..=depth.min(12)).collect();
    let mut x = 12.0f64;
    while (x as u32) < depth {
        x = (x * 1.4).ceil();
        b.push((x as u32).min(depth));
    }
    b.dedup();
    b
}

/// One render: the image, its layer stats, the GPU time if the adapter measured it, and
/// the strategy that formed the layers.
fn render_once(engine: &Engine, scene: &Scene) -> Result<(Vec<u8>, LayerStats, Option<f64>, &'static str)> {
    Ok(match engine {
        Engine::Gpu(gpu) => {
            let img = gpu.render(scene, Capture::default())?;
            // Every stage: fragment lists' collect and sort included.
            let gpu_ms = img
                .timings
                .gpu
                .as_ref()
                .map(|g| g.peel_ms + g.resolve_ms + g.shade_ms + g.finish_ms + g.collect_ms + g.sort_ms);
            let strategy = diaphane_renderer::export::strategy_name(img.strategy);
            (img.composite_rgba8, img.stats, gpu_ms, strategy)
        }
        Engine::Reference => {
            let img = Reference::new(scene).render()?;
            (img.composite_rgba8, img.stats, None, "cpu-reference")
        }
    })
}

/// Renders `scene` `repeat` times after a warm-up: (median ms, which clock, the image,
/// its stats).
fn timed(engine: &Engine, scene: &Scene, repeat: usize) -> Result<(f64, &'static str, Vec<u8>, LayerStats)> {
    let (image, stats, _, _) = render_once(engine, scene)?;
    let mut times = Vec::new();
    let mut timing = "wall";
    for _ in 0..repeat.max(1) {
        let start = Instant::now();
        let (_, _, gpu_ms, _) = render_once(engine, scene)?;
        let wall = start.elapsed().as_secs_f64() * 1e3;
        match gpu_ms {
            Some(ms) => {
                timing = "gpu-timestamps";
                times.push(ms);
            }
            None => times.push(wall),
        }
    }
    Ok((median(times), timing, image, stats))
}

/// Every budget of one scene spec against its complete render: the cases and the
/// summary, or `None` when the scene is deeper than the renderer's largest budget.
pub fn measure_spec(
    engine: &Engine,
    models: &ModelRoot,
    name: &str,
    method_name: &str,
    spec: &SceneSpec,
    repeat: usize,
) -> Result<Option<(Vec<AccuracyCase>, AccuracySummary)>> {
    let mut spec = spec.clone();
    // The depth complexity, from a render with the largest budget.
    spec.layers.max = Some(MAX_LAYERS);
    spec.layers.measure_depth_complexity = true;
    let (_, probe, _, strategy) = render_once(engine, &Scene::resolve(spec.clone(), models)?)?;
    if !probe.complete {
        return Ok(None);
    }
    let depth = probe.rendered.max(1);
    // Budgeted stimuli are rendered without measuring what they leave out.
    spec.layers.measure_depth_complexity = false;
    spec.layers.max = Some(depth);
    let (exact_ms, timing, exact, _) = timed(engine, &Scene::resolve(spec.clone(), models)?, repeat)?;
    let mut smallest = None;
    let mut cases = Vec::new();
    for budget in budgets(depth) {
        spec.layers.max = Some(budget);
        let (time_ms, timing, image, stats) = if budget == depth {
            (exact_ms, timing, exact.clone(), probe)
        } else {
            timed(engine, &Scene::resolve(spec.clone(), models)?, repeat)?
        };
        let error = image_error(&image, &exact)?;
        if smallest.is_none() && error.mean_abs < 1.0 / 255.0 {
            smallest = Some((budget, time_ms));
        }
        cases.push(AccuracyCase {
            scene: name.to_string(),
            method: method_name.to_string(),
            size: spec.size[0],
            budget,
            layers: stats.rendered,
            complete: budget == depth || stats.complete,
            time_ms,
            timing,
            strategy,
            error,
        });
    }
    let (budget, ms) = smallest.unwrap_or((depth, exact_ms));
    Ok(Some((
        cases,
        AccuracySummary {
            scene: name.to_string(),
            method: method_name.to_string(),
            depth_complexity: depth,
            exact_ms,
            timing,
            strategy,
            smallest_budget: budget,
            smallest_budget_ms: ms,
            relative_cost: if exact_ms > 0.0 { ms / exact_ms } else { 1.0 },
        },
    )))
}

/// The scene files: each path, or every `*.json` in a directory, sorted.
pub fn scene_files(paths: &[PathBuf]) -> Result<Vec<PathBuf>> {
    let mut out = Vec::new();
    for p in paths {
        if p.is_dir() {
            let mut v: Vec<PathBuf> = std::fs::read_dir(p)
                .with_context(|| format!("reading {}", p.display()))?
                .flatten()
                .map(|e| e.path())
                .filter(|f| f.extension().is_some_and(|e| e == "json"))
                .collect();
            v.sort();
            out.extend(v);
        } else {
            out.push(p.clone());
        }
    }
    if out.is_empty() {
        bail!("no scene files given");
    }
    Ok(out)
}

/// Every case and summary for the scenes in the methods (none: each scene's own).
pub fn bench_accuracy(
    engine: &Engine,
    models: &ModelRoot,
    files: &[PathBuf],
    methods: &[Method],
    strategies: &[LayerStrategy],
    size: Option<u32>,
    repeat: usize,
) -> Result<(Vec<AccuracyCase>, Vec<AccuracySummary>)> {
    let mut cases = Vec::new();
    let mut summaries = Vec::new();
    for file in files {
        let text = std::fs::read_to_string(file).with_context(|| format!("reading {}", file.display()))?;
        let base = SceneSpec::from_json(&text).with_context(|| format!("in {}", file.display()))?;
        let name = file
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default();
        let variants: Vec<Option<Method>> = if methods.is_empty() {
            vec![base.method]
        } else {
            methods.iter().map(|m| Some(*m)).collect()
        };
        let strategies = if strategies.is_empty() {
            &[base.layers.strategy][..]
        } else {
            strategies
        };
        for (method, &strategy) in variants.iter().flat_map(|m| strategies.iter().map(move |s| (*m, s))) {
            let mut spec = base.clone();
            spec.method = method;
            spec.layers.strategy = strategy;
            if let Some(s) = size {
                spec.size = [s, s];
            }
            // A spec without a method is classic transparency (the default).
            let method_name = method.map(|m| m.name()).unwrap_or("classic").to_string();
            match measure_spec(engine, models, &name, &method_name, &spec, repeat)? {
                Some((c, summary)) => {
                    for case in &c {
                        eprintln!(
                            "{name} {method_name} {} budget {}/{}: {:.2} ms ({}), mean error {:.3}/255",
                            case.strategy,
                            case.budget,
                            summary.depth_complexity,
                            case.time_ms,
                            case.timing,
                            case.error.mean_abs * 255.0
                        );
                    }
                    cases.extend(c);
                    summaries.push(summary);
                }
                None => eprintln!("{name} ({method_name}): more than {MAX_LAYERS} layers deep; skipped"),
            }
        }
    }
    Ok((cases, summaries))
}

/// `accuracy.csv`: one row per case.
pub fn csv(cases: &[AccuracyCase]) -> String {
    let mut out = String::from(
        "scene,method,strategy,size,budget,layers,complete,time_ms,timing,mean_abs_error,max_abs_error,psnr_db,pixels_off_pct\r\n",
    );
    for c in cases {
        let _ = write!(
            out,
            "{},{},{},{},{},{},{},{},{},{},{},{},{}\r\n",
            crate::export::field(&c.scene),
            crate::export::field(&c.method),
            c.strategy,
            c.size,
            c.budget,
            c.layers,
            u8::from(c.complete),
            c.time_ms,
            c.timing,
            c.error.mean_abs,
            c.error.max_abs,
            c.error.psnr_db.map(|p| p.to_string()).unwrap_or_default(),
            c.error.pixels_off_pct
        );
    }
    out
}

/// The markdown table of the summaries.
pub fn markdown(summaries: &[AccuracySummary], adapter: &str) -> String {
    let mut out = format!(
        "Adapter: {adapter}. Errors against the complete render; \"budget for < 1/255\" is the smallest budget whose mean absolute error is below 1/255.\n\n\
         | scene | method | strategy | depth complexity | exact (ms) | budget for < 1/255 | its time (ms) | of exact | timing |\n|---|---|---|---:|---:|---:|---:|---:|---|\n"
    );
    for s in summaries {
        let _ = writeln!(
            out,
            "| {} | {} | {} | {} | {:.2} | {} | {:.2} | {:.0} % | {} |",
            s.scene,
            s.method,
            s.strategy.trim_start_matches("gpu-"),
            s.depth_complexity,
            s.exact_ms,
            s.smallest_budget,
            s.smallest_budget_ms,
            100.0 * s.relative_cost,
            s.timing
        );
    }
    out
}

/// The error-against-time chart of one method: a curve per scene (and per strategy,
/// where more than one was measured).
pub fn chart(cases: &[AccuracyCase], method: &str) -> String {
    let mut series: Vec<(String, Vec<(f64, f64)>)> = Vec::new();
    let several = cases.iter().any(|c| c.strategy != cases[0].strategy);
    for c in cases.iter().filter(|c| c.method == method) {
        // In units of 1/255, floored for the log axis (the exact point is 0).
        let y = (c.error.mean_abs * 255.0).max(0.01);
        let name = if several {
            format!("{} ({})", c.scene, c.strategy.trim_start_matches("gpu-"))
        } else {
            c.scene.clone()
        };
        match series.iter_mut().find(|(s, _)| *s == name) {
            Some((_, pts)) => pts.push((c.time_ms, y)),
            None => series.push((name, vec![(c.time_ms, y)])),
        }
    }
    crate::plot::line_chart(
        &format!("Layer budgets: error against time ({method})"),
        "time per stimulus (ms)",
        "mean absolute error (1/255, log; 0.01 = exact)",
        &series,
        Some(1.0),
    )
}

/// Writes `accuracy.csv`, `accuracy.md` and `accuracy-<method>.svg` into `out`.
pub fn write(out: &Path, cases: &[AccuracyCase], summaries: &[AccuracySummary], adapter: &str) -> Result<()> {
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    std::fs::write(out.join("accuracy.csv"), csv(cases))?;
    std::fs::write(out.join("accuracy.md"), markdown(summaries, adapter))?;
    let mut methods: Vec<&str> = cases.iter().map(|c| c.method.as_str()).collect();
    methods.sort();
    methods.dedup();
    for m in methods {
        let file = m.replace(|c: char| !c.is_ascii_alphanumeric() && c != '-', "_");
        std::fs::write(out.join(format!("accuracy-{file}.svg")), chart(cases, m))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn image_errors_at_their_edges() {
        let a = vec![10u8; 4 * 100];
        let same = image_error(&a, &a).unwrap();
        assert_eq!(
            (same.mean_abs, same.max_abs, same.psnr_db, same.pixels_off_pct),
            (0.0, 0.0, None, 0.0)
        );
        // One channel of one pixel off by 2 (more than 1/255), one by 1 (not counted).
        let mut b = a.clone();
        b[0] = 12;
        b[4] = 11;
        let e = image_error(&a, &b).unwrap();
        assert!((e.max_abs - 2.0 / 255.0).abs() < 1e-15);
        assert!((e.mean_abs - 3.0 / 400.0 / 255.0).abs() < 1e-15);
        assert!((e.pixels_off_pct - 1.0).abs() < 1e-12);
        let black = vec![0u8; 8];
        let white = vec![255u8; 8];
        let full = image_error(&black, &white).unwrap();
        assert_eq!(
            (full.mean_abs, full.psnr_db, full.pixels_off_pct),
            (1.0, Some(0.0), 100.0)
        );
        assert!(image_error(&black, &a).is_err());
        assert!(image_error(&[], &[]).is_err());
    }

    #[test]
    fn budgets_cover_one_to_the_depth() {
        assert_eq!(budgets(1), vec![1]);
        assert_eq!(budgets(5), vec![1, 2, 3, 4, 5]);
        let b = budgets(100);
        assert_eq!((b[0], *b.last().unwrap()), (1, 100));
        assert!(b.windows(2).all(|w| w[0] < w[1]) && b.len() < 25, "{b:?}");
    }
}
