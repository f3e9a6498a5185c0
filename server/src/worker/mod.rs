//! The render worker: one thread that owns the GPU renderer and renders stimuli on
//! demand, with a bounded job queue, single flight (identical concurrent requests render
//! once) and a disk cache named by the scene's content hash. A scene that fails (a bad
//! model, a panic in the renderer, a scene beyond the server's limits) fails only its
//! own requests; after a panic the GPU renderer is made afresh; a worker thread that dies
//! is started again by the next request.

use std::collections::HashMap;
use std::collections::VecDeque;
use std::path::PathBuf;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, PoisonError};

use diaphane_renderer::accuracy::{AccuracyCase, AccuracySummary, measure_spec};
use diaphane_renderer::files::write_atomically;
use diaphane_renderer::{Engine, EngineChoice, ModelRoot, Scene, SceneSpec, SharedChooser, StrategyChoice};
use tokio::sync::oneshot;

use crate::store::Store;

mod cache;
pub mod gc;
mod lanes;
mod prerender;
pub mod remote;
mod stimulus;
mod store;
mod thread;

pub use prerender::*;
use thread::*;

pub use lanes::Lane;
use lanes::{Lanes, Refused};

pub use cache::MEMORY_CACHE_BYTES;
use cache::{memory_cache, read_png};
use diaphane_cache::Lru;
use stimulus::Failure;
pub use stimulus::{Compiled, LimitError, MAX_STIMULUS_LAYERS, MAX_STIMULUS_PIXELS, StimulusManifest, check_limits};
pub use store::{StimulusStore, StimulusStoreError, StoredStimulus, is_stimulus_hash};

/// Studio jobs waiting at once, server-wide (beyond them, [`StimulusError::Busy`]): the
/// studio lane is served only when no participant's job waits, so this bounds how stale
/// a queued frame can get, not what a participant waits for.
pub const STUDIO_QUEUE: usize = 8;

/// A studio frame: the encoded image (a still's PNG exactly as the stimulus of the same
/// spec would be), and what it cost and took (its manifest: the path, the layers, the
/// times).
pub struct Frame {
    pub bytes: Vec<u8>,
    pub encoding: FrameEncoding,
    pub manifest: StimulusManifest,
}

/// How a studio frame is encoded: the still as the stimulus's PNG; an interactive frame
/// (while dragging or sliding) lossy, since it is a preview and is replaced on release.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FrameEncoding {
    Png,
    Jpeg { quality: u8 },
}

impl FrameEncoding {
    /// The studio's interactive frames: JPEG at 80, ~1/6 of the PNG's bytes on the
    /// bunny at 256² (6.3 against 39.6 KiB; docs/benchmarks.md, "The studio").
    pub const INTERACTIVE: FrameEncoding = FrameEncoding::Jpeg { quality: 80 };

    pub fn content_type(self) -> &'static str {
        match self {
            FrameEncoding::Png => "image/png",
            FrameEncoding::Jpeg { .. } => "image/jpeg",
        }
    }
}

/// Why a stimulus could not be had.
#[derive(Clone, Debug, PartialEq)]
pub enum StimulusError {
    /// The queue is full: try again later (HTTP 503 with Retry-After).
    Busy,
    /// The scene failed to render; the message says why.
    Failed(String),
    /// This server has no renderer (`serve --render remote`), and the job needs one in
    /// the process (a studio frame, a measurement, an export).
    NoRenderer,
}

type Waiters = Vec<oneshot::Sender<Result<Arc<Vec<u8>>, StimulusError>>>;

/// What a measurement of layer budgets gives ([`measure_spec`]).
pub type Measured = (Vec<AccuracyCase>, AccuracySummary);

