//! The one entry point for rendering a scene: the GPU or the exact CPU reference, the
//! same question and the same kind of answer. Whoever renders — the CLI, the study
//! server's worker, the benchmarks, the package writer — goes through [`Engine`], which
//! owns what used to be written at each of them: the choice of renderer, the layer
//! strategy for `layers.strategy: "auto"` (and its fallback), and the [`RendererInfo`]
//! a manifest records.

use std::collections::HashMap;
use std::path::Path;
use std::sync::Mutex;
use std::time::Instant;

use crate::error::{RenderError, Result};
use crate::export::{self, Manifest, RendererInfo};
use crate::gpu::{AdapterChoice, Capture, GpuRenderer};
use crate::layers::{LayerStack, LayerStats};
use crate::reference::Reference;
use crate::scene::{ModelRoot, Scene};
use crate::spec::{LayerStrategy, SceneSpec};

/// Which engine to start: the description a server keeps, so that it can start the
/// engine again (after a lost device or a panic) in its own thread.
#[derive(Clone, Debug)]
pub enum EngineChoice {
    /// The GPU adapter chosen by `AdapterChoice` (lavapipe where there is no GPU).
    Gpu(AdapterChoice),
    /// The exact CPU ray caster.
    Reference,
}

impl EngineChoice {
    /// Starts the engine. A GPU engine started here learns, per kind of scene, which
    /// exact layer strategy is cheaper on its adapter ([`Engine::learning`]).
    pub fn start(&self) -> Result<Engine> {
        match self {
            EngineChoice::Gpu(choice) => Ok(Engine::learning(GpuRenderer::new(choice)?)),
            EngineChoice::Reference => Ok(Engine::Reference),
        }
    }
}

/// A renderer, ready. (The GPU's state is boxed: an engine is moved into the threads
/// that own it, and the reference needs none.)
pub enum Engine {
    Gpu(Box<GpuEngine>),
    Reference,
}

pub struct GpuEngine {
    renderer: GpuRenderer,
    /// Present when `auto` scenes get the strategy measured cheaper for their kind.
    chooser: Option<Mutex<StrategyChooser>>,
}

/// One render, from either engine.
pub struct Rendered {
    /// Straight-alpha RGBA8, rows top to bottom.
    pub composite_rgba8: Vec<u8>,
    /// The unquantised composite (when captured; always from the reference).
    pub composite: Option<Vec<[f32; 4]>>,
    /// Every layer (when `Capture::layers`; always from the reference).
    pub stack: Option<LayerStack>,
    pub stats: LayerStats,
    pub renderer: RendererInfo,
    /// Stage name → milliseconds, as the engine measured them.
    pub timings: Vec<(String, f64)>,
    /// GPU execution time of every stage, where the adapter has timestamp queries.
    pub gpu_ms: Option<f64>,
    /// Wall time of the whole render.
    pub render_ms: f64,
}

impl Engine {
    /// The GPU, rendering `auto` scenes as the renderer decides (fragment lists where
    /// the scene fits them, else depth peeling, with the reason).
    pub fn gpu(renderer: GpuRenderer) -> Engine {
        Engine::Gpu(Box::new(GpuEngine {
            renderer,
            chooser: None,
        }))
    }

    /// The GPU, learning per kind of scene which exact strategy is cheaper
    /// ([`StrategyChooser`]): for a server that renders many scenes of a few kinds.
    pub fn learning(renderer: GpuRenderer) -> Engine {
        Engine::Gpu(Box::new(GpuEngine {
            renderer,
            chooser: Some(Mutex::new(StrategyChooser::default())),
        }))
    }

    pub fn gpu_renderer(&self) -> Option<&GpuRenderer> {
        match self {
            Engine::Gpu(g) => Some(&g.renderer),
            Engine::Reference => None,
        }
    }

    /// What renders: the adapter's name, or the CPU reference.
    pub fn describe(&self) -> String {
        match self {
            Engine::Gpu(g) => g.renderer.adapter().name.clone(),
            Engine::Reference => "CPU reference (ray casting)".into(),
        }
    }

