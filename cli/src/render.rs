//! `render`, `gallery`, `adapters`.

use std::path::PathBuf;

use anyhow::{Result, bail};
use clap::Args;
use diaphane_bench::gallery;
use diaphane_renderer::engine::load_scene;
use diaphane_renderer::modelgen::Catalogue;
use diaphane_renderer::{AdapterChoice, Engine, GpuRenderer, ModelRoot, gpu};

/// Which renderer and where models are.
#[derive(Args, Clone)]
pub struct RenderTarget {
    /// Directory that relative model paths in scene specs are resolved against.
    #[arg(long, default_value = ".")]
    pub model_root: PathBuf,
    /// Render with the exact CPU ray caster instead of the GPU.
    #[arg(long)]
    pub reference: bool,
}

impl RenderTarget {
    pub fn models(&self) -> ModelRoot {
        ModelRoot::new(&self.model_root)
    }

    /// The engine asked for: the CPU reference, or the GPU of `DIAPHANE_ADAPTER`.
    pub fn engine(&self) -> Result<Engine> {
        Ok(if self.reference {
            Engine::Reference
        } else {
            Engine::gpu(gpu_renderer()?)
        })
    }
}

/// The GPU of `DIAPHANE_ADAPTER` (lavapipe where there is none).
pub fn gpu_renderer() -> Result<GpuRenderer> {
    let r = GpuRenderer::new(&AdapterChoice::from_env())?;
    tracing::info!("adapter: {}", r.adapter().label());
    Ok(r)
}

#[derive(Args)]
pub struct RenderArgs {
    scene: PathBuf,
    #[arg(long)]
    out: PathBuf,
    #[command(flatten)]
    target: RenderTarget,
}

pub fn render(a: RenderArgs) -> Result<()> {
    let scene = load_scene(&a.scene, &a.target.models())?;
    // What the model file holds that the renderer does not use, set aside on loading.
    for i in &scene.model.ignored {
        eprintln!("{}: {i}", scene.spec.model);
    }
    let m = a.target.engine()?.render_to_dir(&scene, &a.out, true)?;
    let s = m.layer_stats;
    println!(
        "{}: {} layers ({}) at {}×{} by {} → {}",
        scene.spec.model,
        s.rendered,
        if s.complete {
            "complete".to_string()
        } else {
            format!("budget {} cut layers off", s.budget)
        },
        m.width,
        m.height,
        m.renderer
            .adapter
            .as_ref()
            .map(|a| a.label())
            .unwrap_or_else(|| "the CPU reference".into()),
        a.out.display()
    );
    Ok(())
}

#[derive(Args)]
pub struct GalleryArgs {
    #[arg(long)]
    out: PathBuf,
    /// Directory of scene specs (*.json) to add as a section.
    #[arg(long, default_value = "examples/scenes")]
    scenes: PathBuf,
    /// Only the scene files, no effect sections.
    #[arg(long)]
    no_effects: bool,
    /// Only these catalogue models (by name) in the effect sections.
    #[arg(long, value_delimiter = ',')]
    models: Vec<String>,
    /// Side of the effect images, in pixels.
    #[arg(long, default_value_t = 256)]
    size: u32,
    #[command(flatten)]
    target: RenderTarget,
}

pub fn gallery(a: GalleryArgs) -> Result<()> {
    let root = a.target.models();
    let mut sections = Vec::new();
    if !a.no_effects {
        let cat = Catalogue::load(&a.target.model_root.join("models/catalogue.json"))?;
        sections = gallery::effect_sections(&cat, &root, &a.models, a.size)?;
    }
    if a.scenes.is_dir() {
        let files = gallery::scene_files(&a.scenes)?;
        sections.push(gallery::files_section("examples", "Example scenes", &files));
    } else if a.no_effects {
        bail!("no scene directory {}", a.scenes.display());
    }
    let engine = a.target.engine()?;
    let label = match engine.gpu_renderer() {
        Some(g) => g.adapter().label(),
        None => "the CPU reference".to_string(),
    };
    let rendered = gallery::gallery(sections, &root, &engine, &label, &a.out)?;
    let cards: Vec<_> = rendered.iter().flat_map(|s| &s.cards).collect();
    let failed = cards.iter().filter(|c| c.error.is_some()).count();
    println!(
        "gallery of {} images: {}",
        cards.len(),
        a.out.join("index.html").display()
    );
    if failed > 0 {
        bail!(
            "{failed} of {} images failed to render (see the gallery page)",
            cards.len()
        );
    }
    Ok(())
}

pub fn adapters() -> Result<()> {
    let adapters = gpu::list_adapters();
    if adapters.is_empty() {
        println!("no adapters; install a CPU renderer with `apt-get install mesa-vulkan-drivers`");
    }
    for a in adapters {
        println!("{}\t{} {}", a.label(), a.driver, a.driver_info);
    }
    Ok(())
}
