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

enum Job {
    Render {
        hash: String,
        spec: Box<SceneSpec>,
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
    cache_dir: PathBuf,
    renders: AtomicU64,
    restarts: AtomicU64,
}

#[derive(Clone)]
pub struct RenderWorker {
    jobs: Arc<Mutex<SyncSender<Job>>>,
    shared: Arc<Shared>,
    models: Arc<ModelRoot>,
    engine: Engine,
    queue: usize,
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
            cache_dir,
            renders: AtomicU64::new(0),
            restarts: AtomicU64::new(0),
        });
        let jobs = spawn_thread(&shared, &models, &engine, queue)?;
        Ok(RenderWorker {
            jobs: Arc::new(Mutex::new(jobs)),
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

    /// Queues a job; a dead thread is started again once and the job queued there.
    fn enqueue(&self, job: Job) -> Result<(), StimulusError> {
        let mut jobs = self.jobs.lock().expect("jobs poisoned");
        match jobs.try_send(job) {
            Ok(()) => Ok(()),
            Err(TrySendError::Full(_)) => Err(StimulusError::Busy),
            Err(TrySendError::Disconnected(job)) => {
                tracing::error!("the render worker had stopped; starting it again");
                let fresh = spawn_thread(&self.shared, &self.models, &self.engine, self.queue)
                    .map_err(|e| StimulusError::Failed(format!("the render worker could not start again: {e}")))?;
                self.shared.restarts.fetch_add(1, Ordering::Relaxed);
                *jobs = fresh;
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

    /// The PNG of the stimulus `hash` (rendered from `spec` if it is not cached yet).
    pub async fn get(&self, hash: &str, spec: &SceneSpec) -> Result<Arc<Vec<u8>>, StimulusError> {
        let path = self.cached_path(hash);
        if let Ok(bytes) = tokio::fs::read(&path).await {
            return Ok(Arc::new(bytes));
        }
        let (tx, rx) = oneshot::channel();
        // Decide under the lock, act after it (no guard may live across an await).
        let on_disk = {
            let mut inflight = self.shared.inflight.lock().expect("inflight map poisoned");
            // The worker writes the file before it takes the waiters out of the map: a
            // render that finished since the read above is on disk now.
            if !inflight.contains_key(hash) && path.exists() {
                true
            } else if let Some(waiters) = inflight.get_mut(hash) {
                waiters.push(tx);
                false
            } else {
                self.enqueue(Job::Render {
                    hash: hash.to_string(),
                    spec: Box::new(spec.clone()),
                })?;
                inflight.insert(hash.to_string(), vec![tx]);
                false
            }
        };
        if on_disk {
            return tokio::fs::read(&path)
                .await
                .map(Arc::new)
                .map_err(|e| StimulusError::Failed(format!("reading {}: {e}", path.display())));
        }
        rx.await
            .unwrap_or_else(|_| Err(StimulusError::Failed("the render worker dropped the job".into())))
    }
}

impl Shared {
    fn cached_path(&self, hash: &str) -> PathBuf {
        self.cache_dir.join(format!("{hash}.png"))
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
    std::thread::Builder::new()
        .name("render-worker".into())
        .spawn(move || {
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
    while let Ok(job) = rx.recv() {
        let Job::Render { hash, spec } = job else {
            tracing::warn!("render worker exiting on request");
            return;
        };
        // A panic in a render (a bug, a lost device) fails this stimulus, answers its
        // waiters and leaves the worker running for the next, with a renderer made
        // afresh (the old device may be in any state).
        let rendered = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            check_limits(&spec).and_then(|()| render_png(&spec, models, gpu.as_ref()))
        }));
        let panicked = rendered.is_err();
        // After a panic or a lost device (the adapter reset or went away), the next
        // render gets a new device; this one fails with the reason.
        if (panicked || gpu.as_ref().is_some_and(GpuRenderer::is_lost)) && gpu.is_some() {
            match make_gpu(engine) {
                Ok(g) => gpu = g,
                Err(e) => tracing::error!("making the GPU renderer again: {e}"),
            }
        }
        let result = rendered
            .unwrap_or_else(|_| Err("the renderer panicked on this scene".into()))
            .and_then(|png| write_atomically(&shared.cached_path(&hash), &png).map(|()| png));
        if result.is_ok() {
            shared.renders.fetch_add(1, Ordering::Relaxed);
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

fn render_png(spec: &SceneSpec, models: &ModelRoot, gpu: Option<&GpuRenderer>) -> Result<Vec<u8>, String> {
    let scene = Scene::resolve(spec.clone(), models).map_err(|e| e.to_string())?;
    let (w, h) = (scene.width(), scene.height());
    let rgba = match gpu {
        Some(g) => {
            g.render(&scene, Capture::default())
                .map_err(|e| e.to_string())?
                .composite_rgba8
        }
        None => {
            Reference::new(&scene)
                .render()
                .map_err(|e| e.to_string())?
                .composite_rgba8
        }
    };
    export::png_bytes(&rgba, w, h).map_err(|e| e.to_string())
}

fn write_atomically(path: &Path, bytes: &[u8]) -> Result<(), String> {
    let tmp = path.with_extension(format!("png.tmp{}", std::process::id()));
    std::fs::write(&tmp, bytes).map_err(|e| format!("writing {}: {e}", tmp.display()))?;
    std::fs::rename(&tmp, path).map_err(|e| format!("renaming {}: {e}", tmp.display()))
}