enum Job {
    Render {
        hash: String,
        spec: Box<SceneSpec>,
    },
    /// Every layer budget of a stimulus against its complete render (the dashboard's
    /// accuracy/time preview), on the worker's own renderer.
    Measure {
        hash: String,
        spec: Box<SceneSpec>,
        /// Kept by hash for the next request (a study's stimuli; a studio's one-off
        /// specs are not kept, so that they cannot fill the memory).
        remember: bool,
        reply: oneshot::Sender<Result<Arc<Measured>, StimulusError>>,
    },
    /// Both layer strategies measured on a stimulus (`Engine::measure_strategies`):
    /// `study prerender` only, never for a participant's request.
    Calibrate {
        spec: Box<SceneSpec>,
        reply: oneshot::Sender<Result<Option<StrategyChoice>, StimulusError>>,
    },
    /// A studio frame: rendered as a stimulus is, never cached (a studio's specs are
    /// one-offs), answered to its one request.
    Frame {
        spec: Box<SceneSpec>,
        encoding: FrameEncoding,
        reply: oneshot::Sender<Result<Frame, StimulusError>>,
    },
    /// The 2.5D export of a studio view: every layer written into `dir` as
    /// `diaphane render` writes it (`Engine::render_to_dir`, without timings).
    Export {
        spec: Box<SceneSpec>,
        dir: PathBuf,
        reply: oneshot::Sender<Result<(), StimulusError>>,
    },
    /// Holds the worker until told to go on, or until the sender is dropped (tests that
    /// need a job "running" for as long as they say).
    Hold(std::sync::mpsc::Receiver<()>),
    /// Ends the thread as if it had died (tests of the restart).
    Exit,
}

impl Job {
    fn name(&self) -> &'static str {
        match self {
            Job::Render { .. } => "render",
            Job::Measure { .. } => "measure",
            Job::Calibrate { .. } => "calibrate",
            Job::Frame { .. } => "frame",
            Job::Export { .. } => "export",
            Job::Hold(_) => "hold",
            Job::Exit => "exit",
        }
    }
}

/// Jobs the worker remembers having taken, newest last ([`RenderWorker::recent_jobs`]).
const RECENT_JOBS: usize = 64;

/// What the worker threads share with the requests.
struct Shared {
    inflight: Mutex<HashMap<String, Waiters>>,
    /// Budget measurements by stimulus hash (they do not change either).
    /// At most [`MEASURED_KEPT`], the least recently asked for forgotten first.
    measured: Mutex<Lru<String, Arc<Measured>>>,
    /// Encoded PNGs served lately, bounded by [`MEMORY_CACHE_BYTES`]: a cached stimulus
    /// is answered without touching the disk or the database.
    memory: Mutex<Lru<String, axum::body::Bytes>>,
    /// The layer strategies the engine renders `auto` scenes with: filled from the store
    /// and by calibration, kept across engine restarts.
    chooser: SharedChooser,
    /// Stimuli that failed lately, with why (see `recent_failure`).
    failed: Mutex<HashMap<String, (std::time::Instant, String)>>,
    cache_dir: PathBuf,
    /// The store every process shares, behind the disk cache in `cache_dir` (None: the
    /// disk cache is the store, `file://` of `cache_dir`).
    store: Option<StimulusStore>,
    /// The runtime the worker thread writes into `store` on (it is no async thread).
    runtime: Option<tokio::runtime::Handle>,
    /// Stimuli found in `store` rather than rendered.
    fetched: AtomicU64,
    /// Set when participants' stimuli are rendered by worker processes (render jobs).
    remote: std::sync::OnceLock<remote::Remote>,
    /// This worker has no renderer of its own (`serve --render remote`).
    renders_nothing: bool,
    renders: AtomicU64,
    restarts: AtomicU64,
    /// The worker threads started (the live one and any that ended), joined on drop.
    threads: Mutex<Vec<std::thread::JoinHandle<()>>>,
    /// The lane and kind of the jobs taken lately, in the order taken.
    recent: Mutex<VecDeque<(Lane, &'static str)>>,
}

#[derive(Clone)]
pub struct RenderWorker {
    jobs: Arc<Mutex<Arc<Lanes<Job>>>>,
    shared: Arc<Shared>,
    models: Arc<ModelRoot>,
    engine: EngineChoice,
    queue: usize,
    _stop: Arc<StopOnDrop>,
}

/// Dropped with the last clone of a [`RenderWorker`]: ends the worker thread and waits (a
/// few seconds at most) until it has, so that its
/// GPU device is dropped before the process exits: a Vulkan driver torn down at exit
/// under a thread that still holds a device can crash the process (lavapipe does).
struct StopOnDrop {
    jobs: Arc<Mutex<Arc<Lanes<Job>>>>,
    shared: Arc<Shared>,
}

impl Drop for StopOnDrop {
    fn drop(&mut self) {
        if let Ok(jobs) = self.jobs.lock() {
            // Closing drops what waited (their requests fail) and ends the thread after
            // the job it is on.
            jobs.close();
        }
        let deadline = std::time::Instant::now() + std::time::Duration::from_secs(5);
        let threads = std::mem::take(&mut *self.shared.threads.lock().unwrap_or_else(PoisonError::into_inner));
        for t in threads {
            while !t.is_finished() && std::time::Instant::now() < deadline {
                std::thread::sleep(std::time::Duration::from_millis(5));
            }
            if t.is_finished() {
                let _ = t.join();
            }
        }
    }
}

impl RenderWorker {
    /// Starts the worker thread. `queue` bounds the jobs waiting (beyond them,
    /// [`StimulusError::Busy`]).
    /// Fails when the GPU was asked for and no adapter can render: the server then
    /// refuses to start rather than serve stimuli from another renderer under the same
    /// content hashes (pass `--reference` to ray cast on purpose).
    pub fn start(
        models: Arc<ModelRoot>,
        cache_dir: PathBuf,
        queue: usize,
        engine: EngineChoice,
    ) -> Result<RenderWorker, WorkerError> {
        RenderWorker::start_with_store(models, cache_dir, None, queue, engine)
    }

