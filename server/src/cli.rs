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
    /// Generate a study package: fair gauge points, label pairs with exact answers,
    /// text trials and practice scenes for each model and view (and, with --images,
    /// every scene rendered in every method).
    Generate(GenerateArgs),
    /// Serve the studies of the database to participants (until SIGTERM or ctrl-c).
    Serve {
        #[arg(long, default_value = "127.0.0.1:8080")]
        addr: std::net::SocketAddr,
        /// Database URL (see `study --help`).
        #[arg(long, env = "DATABASE_URL", default_value = crate::store::DEFAULT_DATABASE_URL)]
        database: String,
        #[arg(long, default_value = ".")]
        model_root: PathBuf,
        /// Where rendered stimuli are cached (by content hash).
        #[arg(long, default_value = "data/stimuli")]
        cache: PathBuf,
        /// Stimuli waiting to be rendered before requests get 503 + Retry-After.
        #[arg(long, default_value_t = 64)]
        queue: usize,
        /// Render stimuli with the exact CPU ray caster instead of the GPU.
        #[arg(long)]
        reference: bool,
        /// Mark cookies Secure: set this when the site is served over HTTPS (directly or
        /// behind a proxy), so that browsers never send a session in clear text.
        #[arg(long, env = "DIAPHANE_SECURE_COOKIES")]
        secure_cookies: bool,
        /// Behind one reverse proxy: take the client's address (for the login limits)
        /// from the last X-Forwarded-For entry it appends.
        #[arg(long, env = "DIAPHANE_TRUST_FORWARDED_FOR")]
        trust_forwarded_for: bool,
    },
    /// Experimenters' dashboard accounts.
    Admin {
        #[command(subcommand)]
        what: AdminCommand,
        #[arg(long, env = "DATABASE_URL", default_value = crate::store::DEFAULT_DATABASE_URL, global = true)]
        database: String,
    },
    /// Statistics of a trials.csv (as `export trials` writes it): per part × variable ×
    /// method an estimate with its interval, pairwise comparisons with Holm-adjusted p,
    /// omnibus tests — the numbers the dashboard shows.
    Analyze {
        file: PathBuf,
        #[arg(long, default_value_t = 0.95)]
        confidence: f64,
        #[arg(long, value_enum, default_value_t = RateIntervalArg::AdjustedWald)]
        rate_interval: RateIntervalArg,
        /// Also summarise per model.
        #[arg(long)]
        by_model: bool,
        /// What one observation is: `participant` (each participant's mean, geometric
        /// mean or proportion; the design's independent unit) or `trial` (every trial
        /// counted as independent, as the thesis analysed it).
        #[arg(long, value_enum, default_value_t = UnitArg::Participant)]
        unit: UnitArg,
        #[arg(long, value_enum, default_value_t = AnalyzeFormat::Table)]
        format: AnalyzeFormat,
    },
    /// Tidy CSV of a study's results, streamed from the database.
    Export {
        #[command(subcommand)]
        what: ExportCommand,
        #[arg(long, env = "DATABASE_URL", default_value = crate::store::DEFAULT_DATABASE_URL, global = true)]
        database: String,
    },
    /// Print the balanced Latin square (Williams design) for N conditions as a JSON array
    /// of rows of 1-based condition numbers.
    LatinSquare { n: usize },
    /// Studies in the database: import a package, export one, list them.
    Study {
        #[command(subcommand)]
        what: StudyCommand,
        /// Database URL: sqlite://FILE (default sqlite://data/diaphane.db) or
        /// postgres://…; DATABASE_URL is read when this is absent.
        #[arg(long, env = "DATABASE_URL", default_value = crate::store::DEFAULT_DATABASE_URL, global = true)]
        database: String,
    },
    /// Build or list the models of models/catalogue.json.
    Models {
        #[command(subcommand)]
        what: ModelsCommand,
    },
}

