//! What a layer budget costs in accuracy and saves in time, for one scene: every
//! budget from 1 up to the scene's depth complexity rendered and compared with the
//! complete render (mean and largest error, PSNR, pixels off by more than 1/255), with
//! the time of each render (GPU timestamp queries where the adapter has them, wall time
//! otherwise; each figure says which). The dashboard's layer-budget preview and `diaphane
//! bench accuracy` both measure through [`measure_spec`].

use std::time::Instant;

use serde::Serialize;

use crate::engine::Engine;
use crate::error::{RenderError, Result};
use crate::gpu::Capture;
use crate::layers::LayerStats;
use crate::scene::{ModelRoot, Scene};
use crate::spec::{MAX_LAYERS, SceneSpec};

/// The median of timings (NaN for none: every caller measures at least once).
pub fn median(mut v: Vec<f64>) -> f64 {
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
        return Err(RenderError::Compare(format!(
            "RGBA8 images of {} and {} bytes",
            a.len(),
            b.len()
        )));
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
    pub strategy: String,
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
    pub strategy: String,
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
fn render_once(engine: &Engine, scene: &Scene) -> Result<(Vec<u8>, LayerStats, Option<f64>, String)> {
    let img = engine.render(scene, Capture::default())?;
    Ok((img.composite_rgba8, img.stats, img.gpu_ms, img.renderer.strategy))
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
            strategy: strategy.clone(),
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn median_of_odd_even_and_empty() {
        assert_eq!(median(vec![3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(vec![4.0, 1.0, 2.0, 3.0]), 2.5);
        assert!(median(vec![]).is_nan());
    }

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
