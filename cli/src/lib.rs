//! The `diaphane` command line: arguments parsed here, every command one call into a
//! library crate (`diaphane-renderer`, `-generator`, `-study`, `-server`, `-bench`).
//! Commands are grouped by module: rendering ([`render`]), studies ([`study`]),
//! accounts ([`admin`]), benchmarks ([`bench`]), models ([`models`]) and the server
//! ([`serve`]).

use anyhow::Result;
use clap::{Parser, Subcommand};

mod admin;
mod bench;
mod models;
mod render;
mod serve;
mod stimuli;
mod study;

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

/// Where `diaphane` keeps its data unless `--database` or `DATABASE_URL` says otherwise.
const DATABASE: &str = diaphane_server::store::DEFAULT_DATABASE_URL;

#[derive(Subcommand)]
enum Command {
    /// Render a scene spec into a directory: composite, layer stack, normals, manifest.
    Render(render::RenderArgs),
    /// Render every method, cue and shading mode on every shipped model, the thesis's
    /// figure sweeps and the example scenes into an HTML contact sheet.
    Gallery(render::GalleryArgs),
    /// List the graphics adapters wgpu finds, best first.
    Adapters,
    /// Benchmarks (timings, never pass/fail).
    Bench {
        #[command(subcommand)]
        what: bench::BenchCommand,
    },
    /// Generate a study package: fair gauge points, label pairs with exact answers,
    /// text trials and practice scenes for each model and view (and, with --images,
    /// every scene rendered in every method).
    Generate(study::GenerateArgs),
    /// Serve the studies of the database to participants (until SIGTERM or ctrl-c).
    Serve(serve::ServeArgs),
    /// Take render jobs from the database (for servers run with --render remote|both),
    /// render them, and keep them in the shared stimulus store (until SIGTERM or ctrl-c).
    Worker(serve::WorkerArgs),
    /// Experimenters' dashboard accounts.
    Admin {
        #[command(subcommand)]
        what: admin::AdminCommand,
        #[arg(long, env = "DATABASE_URL", default_value = DATABASE, global = true)]
        database: String,
    },
    /// Statistics of a trials.csv (as `export trials` writes it): per part × variable ×
    /// method an estimate with its interval, pairwise comparisons with Holm-adjusted p,
    /// omnibus tests and mixed models — the numbers the dashboard shows.
    Analyze(study::AnalyzeArgs),
    /// Tidy CSV of a study's results, streamed from the database.
    Export {
        #[command(subcommand)]
        what: study::ExportCommand,
        #[arg(long, env = "DATABASE_URL", default_value = DATABASE, global = true)]
        database: String,
    },
    /// Print the balanced Latin square (Williams design) for N conditions as a JSON array
    /// of rows of 1-based condition numbers.
    LatinSquare { n: usize },
    /// Studies in the database: import a package, export one, list them.
    Study {
        #[command(subcommand)]
        what: study::StudyCommand,
        /// Database URL: sqlite://FILE (default sqlite://data/diaphane.db) or
        /// postgres://…; DATABASE_URL is read when this is absent.
        #[arg(long, env = "DATABASE_URL", default_value = DATABASE, global = true)]
        database: String,
    },
    /// The stimulus store: collect the stimuli no study refers to any more.
    Stimuli {
        #[command(subcommand)]
        what: stimuli::StimuliCommand,
        #[arg(long, env = "DATABASE_URL", default_value = DATABASE, global = true)]
        database: String,
    },
    /// Build or list the models of models/catalogue.json, or add a model of one's own.
    Models {
        #[command(subcommand)]
        what: models::ModelsCommand,
        /// Database URL (for `models add`): sqlite://FILE (default
        /// sqlite://data/diaphane.db) or postgres://…; DATABASE_URL is read when absent.
        #[arg(long, env = "DATABASE_URL", default_value = DATABASE, global = true)]
        database: String,
    },
}

/// Runs the CLI; returns the process exit code.
pub fn main() -> i32 {
    match run(Cli::parse()) {
        Ok(()) => 0,
        Err(e) => {
            eprintln!("error: {e:#}");
            1
        }
    }
}

fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Render(args) => render::render(args),
        Command::Gallery(args) => render::gallery(args),
        Command::Adapters => render::adapters(),
        Command::Bench { what } => bench::run(what),
        Command::Generate(args) => study::generate(args),
        Command::Serve(args) => serve::serve(args),
        Command::Worker(args) => serve::worker(args),
        Command::Admin { what, database } => admin::run(what, &database),
        Command::Analyze(args) => study::analyze(args),
        Command::Export { what, database } => study::export(what, &database),
        Command::LatinSquare { n } => study::latin_square(n),
        Command::Study { what, database } => study::run(what, &database),
        Command::Models { what, database } => models::run(what, &database),
        Command::Stimuli { what, database } => stimuli::run(what, &database),
    }
}