    /// [`RenderWorker::start`] in front of a store shared with other processes: a
    /// stimulus not in `cache_dir` is looked for in `store` before it is rendered, and
    /// every render is written to both. `store` the file store of `cache_dir` itself is
    /// the same as none. Called within a Tokio runtime (the worker thread writes to the
    /// store on it).
    pub fn start_with_store(
        models: Arc<ModelRoot>,
        cache_dir: PathBuf,
        store: Option<StimulusStore>,
        queue: usize,
        engine: EngineChoice,
    ) -> Result<RenderWorker, WorkerError> {
        RenderWorker::make(models, cache_dir, store, queue, Some(engine))
    }

    /// A worker with no renderer (`serve --render remote`): participants' stimuli come
    /// from the shared store or from worker processes through the render jobs of `db`
    /// (Postgres); whatever would need a renderer here (studio frames, measurements,
    /// exports) fails with why.
    pub fn renders_nothing(
        models: Arc<ModelRoot>,
        cache_dir: PathBuf,
        store: StimulusStore,
        db: Store,
    ) -> Result<RenderWorker, WorkerError> {
        let w = RenderWorker::make(models, cache_dir, Some(store), 1, None)?;
        w.render_through_jobs(db)?;
        Ok(w)
    }

    /// From now on, participants' stimuli not in a cache or the store are rendered by
    /// worker processes through the render jobs of `db` (Postgres), not by this worker
    /// (`serve --render both`: this process's renderer then takes jobs as well, and
    /// serves the studio).
    pub fn render_through_jobs(&self, db: Store) -> Result<(), WorkerError> {
        if db.backend() != crate::store::Backend::Postgres {
            return Err(WorkerError::Cache(
                "rendering through jobs (--render remote|both) needs Postgres; SQLite renders in the server (--render local)".into(),
            ));
        }
        if self.shared.store.is_none() {
            return Err(WorkerError::Cache(
                "rendering through jobs needs a stimulus store that other processes share (--stimulus-store postgres or s3://…)".into(),
            ));
        }
        let _ = self.shared.remote.set(remote::Remote::start(db));
        Ok(())
    }

