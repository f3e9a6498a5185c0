//! The render worker: one thread that owns the GPU renderer and renders stimuli on
//! demand, with a bounded job queue, single flight (identical concurrent requests render
//! once) and a disk cache named by the scene's content hash.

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

struct Job {
    hash: String,
    spec: SceneSpec,
}

#[derive(Clone)]
pub struct RenderWorker {
    jobs: SyncSender<Job>,
    inflight: Arc<Mutex<HashMap<String, Waiters>>>,
    cache_dir: PathBuf,
    renders: Arc<AtomicU64>,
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
        let (tx, rx) = sync_channel::<Job>(queue.max(1));
        let worker = RenderWorker {
            jobs: tx,
            inflight: Arc::new(Mutex::new(HashMap::new())),
            cache_dir,
            renders: Arc::new(AtomicU64::new(0)),
        };
        let w = worker.clone();
        let (ready_tx, ready_rx) = std::sync::mpsc::channel::<Result<(), String>>();
        std::thread::Builder::new()
            .name("render-worker".into())
            .spawn(move || {
                // The device is made and used on this thread only.
                let gpu = match &engine {
                    Engine::Gpu(choice) => match GpuRenderer::new(choice) {
                        Ok(g) => {
                            tracing::info!("render worker on {}", g.adapter().label());
                            Some(g)
                        }
                        Err(e) => {
                            let _ = ready_tx.send(Err(e.to_string()));
                            return;
                        }
                    },
                    Engine::Reference => None,
                };
                let _ = ready_tx.send(Ok(()));
                w.run(rx, models, gpu)
            })?;
        match ready_rx.recv() {
            Ok(Ok(())) => Ok(worker),
            Ok(Err(e)) => {
                anyhow::bail!("the render worker has no GPU: {e} (or pass --reference to ray cast on the CPU)")
            }
            Err(_) => anyhow::bail!("the render worker stopped while starting"),
        }
    }

    /// How many stimuli this worker has rendered (cache hits and joined requests do not
    /// count).
    pub fn renders(&self) -> u64 {
        self.renders.load(Ordering::Relaxed)
    }

    pub fn cached_path(&self, hash: &str) -> PathBuf {
        self.cache_dir.join(format!("{hash}.png"))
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
            let mut inflight = self.inflight.lock().expect("inflight map poisoned");
            // The worker writes the file before it takes the waiters out of the map: a
            // render that finished since the read above is on disk now.
            if !inflight.contains_key(hash) && path.exists() {
                true
            } else if let Some(waiters) = inflight.get_mut(hash) {
                waiters.push(tx);
                false
            } else {
                match self.jobs.try_send(Job {
                    hash: hash.to_string(),
                    spec: spec.clone(),
                }) {
                    Ok(()) => {
                        inflight.insert(hash.to_string(), vec![tx]);
                        false
                    }
                    Err(TrySendError::Full(_)) => return Err(StimulusError::Busy),
                    Err(TrySendError::Disconnected(_)) => {
                        return Err(StimulusError::Failed("the render worker has stopped".into()));
                    }
                }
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

    fn run(self, rx: Receiver<Job>, models: Arc<ModelRoot>, gpu: Option<GpuRenderer>) {
        while let Ok(job) = rx.recv() {
            // A panic in a render (a bug, a lost device) fails this stimulus, answers its
            // waiters and leaves the worker running for the next.
            let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                render_png(&job.spec, &models, gpu.as_ref())
            }))
            .unwrap_or_else(|_| Err("the renderer panicked on this scene".into()))
            .and_then(|png| write_atomically(&self.cached_path(&job.hash), &png).map(|()| png));
            if result.is_ok() {
                self.renders.fetch_add(1, Ordering::Relaxed);
            }
            let result = result.map(Arc::new).map_err(StimulusError::Failed);
            if let Err(StimulusError::Failed(e)) = &result {
                tracing::warn!("stimulus {} failed: {e}", job.hash);
            }
            let waiters = self
                .inflight
                .lock()
                .expect("inflight map poisoned")
                .remove(&job.hash)
                .unwrap_or_default();
            for w in waiters {
                let _ = w.send(result.clone());
            }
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
