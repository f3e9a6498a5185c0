//! The one entry point for rendering a scene: the GPU or the exact CPU reference, the
//! same question and the same kind of answer. Whoever renders — the CLI, the study
//! server's worker, the benchmarks, the package writer — goes through [`Engine`], which
//! owns what used to be written at each of them: the choice of renderer, the layer
//! strategy for `layers.strategy: "auto"` (and its fallback), and the [`RendererInfo`]
//! a manifest records.

use std::collections::{HashMap, HashSet};
use std::path::Path;
use std::sync::{Arc, Mutex, PoisonError};
use std::time::Instant;

use serde::{Deserialize, Serialize};

use crate::error::{RenderError, Result};
use crate::export::{self, Manifest, RendererInfo};
use crate::gpu::{AdapterChoice, Capture, GpuRenderer, RenderPath};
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
    /// Starts the engine. A GPU engine started here renders `auto` scenes with the
    /// strategy measured cheaper for their kind where one was measured
    /// ([`Engine::learning`]).
    pub fn start(&self) -> Result<Engine> {
        self.start_with(SharedChooser::default())
    }

    /// Starts the engine with a chooser its owner keeps (and fills from the store)
    /// across restarts of the engine.
    pub fn start_with(&self, chooser: SharedChooser) -> Result<Engine> {
        match self {
            EngineChoice::Gpu(choice) => Ok(Engine::learning(GpuRenderer::new(choice)?, chooser)),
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
    chooser: Option<SharedChooser>,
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

    /// The GPU, rendering `auto` scenes with the strategies `chooser` holds
    /// ([`StrategyChooser`]): for a server that renders many scenes of a few kinds.
    pub fn learning(renderer: GpuRenderer, chooser: SharedChooser) -> Engine {
        Engine::Gpu(Box::new(GpuEngine {
            renderer,
            chooser: Some(chooser),
        }))
    }

    /// Measures both exact strategies on `scene` as a stimulus renders it and keeps the
    /// cheaper in this engine's chooser; `None` where there is nothing to choose (the
    /// reference, an adapter without fragment lists, a strategy the spec fixes, a
    /// one-pass scene, or a kind already measured). Never run for a participant's
    /// request: `study prerender` runs it, before the stimuli are rendered.
    pub fn measure_strategies(&self, scene: &Scene) -> Result<Option<StrategyChoice>> {
        let Engine::Gpu(g) = self else { return Ok(None) };
        let Some(chooser) = &g.chooser else { return Ok(None) };
        let r = &g.renderer;
        if scene.spec.layers.strategy != LayerStrategy::Auto
            || !r.has_fragment_lists()
            || GpuRenderer::lists_path(scene, Capture::default()).0 == RenderPath::OnePass
        {
            return Ok(None);
        }
        let key = StrategyKey::of(scene, &r.adapter().name);
        if chooser
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .known
            .contains_key(&key)
        {
            return Ok(None);
        }
        // Each strategy twice, the second timed: the first compiles and uploads.
        let timed = |strategy| -> Result<Option<f64>> {
            let mut s = scene.clone();
            s.spec.layers.strategy = strategy;
            let mut ms = None;
            for _ in 0..2 {
                let start = Instant::now();
                match r.render(&s, Capture::default()) {
                    Ok(_) => ms = Some(start.elapsed().as_secs_f64() * 1e3),
                    Err(RenderError::Limit(_)) if strategy == LayerStrategy::FragmentList => return Ok(None),
                    Err(e) => return Err(e),
                }
            }
            Ok(ms)
        };
        let lists_ms = timed(LayerStrategy::FragmentList)?;
        let peeling_ms = timed(LayerStrategy::DepthPeeling)?.unwrap_or(f64::INFINITY);
        let strategy = match lists_ms {
            Some(l) if l <= peeling_ms => LayerStrategy::FragmentList,
            _ => LayerStrategy::DepthPeeling,
        };
        let choice = StrategyChoice {
            key,
            strategy,
            lists_ms,
            peeling_ms,
        };
        chooser
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .remember(choice.clone());
        Ok(Some(choice))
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
        // One-pass scenes need no choice: one geometry pass beats 1 + 2 per layer.
        let per_layer = GpuRenderer::lists_path(scene, capture).0 == RenderPath::PerLayer;
        let key = StrategyKey::of(scene, &g.adapter().name);
        let choosing = scene.spec.layers.strategy == LayerStrategy::Auto && g.has_fragment_lists();
        let chosen = match &self.chooser {
            Some(c) if choosing => {
                let c = c.lock().unwrap_or_else(PoisonError::into_inner);
                if c.unfit.contains(&key) {
                    // Learnt from an earlier render of this kind: no failed attempt again.
                    Some((
                        LayerStrategy::DepthPeeling,
                        "fragment lists do not fit this kind of scene (an earlier render overflowed them)".into(),
                    ))
                } else if per_layer {
                    Some(c.choose(&key))
                } else {
                    None
                }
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
        let asked = chosen.as_ref().map(|(s, _)| *s);
        if let Some(chooser) = &self.chooser
            && choosing
            && asked != Some(LayerStrategy::DepthPeeling)
            && img.strategy == LayerStrategy::DepthPeeling
        {
            // Fragment lists were tried (by the chooser, or by the renderer's own `auto`
            // on a one-pass scene) and did not fit: the next render of the kind peels.
            chooser.lock().unwrap_or_else(PoisonError::into_inner).mark_unfit(key);
        }
        let mut img = img;
        if asked == Some(LayerStrategy::DepthPeeling) {
            img.path_reason =
                "depth peeling (chosen for this kind of scene: see strategy_note) forms one image per layer".into();
        }
        let mut renderer = RendererInfo::gpu(&img, g.adapter());
        if let Some((_, why)) = chosen {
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

/// What the cost of a layer strategy depends on: the adapter, the model, the size and
/// the layer budget. (Effects change the shading's cost, alike for both strategies.)
#[derive(Clone, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct StrategyKey {
    pub adapter: String,
    pub model_hash: String,
    pub width: u32,
    pub height: u32,
    pub budget: u32,
}

impl StrategyKey {
    pub fn of(scene: &Scene, adapter: &str) -> StrategyKey {
        StrategyKey {
            adapter: adapter.to_string(),
            model_hash: scene.model.content_hash.clone(),
            width: scene.width(),
            height: scene.height(),
            budget: scene.layer_budget(),
        }
    }
}

/// A measured choice of layer strategy for one kind of per-layer scene.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StrategyChoice {
    pub key: StrategyKey,
    /// `FragmentList` or `DepthPeeling`.
    pub strategy: LayerStrategy,
    /// Wall time of a warm render with fragment lists (None: they do not fit).
    pub lists_ms: Option<f64>,
    pub peeling_ms: f64,
}

/// The chooser an engine renders with, shared with its owner (the render worker keeps
/// it across engine restarts and fills it from the store).
pub type SharedChooser = Arc<Mutex<StrategyChooser>>;

/// The layer strategy of `layers.strategy: "auto"` for scenes on the per-layer path
/// (one-pass scenes always use fragment lists). Both strategies are exact (the
/// renderer's tests hold them to each other bit for bit), so the choice changes the
/// cost only. It is never measured on a participant's request: a kind of scene that
/// was measured ([`Engine::measure_strategies`], run by `study prerender` and kept in
/// the store) gets the cheaper one; any other gets fragment lists, which are cheaper
/// wherever they fit on every adapter measured (docs/benchmarks.md), and depth peeling
/// from the first render on which they did not fit.
#[derive(Default)]
pub struct StrategyChooser {
    known: HashMap<StrategyKey, StrategyChoice>,
    /// Kinds whose fragment lists did not fit (learnt from renders, at no cost).
    unfit: HashSet<StrategyKey>,
}

impl StrategyChooser {
    /// Kinds of scene remembered; beyond it the memory starts afresh.
    const KEPT: usize = 4096;

    /// Keeps a measured choice.
    pub fn remember(&mut self, choice: StrategyChoice) {
        if self.known.len() >= Self::KEPT {
            self.known.clear();
        }
        self.known.insert(choice.key.clone(), choice);
    }

    /// Keeps that fragment lists do not fit scenes of this kind.
    fn mark_unfit(&mut self, key: StrategyKey) {
        if self.unfit.len() >= Self::KEPT {
            self.unfit.clear();
        }
        self.unfit.insert(key);
    }

    /// The strategy to render a per-layer scene of this kind with, and why (kinds whose
    /// lists did not fit are peeled before this is asked).
    pub fn choose(&self, key: &StrategyKey) -> (LayerStrategy, String) {
        match self.known.get(key) {
            Some(c) => {
                let lists = c.lists_ms.map_or("do not fit".to_string(), |l| format!("{l:.1} ms"));
                let (cheaper, other) = match c.strategy {
                    LayerStrategy::FragmentList => (
                        format!("fragment lists {lists}"),
                        format!("depth peeling {:.1} ms", c.peeling_ms),
                    ),
                    _ => (
                        format!("depth peeling {:.1} ms", c.peeling_ms),
                        format!("fragment lists {lists}"),
                    ),
                };
                (c.strategy, format!("measured cheaper: {cheaper}, {other}"))
            }
            None => (
                LayerStrategy::FragmentList,
                "not measured on this adapter: fragment lists, the cheaper wherever they fit".into(),
            ),
        }
    }
}
