//! `bench render|effects|accuracy|analysis|ingest|soak|png`: each prints a markdown table
//! (and writes JSON on request) with the command and the machine it ran on.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Duration;

use anyhow::{Context, Result, bail};
use clap::Subcommand;
use diaphane_bench::{accuracy, ingest, render, soak};
use diaphane_renderer::modelgen::Catalogue;
use diaphane_renderer::spec::{LayerStrategy, Method};
use diaphane_renderer::{Engine, GpuRenderer, ModelRoot};
use diaphane_server::package::read_package;

use crate::render::gpu_renderer;

#[derive(Subcommand)]
pub enum BenchCommand {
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
        /// The layer budget of every case (the default renders every layer of the
        /// shipped models).
        #[arg(long, default_value_t = 64)]
        max_layers: u32,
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
    /// The studio's frames on the server: frames a second and the time from a frame's
    /// request into the render worker to its encoded PNG, for each model, method and
    /// size, one frame in flight (as the studio sends them), the first frame of each
    /// combination (which compiles its shaders) reported apart.
    Studio {
        #[arg(long, value_delimiter = ',', default_value = "models/bunny.obj,models/adk.obj")]
        models: Vec<String>,
        #[arg(long, value_delimiter = ',', default_value = "classic,ghosting")]
        methods: Vec<String>,
        /// Interactive and still sides.
        #[arg(long, value_delimiter = ',', default_value = "256,512")]
        sizes: Vec<u32>,
        /// Frames per case after the first.
        #[arg(long, default_value_t = 30)]
        frames: usize,
        #[arg(long, default_value = ".")]
        model_root: PathBuf,
        #[arg(long)]
        json: Option<PathBuf>,
    },
    /// Time to compute the dashboard's statistics for N synthetic trials (and to read
    /// them from trials.csv, as `analyze` does).
    Analysis {
        #[arg(long, default_value_t = 1_000_000)]
        trials: usize,
    },
    /// The dashboard's results page for a study of N trials on a real database: the
    /// database filled through the trial path, then the gather from the store, the
    /// statistics and the whole page (GET, logged in) timed.
    Results {
        /// The database to fill (use a throwaway one: it gets the study and its trials).
        #[arg(long, default_value = "sqlite://out/bench-results/results.db")]
        database: String,
        #[arg(long, default_value = "studies/demo")]
        package: PathBuf,
        #[arg(long, default_value_t = 1_000_000)]
        trials: usize,
        /// Timed runs (medians are reported).
        #[arg(long, default_value_t = 3)]
        repeat: usize,
        #[arg(long, default_value = ".")]
        model_root: PathBuf,
        #[arg(long)]
        json: Option<PathBuf>,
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
        /// Open loop instead of `wrk`'s closed loop: each of `--concurrency` participants
        /// posts one trial every this many seconds for `--seconds`, whatever the answers
        /// (latency counted from when each post was due). No ceiling is run.
        #[arg(long)]
        open_loop: Option<f64>,
        #[arg(long, default_value = ".")]
        model_root: PathBuf,
        #[arg(long)]
        json: Option<PathBuf>,
    },
    /// Participants at human pace against a running server for minutes (see
    /// scripts/soak.sh): acknowledged against stored trials, latency, status codes, the
    /// server's peak RSS and open file descriptors.
    Soak {
        /// The server.
        #[arg(long, default_value = "http://127.0.0.1:8080")]
        url: String,
        /// An open study of that server.
        #[arg(long, default_value = "demo")]
        study: String,
        /// Participants at once (each from its own loopback address 127.x.y.z).
        #[arg(long, default_value_t = 1000)]
        participants: usize,
        #[arg(long, default_value_t = 600.0)]
        seconds: f64,
        /// Think time per trial, uniform between these seconds.
        #[arg(long, value_delimiter = ',', default_value = "2,5")]
        pace: Vec<f64>,
        /// The server's process id (its peak RSS and open fds are sampled from /proc).
        #[arg(long)]
        server_pid: Option<u32>,
        /// The server's database, to count the stored trials when the run is over.
        #[arg(long)]
        database: Option<String>,
        /// The name of the backend in the report's table.
        #[arg(long, default_value = "server")]
        label: String,
        #[arg(long)]
        json: Option<PathBuf>,
        /// Write the time of every acknowledged trial here (Unix seconds, one a line).
        #[arg(long)]
        ack_log: Option<PathBuf>,
    },
    /// PNG encoder settings on existing images: time and size.
    Png {
        files: Vec<PathBuf>,
        #[arg(long, default_value_t = 9)]
        repeat: usize,
    },
}