    fn make(
        models: Arc<ModelRoot>,
        cache_dir: PathBuf,
        store: Option<StimulusStore>,
        queue: usize,
        engine: Option<EngineChoice>,
    ) -> Result<RenderWorker, WorkerError> {
        std::fs::create_dir_all(&cache_dir).map_err(|e| WorkerError::Cache(format!("{}: {e}", cache_dir.display())))?;
        let store = store.filter(|s| !s.is_dir(&cache_dir));
        let runtime = match (&store, tokio::runtime::Handle::try_current()) {
            (None, _) => None,
            (Some(_), Ok(h)) => Some(h),
            (Some(s), Err(_)) => {
                return Err(WorkerError::Cache(format!(
                    "the stimulus store {} needs the worker to start within a Tokio runtime",
                    s.describe()
                )));
            }
        };
        let shared = Arc::new(Shared {
            store,
            runtime,
            fetched: AtomicU64::new(0),
            remote: std::sync::OnceLock::new(),
            renders_nothing: engine.is_none(),
            inflight: Mutex::new(HashMap::new()),
            measured: Mutex::new(Lru::new(MEASURED_KEPT)),
            failed: Mutex::new(HashMap::new()),
            chooser: SharedChooser::default(),
            memory: Mutex::new(memory_cache()),
            cache_dir,
            renders: AtomicU64::new(0),
            restarts: AtomicU64::new(0),
            threads: Mutex::new(Vec::new()),
            recent: Mutex::new(VecDeque::new()),
        });
        let jobs = Arc::new(Mutex::new(match &engine {
            Some(engine) => spawn_thread(&shared, &models, engine, queue)?,
            None => {
                let closed = Arc::new(Lanes::new(1, 1));
                closed.close();
                closed
            }
        }));
        let engine = engine.unwrap_or(EngineChoice::Reference);
        Ok(RenderWorker {
            _stop: Arc::new(StopOnDrop {
                jobs: jobs.clone(),
                shared: shared.clone(),
            }),
            jobs,
            shared,
            models,
            engine,
            queue,
        })
    }

    /// How many times a dead worker thread was started again.
    pub fn restarts(&self) -> u64 {
        self.shared.restarts.load(Ordering::Relaxed)
    }

    /// Ends the worker thread as a crash would (for tests of the restart).
    #[doc(hidden)]
    pub fn simulate_crash(&self) {
        let _ = self
            .jobs
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .push(Lane::Participant, Job::Exit);
    }

    /// Holds the worker on a studio-lane job until the returned sender sends or is
    /// dropped: a test's stand-in for the studio job that is running.
    #[doc(hidden)]
    pub async fn hold_studio(&self) -> Result<std::sync::mpsc::Sender<()>, StimulusError> {
        let (tx, rx) = std::sync::mpsc::channel();
        self.enqueue(Lane::Studio, Job::Hold(rx)).await?;
        Ok(tx)
    }

    /// Jobs waiting in each lane now: (participant, studio).
    pub fn waiting(&self) -> (usize, usize) {
        self.jobs.lock().unwrap_or_else(PoisonError::into_inner).waiting()
    }

    /// The lane and kind (`render`, `measure`, `calibrate`, `frame`, `hold`) of the last
    /// jobs the worker took, in the order it took them.
    pub fn recent_jobs(&self) -> Vec<(Lane, &'static str)> {
        self.shared
            .recent
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .iter()
            .copied()
            .collect()
    }

    /// A studio frame of `spec`: rendered as its stimulus would be (the same PNG, byte
    /// for byte), in the studio lane, so that it never goes before a participant's
    /// stimulus. Not cached.
    pub async fn frame(&self, spec: &SceneSpec, encoding: FrameEncoding) -> Result<Frame, StimulusError> {
        check_limits(spec).map_err(|e| StimulusError::Failed(e.to_string()))?;
        let (tx, rx) = oneshot::channel();
        self.enqueue(
            Lane::Studio,
            Job::Frame {
                spec: Box::new(spec.clone()),
                encoding,
                reply: tx,
            },
        )
        .await?;
        reply_within(rx, "the frame").await
    }

    /// Makes the engine render `auto` scenes of these kinds with these strategies (what
    /// the store kept from earlier calibrations).
    pub fn remember_strategies(&self, choices: impl IntoIterator<Item = StrategyChoice>) {
        let mut chooser = self.shared.chooser.lock().unwrap_or_else(PoisonError::into_inner);
        for c in choices {
            chooser.remember(c);
        }
    }

