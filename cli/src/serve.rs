//! `serve`.

use std::path::PathBuf;
use std::sync::Arc;

use anyhow::Result;
use clap::Args;
use diaphane_renderer::{AdapterChoice, EngineChoice, ModelRoot};
use diaphane_server::http::{AppState, ServerOptions};
use diaphane_server::store::Store;
use diaphane_server::worker::remote::{RenderMode, WorkerLoop, take_jobs};
use diaphane_server::worker::{RenderWorker, StimulusStore};

#[derive(Args)]
pub struct ServeArgs {
    #[arg(long, default_value = "127.0.0.1:8080")]
    addr: std::net::SocketAddr,
    /// Database URL (see `study --help`).
    #[arg(long, env = "DATABASE_URL", default_value = crate::DATABASE)]
    database: String,
    #[command(flatten)]
    stimuli: StimulusArgs,
    /// Where participants' stimuli are rendered: local (in this process, the default),
    /// remote (by `diaphane worker` processes through the database's render jobs; this
    /// process renders nothing) or both (through the jobs, and this process takes jobs
    /// too). remote and both need Postgres and a shared --stimulus-store.
    #[arg(long, env = "DIAPHANE_RENDER", default_value = "local", value_parser = ["local", "remote", "both"])]
    render: String,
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
    /// Behind one reverse proxy: take the client's address (for the login limits and
    /// the per-client request limit) from the last X-Forwarded-For entry it appends;
    /// connections are then not capped per address (they all come from the proxy).
    #[arg(long, env = "DIAPHANE_TRUST_FORWARDED_FOR")]
    trust_forwarded_for: bool,
    /// Import the demo study (studies/demo under the model root) and open it, when it is
    /// not in the database yet; a demo that exists is left as it is (a closed demo is
    /// never reopened). Off unless asked for (DIAPHANE_DEMO=1 in the compose file).
    #[arg(long, env = "DIAPHANE_DEMO")]
    demo: bool,
}

/// Where stimuli are rendered from and kept: what `serve` and `study prerender` share.
#[derive(Args)]
pub struct StimulusArgs {
    #[arg(long, default_value = ".")]
    pub model_root: PathBuf,
    /// Where rendered stimuli are cached on this machine (by content hash): the store
    /// itself unless --stimulus-store names another, then the disk cache in front of it.
    #[arg(long, default_value = "data/stimuli")]
    pub cache: PathBuf,
    /// The store every server process shares: file://DIR (default: file:// of --cache),
    /// postgres (the study database's table; Postgres only) or s3://BUCKET/PREFIX
    /// (credentials, region and endpoint from AWS_* variables). See docs/study-server.md,
    /// "Deployment".
    #[arg(long, env = "DIAPHANE_STIMULUS_STORE")]
    pub stimulus_store: Option<String>,
}

impl StimulusArgs {
    /// The store `--stimulus-store` names, or the file store of `--cache`.
    pub fn open(&self, store: &Store) -> Result<StimulusStore> {
        open_stimulus_store(self.stimulus_store.as_deref(), &self.cache, store)
    }
}

/// `serve --demo`: the demo imported and opened once, never reopened.
async fn import_demo(store: &Store, model_root: &std::path::Path) -> Result<()> {
    use diaphane_server::store::{Holds, StudyStatus};
    let package = diaphane_server::package::read_package(&model_root.join("studies/demo"))?;
    match store.holds(&package).await? {
        Holds::Absent => {
            diaphane_server::package::verify_against_models(&package, &ModelRoot::new(model_root))?;
            store.import(&package).await?;
            store.set_status(&package.slug, StudyStatus::Open).await?;
            tracing::info!("imported and opened the demo study {:?}", package.slug);
        }
        Holds::Same | Holds::Different => {
            let study = store.study(&package.slug).await?;
            tracing::info!(
                "the demo study {:?} exists ({}): left as it is",
                package.slug,
                study.status.as_str()
            );
        }
    }
    Ok(())
}

/// Re-reads the layer strategies every [`STRATEGY_REFRESH`], so that a measurement made
/// by one process (a prerender, another server) reaches every process while it runs.
pub fn refresh_strategies(store: &Store, worker: &RenderWorker) {
    let (store, worker) = (store.clone(), worker.clone());
    tokio::spawn(async move {
        loop {
            tokio::time::sleep(STRATEGY_REFRESH).await;
            match store.strategy_choices().await {
                Ok(c) => worker.remember_strategies(c),
                Err(e) => tracing::warn!("re-reading the layer strategies: {e}"),
            }
        }
    });
}

/// How often each process re-reads the layer strategies.
pub const STRATEGY_REFRESH: std::time::Duration = std::time::Duration::from_secs(30);

/// This process's name in the render jobs: host name and process id.
pub fn worker_id() -> String {
    let host = std::fs::read_to_string("/proc/sys/kernel/hostname").unwrap_or_else(|_| "host".into());
    format!("{}:{}", host.trim(), std::process::id())
}

/// The stimulus store `url` names (`--stimulus-store`), or the file store of `cache`.
pub fn open_stimulus_store(url: Option<&str>, cache: &std::path::Path, store: &Store) -> Result<StimulusStore> {
    Ok(match url {
        Some(url) => StimulusStore::open(url, store)?,
        None => StimulusStore::File(cache.to_path_buf()),
    })
}