#[derive(Args)]
struct GenerateArgs {
    /// A recipe file (JSON, see docs/generator.md) instead of the flags below.
    #[arg(long, conflicts_with_all = ["models", "views", "gauges", "label_pairs", "seed", "size", "slug", "title", "practice_model"])]
    recipe: Option<PathBuf>,
    /// OBJ file relative to --model-root; repeat (or separate by commas) for several.
    #[arg(long = "model", value_delimiter = ',')]
    models: Vec<String>,
    /// Views per model.
    #[arg(long)]
    views: Option<u32>,
    /// Gauge points per shape scene.
    #[arg(long)]
    gauges: Option<u32>,
    /// Depth scenes (label pairs) per model and view.
    #[arg(long)]
    label_pairs: Option<u32>,
    #[arg(long)]
    seed: Option<u64>,
    /// Side of the square stimuli, in pixels.
    #[arg(long)]
    size: Option<u32>,
    #[arg(long)]
    slug: Option<String>,
    #[arg(long)]
    title: Option<String>,
    /// Model of the practice scenes (default: the first model, from another view).
    #[arg(long)]
    practice_model: Option<String>,
    /// Emit the scenes that are fair and list the others under `skipped`.
    #[arg(long)]
    skip_unfair: bool,
    #[command(flatten)]
    output: PackageOutput,
}

/// Where and how a package is written (`generate`, `study export`).
#[derive(Args)]
struct PackageOutput {
    #[arg(long)]
    out: PathBuf,
    /// Also render every scene in every method (the 2.5D export) into the package.
    #[arg(long)]
    images: bool,
    /// Replace an existing package in --out.
    #[arg(long)]
    force: bool,
    #[command(flatten)]
    target: RenderTarget,
}

impl PackageOutput {
    fn models(&self) -> ModelRoot {
        ModelRoot::new(&self.target.model_root)
    }

    fn write(&self, package: &mut diaphane_generator::StudyPackage, models: &ModelRoot) -> Result<PathBuf> {
        let gpu = if self.images && !self.target.reference {
            Some(gpu_renderer()?)
        } else {
            None
        };
        let engine = match &gpu {
            Some(g) => Engine::Gpu(g),
            None => Engine::Reference,
        };
        crate::package::write_package(&self.out, package, self.images.then_some(&engine), models, self.force)
    }
}

impl GenerateArgs {
    fn recipe(&self) -> Result<diaphane_generator::Recipe> {
        if let Some(path) = &self.recipe {
            let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
            let mut r =
                diaphane_generator::Recipe::from_json(&text).with_context(|| format!("in {}", path.display()))?;
            r.skip_unfair |= self.skip_unfair;
            return Ok(r);
        }
        if self.models.is_empty() {
            bail!("name a model with --model models/X.obj (or give --recipe FILE)");
        }
        let mut doc = serde_json::json!({ "models": self.models, "skip_unfair": self.skip_unfair });
        let o = doc.as_object_mut().expect("an object");
        if let Some(v) = self.views {
            o.insert("views".into(), v.into());
        }
        if let Some(v) = self.gauges {
            o.insert("gauges".into(), v.into());
        }
        if let Some(v) = self.label_pairs {
            o.insert("label_pairs".into(), v.into());
        }
        if let Some(v) = self.seed {
            o.insert("seed".into(), v.into());
        }
        if let Some(v) = self.size {
            o.insert("size".into(), serde_json::json!([v, v]));
        }
        if let Some(v) = &self.slug {
            o.insert("slug".into(), v.clone().into());
        }
        if let Some(v) = &self.title {
            o.insert("title".into(), v.clone().into());
        }
        if let Some(v) = &self.practice_model {
            o.insert("practice_model".into(), v.clone().into());
        }
        Ok(diaphane_generator::Recipe::from_json(&doc.to_string())?)
    }
}

#[derive(Clone, Copy, clap::ValueEnum)]
enum RateIntervalArg {
    AdjustedWald,
    Wilson,
    ClopperPearson,
}

#[derive(Clone, Copy, clap::ValueEnum)]
enum AnalyzeFormat {
    Json,
    Table,
}

#[derive(Clone, Copy, clap::ValueEnum)]
enum UnitArg {
    Participant,
    Trial,
}

#[derive(Subcommand)]
enum AdminCommand {
    /// Create an account (an administrator unless --experimenter), the password read
    /// from standard input (one line) so that it never shows in the process list.
    Create {
        #[arg(long)]
        email: String,
        #[arg(long, required = true)]
        password_stdin: bool,
        /// An experimenter who sees only the studies they have a role on.
        #[arg(long)]
        experimenter: bool,
    },
    /// Set a new password (read from standard input); the account's sessions end.
    Password {
        #[arg(long)]
        email: String,
        #[arg(long, required = true)]
        password_stdin: bool,
    },
    /// List the accounts.
    List,
}