    /// Measures both layer strategies on the stimulus `spec` where its kind has no
    /// choice yet (`Engine::measure_strategies`); the new choice, for the store.
    pub async fn calibrate(&self, spec: &SceneSpec) -> Result<Option<StrategyChoice>, StimulusError> {
        let (tx, rx) = oneshot::channel();
        self.enqueue(
            Lane::Participant,
            Job::Calibrate {
                spec: Box::new(spec.clone()),
                reply: tx,
            },
        )
        .await?;
        reply_within(rx, "the calibration").await
    }

    /// Every layer budget of the stimulus `hash` against its complete render, with the
    /// time of each (measured once per stimulus, then remembered).
    pub async fn measure(&self, hash: &str, spec: &SceneSpec) -> Result<Arc<Measured>, StimulusError> {
        if let Some(m) = self
            .shared
            .measured
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .get(hash)
        {
            return Ok(m.clone());
        }
        let (tx, rx) = oneshot::channel();
        self.enqueue(
            Lane::Participant,
            Job::Measure {
                hash: hash.to_string(),
                spec: Box::new(spec.clone()),
                remember: true,
                reply: tx,
            },
        )
        .await?;
        reply_within(rx, "the measurement").await
    }

    /// [`RenderWorker::measure`] of a studio's spec: in the studio lane (after every
    /// participant's job), not remembered.
    pub async fn measure_for_studio(&self, spec: &SceneSpec) -> Result<Arc<Measured>, StimulusError> {
        check_limits(spec).map_err(|e| StimulusError::Failed(e.to_string()))?;
        let (tx, rx) = oneshot::channel();
        self.enqueue(
            Lane::Studio,
            Job::Measure {
                hash: "studio".into(),
                spec: Box::new(spec.clone()),
                remember: false,
                reply: tx,
            },
        )
        .await?;
        reply_within(rx, "the measurement").await
    }

    /// The 2.5D export of a studio view into `dir` (what `diaphane render` writes: the
    /// composite, every layer, the manifest), in the studio lane.
    pub async fn export_for_studio(&self, spec: &SceneSpec, dir: PathBuf) -> Result<(), StimulusError> {
        check_limits(spec).map_err(|e| StimulusError::Failed(e.to_string()))?;
        let (tx, rx) = oneshot::channel();
        self.enqueue(
            Lane::Studio,
            Job::Export {
                spec: Box::new(spec.clone()),
                dir,
                reply: tx,
            },
        )
        .await?;
        reply_within(rx, "the export").await
    }

    /// Queues a job. A dead thread is started again (off the async threads, with no lock
    /// held while the new renderer is made) and the job queued there.
    async fn enqueue(&self, lane: Lane, job: Job) -> Result<(), StimulusError> {
        if self.shared.renders_nothing {
            return Err(StimulusError::NoRenderer);
        }
        let job = match self.jobs.lock().unwrap_or_else(PoisonError::into_inner).push(lane, job) {
            Ok(()) => return Ok(()),
            Err(Refused::Full(_)) => return Err(StimulusError::Busy),
            Err(Refused::Closed(job)) => job,
        };
        tracing::error!("the render worker had stopped; starting it again");
        let (shared, models, engine, queue) = (
            self.shared.clone(),
            self.models.clone(),
            self.engine.clone(),
            self.queue,
        );
        let fresh = tokio::task::spawn_blocking(move || spawn_thread(&shared, &models, &engine, queue))
            .await
            .map_err(|e| StimulusError::Failed(format!("starting the render worker: {e}")))?
            .map_err(|e| StimulusError::Failed(format!("the render worker could not start again: {e}")))?;
        let mut jobs = self.jobs.lock().unwrap_or_else(PoisonError::into_inner);
        match jobs.push(lane, job) {
            // Another request started it meanwhile: that one stays, ours ends with `fresh`.
            Ok(()) => {
                fresh.close();
                Ok(())
            }
            Err(Refused::Full(_)) => {
                fresh.close();
                Err(StimulusError::Busy)
            }
            Err(Refused::Closed(job)) => {
                *jobs = fresh;
                self.shared.restarts.fetch_add(1, Ordering::Relaxed);
                jobs.push(lane, job).map_err(|_| StimulusError::Busy)
            }
        }
    }

    /// How many stimuli this worker has rendered (cache hits and joined requests do not
    /// count).
    pub fn renders(&self) -> u64 {
        self.shared.renders.load(Ordering::Relaxed)
    }

