//! One stimulus: the limits of what the server renders, the render through the
//! engine, the PNG and the manifest written beside it.

use super::FrameEncoding;
use diaphane_renderer::{Capture, Engine, ModelRoot, RenderError, Scene, SceneSpec, export};

/// The largest stimulus the server renders: a side of 2048 pixels and 64 layers (the
/// layer stack of such a scene is about 1.3 GiB); a package scene beyond it is refused
/// at import, and the worker refuses it too.
pub const MAX_STIMULUS_PIXELS: u64 = 2048 * 2048;
pub const MAX_STIMULUS_LAYERS: u32 = 64;

/// A scene beyond what the server renders.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum LimitError {
    #[error("the scene is {0} × {1} pixels; the server renders at most {MAX_STIMULUS_PIXELS} pixels (2048 × 2048)")]
    Pixels(u32, u32),
    #[error("the scene asks for {0} layers; the server renders at most {MAX_STIMULUS_LAYERS}")]
    Layers(u32),
}

/// Whether the server renders this scene (`MAX_STIMULUS_*`).
pub fn check_limits(spec: &SceneSpec) -> Result<(), LimitError> {
    let [w, h] = spec.size;
    if u64::from(w) * u64::from(h) > MAX_STIMULUS_PIXELS {
        return Err(LimitError::Pixels(w, h));
    }
    if let Some(layers) = spec.layers.max
        && layers > MAX_STIMULUS_LAYERS
    {
        return Err(LimitError::Layers(layers));
    }
    Ok(())
}

/// What the worker writes beside each stimulus it renders (`<hash>.json`): which
/// strategy formed the layers (and why, when `auto` could not use fragment lists), the
/// layer stats and the times, so that an experimenter can see what a stimulus cost.
#[derive(serde::Serialize)]
pub struct StimulusManifest {
    pub renderer_version: &'static str,
    pub scene_hash: String,
    pub renderer: export::RendererInfo,
    pub layer_stats: diaphane_renderer::LayerStats,
    pub render_ms: f64,
    pub encode_ms: f64,
    /// The render's stages and their times (ms), as the engine timed them (upload,
    /// layers, readback, and on a GPU with timestamp queries each pass).
    pub stages: Vec<(String, f64)>,
    /// What the scene compiles: what an effect that is off leaves out.
    pub compiled: Compiled,
}

/// What a scene's effect plan compiles ([`diaphane_renderer::effects::plan::EffectPlan`]):
/// shown with each studio frame, so that "an effect that is off costs nothing" can be
/// seen as well as be true.
#[derive(serde::Serialize)]
pub struct Compiled {
    /// The opacity expression's cues, each once, in the order they first appear.
    pub cues: Vec<&'static str>,
    /// The shading model.
    pub shading: &'static str,
    /// The colour mode, if any.
    pub colour: Option<&'static str>,
    pub edges: bool,
    pub selective_transparency: bool,
    /// What reads each layer's neighbouring pixels (and so needs the per-layer path).
    pub reads_neighbours: Option<&'static str>,
    /// Whether the next sample's depth is read (distance, fog, selective transparency).
    pub reads_next_depth: bool,
    pub lights: usize,
}

impl Compiled {
    pub fn of(scene: &Scene) -> Compiled {
        let plan = &scene.effects;
        let mut cues: Vec<&'static str> = Vec::new();
        for c in plan.opacity.cues() {
            if !cues.contains(&c.name()) {
                cues.push(c.name());
            }
        }
        Compiled {
            cues,
            shading: plan.shading.name(),
            colour: plan.colour.as_ref().map(|c| c.name()),
            edges: plan.edges.is_some(),
            selective_transparency: plan.selective,
            reads_neighbours: plan.neighbour_reason(),
            reads_next_depth: plan.needs_next(),
            lights: scene.lights.len(),
        }
    }
}

/// Renders `spec` into a PNG with its manifest. The engine picks the layer strategy of
/// `auto` scenes (after the content hash was taken: the strategy changes the cost, never
/// the image).
/// Why one stimulus failed; its message is what a request for it hears (and the log).
#[derive(Debug, thiserror::Error)]
pub(super) enum Failure {
    #[error(transparent)]
    Limit(#[from] LimitError),
    #[error(transparent)]
    Render(#[from] RenderError),
    #[error("the scene is deeper than the largest layer budget")]
    TooDeep,
    #[error("the renderer panicked on this scene")]
    Panic,
    #[error("the stimulus's manifest: {0}")]
    Manifest(#[from] serde_json::Error),
}

pub(super) fn render_png(
    spec: &SceneSpec,
    models: &ModelRoot,
    engine: &Engine,
) -> Result<(Vec<u8>, StimulusManifest), RenderError> {
    render_encoded(spec, models, engine, FrameEncoding::Png)
}

/// [`render_png`], encoded as asked: a studio's interactive frame is a JPEG of the same
/// render (a stimulus, and a studio's still, is always the PNG).
pub(super) fn render_encoded(
    spec: &SceneSpec,
    models: &ModelRoot,
    engine: &Engine,
    encoding: FrameEncoding,
) -> Result<(Vec<u8>, StimulusManifest), RenderError> {
    let scene = Scene::resolve(spec.clone(), models)?;
    let img = engine.render(&scene, Capture::default())?;
    let start = std::time::Instant::now();
    let (w, h) = (scene.width(), scene.height());
    let png = match encoding {
        FrameEncoding::Png => export::png_bytes(&img.composite_rgba8, w, h)?,
        FrameEncoding::Jpeg { quality } => export::jpeg_bytes(&img.composite_rgba8, w, h, quality)?,
    };
    let manifest = StimulusManifest {
        renderer_version: diaphane_renderer::VERSION,
        scene_hash: scene.content_hash.clone(),
        renderer: img.renderer,
        layer_stats: img.stats,
        render_ms: img.render_ms,
        encode_ms: start.elapsed().as_secs_f64() * 1e3,
        stages: img.timings.clone(),
        compiled: Compiled::of(&scene),
    };
    Ok((png, manifest))
}
