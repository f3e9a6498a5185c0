//! Rendering a scene file to a directory: the shared step of `diaphane render`,
//! `diaphane gallery` and (later) the study server's stimulus cache.

use std::path::Path;
use std::time::Instant;

use anyhow::{Context, Result};
use diaphane_renderer::export::{self, Manifest, Rendered, RendererInfo};
use diaphane_renderer::{Capture, GpuRenderer, ModelRoot, Reference, Scene, SceneSpec};

/// Which renderer to use.
pub enum Engine<'a> {
    Gpu(&'a GpuRenderer),
    Reference,
}

/// Reads and resolves a scene spec file.
pub fn load_scene(spec_path: &Path, models: &ModelRoot) -> Result<Scene> {
    let text = std::fs::read_to_string(spec_path).with_context(|| format!("reading {}", spec_path.display()))?;
    let spec = SceneSpec::from_json(&text).with_context(|| format!("in {}", spec_path.display()))?;
    Scene::resolve(spec, models).with_context(|| format!("in {}", spec_path.display()))
}

/// Renders `scene` with `engine` and writes the 2.5D stack into `out`.
pub fn render_to_dir(scene: &Scene, engine: &Engine<'_>, out: &Path) -> Result<Manifest> {
    render_to_dir_with(scene, engine, out, true)
}

/// As [`render_to_dir`]; without `timings` the manifest leaves them out, so that the
/// same scene on the same adapter writes the same bytes (study packages).
pub fn render_to_dir_with(scene: &Scene, engine: &Engine<'_>, out: &Path, timings: bool) -> Result<Manifest> {
    let keep = timings;
    let total = Instant::now();
    let manifest = match engine {
        Engine::Gpu(gpu) => {
            let img = gpu.render(
                scene,
                Capture {
                    layers: true,
                    composite_f32: false,
                },
            )?;
            let t = &img.timings;
            let mut timings = vec![
                ("upload".to_string(), t.upload_ms),
                ("layers".to_string(), t.layers_ms),
                ("finish".to_string(), t.finish_ms),
                ("readback".to_string(), t.readback_ms),
                ("layer_readback".to_string(), t.capture_ms),
            ];
            if let Some(g) = &t.gpu {
                timings.push(("gpu_peel".into(), g.peel_ms));
                timings.push(("gpu_resolve".into(), g.resolve_ms));
                timings.push(("gpu_shade_composite".into(), g.shade_ms));
                timings.push(("gpu_finish".into(), g.finish_ms));
                if img.lists.is_some() {
                    timings.push(("gpu_collect".into(), g.collect_ms));
                    timings.push(("gpu_sort".into(), g.sort_ms));
                }
            }
            let stack = img.stack.as_ref().expect("layers were captured");
            export::write(
                out,
                scene,
                &Rendered {
                    composite_rgba8: &img.composite_rgba8,
                    stack,
                    stats: img.stats,
                    renderer: RendererInfo::gpu(&img, gpu.adapter()),
                    timings: keep.then_some(timings),
                },
            )?
        }
        Engine::Reference => {
            let start = Instant::now();
            let reference = Reference::new(scene);
            let build_ms = start.elapsed().as_secs_f64() * 1e3;
            let img = reference.render()?;
            export::write(
                out,
                scene,
                &Rendered {
                    composite_rgba8: &img.composite_rgba8,
                    stack: &img.stack,
                    stats: img.stats,
                    renderer: RendererInfo {
                        strategy: "cpu-reference".into(),
                        strategy_note: None,
                        adapter: None,
                    },
                    timings: keep.then(|| vec![("bvh_build".into(), build_ms), ("ray_cast".into(), img.cast_ms)]),
                },
            )?
        }
    };
    tracing::debug!(
        "rendered {} in {:.1} ms",
        out.display(),
        total.elapsed().as_secs_f64() * 1e3
    );
    Ok(manifest)
}
