//! The render worker: one thread that owns the GPU renderer and renders stimuli on
//! demand, with a bounded job queue, single flight (identical concurrent requests render
//! once) and a disk cache named by the scene's content hash. A scene that fails (a bad
//! model, a panic in the renderer, a scene beyond the server's limits) fails only its
//! own requests; after a panic the GPU renderer is made afresh; a worker thread that dies
//! is started again by the next request.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, SyncSender, TrySendError, sync_channel};
use std::sync::{Arc, Mutex};

use diaphane_renderer::spec::LayerStrategy;
use diaphane_renderer::{AdapterChoice, Capture, GpuRenderer, ModelRoot, Reference, Scene, SceneSpec, export};
use tokio::sync::oneshot;

/// Why a stimulus could not be had.
#[derive(Clone, Debug, PartialEq)]
pub enum StimulusError {
    /// The queue is full: try again later (HTTP 503 with Retry-After).
    Busy,
    /// The scene failed to render; the message says why.
    Failed(String),
}

type Waiters = Vec<oneshot::Sender<Result<Arc<Vec<u8>>, StimulusError>>>;

/// What a measurement of layer budgets gives (`crate::accuracy`).
pub type Measured = (Vec<crate::accuracy::AccuracyCase>, crate::accuracy::AccuracySummary);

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
        reply: oneshot::Sender<Result<Arc<Measured>, StimulusError>>,
    },
    /// Ends the thread as if it had died (tests of the restart).
    Exit,
}

/// The largest stimulus the server renders: a side of 2048 pixels and 64 layers (the
/// layer stack of such a scene is about 1.3 GiB); a package scene beyond it is refused
/// at import, and the worker refuses it too.
pub const MAX_STIMULUS_PIXELS: u64 = 2048 * 2048;
pub const MAX_STIMULUS_LAYERS: u32 = 64;

/// Whether the server renders this scene (`MAX_STIMULUS_*`).
pub fn check_limits(spec: &SceneSpec) -> Result<(), String> {
    let [w, h] = spec.size;
    if u64::from(w) * u64::from(h) > MAX_STIMULUS_PIXELS {
        return Err(format!(
            "the scene is {w} × {h} pixels; the server renders at most {MAX_STIMULUS_PIXELS} pixels (2048 × 2048)"
        ));
    }
    if let Some(layers) = spec.layers.max
        && layers > MAX_STIMULUS_LAYERS
    {
        return Err(format!(
            "the scene asks for {layers} layers; the server renders at most {MAX_STIMULUS_LAYERS}"
        ));
    }
    Ok(())
}

/// What the worker threads share with the requests.
struct Shared {
    inflight: Mutex<HashMap<String, Waiters>>,
    /// Budget measurements by stimulus hash (they do not change either).
    measured: Mutex<HashMap<String, Arc<Measured>>>,
    /// Encoded PNGs served lately, bounded by [`MEMORY_CACHE_BYTES`]: a cached stimulus
    /// is answered without touching the disk or the database.
    memory: Mutex<MemoryCache>,
    /// Stimuli that failed lately, with why (see `recent_failure`).
    failed: Mutex<HashMap<String, (std::time::Instant, String)>>,
    cache_dir: PathBuf,
    renders: AtomicU64,
    restarts: AtomicU64,
    /// The worker threads started (the live one and any that ended), joined on drop.
    threads: Mutex<Vec<std::thread::JoinHandle<()>>>,
}

#[derive(Clone)]
pub struct RenderWorker {
    jobs: Arc<Mutex<SyncSender<Job>>>,
    shared: Arc<Shared>,
    models: Arc<ModelRoot>,
    engine: Engine,
    queue: usize,
    _stop: Arc<StopOnDrop>,
}

/// Dropped with the last clone of a [`RenderWorker`]: ends the worker thread and waits (a
/// few seconds at most) until it has, so that its
/// GPU device is dropped before the process exits: a Vulkan driver torn down at exit
/// under a thread that still holds a device can crash the process (lavapipe does).
struct StopOnDrop {
    jobs: Arc<Mutex<SyncSender<Job>>>,
    shared: Arc<Shared>,
}