/// The engine a server or a prerender renders with.
pub fn engine_choice(reference: bool) -> EngineChoice {
    if reference {
        EngineChoice::Reference
    } else {
        EngineChoice::Gpu(AdapterChoice::from_env())
    }
}

pub fn serve(a: ServeArgs) -> Result<()> {
    let runtime = tokio::runtime::Builder::new_multi_thread().enable_all().build()?;
    runtime.block_on(async {
        let store = Store::open(&a.database).await?;
        if a.demo {
            import_demo(&store, &a.stimuli.model_root).await?;
        }
        let models = Arc::new(ModelRoot::new(&a.stimuli.model_root));
        let stimuli = a.stimuli.open(&store)?;
        let cache = a.stimuli.cache;
        tracing::info!(
            "stimuli kept in {}, cached on disk in {}",
            stimuli.describe(),
            cache.display()
        );
        let mode = RenderMode::parse(&a.render).expect("clap checked it");
        let worker = match mode {
            RenderMode::Remote => RenderWorker::renders_nothing(models.clone(), cache, stimuli, store.clone())?,
            RenderMode::Local | RenderMode::Both => RenderWorker::start_with_store(
                models.clone(),
                cache,
                Some(stimuli),
                a.queue,
                engine_choice(a.reference),
            )?,
        };
        if mode == RenderMode::Both {
            worker.render_through_jobs(store.clone())?;
            let (store, worker) = (store.clone(), worker.clone());
            tokio::spawn(async move {
                let options = WorkerLoop {
                    id: worker_id(),
                    lease: std::time::Duration::from_secs(30),
                };
                if let Err(e) = take_jobs(&store, &worker, &options, std::future::pending()).await {
                    tracing::error!("this server stopped taking render jobs: {e}");
                }
            });
        }
        // The layer strategies `study prerender` measured: no request measures one; and
        // what another process measures reaches this one within a refresh.
        worker.remember_strategies(store.strategy_choices().await?);
        refresh_strategies(&store, &worker);
        let options = ServerOptions {
            secure_cookies: a.secure_cookies,
            trust_forwarded_for: a.trust_forwarded_for,
            ..ServerOptions::default()
        };
        let state = AppState::with_options(store.clone(), models, worker, options);
        // The open studies' plans, computed while the server already accepts (its
        // /healthz says "warming" meanwhile): a restart under load is not a stampede.
        diaphane_server::http::plans::spawn_warming(&state);
        let result = diaphane_server::http::serve(a.addr, state).await;
        store.close().await;
        Ok(result?)
    })
}

#[derive(Args)]
pub struct WorkerArgs {
    /// The study database (Postgres: the render jobs are there).
    #[arg(long, env = "DATABASE_URL")]
    database: String,
    /// The store the web processes read (postgres or s3://…; as `serve --stimulus-store`).
    #[arg(long, env = "DIAPHANE_STIMULUS_STORE")]
    stimulus_store: String,
    /// This machine's disk cache.
    #[arg(long, default_value = "data/stimuli")]
    cache: PathBuf,
    #[arg(long, default_value = ".")]
    model_root: PathBuf,
    /// Render with the exact CPU ray caster instead of the GPU.
    #[arg(long)]
    reference: bool,
    /// This worker's name in the jobs table (default: host name and process id).
    #[arg(long)]
    id: Option<String>,
    /// How long a job stays this worker's without a renewal (renewed every third of
    /// it while rendering); a job of a worker that died is taken again after it.
    #[arg(long, default_value_t = 30)]
    lease_seconds: u64,
}

/// `diaphane worker`: takes render jobs until SIGTERM or ctrl-c.
pub fn worker(a: WorkerArgs) -> Result<()> {
    let runtime = tokio::runtime::Builder::new_multi_thread().enable_all().build()?;
    runtime.block_on(async {
        let store = Store::open(&a.database).await?;
        if store.backend() != diaphane_server::store::Backend::Postgres {
            anyhow::bail!(
                "diaphane worker takes render jobs from Postgres; a SQLite server renders in its own process"
            );
        }
        let stimuli = StimulusStore::open(&a.stimulus_store, &store)?;
        if stimuli.is_dir(&a.cache) {
            anyhow::bail!(
                "--stimulus-store is --cache itself: the web processes would not see what this worker renders"
            );
        }
        let models = Arc::new(ModelRoot::new(&a.model_root));
        let worker =
            RenderWorker::start_with_store(models, a.cache, Some(stimuli.clone()), 4, engine_choice(a.reference))?;
        worker.remember_strategies(store.strategy_choices().await?);
        refresh_strategies(&store, &worker);
        let options = WorkerLoop {
            id: a.id.unwrap_or_else(worker_id),
            lease: std::time::Duration::from_secs(a.lease_seconds.max(1)),
        };
        tracing::info!(
            "render worker {} taking jobs, storing in {}",
            options.id,
            stimuli.describe()
        );
        let stop = async {
            let mut term =
                tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()).expect("SIGTERM handler");
            tokio::select! {
                _ = tokio::signal::ctrl_c() => {}
                _ = term.recv() => {}
            }
        };
        let done = take_jobs(&store, &worker, &options, stop).await?;
        tracing::info!("render worker {} stopping after {done} jobs", options.id);
        store.close().await;
        Ok(())
    })
}
