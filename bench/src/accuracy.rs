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

use anyhow::{Context, Result, bail};
use diaphane_renderer::accuracy::{AccuracyCase, AccuracySummary, measure_spec};
use diaphane_renderer::spec::{LayerStrategy, MAX_LAYERS, Method};
use diaphane_renderer::{Engine, ModelRoot, SceneSpec};
use diaphane_server::export::field;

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
            field(&c.scene),
            field(&c.method),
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
        std::fs::write(
            out.join(format!("accuracy-{file}.svg")),
            diaphane_study::plot::budget_chart(cases, m),
        )?;
    }
    Ok(())
}