impl Drop for StopOnDrop {
    fn drop(&mut self) {
        if let Ok(jobs) = self.jobs.lock() {
            let _ = jobs.try_send(Job::Exit);
        }
        let deadline = std::time::Instant::now() + std::time::Duration::from_secs(5);
        let threads = std::mem::take(&mut *self.shared.threads.lock().unwrap_or_else(|e| e.into_inner()));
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

/// Which renderer the worker uses.
#[derive(Clone, Debug)]
pub enum Engine {
    /// The GPU (`DIAPHANE_ADAPTER` picks it; lavapipe without a GPU).
    Gpu(AdapterChoice),
    /// The exact CPU ray caster (no adapter needed).
    Reference,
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
        engine: Engine,
    ) -> anyhow::Result<RenderWorker> {
        std::fs::create_dir_all(&cache_dir)?;
        let shared = Arc::new(Shared {
            inflight: Mutex::new(HashMap::new()),
            measured: Mutex::new(HashMap::new()),
            failed: Mutex::new(HashMap::new()),
            memory: Mutex::new(MemoryCache::default()),
            cache_dir,
            renders: AtomicU64::new(0),
            restarts: AtomicU64::new(0),
            threads: Mutex::new(Vec::new()),
        });
        let jobs = Arc::new(Mutex::new(spawn_thread(&shared, &models, &engine, queue)?));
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
        let _ = self.jobs.lock().expect("jobs poisoned").send(Job::Exit);
    }

    /// Every layer budget of the stimulus `hash` against its complete render, with the
    /// time of each (measured once per stimulus, then remembered).
    pub async fn measure(&self, hash: &str, spec: &SceneSpec) -> Result<Arc<Measured>, StimulusError> {
        if let Some(m) = self.shared.measured.lock().expect("measured poisoned").get(hash) {
            return Ok(m.clone());
        }
        let (tx, rx) = oneshot::channel();
        self.enqueue(Job::Measure {
            hash: hash.to_string(),
            spec: Box::new(spec.clone()),
            reply: tx,
        })
        .await?;
        match tokio::time::timeout(JOB_TIMEOUT, rx).await {
            Ok(Ok(r)) => r,
            Ok(Err(_)) => Err(StimulusError::Failed("the render worker dropped the job".into())),
            Err(_) => Err(StimulusError::Failed("the measurement took too long".into())),
        }
    }

    /// Queues a job. A dead thread is started again (off the async threads, with no lock
    /// held while the new renderer is made) and the job queued there.
    async fn enqueue(&self, job: Job) -> Result<(), StimulusError> {
        let job = match self.jobs.lock().expect("jobs poisoned").try_send(job) {
            Ok(()) => return Ok(()),
            Err(TrySendError::Full(_)) => return Err(StimulusError::Busy),
            Err(TrySendError::Disconnected(job)) => job,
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
        let mut jobs = self.jobs.lock().expect("jobs poisoned");
        match jobs.try_send(job) {
            // Another request started it meanwhile: that one stays, ours ends with `fresh`.
            Ok(()) => Ok(()),
            Err(TrySendError::Full(_)) => Err(StimulusError::Busy),
            Err(TrySendError::Disconnected(job)) => {
                *jobs = fresh;
                self.shared.restarts.fetch_add(1, Ordering::Relaxed);
                jobs.try_send(job).map_err(|_| StimulusError::Busy)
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
            .expect("memory cache poisoned")
            .files
            .get(hash)
        {
            return Some(b.clone());
        }
        let bytes = axum::body::Bytes::from(read_png(&self.cached_path(hash)).await?);
        self.shared
            .memory
            .lock()
            .expect("memory cache poisoned")
            .insert(hash, bytes.clone());
        Some(bytes)
    }

    /// The PNG of the stimulus `hash` (rendered from `spec` if it is not cached yet).
    pub async fn get(&self, hash: &str, spec: &SceneSpec) -> Result<Arc<Vec<u8>>, StimulusError> {
        if let Some(why) = self.shared.recent_failure(hash) {
            return Err(StimulusError::Failed(why));
        }
        let path = self.cached_path(hash);
        if let Some(bytes) = read_png(&path).await {
            return Ok(Arc::new(bytes));
        }
        let (tx, rx) = oneshot::channel();
        enum Next {
            Disk,
            Wait,
            Enqueue,
        }
        // Decide under the lock, act after it (no guard may live across an await).
        let next = {
            let mut inflight = self.shared.inflight.lock().expect("inflight map poisoned");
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
                if let Err(e) = self.enqueue(job).await {
                    // Everyone who joined this request in the meantime hears the same.
                    let waiters = self.shared.inflight.lock().expect("inflight map poisoned").remove(hash);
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
        let failed = self.failed.lock().expect("failed map poisoned");
        failed
            .get(hash)
            .filter(|(when, _)| when.elapsed() < FAILURE_MEMORY)
            .map(|(_, why)| why.clone())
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

/// The most bytes of PNGs kept in memory (a demo study's 88 stimuli take about 3 MiB).
pub const MEMORY_CACHE_BYTES: usize = 256 << 20;

/// PNGs by hash, dropping the oldest inserted when full.
#[derive(Default)]
struct MemoryCache {
    files: HashMap<String, axum::body::Bytes>,
    order: std::collections::VecDeque<String>,
    bytes: usize,
}

impl MemoryCache {
    fn insert(&mut self, hash: &str, png: axum::body::Bytes) {
        if png.len() > MEMORY_CACHE_BYTES || self.files.contains_key(hash) {
            return;
        }
        while self.bytes + png.len() > MEMORY_CACHE_BYTES {
            let Some(old) = self.order.pop_front() else { break };
            if let Some(b) = self.files.remove(&old) {
                self.bytes -= b.len();
            }
        }
        self.bytes += png.len();
        self.order.push_back(hash.to_string());
        self.files.insert(hash.to_string(), png);
    }
}

/// How long a request waits for its render or measurement before it gives up.
pub const JOB_TIMEOUT: std::time::Duration = std::time::Duration::from_secs(300);
/// How long a failed stimulus is answered from memory before it is tried again.
pub const FAILURE_MEMORY: std::time::Duration = std::time::Duration::from_secs(60);

/// The worker thread's queue while it runs; when the thread ends — by request, or by a
/// panic that escaped — the queue is closed first (nothing more can be sent into it) and
/// then every waiting request is failed, so that none waits for ever.
struct Stopping<'a> {
    shared: &'a Shared,
    rx: Option<Receiver<Job>>,
}

impl Drop for Stopping<'_> {
    fn drop(&mut self) {
        drop(self.rx.take());
        self.shared.fail_pending("the render worker stopped; try again");
    }
}

/// A cached PNG, if it is there and whole (a file cut short by a crash is removed).
async fn read_png(path: &Path) -> Option<Vec<u8>> {
    let bytes = tokio::fs::read(path).await.ok()?;
    if bytes.len() > 8 && bytes.starts_with(b"\x89PNG\r\n\x1a\n") && bytes.ends_with(b"IEND\xaeB`\x82") {
        Some(bytes)
    } else {
        let _ = tokio::fs::remove_file(path).await;
        None
    }
}

/// Starts a worker thread with its own renderer; returns its queue once the renderer is
/// made (or why it could not be).
fn spawn_thread(
    shared: &Arc<Shared>,
    models: &Arc<ModelRoot>,
    engine: &Engine,
    queue: usize,
) -> anyhow::Result<SyncSender<Job>> {
    let (tx, rx) = sync_channel::<Job>(queue.max(1));
    let (ready_tx, ready_rx) = std::sync::mpsc::channel::<Result<(), String>>();
    let (shared, models, engine) = (shared.clone(), models.clone(), engine.clone());
    let thread_shared = shared.clone();
    let handle = std::thread::Builder::new()
        .name("render-worker".into())
        .spawn(move || {
            let shared = thread_shared;
            // The device is made and used on this thread only.
            let gpu = match make_gpu(&engine) {
                Ok(g) => g,
                Err(e) => {
                    let _ = ready_tx.send(Err(e));
                    return;
                }
            };
            let _ = ready_tx.send(Ok(()));
            run(&shared, rx, &models, &engine, gpu)
        })?;
    shared.threads.lock().expect("threads poisoned").push(handle);
    match ready_rx.recv() {
        Ok(Ok(())) => Ok(tx),
        Ok(Err(e)) => {
            anyhow::bail!("the render worker has no GPU: {e} (or pass --reference to ray cast on the CPU)")
        }
        Err(_) => anyhow::bail!("the render worker stopped while starting"),
    }
}

fn make_gpu(engine: &Engine) -> Result<Option<GpuRenderer>, String> {
    match engine {
        Engine::Gpu(choice) => {
            let g = GpuRenderer::new(choice).map_err(|e| e.to_string())?;
            tracing::info!("render worker on {}", g.adapter().label());
            Ok(Some(g))
        }
        Engine::Reference => Ok(None),
    }
}

fn run(shared: &Shared, rx: Receiver<Job>, models: &ModelRoot, engine: &Engine, mut gpu: Option<GpuRenderer>) {
    let stopping = Stopping { shared, rx: Some(rx) };
    let mut chooser = StrategyChooser::default();
    while let Some(Ok(job)) = stopping.rx.as_ref().map(Receiver::recv) {
        let (hash, spec) = match job {
            Job::Render { hash, spec } => (hash, spec),
            Job::Measure { hash, spec, reply } => {
                let measured = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                    check_limits(&spec)?;
                    let engine = match &gpu {
                        Some(g) => crate::render::Engine::Gpu(g),
                        None => crate::render::Engine::Reference,
                    };
                    crate::accuracy::measure_spec(
                        &engine,
                        models,
                        &hash,
                        spec.method.map(|m| m.name()).unwrap_or(""),
                        &spec,
                        1,
                    )
                    .map_err(|e| format!("{e:#}"))?
                    .ok_or_else(|| "the scene is deeper than the largest layer budget".to_string())
                }))
                .unwrap_or_else(|_| Err("the renderer panicked on this scene".into()))
                .map(Arc::new);
                if let Ok(m) = &measured {
                    shared
                        .measured
                        .lock()
                        .expect("measured poisoned")
                        .insert(hash, m.clone());
                }
                let _ = reply.send(measured.map_err(StimulusError::Failed));
                continue;
            }
            Job::Exit => {
                tracing::warn!("render worker exiting on request");
                return;
            }
        };
        // A panic in a render (a bug, a lost device) fails this stimulus, answers its
        // waiters and leaves the worker running for the next, with a renderer made
        // afresh (the old device may be in any state).
        let rendered = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            check_limits(&spec).and_then(|()| render_png(&spec, models, gpu.as_ref(), &mut chooser))
        }));
        let panicked = rendered.is_err();
        // After a panic or a lost device (the adapter reset or went away), the next
        // render gets a new device; this one fails with the reason.
        if (panicked || gpu.as_ref().is_some_and(GpuRenderer::is_lost)) && gpu.is_some() {
            match std::panic::catch_unwind(|| make_gpu(engine)) {
                Ok(Ok(g)) => gpu = g,
                Ok(Err(e)) => tracing::error!("making the GPU renderer again: {e}"),
                Err(_) => tracing::error!("making the GPU renderer again panicked"),
            }
        }
        let result = rendered
            .unwrap_or_else(|_| Err("the renderer panicked on this scene".into()))
            .and_then(|(png, manifest)| {
                // The manifest first: a PNG in the cache always has its manifest beside it.
                let json = serde_json::to_vec_pretty(&manifest).expect("manifest serialises");
                write_atomically(&shared.cached_path(&hash).with_extension("json"), &json)?;
                write_atomically(&shared.cached_path(&hash), &png).map(|()| png)
            });
        match &result {
            Ok(_) => {
                shared.renders.fetch_add(1, Ordering::Relaxed);
                shared.failed.lock().expect("failed map poisoned").remove(&hash);
            }
            Err(why) => {
                shared
                    .failed
                    .lock()
                    .expect("failed map poisoned")
                    .insert(hash.clone(), (std::time::Instant::now(), why.clone()));
            }
        }
        let result = result.map(Arc::new).map_err(StimulusError::Failed);
        if let Err(StimulusError::Failed(e)) = &result {
            tracing::warn!("stimulus {hash} failed: {e}");
        }
        let waiters = shared
            .inflight
            .lock()
            .expect("inflight map poisoned")
            .remove(&hash)
            .unwrap_or_default();
        for w in waiters {
            let _ = w.send(result.clone());
        }
    }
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
}

