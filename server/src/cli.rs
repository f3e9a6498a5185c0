//! The `diaphane` command line. Each subcommand is a thin shell over a library call.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use clap::{Args, Parser, Subcommand};
use diaphane_renderer::modelgen::Catalogue;
use diaphane_renderer::{AdapterChoice, GpuRenderer, ModelRoot, gpu};

use crate::render::{Engine, load_scene, render_to_dir};

#[derive(Parser)]
#[command(
    name = "diaphane",
    version,
    about = "Perceptual studies of semi-transparent 3D rendering"
)]
pub struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Args, Clone)]
struct RenderTarget {
    /// Directory that relative model paths in scene specs are resolved against.
    #[arg(long, default_value = ".")]
    model_root: PathBuf,
    /// Render with the exact CPU ray caster instead of the GPU.
    #[arg(long)]
    reference: bool,
}

#[derive(Subcommand)]
enum Command {
    /// Render a scene spec into a directory: composite, layer stack, normals, manifest.
    Render {
        scene: PathBuf,
        #[arg(long)]
        out: PathBuf,
        #[command(flatten)]
        target: RenderTarget,
    },
    /// Render every method, cue and shading mode on every shipped model, the thesis's
    /// figure sweeps and the example scenes into an HTML contact sheet.
    Gallery {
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
    },
    /// List the graphics adapters wgpu finds, best first.
    Adapters,
    /// Benchmarks (timings, never pass/fail).
    Bench {
        #[command(subcommand)]
        what: BenchCommand,
    },
    /// Build or list the models of models/catalogue.json.
    Models {
        #[command(subcommand)]
        what: ModelsCommand,
    },
}

#[derive(Subcommand)]
enum BenchCommand {
    /// Milliseconds per stimulus for each model and size, by stage.
    Render {
        /// Model files (relative to --model-root); default: every catalogue model.
        #[arg(long, value_delimiter = ',')]
        models: Vec<String>,
        #[arg(long, value_delimiter = ',', default_value = "512,1024")]
        sizes: Vec<u32>,
        #[arg(long, default_value_t = 5)]
        repeat: usize,
        /// Also time the exact CPU reference.
        #[arg(long)]
        reference: bool,
        #[arg(long, default_value = ".")]
        model_root: PathBuf,
        /// Write the cases as JSON here too.
        #[arg(long)]
        json: Option<PathBuf>,
    },
    /// Each effect on and off against the classic baseline.
    Effects {
        #[arg(long, default_value = "models/gramicidin.obj")]
        model: String,
        #[arg(long, default_value_t = 1024)]
        size: u32,
        #[arg(long, default_value_t = 7)]
        repeat: usize,
        #[arg(long, default_value = ".")]
        model_root: PathBuf,
        #[arg(long)]
        json: Option<PathBuf>,
    },
    /// PNG encoder settings on existing images: time and size.
    Png {
        files: Vec<PathBuf>,
        #[arg(long, default_value_t = 9)]
        repeat: usize,
    },
}

#[derive(Subcommand)]
enum ModelsCommand {
    /// Generate the catalogue's generated models that are missing (or all with --all).
    Build {
        #[arg(long, default_value = "models/catalogue.json")]
        catalogue: PathBuf,
        /// Regenerate every model with a recipe, committed ones included.
        #[arg(long)]
        all: bool,
        /// Regenerate and compare with the files on disk instead of writing.
        #[arg(long)]
        check: bool,
    },
    /// Print the catalogue with triangle counts as loaded.
    List {
        #[arg(long, default_value = "models/catalogue.json")]
        catalogue: PathBuf,
    },
}

/// Runs the CLI; returns the process exit code.
pub fn main() -> i32 {
    let cli = Cli::parse();
    match run(cli) {
        Ok(()) => 0,
        Err(e) => {
            eprintln!("error: {e:#}");
            1
        }
    }
}

fn gpu_renderer() -> Result<GpuRenderer> {
    let r = GpuRenderer::new(&AdapterChoice::from_env())?;
    tracing::info!("adapter: {}", r.adapter().label());
    Ok(r)
}

fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Render { scene, out, target } => {
            let models = ModelRoot::new(&target.model_root);
            let scene = load_scene(&scene, &models)?;
            let gpu = if target.reference { None } else { Some(gpu_renderer()?) };
            let engine = match &gpu {
                Some(g) => Engine::Gpu(g),
                None => Engine::Reference,
            };
            let m = render_to_dir(&scene, &engine, &out)?;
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
                out.display()
            );
            Ok(())
        }
        Command::Gallery {
            out,
            scenes,
            no_effects,
            models,
            size,
            target,
        } => {
            let root = ModelRoot::new(&target.model_root);
            let mut sections = Vec::new();
            if !no_effects {
                let cat = Catalogue::load(&target.model_root.join("models/catalogue.json"))?;
                sections = crate::gallery::effect_sections(&cat, &root, &models, size)?;
            }
            if scenes.is_dir() {
                let files = crate::gallery::scene_files(&scenes)?;
                sections.push(crate::gallery::files_section("examples", "Example scenes", &files));
            } else if no_effects {
                bail!("no scene directory {}", scenes.display());
            }
            let gpu = if target.reference { None } else { Some(gpu_renderer()?) };
            let (engine, label) = match &gpu {
                Some(g) => (Engine::Gpu(g), g.adapter().label()),
                None => (Engine::Reference, "the CPU reference".to_string()),
            };
            let rendered = crate::gallery::gallery(sections, &root, &engine, &label, &out)?;
            let cards: Vec<_> = rendered.iter().flat_map(|s| &s.cards).collect();
            let failed = cards.iter().filter(|c| c.error.is_some()).count();
            println!(
                "gallery of {} images: {}",
                cards.len(),
                out.join("index.html").display()
            );
            if failed > 0 {
                bail!(
                    "{failed} of {} images failed to render (see the gallery page)",
                    cards.len()
                );
            }
            Ok(())
        }
        Command::Adapters => {
            let adapters = gpu::list_adapters();
            if adapters.is_empty() {
                println!("no adapters; install a CPU renderer with `apt-get install mesa-vulkan-drivers`");
            }
            for a in adapters {
                println!("{}\t{} {}", a.label(), a.driver, a.driver_info);
            }
            Ok(())
        }
        Command::Bench { what } => match what {
            BenchCommand::Render {
                models,
                sizes,
                repeat,
                reference,
                model_root,
                json,
            } => {
                let root = ModelRoot::new(&model_root);
                let files = if models.is_empty() {
                    let cat_path = model_root.join("models/catalogue.json");
                    let cat = Catalogue::load(&cat_path)?;
                    cat.models.iter().map(|m| format!("models/{}", m.file)).collect()
                } else {
                    models
                };
                let gpu = gpu_renderer()?;
                let cases = crate::bench::bench_render(&gpu, &root, &files, &sizes, repeat, reference)?;
                println!(
                    "{}",
                    crate::bench::markdown(&cases, &gpu.adapter().label(), gpu.has_timestamps())
                );
                println!(
                    "Machine: {} logical CPUs. Command: `diaphane bench render --sizes {} --repeat {repeat}{}`.",
                    std::thread::available_parallelism().map(|n| n.get()).unwrap_or(0),
                    sizes.iter().map(|s| s.to_string()).collect::<Vec<_>>().join(","),
                    if reference { " --reference" } else { "" }
                );
                if let Some(path) = json {
                    std::fs::write(&path, serde_json::to_string_pretty(&cases)?)?;
                }
                Ok(())
            }
            BenchCommand::Effects {
                model,
                size,
                repeat,
                model_root,
                json,
            } => {
                let root = ModelRoot::new(&model_root);
                let gpu = gpu_renderer()?;
                let (base, cases) = crate::bench::bench_effects(&gpu, &root, &model, size, repeat)?;
                println!(
                    "{}",
                    crate::bench::effects_markdown(&base, &cases, &gpu.adapter().label())
                );
                println!(
                    "Machine: {} logical CPUs. Command: `diaphane bench effects --model {model} --size {size} --repeat {repeat}`.",
                    std::thread::available_parallelism().map(|n| n.get()).unwrap_or(0)
                );
                if let Some(path) = json {
                    let doc = serde_json::json!({
                        "adapter": gpu.adapter().label(),
                        "command": format!("diaphane bench effects --model {model} --size {size} --repeat {repeat}"),
                        "baseline": base,
                        "cases": cases,
                    });
                    std::fs::write(&path, serde_json::to_string_pretty(&doc)?)?;
                }
                Ok(())
            }
            BenchCommand::Png { files, repeat } => {
                if files.is_empty() {
                    bail!("name one or more PNG files");
                }
                println!("{}", crate::bench::bench_png(&files, repeat)?);
                Ok(())
            }
        },
        Command::Models { what } => match what {
            ModelsCommand::Build { catalogue, all, check } => build_models(&catalogue, all, check),
            ModelsCommand::List { catalogue } => {
                let cat = Catalogue::load(&catalogue)?;
                let dir = catalogue.parent().unwrap_or(Path::new("."));
                for m in &cat.models {
                    let path = m.path(dir);
                    let status = match diaphane_renderer::geometry::load_obj(&path) {
                        Ok(model) => format!("{} triangles, {} meshes", model.triangle_count(), model.meshes.len()),
                        Err(e) => format!("not loadable: {e}"),
                    };
                    println!("{}\t{}\t{}", m.name, path.display(), status);
                }
                Ok(())
            }
        },
    }
}

fn build_models(catalogue: &Path, all: bool, check: bool) -> Result<()> {
    let cat = Catalogue::load(catalogue)?;
    let dir = catalogue.parent().unwrap_or(Path::new("."));
    let mut mismatches = Vec::new();
    for entry in &cat.models {
        let Some(recipe) = &entry.recipe else { continue };
        let path = entry.path(dir);
        let wanted = all || check || !entry.committed;
        if !wanted || (!all && !check && path.exists()) {
            continue;
        }
        let text = recipe.generate(dir, entry)?;
        if check {
            if !entry.committed && !path.exists() {
                println!("{}: not generated yet (run `diaphane models build`)", path.display());
                continue;
            }
            let on_disk = std::fs::read_to_string(&path).unwrap_or_default();
            if on_disk != text {
                mismatches.push(path.display().to_string());
            }
            println!(
                "{}: {}",
                path.display(),
                if on_disk == text { "identical" } else { "DIFFERS" }
            );
            continue;
        }
        if let Some(parent) = path.parent() {
            std::fs::create_dir_all(parent)?;
        }
        // Write beside and rename, so that a reader never sees half a model.
        let tmp = path.with_extension(format!("obj.tmp{}", std::process::id()));
        std::fs::write(&tmp, &text).with_context(|| format!("writing {}", tmp.display()))?;
        std::fs::rename(&tmp, &path).with_context(|| format!("renaming {} to {}", tmp.display(), path.display()))?;
        println!("{}: generated ({} bytes)", path.display(), text.len());
    }
    if !mismatches.is_empty() {
        bail!("regenerated models differ from the files: {}", mismatches.join(", "));
    }
    Ok(())
}