    pub fn cached_path(&self, hash: &str) -> PathBuf {
        self.shared.cached_path(hash)
    }

    /// The PNG of `hash` if it is cached (in memory, or whole on disk), without rendering:
    /// the fast path of `/stimuli/{hash}.png`, which then needs no database lookup.
    pub async fn cached(&self, hash: &str) -> Option<axum::body::Bytes> {
        if let Some(b) = self
            .shared
            .memory
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .get(hash)
        {
            return Some(b.clone());
        }
        let bytes = match read_png(&self.cached_path(hash)).await {
            Some(b) => axum::body::Bytes::from(b),
            None => self.fetch_from_store(hash).await?,
        };
        self.shared
            .memory
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .insert(hash.to_string(), bytes.clone());
        Some(bytes)
    }

    /// Stimuli this worker found in its shared store instead of rendering them.
    pub fn fetched(&self) -> u64 {
        self.shared.fetched.load(Ordering::Relaxed)
    }

    /// What the worker keeps stimuli in beyond its disk cache, if anything.
    pub fn store(&self) -> Option<&StimulusStore> {
        self.shared.store.as_ref()
    }

    /// Whether the stimulus `hash` is kept (on disk here, or in the shared store),
    /// without rendering it.
    pub async fn is_kept(&self, hash: &str) -> bool {
        read_png(&self.cached_path(hash)).await.is_some() || self.fetch_from_store(hash).await.is_some()
    }

    /// The PNG of `hash` from the shared store, copied into the disk cache for the next
    /// request (a failing store is logged and treated as a miss: the stimulus is then
    /// rendered, which costs time but never a participant's trial).
    async fn fetch_from_store(&self, hash: &str) -> Option<axum::body::Bytes> {
        let store = self.shared.store.as_ref()?;
        let bytes = match store.get(hash).await {
            Ok(Some(b)) => b,
            Ok(None) => return None,
            Err(e) => {
                tracing::warn!("reading {hash} from the stimulus store: {e}");
                return None;
            }
        };
        let manifest = store.manifest(hash).await.ok().flatten();
        let (path, png) = (self.cached_path(hash), bytes.clone());
        let written = tokio::task::spawn_blocking(move || -> Result<(), String> {
            if let Some(m) = manifest {
                write_atomically(&path.with_extension("json"), &m).map_err(|e| e.to_string())?;
            }
            write_atomically(&path, &png).map_err(|e| e.to_string())
        })
        .await
        .map_err(|e| e.to_string())
        .and_then(|r| r);
        if let Err(e) = written {
            tracing::warn!("caching {hash} from the stimulus store on disk: {e}");
        }
        self.shared.fetched.fetch_add(1, Ordering::Relaxed);
        Some(bytes)
    }

    /// The PNG of the stimulus `hash` (rendered from `spec` if it is not cached yet: here,
    /// or by a worker process when this worker renders through jobs).
    pub async fn get(&self, hash: &str, spec: &SceneSpec) -> Result<Arc<Vec<u8>>, StimulusError> {
        if self.shared.remote.get().is_none() {
            return self.render_here(hash, spec).await;
        }
        if let Some(bytes) = read_png(&self.cached_path(hash)).await {
            return Ok(Arc::new(bytes));
        }
        self.render_remotely(hash, spec).await
    }