    /// Renders `scene`. A GPU engine that learns strategies picks one for `auto` scenes
    /// after the scene's content hash was taken (the strategy changes the cost, never the
    /// image) and falls back to depth peeling, with the reason, when fragment lists do
    /// not fit.
    pub fn render(&self, scene: &Scene, capture: Capture) -> Result<Rendered> {
        let start = Instant::now();
        match self {
            Engine::Gpu(g) => g.render(scene, capture, start),
            Engine::Reference => {
                let reference = Reference::new(scene);
                let build_ms = start.elapsed().as_secs_f64() * 1e3;
                let img = reference.render()?;
                Ok(Rendered {
                    composite_rgba8: img.composite_rgba8,
                    composite: Some(img.composite),
                    stack: Some(img.stack),
                    stats: img.stats,
                    renderer: RendererInfo {
                        strategy: "cpu-reference".into(),
                        strategy_note: None,
                        path: None,
                        path_reason: None,
                        adapter: None,
                    },
                    timings: vec![("bvh_build".into(), build_ms), ("ray_cast".into(), img.cast_ms)],
                    gpu_ms: None,
                    render_ms: start.elapsed().as_secs_f64() * 1e3,
                })
            }
        }
    }

    /// Renders `scene` with every layer and writes the 2.5D stack into `out`; without
    /// `timings` the manifest leaves them out, so that the same scene on the same
    /// adapter writes the same bytes (study packages).
    pub fn render_to_dir(&self, scene: &Scene, out: &Path, timings: bool) -> Result<Manifest> {
        let img = self.render(
            scene,
            Capture {
                layers: true,
                composite_f32: false,
            },
        )?;
        let stack = img
            .stack
            .as_ref()
            .ok_or_else(|| RenderError::Gpu("the layers were asked for and not captured".into()))?;
        let manifest = export::write(
            out,
            scene,
            &export::Output {
                composite_rgba8: &img.composite_rgba8,
                stack,
                stats: img.stats,
                renderer: img.renderer.clone(),
                timings: timings.then(|| img.timings.clone()),
            },
        )?;
        tracing::debug!("rendered {} in {:.1} ms", out.display(), img.render_ms);
        Ok(manifest)
    }
}

impl GpuEngine {
    fn render(&self, scene: &Scene, capture: Capture, start: Instant) -> Result<Rendered> {
        let g = &self.renderer;
        let chosen = match &self.chooser {
            Some(c) if scene.spec.layers.strategy == LayerStrategy::Auto && g.has_fragment_lists() => {
                Some(c.lock().unwrap_or_else(|e| e.into_inner()).choose(scene))
            }
            _ => None,
        };
        let img = match &chosen {
            None => g.render(scene, capture)?,
            Some((strategy, _)) => {
                let mut scene = scene.clone();
                scene.spec.layers.strategy = *strategy;
                match g.render(&scene, capture) {
                    // Lists beyond their bounds: peel, as `auto` would have.
                    Err(RenderError::Limit(why)) if *strategy == LayerStrategy::FragmentList => {
                        scene.spec.layers.strategy = LayerStrategy::DepthPeeling;
                        let mut img = g.render(&scene, capture)?;
                        img.strategy_note = Some(why);
                        img
                    }
                    other => other?,
                }
            }
        };
        let render_ms = start.elapsed().as_secs_f64() * 1e3;
        let mut renderer = RendererInfo::gpu(&img, g.adapter());
        if let (Some((asked, why)), Some(chooser)) = (chosen, &self.chooser) {
            chooser
                .lock()
                .unwrap_or_else(|e| e.into_inner())
                .record(scene, asked, img.strategy, render_ms);
            renderer.strategy_note = Some(img.strategy_note.clone().unwrap_or(why));
        }
        let t = &img.timings;
        let mut timings = vec![
            ("upload".to_string(), t.upload_ms),
            ("layers".to_string(), t.layers_ms),
            ("finish".to_string(), t.finish_ms),
            ("readback".to_string(), t.readback_ms),
            ("layer_readback".to_string(), t.capture_ms),
        ];
        if let Some(s) = &t.gpu {
            timings.push(("gpu_peel".into(), s.peel_ms));
            timings.push(("gpu_resolve".into(), s.resolve_ms));
            timings.push(("gpu_shade_composite".into(), s.shade_ms));
            timings.push(("gpu_finish".into(), s.finish_ms));
            if img.lists.is_some() {
                timings.push(("gpu_collect".into(), s.collect_ms));
                timings.push(("gpu_sort".into(), s.sort_ms));
            }
            if img.path == crate::gpu::RenderPath::OnePass {
                timings.push(("gpu_one_pass_composite".into(), s.one_pass_ms));
            }
        }
        // Every stage: fragment lists' collect and sort, and the one-pass composite, included.
        let gpu_ms = t.gpu.as_ref().map(|s| s.total_ms());
        Ok(Rendered {
            composite_rgba8: img.composite_rgba8,
            composite: img.composite,
            stack: img.stack,
            stats: img.stats,
            renderer,
            timings,
            gpu_ms,
            render_ms,
        })
    }
}