#[derive(Subcommand)]
enum ExportCommand {
    /// trials.csv: one row per trial (see docs/study-server.md for the columns).
    Trials {
        #[arg(long)]
        study: String,
        /// The file to write (`-`: standard output).
        #[arg(long)]
        out: PathBuf,
    },
    /// participants.csv: one row per participant.
    Participants {
        #[arg(long)]
        study: String,
        #[arg(long)]
        out: PathBuf,
    },
}

#[derive(Subcommand)]
enum StudyCommand {
    /// Create a study from a package (its directory or its study.json). Every scene
    /// is checked again against the models on disk, which must be the ones the
    /// package was made from.
    Import {
        package: PathBuf,
        #[arg(long, default_value = ".")]
        model_root: PathBuf,
        /// A study with the package's slug exists already: leave it and succeed (when
        /// it holds this very package) instead of failing.
        #[arg(long)]
        skip_existing: bool,
    },
    /// How every label of a package looks in every method's stimulus, against what the
    /// thesis demands there (readable, crossing the surface, hidden): a table, or JSON
    /// with --json. Reads no database; exits 1 when a label fails its demand.
    Audit {
        package: PathBuf,
        #[arg(long, default_value = ".")]
        model_root: PathBuf,
        #[arg(long)]
        json: bool,
    },
    /// Write a study's package (study.json; with --images, every stimulus too).
    Export {
        slug: String,
        #[command(flatten)]
        output: PackageOutput,
    },
    /// The studies in the database.
    List,
    /// The study's design: models, methods, the Latin square, the parts with their
    /// repetition counts (trials per participant), the cells' fill, its settings.
    Show { slug: String },
    /// Change a study's settings.
    Set {
        slug: String,
        #[arg(long)]
        title: Option<String>,
        /// A file with the consent text shown before the study.
        #[arg(long)]
        consent_file: Option<PathBuf>,
        /// The code the done page shows (e.g. Prolific's completion code).
        #[arg(long)]
        completion_code: Option<String>,
        /// Send finished participants here instead of showing the code ("" removes it).
        #[arg(long)]
        redirect_url: Option<String>,
        /// A started participant holds their cell for this long after last being seen.
        #[arg(long)]
        active_timeout_s: Option<i64>,
    },
    /// Render every stimulus of the study (every cell's plan) into the cache, with
    /// progress, so that participants never wait for a render.
    Prerender {
        slug: String,
        #[arg(long, default_value = ".")]
        model_root: PathBuf,
        #[arg(long, default_value = "data/stimuli")]
        cache: PathBuf,
        #[arg(long)]
        reference: bool,
    },
    /// Open a study to participants.
    Open {
        slug: String,
        /// First render every stimulus into the cache (as `prerender`), with progress.
        #[arg(long)]
        prerender: bool,
        #[arg(long, default_value = ".")]
        model_root: PathBuf,
        #[arg(long, default_value = "data/stimuli")]
        cache: PathBuf,
        #[arg(long)]
        reference: bool,
    },
    /// Close a study (its link answers "not available").
    Close { slug: String },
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
        /// Layer strategies (depth-peeling, fragment-list); default: each the adapter has.
        #[arg(long, value_delimiter = ',')]
        strategies: Vec<String>,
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
    /// What a layer budget costs in accuracy and saves in time: every budget from 1 to
    /// each scene's depth complexity against the complete render (CSV, markdown, SVG).
    Accuracy {
        /// Scene files or directories of them.
        #[arg(long, value_delimiter = ',', default_value = "examples/scenes")]
        scenes: Vec<PathBuf>,
        /// Methods to render each scene in (default: the scene's own).
        #[arg(long, value_delimiter = ',')]
        methods: Vec<String>,
        /// Layer strategies to measure each in (depth-peeling, fragment-list); default:
        /// each the adapter has.
        #[arg(long, value_delimiter = ',')]
        strategies: Vec<String>,
        /// Render every scene at this side instead of its own size.
        #[arg(long)]
        size: Option<u32>,
        #[arg(long, default_value_t = 3)]
        repeat: usize,
        #[arg(long, default_value = ".")]
        model_root: PathBuf,
        #[arg(long)]
        out: PathBuf,
    },
    /// Time to compute the dashboard's statistics for N synthetic trials (and to read
    /// them from trials.csv, as `analyze` does).
    Analysis {
        #[arg(long, default_value_t = 1_000_000)]
        trials: usize,
    },
    /// Trials stored per second over HTTP (driven by `wrk`) at each concurrency, against
    /// the database's own insert ceiling at the same concurrency and durability.
    Ingest {
        /// The database to fill (use a throwaway one: it gets the study and its trials).
        #[arg(long, default_value = "sqlite://out/bench-ingest/ingest.db")]
        database: String,
        /// The study package whose trials the simulated participants post.
        #[arg(long, default_value = "studies/demo")]
        package: PathBuf,
        #[arg(long, value_delimiter = ',', default_value = "1,100,1000")]
        concurrency: Vec<usize>,
        #[arg(long, default_value_t = 10.0)]
        seconds: f64,
        /// Runs per level (medians are reported).
        #[arg(long, default_value_t = 3)]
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

/// `--strategies`: the named layer strategies, or (none named) each the adapter has.
fn parse_strategies(gpu: &GpuRenderer, names: &[String]) -> Result<Vec<diaphane_renderer::spec::LayerStrategy>> {
    if names.is_empty() {
        return Ok(crate::bench::strategies(gpu));
    }
    names
        .iter()
        .map(|s| {
            serde_json::from_value(serde_json::Value::String(s.clone()))
                .map_err(|_| anyhow::anyhow!("unknown strategy {s:?}; use depth-peeling or fragment-list"))
        })
        .collect()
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
                strategies,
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
                let strategies = parse_strategies(&gpu, &strategies)?;
                let cases = crate::bench::bench_render(&gpu, &root, &files, &sizes, &strategies, repeat, reference)?;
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
            BenchCommand::Accuracy {
                scenes,
                methods,
                strategies,
                size,
                repeat,
                model_root,
                out,
            } => {
                let methods: Vec<diaphane_renderer::spec::Method> = methods
                    .iter()
                    .map(|m| {
                        diaphane_renderer::spec::Method::ALL
                            .into_iter()
                            .find(|x| x.name() == m)
                            .with_context(|| format!("no method {m:?} (labels-over, classic, ghosting, opaque)"))
                    })
                    .collect::<Result<_>>()?;
                let files = crate::accuracy::scene_files(&scenes)?;
                let gpu = gpu_renderer()?;
                let strategies = parse_strategies(&gpu, &strategies)?;
                let root = ModelRoot::new(&model_root);
                let (cases, summaries) = crate::accuracy::bench_accuracy(
                    &Engine::Gpu(&gpu),
                    &root,
                    &files,
                    &methods,
                    &strategies,
                    size,
                    repeat,
                )?;
                let adapter = gpu.adapter().label();
                crate::accuracy::write(&out, &cases, &summaries, &adapter)?;
                println!("{}", crate::accuracy::markdown(&summaries, &adapter));
                println!(
                    "Machine: {} logical CPUs. {} cases → {}",
                    std::thread::available_parallelism().map(|n| n.get()).unwrap_or(0),
                    cases.len(),
                    out.display()
                );
                Ok(())
            }
            BenchCommand::Ingest {
                database,
                package,
                concurrency,
                seconds,
                repeat,
                model_root,
                json,
            } => {
                let p = crate::package::read_package(&package)?;
                let scratch = std::env::temp_dir().join(format!("diaphane-ingest-{}", std::process::id()));
                std::fs::create_dir_all(&scratch)?;
                if let Some(path) = database.strip_prefix("sqlite://")
                    && let Some(dir) = Path::new(path).parent()
                {
                    std::fs::create_dir_all(dir)?;
                }
                let models = std::sync::Arc::new(ModelRoot::new(&model_root));
                let rt = tokio::runtime::Runtime::new()?;
                let cases = rt.block_on(crate::ingest::bench_ingest(
                    &database,
                    &p,
                    models,
                    &concurrency,
                    seconds,
                    repeat,
                    &scratch,
                ));
                let _ = std::fs::remove_dir_all(&scratch);
                let cases = cases?;
                println!("{}", crate::ingest::markdown(&cases));
                println!(
                    "Machine: {} logical CPUs. Command: `diaphane bench ingest --database {} --concurrency {} --seconds {seconds} --repeat {repeat}`.",
                    std::thread::available_parallelism().map(|n| n.get()).unwrap_or(0),
                    crate::store::redact(&database),
                    concurrency.iter().map(|c| c.to_string()).collect::<Vec<_>>().join(","),
                );
                if let Some(path) = json {
                    std::fs::write(&path, serde_json::to_string_pretty(&cases)?)?;
                }
                Ok(())
            }
            BenchCommand::Analysis { trials } => {
                println!("{}", crate::analysis::bench(trials)?);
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
        Command::Generate(args) => {
            let recipe = args.recipe()?;
            let models = args.output.models();
            let mut package = diaphane_generator::generate(&recipe, &models)?;
            let path = args.output.write(&mut package, &models)?;
            let count =
                |t: diaphane_generator::Task| package.scenes.iter().filter(|s| s.task == t && !s.practice).count();
            println!(
                "{}: {} shape scenes ({} gauge points), {} depth scenes, {} text trials, {} practice scenes{}",
                path.display(),
                count(diaphane_generator::Task::Shape),
                package.scenes.iter().map(|s| s.truth.gauges.len()).sum::<usize>(),
                count(diaphane_generator::Task::Depth),
                package.text_trials.iter().filter(|t| !t.practice).count(),
                package.scenes.iter().filter(|s| s.practice).count(),
                if args.output.images {
                    format!(", {} images", package.scenes.len() * package.methods.len())
                } else {
                    String::new()
                }
            );
            for r in &package.skipped {
                eprintln!("skipped {}: {}", r.scene, r.reason);
            }
            Ok(())
        }
        Command::Study { what, database } => run_study(what, &database),
        Command::Export { what, database } => {
            let runtime = tokio::runtime::Builder::new_current_thread().enable_all().build()?;
            runtime.block_on(async {
                let store = crate::store::Store::open(&database).await?;
                let (study, out, trials) = match &what {
                    ExportCommand::Trials { study, out } => (study, out, true),
                    ExportCommand::Participants { study, out } => (study, out, false),
                };
                if out.as_os_str() == "-" {
                    let mut w = std::io::BufWriter::new(std::io::stdout());
                    let n = if trials {
                        store.export_trials(study, &mut w).await?
                    } else {
                        store.export_participants(study, &mut w).await?
                    };
                    std::io::Write::flush(&mut w)?;
                    eprintln!("{n} rows");
                } else {
                    // Written beside and renamed: a failed export leaves no half file.
                    let tmp = out.with_extension(format!("csv.tmp{}", std::process::id()));
                    let mut w = std::io::BufWriter::new(
                        std::fs::File::create(&tmp).with_context(|| format!("creating {}", tmp.display()))?,
                    );
                    let result = if trials {
                        store.export_trials(study, &mut w).await
                    } else {
                        store.export_participants(study, &mut w).await
                    };
                    let n = match result {
                        Ok(n) => n,
                        Err(e) => {
                            drop(w);
                            let _ = std::fs::remove_file(&tmp);
                            return Err(e.into());
                        }
                    };
                    std::io::Write::flush(&mut w)?;
                    drop(w);
                    std::fs::rename(&tmp, out).with_context(|| format!("renaming to {}", out.display()))?;
                    eprintln!("{n} rows → {}", out.display());
                }
                store.close().await;
                Ok(())
            })
        }
        Command::Admin { what, database } => run_admin(what, &database),
        Command::Analyze {
            file,
            confidence,
            rate_interval,
            by_model,
            unit,
            format,
        } => {
            let input = std::fs::File::open(&file).with_context(|| format!("opening {}", file.display()))?;
            let data = crate::analysis::read_csv(std::io::BufReader::new(input), by_model)
                .with_context(|| format!("in {}", file.display()))?;
            let options = crate::analysis::Options {
                confidence,
                rate_interval: match rate_interval {
                    RateIntervalArg::AdjustedWald => crate::stats::RateInterval::AdjustedWald,
                    RateIntervalArg::Wilson => crate::stats::RateInterval::Wilson,
                    RateIntervalArg::ClopperPearson => crate::stats::RateInterval::ClopperPearson,
                },
                by_model,
                unit: match unit {
                    UnitArg::Participant => crate::analysis::Unit::Participant,
                    UnitArg::Trial => crate::analysis::Unit::Trial,
                },
            };
            let report = data.report(&options).map_err(anyhow::Error::msg)?;
            match format {
                AnalyzeFormat::Json => println!("{}", serde_json::to_string_pretty(&report)?),
                AnalyzeFormat::Table => print!("{}", report.table()),
            }
            Ok(())
        }
        Command::LatinSquare { n } => {
            let rows = crate::design::williams_one_based(n).map_err(anyhow::Error::msg)?;
            println!("{}", serde_json::to_string(&rows)?);
            Ok(())
        }
        Command::Serve {
            addr,
            database,
            model_root,
            cache,
            queue,
            reference,
            secure_cookies,
            trust_forwarded_for,
        } => {
            let runtime = tokio::runtime::Builder::new_multi_thread().enable_all().build()?;
            runtime.block_on(async {
                let store = crate::store::Store::open(&database).await?;
                let models = std::sync::Arc::new(ModelRoot::new(&model_root));
                let engine = if reference {
                    crate::worker::Engine::Reference
                } else {
                    crate::worker::Engine::Gpu(AdapterChoice::from_env())
                };
                let worker = crate::worker::RenderWorker::start(models.clone(), cache, queue, engine)?;
                let state = crate::http::AppState::with_options(
                    store.clone(),
                    models,
                    worker,
                    crate::http::ServerOptions {
                        secure_cookies,
                        trust_forwarded_for,
                    },
                );
                let result = crate::http::serve(addr, state).await;
                store.close().await;
                result
            })
        }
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

/// One line of standard input, without its line end.
fn read_password() -> Result<String> {
    let mut line = String::new();
    std::io::stdin()
        .read_line(&mut line)
        .context("reading the password from standard input")?;
    let password = line.trim_end_matches(['\r', '\n']).to_string();
    if password.is_empty() {
        bail!("no password on standard input (e.g. `printf '%s\\n' \"$PASSWORD\" | diaphane admin create …`)");
    }
    Ok(password)
}

fn run_admin(what: AdminCommand, database: &str) -> Result<()> {
    let runtime = tokio::runtime::Builder::new_current_thread().enable_all().build()?;
    runtime.block_on(async {
        let store = crate::store::Store::open(database).await?;
        match what {
            AdminCommand::Create {
                email, experimenter, ..
            } => {
                let hash = crate::auth::hash_password(&read_password()?).map_err(anyhow::Error::msg)?;
                let who = store.create_experimenter(&email, &hash, !experimenter).await?;
                println!(
                    "created {} {} (id {})",
                    if who.is_admin { "administrator" } else { "experimenter" },
                    who.email,
                    who.id
                );
            }
            AdminCommand::Password { email, .. } => {
                let who = store
                    .experimenter_by_email(&email)
                    .await?
                    .with_context(|| format!("no account for {email:?}"))?;
                let hash = crate::auth::hash_password(&read_password()?).map_err(anyhow::Error::msg)?;
                store.set_password(who.id, &hash).await?;
                println!("password of {} changed; its sessions ended", who.email);
            }
            AdminCommand::List => {
                for e in store.experimenters().await? {
                    println!(
                        "{}\t{}",
                        e.email,
                        if e.is_admin { "administrator" } else { "experimenter" }
                    );
                }
            }
        }
        store.close().await;
        Ok(())
    })
}

fn run_study(what: StudyCommand, database: &str) -> Result<()> {
    if let StudyCommand::Audit {
        package,
        model_root,
        json,
    } = &what
    {
        return audit_package(package, model_root, *json);
    }
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()?;
    runtime.block_on(async {
        let store = crate::store::Store::open(database).await?;
        let result = match what {
            StudyCommand::Import {
                package,
                model_root,
                skip_existing,
            } => {
                let p = crate::package::read_package(&package)?;
                if skip_existing && let Ok(existing) = store.export(&p.slug).await {
                    let mut incoming = p.clone();
                    for s in &mut incoming.scenes {
                        s.methods.clear();
                        s.normal_map = None;
                    }
                    if existing.to_json_bytes() != incoming.to_json_bytes() {
                        bail!(
                            "the study {:?} exists with a different package; export it or choose another slug",
                            p.slug
                        );
                    }
                    println!("study {:?} is already imported", p.slug);
                    return Ok(());
                }
                let models = ModelRoot::new(&model_root);
                crate::package::verify_against_models(&p, &models)?;
                store.import(&p).await?;
                println!(
                    "imported study {:?} ({} scenes, {} text trials) into {}",
                    p.slug,
                    p.scenes.len(),
                    p.text_trials.iter().filter(|t| !t.practice).count(),
                    database
                );
                Ok(())
            }
            StudyCommand::Export { slug, output } => {
                let mut p = store.export(&slug).await?;
                let path = output.write(&mut p, &output.models())?;
                println!("exported study {slug:?} to {}", path.display());
                Ok(())
            }
            // Answered above, before a store is opened; the same answer here.
            StudyCommand::Audit {
                package,
                model_root,
                json,
            } => audit_package(&package, &model_root, json),
            StudyCommand::Show { slug } => show_study(&store, &slug).await,
            StudyCommand::Set {
                slug,
                title,
                consent_file,
                completion_code,
                redirect_url,
                active_timeout_s,
            } => {
                let consent_text = match consent_file {
                    Some(f) => Some(std::fs::read_to_string(&f).with_context(|| format!("reading {}", f.display()))?),
                    None => None,
                };
                let settings = crate::store::StudySettings {
                    title,
                    consent_text,
                    completion_code,
                    redirect_url: redirect_url.map(|u| (!u.is_empty()).then_some(u)),
                    active_timeout_s,
                };
                store.update_settings(&slug, &settings).await?;
                println!("study {slug:?} updated");
                Ok(())
            }
            StudyCommand::Prerender {
                slug,
                model_root,
                cache,
                reference,
            } => prerender(&store, &slug, model_root, cache, reference).await,
            StudyCommand::Open {
                slug,
                prerender: first,
                model_root,
                cache,
                reference,
            } => {
                if first {
                    prerender(&store, &slug, model_root, cache, reference).await?;
                }
                store.set_status(&slug, "open").await?;
                println!("study {slug:?} is open");
                Ok(())
            }
            StudyCommand::Close { slug } => {
                store.set_status(&slug, "closed").await?;
                println!("study {slug:?} is closed");
                Ok(())
            }
            StudyCommand::List => {
                for s in store.list().await? {
                    println!(
                        "{}\t{}\t{} scenes\t{}\t{}",
                        s.slug, s.status, s.scenes, s.created_at, s.title
                    );
                }
                Ok(())
            }
        };
        store.close().await;
        result
    })
}

async fn show_study(store: &crate::store::Store, slug: &str) -> Result<()> {
    let study = store.study(slug).await?;
    let p = &study.package;
    let models = crate::plan::test_models(p);
    let rows = crate::plan::latin_rows(p).map_err(anyhow::Error::msg)?;
    println!("{} ({}): {}", study.slug, study.status, study.title);
    println!("models (counterbalanced): {}", models.join(", "));
    let methods: Vec<&str> = p.methods.iter().map(|m| m.name()).collect();
    println!("methods (between subjects): {}", methods.join(", "));
    println!(
        "Latin square ({} rows × {} methods = {} cells):",
        rows.len(),
        methods.len(),
        rows.len() * methods.len()
    );
    for (i, r) in rows.iter().enumerate() {
        let names: Vec<&str> = r.iter().map(|&k| models[k].as_str()).collect();
        println!("  row {}: {}", i + 1, names.join(" → "));
    }
    let plan = crate::plan::plan(p, 0, 0).map_err(anyhow::Error::msg)?;
    println!("parts (trials per participant, practice in brackets):");
    println!("  participant: 1 (consent, age, gender)");
    for part in [
        crate::plan::Part::Shape,
        crate::plan::Part::Depth,
        crate::plan::Part::Text,
    ] {
        let n = plan.iter().filter(|t| t.part == part && !t.practice).count();
        let k = plan.iter().filter(|t| t.part == part && t.practice).count();
        println!("  {}: {n} [{k}]", part.as_str());
    }
    let counts = store.cell_counts(slug, crate::store::unix_now()).await?;
    println!("cell fill (rows × methods, finished + active):");
    for (i, r) in counts.iter().enumerate() {
        println!("  row {}: {:?}", i + 1, r);
    }
    println!(
        "completion code: {}; redirect: {}",
        study.completion_code,
        study.redirect_url.as_deref().unwrap_or("none")
    );
    Ok(())
}

/// Renders every stimulus of every cell's plan that is not cached yet, printing progress.
async fn prerender(
    store: &crate::store::Store,
    slug: &str,
    model_root: PathBuf,
    cache: PathBuf,
    reference: bool,
) -> Result<()> {
    let study = store.study(slug).await?;
    let models = std::sync::Arc::new(ModelRoot::new(&model_root));
    let rows = crate::plan::latin_rows(&study.package)
        .map_err(anyhow::Error::msg)?
        .len();
    let mut stimuli: Vec<(String, diaphane_renderer::SceneSpec)> = Vec::new();
    let mut seen = std::collections::BTreeSet::new();
    for row in 0..rows {
        for method in 0..study.package.methods.len() {
            for t in crate::plan::plan(&study.package, row, method).map_err(anyhow::Error::msg)? {
                let scene = diaphane_renderer::Scene::resolve(t.spec.clone(), &models)?;
                if seen.insert(scene.content_hash.clone()) {
                    stimuli.push((scene.content_hash, t.spec));
                }
            }
        }
    }
    let engine = if reference {
        crate::worker::Engine::Reference
    } else {
        crate::worker::Engine::Gpu(AdapterChoice::from_env())
    };
    let worker = crate::worker::RenderWorker::start(models, cache, 4, engine)?;
    let total = stimuli.len();
    let start = std::time::Instant::now();
    for (i, (hash, spec)) in stimuli.iter().enumerate() {
        store.remember_stimulus(hash, spec).await?;
        let cached = worker.cached_path(hash).exists();
        let t = std::time::Instant::now();
        worker
            .get(hash, spec)
            .await
            .map_err(|e| anyhow::anyhow!("stimulus {hash}: {e:?}"))?;
        println!(
            "[{}/{total}] {} {}{}",
            i + 1,
            spec.model,
            spec.method.map(|m| m.name()).unwrap_or("-"),
            if cached {
                " (cached)".to_string()
            } else {
                format!(" {:.0} ms", t.elapsed().as_secs_f64() * 1e3)
            }
        );
    }
    println!(
        "{total} stimuli of {slug:?} ready in {:.1} s",
        start.elapsed().as_secs_f64()
    );
    Ok(())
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

/// `diaphane study audit`: every label's look in every method, and a summary.
fn audit_package(package: &Path, model_root: &Path, json: bool) -> Result<()> {
    let p = crate::package::read_package(package)?;
    let models = ModelRoot::new(model_root);
    let rows = diaphane_generator::audit_package(&p, |file| Ok(models.load(file)?)).map_err(anyhow::Error::msg)?;
    let failing = rows.iter().filter(|r| r.problem.is_some()).count();
    if json {
        println!("{}", serde_json::to_string_pretty(&rows)?);
    } else {
        println!(
            "{:<28} {:<6} {:<12} {:<12} {:>6} {:>8}  {:<22} problem",
            "scene", "task", "label", "method", "seen", "contrast", "demand"
        );
        for r in &rows {
            println!(
                "{:<28} {:<6} {:<12} {:<12} {:>5.0}% {:>8.2}  {:<22} {}",
                r.scene,
                format!("{:?}", r.task).to_lowercase(),
                r.label,
                r.method,
                r.seen * 100.0,
                r.contrast,
                r.demand,
                r.problem.as_deref().unwrap_or("")
            );
        }
        println!("{failing} of {} label looks fail their demand", rows.len());
    }
    if failing > 0 {
        bail!(
            "{failing} of {} label looks fail what the thesis demands of them",
            rows.len()
        );
    }
    Ok(())
}