    /// [`RenderWorker::get`] rendered by this worker's own renderer if it is not kept
    /// (what `diaphane worker` does with a job).
    pub async fn render_here(&self, hash: &str, spec: &SceneSpec) -> Result<Arc<Vec<u8>>, StimulusError> {
        if let Some(why) = self.shared.recent_failure(hash) {
            return Err(StimulusError::Failed(why));
        }
        let path = self.cached_path(hash);
        if let Some(bytes) = read_png(&path).await {
            return Ok(Arc::new(bytes));
        }
        if let Some(bytes) = self.fetch_from_store(hash).await {
            return Ok(Arc::new(bytes.to_vec()));
        }
        let (tx, rx) = oneshot::channel();
        enum Next {
            Disk,
            Wait,
            Enqueue,
        }
        // Decide under the lock, act after it (no guard may live across an await).
        let next = {
            let mut inflight = self.shared.inflight.lock().unwrap_or_else(PoisonError::into_inner);
            // The worker writes the file before it takes the waiters out of the map: a
            // render that finished since the read above is on disk now.
            if !inflight.contains_key(hash) && path.exists() {
                Next::Disk
            } else if let Some(waiters) = inflight.get_mut(hash) {
                waiters.push(tx);
                Next::Wait
            } else {
                inflight.insert(hash.to_string(), vec![tx]);
                Next::Enqueue
            }
        };
        match next {
            Next::Disk => {
                return read_png(&path)
                    .await
                    .map(Arc::new)
                    .ok_or_else(|| StimulusError::Failed(format!("reading {}", path.display())));
            }
            Next::Wait => {}
            Next::Enqueue => {
                let job = Job::Render {
                    hash: hash.to_string(),
                    spec: Box::new(spec.clone()),
                };
                if let Err(e) = self.enqueue(Lane::Participant, job).await {
                    // Everyone who joined this request in the meantime hears the same.
                    let waiters = self
                        .shared
                        .inflight
                        .lock()
                        .unwrap_or_else(PoisonError::into_inner)
                        .remove(hash);
                    for w in waiters.unwrap_or_default() {
                        let _ = w.send(Err(e.clone()));
                    }
                }
            }
        }
        match tokio::time::timeout(JOB_TIMEOUT, rx).await {
            Ok(Ok(r)) => r,
            Ok(Err(_)) => Err(StimulusError::Failed("the render worker dropped the job".into())),
            Err(_) => Err(StimulusError::Failed("the render took too long".into())),
        }
    }
}

impl Shared {
    fn cached_path(&self, hash: &str) -> PathBuf {
        self.cache_dir.join(format!("{hash}.png"))
    }

    /// Why this stimulus failed, if it did within [`FAILURE_MEMORY`]: a broken scene is
    /// not rendered again for every retry of every participant.
    fn recent_failure(&self, hash: &str) -> Option<String> {
        let failed = self.failed.lock().unwrap_or_else(PoisonError::into_inner);
        failed
            .get(hash)
            .filter(|(when, _)| when.elapsed() < FAILURE_MEMORY)
            .map(|(_, why)| why.clone())
    }

    /// Writes a render into the shared store, if there is one (on the worker thread,
    /// before its waiters hear of it: another process that asks next finds it). A store
    /// that fails is logged: this process has the stimulus on disk, and another one
    /// renders it again.
    fn keep_in_store(&self, hash: &str, png: &[u8], manifest: &[u8]) {
        let (Some(store), Some(runtime)) = (&self.store, &self.runtime) else {
            return;
        };
        if let Err(e) = runtime.block_on(store.put(hash, png, manifest)) {
            tracing::warn!("keeping {hash} in the stimulus store: {e}");
        }
    }

    /// Fails every request still waiting (the thread is stopping).
    fn fail_pending(&self, why: &str) {
        let pending: Vec<Waiters> = match self.inflight.lock() {
            Ok(mut m) => m.drain().map(|(_, w)| w).collect(),
            Err(poisoned) => poisoned.into_inner().drain().map(|(_, w)| w).collect(),
        };
        for w in pending.into_iter().flatten() {
            let _ = w.send(Err(StimulusError::Failed(why.into())));
        }
    }
}

/// How long a request waits for its render or measurement before it gives up.
pub const JOB_TIMEOUT: std::time::Duration = std::time::Duration::from_secs(300);
/// Stimuli whose budget measurement is remembered (each a few hundred bytes: every
/// stimulus of a few large studies).
pub const MEASURED_KEPT: usize = 4096;

/// How long a failed stimulus is answered from memory before it is tried again.
pub const FAILURE_MEMORY: std::time::Duration = std::time::Duration::from_secs(60);

/// Why a render worker could not start.
#[derive(Debug, thiserror::Error)]
pub enum WorkerError {
    #[error("the render cache: {0}")]
    Cache(String),
    #[error("the render worker has no GPU: {0} (or pass --reference to ray cast on the CPU)")]
    NoGpu(diaphane_renderer::RenderError),
    #[error("the render worker could not start: {0}")]
    Thread(String),
}