/// Picks, for `layers.strategy: "auto"`, the layer strategy measured cheapest on this
/// worker's adapter for scenes like this one (same model, size and layer budget: what the
/// cost depends on). Both strategies are exact (the renderer's tests hold them to each
/// other bit for bit), so trying each once per kind of scene costs time only; a study's
/// stimuli share models and sizes, so the choice is learnt within its first few renders.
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

fn render_png(
    spec: &SceneSpec,
    models: &ModelRoot,
    gpu: Option<&GpuRenderer>,
    chooser: &mut StrategyChooser,
) -> Result<(Vec<u8>, StimulusManifest), String> {
    let mut scene = Scene::resolve(spec.clone(), models).map_err(|e| e.to_string())?;
    let (w, h) = (scene.width(), scene.height());
    let start = std::time::Instant::now();
    let (rgba, renderer, layer_stats) = match gpu {
        Some(g) => {
            // Decided here, after the content hash was taken: the strategy changes the
            // cost, never the image.
            let chosen =
                (spec.layers.strategy == LayerStrategy::Auto && g.has_fragment_lists()).then(|| chooser.choose(&scene));
            if let Some((strategy, _)) = &chosen {
                scene.spec.layers.strategy = *strategy;
            }
            let img = match g.render(&scene, Capture::default()) {
                // Lists beyond their bounds: peel, as `auto` would have.
                Err(diaphane_renderer::RenderError::Limit(why))
                    if chosen.as_ref().is_some_and(|(s, _)| *s == LayerStrategy::FragmentList) =>
                {
                    scene.spec.layers.strategy = LayerStrategy::DepthPeeling;
                    let mut img = g.render(&scene, Capture::default()).map_err(|e| e.to_string())?;
                    img.strategy_note = Some(why);
                    img
                }
                other => other.map_err(|e| e.to_string())?,
            };
            if let Some((asked, why)) = chosen {
                chooser.record(&scene, asked, img.strategy, start.elapsed().as_secs_f64() * 1e3);
                let mut info = export::RendererInfo::gpu(&img, g.adapter());
                info.strategy_note = Some(img.strategy_note.clone().unwrap_or(why));
                (img.composite_rgba8, info, img.stats)
            } else {
                let info = export::RendererInfo::gpu(&img, g.adapter());
                (img.composite_rgba8, info, img.stats)
            }
        }
        None => {
            let img = Reference::new(&scene).render().map_err(|e| e.to_string())?;
            let info = export::RendererInfo {
                strategy: "cpu-reference".into(),
                strategy_note: None,
                adapter: None,
            };
            (img.composite_rgba8, info, img.stats)
        }
    };
    let render_ms = start.elapsed().as_secs_f64() * 1e3;
    let start = std::time::Instant::now();
    let png = export::png_bytes(&rgba, w, h).map_err(|e| e.to_string())?;
    let manifest = StimulusManifest {
        renderer_version: diaphane_renderer::VERSION,
        scene_hash: scene.content_hash.clone(),
        renderer,
        layer_stats,
        render_ms,
        encode_ms: start.elapsed().as_secs_f64() * 1e3,
    };
    Ok((png, manifest))
}

/// Written beside and renamed, the data synced first: after a crash or a power loss the
/// cache holds the whole file or none (and `read_png` drops one cut short anyway).
fn write_atomically(path: &Path, bytes: &[u8]) -> Result<(), String> {
    use std::io::Write;
    let mut name = path.file_name().unwrap_or_default().to_os_string();
    name.push(format!(".tmp{}", std::process::id()));
    let tmp = path.with_file_name(name);
    let mut f = std::fs::File::create(&tmp).map_err(|e| format!("writing {}: {e}", tmp.display()))?;
    f.write_all(bytes)
        .and_then(|()| f.sync_all())
        .map_err(|e| format!("writing {}: {e}", tmp.display()))?;
    std::fs::rename(&tmp, path).map_err(|e| format!("renaming {}: {e}", tmp.display()))
}