/// Reads and resolves a scene spec file.
pub fn load_scene(spec_path: &Path, models: &ModelRoot) -> Result<Scene> {
    let text = std::fs::read_to_string(spec_path).map_err(|e| RenderError::io(spec_path, e))?;
    let spec = SceneSpec::from_json(&text).map_err(|e| e.in_file(spec_path))?;
    Scene::resolve(spec, models).map_err(|e| e.in_file(spec_path))
}

/// Picks, for `layers.strategy: "auto"`, the layer strategy measured cheapest on this
/// engine's adapter for scenes like this one (same model, size and layer budget: what
/// the cost depends on). Both strategies are exact (the renderer's tests hold them to
/// each other bit for bit), so trying each once per kind of scene costs time only; a
/// study's stimuli share models and sizes, so the choice is learnt within its first few
/// renders.
#[derive(Default)]
pub struct StrategyChooser {
    /// Last wall time (ms) of each strategy, [fragment lists, depth peeling], by
    /// (model hash, width, height, budget); fragment lists that did not fit count as ∞.
    costs: HashMap<(String, u32, u32, u32), [Option<f64>; 2]>,
}

impl StrategyChooser {
    /// Kinds of scene remembered; beyond it the memory starts afresh.
    const KEPT: usize = 4096;

    fn key(scene: &Scene) -> (String, u32, u32, u32) {
        (
            scene.model.content_hash.clone(),
            scene.width(),
            scene.height(),
            scene.layer_budget(),
        )
    }

    /// The strategy to render `scene` with, and why.
    pub fn choose(&self, scene: &Scene) -> (LayerStrategy, String) {
        match self.costs.get(&Self::key(scene)).copied().unwrap_or_default() {
            [None, _] => (
                LayerStrategy::FragmentList,
                "first render of its kind: fragment lists".into(),
            ),
            [Some(l), None] if l.is_finite() => (
                LayerStrategy::DepthPeeling,
                format!("measuring depth peeling against fragment lists ({l:.1} ms)"),
            ),
            [Some(_), None] => (
                LayerStrategy::DepthPeeling,
                "fragment lists do not fit this scene".into(),
            ),
            [Some(l), Some(p)] if l <= p => (
                LayerStrategy::FragmentList,
                format!("measured cheaper: fragment lists {l:.1} ms, depth peeling {p:.1} ms"),
            ),
            [Some(l), Some(p)] => (
                LayerStrategy::DepthPeeling,
                format!("measured cheaper: depth peeling {p:.1} ms, fragment lists {l:.1} ms"),
            ),
        }
    }

    /// Records what a render of `scene` with `used` cost (`asked` is what was chosen:
    /// lists that fell back to peeling did not fit).
    pub fn record(&mut self, scene: &Scene, asked: LayerStrategy, used: LayerStrategy, ms: f64) {
        if self.costs.len() >= Self::KEPT {
            self.costs.clear();
        }
        let entry = self.costs.entry(Self::key(scene)).or_default();
        if asked == LayerStrategy::FragmentList && used != asked {
            entry[0] = Some(f64::INFINITY);
        }
        match used {
            LayerStrategy::FragmentList => entry[0] = Some(ms),
            LayerStrategy::DepthPeeling => entry[1] = Some(ms),
            LayerStrategy::Auto => {}
        }
    }
}