/// `--strategies`: the named layer strategies, or (none named) each the adapter has.
fn parse_strategies(gpu: &GpuRenderer, names: &[String]) -> Result<Vec<LayerStrategy>> {
    if names.is_empty() {
        return Ok(render::strategies(gpu));
    }
    names
        .iter()
        .map(|s| {
            serde_json::from_value(serde_json::Value::String(s.clone()))
                .map_err(|_| anyhow::anyhow!("unknown strategy {s:?}; use depth-peeling or fragment-list"))
        })
        .collect()
}

fn cpus() -> usize {
    std::thread::available_parallelism().map(|n| n.get()).unwrap_or(0)
}

/// What `bench ingest` and `bench results` start from: the package, a scratch folder of
/// this process's own, the models, a runtime; and the SQLite file's folder, made.
fn database_bench(
    database: &str,
    package: &Path,
    model_root: &Path,
    name: &str,
) -> Result<(
    diaphane_generator::StudyPackage,
    PathBuf,
    Arc<ModelRoot>,
    tokio::runtime::Runtime,
)> {
    let p = read_package(package)?;
    let scratch = std::env::temp_dir().join(format!("diaphane-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&scratch)?;
    if let Some(path) = database.strip_prefix("sqlite://")
        && let Some(dir) = Path::new(path).parent()
    {
        std::fs::create_dir_all(dir)?;
    }
    Ok((
        p,
        scratch,
        Arc::new(ModelRoot::new(model_root)),
        tokio::runtime::Runtime::new()?,
    ))
}

fn write_json(path: Option<PathBuf>, value: &impl serde::Serialize) -> Result<()> {
    if let Some(path) = path {
        diaphane_renderer::files::write_atomically(&path, serde_json::to_string_pretty(value)?.as_bytes())?;
    }
    Ok(())
}

pub fn run(what: BenchCommand) -> Result<()> {
    match what {
        BenchCommand::Render {
            models,
            sizes,
            strategies,
            repeat,
            reference,
            max_layers,
            model_root,
            json,
        } => {
            if max_layers == 0 {
                anyhow::bail!("--max-layers must be at least 1");
            }
            let files = if models.is_empty() {
                let cat = Catalogue::load(&model_root.join("models/catalogue.json"))?;
                cat.models.iter().map(|m| format!("models/{}", m.file)).collect()
            } else {
                models
            };
            let gpu = gpu_renderer()?;
            let strategies = parse_strategies(&gpu, &strategies)?;
            let root = ModelRoot::new(&model_root);
            let cases = render::bench_render(
                &gpu,
                &root,
                &render::BenchCases {
                    model_files: &files,
                    sizes: &sizes,
                    strategies: &strategies,
                    max_layers,
                },
                repeat,
                reference,
            )?;
            println!(
                "{}",
                render::markdown(&cases, &gpu.adapter().label(), gpu.has_timestamps())
            );
            println!(
                "Machine: {} logical CPUs. Command: `diaphane bench render --sizes {} --repeat {repeat}{}`.",
                cpus(),
                sizes.iter().map(|s| s.to_string()).collect::<Vec<_>>().join(","),
                if reference { " --reference" } else { "" }
            );
            write_json(json, &cases)
        }
        BenchCommand::Effects {
            model,
            size,
            repeat,
            model_root,
            json,
        } => {
            let gpu = gpu_renderer()?;
            let (base, cases) = render::bench_effects(&gpu, &ModelRoot::new(&model_root), &model, size, repeat)?;
            println!("{}", render::effects_markdown(&base, &cases, &gpu.adapter().label()));
            let command = format!("diaphane bench effects --model {model} --size {size} --repeat {repeat}");
            println!("Machine: {} logical CPUs. Command: `{command}`.", cpus());
            write_json(
                json,
                &serde_json::json!({"adapter": gpu.adapter().label(), "command": command, "baseline": base, "cases": cases}),
            )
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
            let methods: Vec<Method> = methods
                .iter()
                .map(|m| {
                    Method::ALL
                        .into_iter()
                        .find(|x| x.name() == m)
                        .with_context(|| format!("no method {m:?} (labels-over, classic, ghosting, opaque)"))
                })
                .collect::<Result<_>>()?;
            let files = accuracy::scene_files(&scenes)?;
            let gpu = gpu_renderer()?;
            let strategies = parse_strategies(&gpu, &strategies)?;
            let adapter = gpu.adapter().label();
            let engine = Engine::gpu(gpu);
            let root = ModelRoot::new(&model_root);
            let (cases, summaries) =
                accuracy::bench_accuracy(&engine, &root, &files, &methods, &strategies, size, repeat)?;
            accuracy::write(&out, &cases, &summaries, &adapter)?;
            println!("{}", accuracy::markdown(&summaries, &adapter));
            println!(
                "Machine: {} logical CPUs. {} cases → {}",
                cpus(),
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
            open_loop,
            model_root,
            json,
        } => {
            let (p, scratch, models, rt) = database_bench(&database, &package, &model_root, "ingest")?;
            if let Some(interval) = open_loop {
                if !(interval.is_finite() && interval > 0.0) {
                    anyhow::bail!("--open-loop takes a positive number of seconds, got {interval}");
                }
                let cases = rt.block_on(ingest::bench_open_loop(
                    &database,
                    &p,
                    models,
                    &concurrency,
                    std::time::Duration::from_secs_f64(interval),
                    seconds,
                    &scratch,
                ));
                let _ = std::fs::remove_dir_all(&scratch);
                let cases = cases?;
                println!("{}", ingest::open_loop_markdown(&cases));
                println!(
                    "Machine: {} logical CPUs. Command: `diaphane bench ingest --database {} --concurrency {} --seconds {seconds} --open-loop {interval}`.",
                    cpus(),
                    diaphane_server::store::redact(&database),
                    concurrency.iter().map(|c| c.to_string()).collect::<Vec<_>>().join(","),
                );
                return write_json(json, &cases);
            }
            let cases = rt.block_on(ingest::bench_ingest(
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
            println!("{}", ingest::markdown(&cases));
            println!(
                "Machine: {} logical CPUs. Command: `diaphane bench ingest --database {} --concurrency {} --seconds {seconds} --repeat {repeat}`.",
                cpus(),
                diaphane_server::store::redact(&database),
                concurrency.iter().map(|c| c.to_string()).collect::<Vec<_>>().join(","),
            );
            write_json(json, &cases)
        }
        BenchCommand::Soak {
            url,
            study,
            participants,
            seconds,
            pace,
            server_pid,
            database,
            label,
            json,
            ack_log,
        } => {
            let pace = match pace[..] {
                [a, b] if a.is_finite() && b.is_finite() && 0.0 <= a && a <= b => {
                    (Duration::from_secs_f64(a), Duration::from_secs_f64(b))
                }
                _ => bail!("--pace: give two seconds, shortest first (e.g. 2,5)"),
            };
            if !(seconds.is_finite() && seconds > 0.0) {
                bail!("--seconds: give a positive duration");
            }
            let options = soak::SoakOptions {
                url,
                study,
                participants,
                duration: Duration::from_secs_f64(seconds),
                pace,
                server_pid,
                database,
                ack_log,
            };
            let rt = tokio::runtime::Runtime::new()?;
            let report = rt.block_on(soak::soak(&options))?;
            println!("{}", soak::markdown(&label, &report));
            println!(
                "Machine: {} logical CPUs, client and server on the same machine. Command: `diaphane bench soak --participants {participants} --seconds {seconds}`.",
                cpus()
            );
            write_json(json, &report)
        }
        BenchCommand::Studio {
            models,
            methods,
            sizes,
            frames,
            model_root,
            json,
        } => {
            if frames == 0 || sizes.iter().any(|s| !(16..=2048).contains(s)) {
                bail!("--frames must be at least 1 and each size 16–2048");
            }
            let rt = tokio::runtime::Runtime::new()?;
            let report = rt.block_on(studio_frames(&models, &methods, &sizes, frames, &model_root))?;
            println!("{}", report.0);
            println!(
                "Machine: {} logical CPUs; adapter {}. Command: `diaphane bench studio --frames {frames}`.",
                cpus(),
                report.2
            );
            write_json(json, &report.1)
        }
        BenchCommand::Analysis { trials } => {
            println!("{}", diaphane_bench::analysis::bench(trials)?);
            Ok(())
        }
        BenchCommand::Results {
            database,
            package,
            trials,
            repeat,
            model_root,
            json,
        } => {
            let (p, scratch, models, rt) = database_bench(&database, &package, &model_root, "results")?;
            let case = rt.block_on(diaphane_bench::results::bench_results(
                &database, &p, models, trials, repeat, &scratch,
            ));
            let _ = std::fs::remove_dir_all(&scratch);
            let case = case?;
            println!("{}", diaphane_bench::results::markdown(std::slice::from_ref(&case)));
            println!(
                "Machine: {} logical CPUs. Command: `diaphane bench results --database {} --trials {trials} --repeat {repeat}`.",
                cpus(),
                diaphane_server::store::redact(&database),
            );
            write_json(json, &case)
        }
        BenchCommand::Png { files, repeat } => {
            if files.is_empty() {
                bail!("name one or more PNG files");
            }
            println!("{}", render::bench_png(&files, repeat)?);
            Ok(())
        }
    }
}

/// One case of `bench studio`.
#[derive(serde::Serialize)]
struct StudioCase {
    model: String,
    method: String,
    side: u32,
    first_ms: f64,
    p50_ms: f64,
    p95_ms: f64,
    frames_per_s: f64,
    /// `png` (the still) or `jpeg` (an interactive frame).
    encoding: String,
    kib: f64,
    path: Option<String>,
}

/// `bench studio`: frames through the server's render worker, as the studio asks for
/// them (one in flight, each a new yaw, so nothing is cached): the markdown table, the
/// cases, the adapter.
async fn studio_frames(
    models: &[String],
    methods: &[String],
    sizes: &[u32],
    frames: usize,
    model_root: &Path,
) -> Result<(String, Vec<StudioCase>, String)> {
    let root = Arc::new(ModelRoot::new(model_root));
    let scratch = std::env::temp_dir().join(format!("diaphane-studio-bench-{}", std::process::id()));
    let worker = diaphane_server::worker::RenderWorker::start(
        root,
        scratch.clone(),
        8,
        diaphane_renderer::EngineChoice::Gpu(diaphane_renderer::AdapterChoice::from_env()),
    )?;
    let mut cases = Vec::new();
    let mut adapter = String::from("?");
    let mut table = String::from(
        "| model | method | side | encoding, KiB | first frame ms (compiles) | p50 ms | p95 ms | frames/s | path |\n|---|---|---:|---|---:|---:|---:|---:|---|\n",
    );
    // The largest side is the still (the stimulus's PNG); smaller ones are interactive
    // frames, encoded as the studio sends them while dragging.
    let still_side = sizes.iter().copied().max().unwrap_or(512);
    for model in models {
        for method in methods {
            for &side in sizes {
                let spec = |yaw: f64| {
                    diaphane_renderer::SceneSpec::from_json(
                        &serde_json::json!({"model": model, "size": [side, side], "method": method,
                                            "camera": {"yaw_deg": yaw, "pitch_deg": 10.0}})
                        .to_string(),
                    )
                };
                let encoding = if side == still_side {
                    diaphane_server::worker::FrameEncoding::Png
                } else {
                    diaphane_server::worker::FrameEncoding::INTERACTIVE
                };
                let started = std::time::Instant::now();
                let first = worker
                    .frame(&spec(0.0)?, encoding)
                    .await
                    .map_err(|e| anyhow::anyhow!("{model} {method} {side}: {e:?}"))?;
                let first_ms = started.elapsed().as_secs_f64() * 1e3;
                if let Some(a) = &first.manifest.renderer.adapter {
                    adapter = a.label();
                }
                let mut times = Vec::with_capacity(frames);
                let all = std::time::Instant::now();
                for i in 0..frames {
                    let s = spec(1.0 + i as f64 * 3.0)?;
                    let t = std::time::Instant::now();
                    worker
                        .frame(&s, encoding)
                        .await
                        .map_err(|e| anyhow::anyhow!("{model} {method} {side}: {e:?}"))?;
                    times.push(t.elapsed().as_secs_f64() * 1e3);
                }
                let per_s = frames as f64 / all.elapsed().as_secs_f64();
                times.sort_by(f64::total_cmp);
                let at = |q: f64| times[((times.len() as f64 - 1.0) * q).round() as usize];
                let case = StudioCase {
                    model: model.clone(),
                    method: method.clone(),
                    side,
                    first_ms,
                    p50_ms: at(0.5),
                    p95_ms: at(0.95),
                    frames_per_s: per_s,
                    encoding: encoding.content_type().trim_start_matches("image/").to_string(),
                    kib: first.bytes.len() as f64 / 1024.0,
                    path: first.manifest.renderer.path.clone(),
                };
                table.push_str(&format!(
                    "| {} | {} | {side}² | {}, {:.1} | {:.1} | {:.1} | {:.1} | {:.1} | {} |\n",
                    case.model,
                    case.method,
                    case.encoding,
                    case.kib,
                    case.first_ms,
                    case.p50_ms,
                    case.p95_ms,
                    case.frames_per_s,
                    case.path.as_deref().unwrap_or(&first.manifest.renderer.strategy)
                ));
                cases.push(case);
            }
        }
    }
    drop(worker);
    let _ = std::fs::remove_dir_all(&scratch);
    Ok((table, cases, adapter))
}
