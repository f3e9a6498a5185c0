//! Rendering in other processes: a web process that queues its participants' stimuli
//! as render jobs in Postgres (`serve --render remote|both`) and waits for them, and the
//! loop of `diaphane worker`, which takes them (`store::render_jobs`).
//!
//! A waiting request is woken by `LISTEN render_jobs_done` (one connection per process,
//! its hashes fanned out to the waiters), and looks at the shared store and the job
//! every [`POLL`] as well, so that a lost notification or a dropped LISTEN connection
//! costs at most that long.

use std::sync::Arc;
use std::time::Duration;

use diaphane_renderer::SceneSpec;
use tokio::sync::broadcast;

use super::{RenderWorker, StimulusError};
use crate::store::{JobPriority, JobState, Store};

/// How often a waiting request looks for its stimulus without being told.
pub const POLL: Duration = Duration::from_secs(1);
/// How long a failed job's failure stands before a new request queues it again.
pub const FAILURE_STANDS_MS: i64 = 60_000;

/// Where the stimuli of participants' requests are rendered (`serve --render`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RenderMode {
    /// In this process (the default; the only mode on SQLite).
    Local,
    /// By `diaphane worker` processes through the render jobs; this process renders
    /// nothing (the studio, which needs a renderer of its own, says so).
    Remote,
    /// Through the render jobs, and this process takes jobs too; the studio renders here.
    Both,
}

impl RenderMode {
    pub fn parse(s: &str) -> Option<RenderMode> {
        match s {
            "local" => Some(RenderMode::Local),
            "remote" => Some(RenderMode::Remote),
            "both" => Some(RenderMode::Both),
            _ => None,
        }
    }
}

/// What a worker that queues its stimuli keeps.
pub(super) struct Remote {
    pub(super) db: Store,
    pub(super) done: broadcast::Sender<String>,
}

impl Remote {
    /// Starts the process's LISTEN connection (reconnected after a second whenever it
    /// drops) and returns what the requests wait on.
    pub(super) fn start(db: Store) -> Remote {
        let (done, _) = broadcast::channel(4096);
        let sender = done.clone();
        let url = db.url().to_string();
        tokio::spawn(async move {
            loop {
                if let Err(e) = listen(&url, &sender).await {
                    tracing::warn!("the render jobs' LISTEN connection: {e}; again in 1 s");
                }
                tokio::time::sleep(Duration::from_secs(1)).await;
            }
        });
        Remote { db, done }
    }
}

/// Forwards every finished job's hash to the waiters until the connection fails.
async fn listen(url: &str, done: &broadcast::Sender<String>) -> Result<(), sqlx::Error> {
    let mut listener = sqlx::postgres::PgListener::connect(url).await?;
    listener.listen(crate::store::DONE_CHANNEL).await?;
    loop {
        let n = listener.recv().await?;
        // No receiver now is no error: nobody waits.
        let _ = done.send(n.payload().to_string());
    }
}

impl RenderWorker {
    /// The stimulus `hash` rendered by a worker process: queued as a job (one per hash,
    /// whoever else asked) and waited for until it is in the shared store, or its job
    /// failed, or [`super::JOB_TIMEOUT`] passed.
    pub(super) async fn render_remotely(&self, hash: &str, spec: &SceneSpec) -> Result<Arc<Vec<u8>>, StimulusError> {
        let remote = self.shared.remote.get().expect("render_remotely needs a remote");
        let failed = |e: crate::store::StoreError| StimulusError::Failed(format!("queueing the render: {e}"));
        let mut told = remote.done.subscribe();
        let json = serde_json::to_string(spec).map_err(|e| StimulusError::Failed(e.to_string()))?;
        remote
            .db
            .queue_render(hash, &json, JobPriority::Participant, FAILURE_STANDS_MS)
            .await
            .map_err(failed)?;
        let deadline = tokio::time::Instant::now() + super::JOB_TIMEOUT;
        loop {
            if let Some(bytes) = self.fetch_from_store(hash).await {
                return Ok(Arc::new(bytes.to_vec()));
            }
            match remote.db.render_state(hash).await.map_err(failed)? {
                Some(JobState::Failed(why)) => return Err(StimulusError::Failed(why)),
                // Done but not in the store: the store lost it (a gc, a bucket emptied);
                // queue it again.
                Some(JobState::Done) | None => {
                    remote
                        .db
                        .requeue_render(hash, &json, JobPriority::Participant)
                        .await
                        .map_err(failed)?;
                }
                Some(JobState::Queued | JobState::Running) => {}
            }
            // Until told of this hash, or the next poll.
            let wait = async {
                loop {
                    match told.recv().await {
                        Ok(h) if h == hash => return,
                        Ok(_) => {}
                        Err(broadcast::error::RecvError::Lagged(_)) => return,
                        Err(broadcast::error::RecvError::Closed) => std::future::pending::<()>().await,
                    }
                }
            };
            let next = (tokio::time::Instant::now() + POLL).min(deadline);
            let _ = tokio::time::timeout_at(next, wait).await;
            if tokio::time::Instant::now() >= deadline {
                return Err(StimulusError::Failed("the render took too long".into()));
            }
        }
    }
}

/// How `diaphane worker` runs.
#[derive(Clone, Debug)]
pub struct WorkerLoop {
    /// This worker's name in the jobs table (host and process id by default).
    pub id: String,
    /// How long a job stays this worker's without a renewal.
    pub lease: Duration,
}

/// Takes render jobs from `db` until `stop` resolves: each rendered by `worker` (its
/// own engine, in front of the shared store), stored, and marked done; the lease renewed
/// every third of its length meanwhile. Returns how many jobs it finished.
pub async fn take_jobs(
    db: &Store,
    worker: &RenderWorker,
    options: &WorkerLoop,
    stop: impl std::future::Future<Output = ()>,
) -> Result<u64, crate::store::StoreError> {
    tokio::pin!(stop);
    let lease_ms = options.lease.as_millis() as i64;
    let mut queued = QueuedListener::start(db.url().to_string());
    let mut finished = 0;
    loop {
        let job = tokio::select! {
            _ = &mut stop => return Ok(finished),
            job = db.claim_render(&options.id, lease_ms) => job,
        };
        let job = match job {
            Ok(j) => j,
            Err(e) => {
                tracing::warn!("taking a render job: {e}; again in 1 s");
                tokio::time::sleep(Duration::from_secs(1)).await;
                continue;
            }
        };
        let Some(job) = job else {
            tokio::select! {
                _ = &mut stop => return Ok(finished),
                _ = queued.next(POLL) => {}
            }
            continue;
        };
        tracing::info!(hash = %job.hash, attempt = job.attempts, "render job taken");
        // The lease is renewed while the render runs, so that a long render is not
        // taken twice; a renewal that finds the job gone (our lease ran out and another
        // worker has it) only logs: the stimulus is the same whoever stores it first.
        let renewing = {
            let (db, hash, id) = (db.clone(), job.hash.clone(), options.id.clone());
            let every = options.lease / 3;
            tokio::spawn(async move {
                loop {
                    tokio::time::sleep(every).await;
                    match db.renew_render(&hash, &id, lease_ms).await {
                        Ok(true) => {}
                        Ok(false) => tracing::warn!("render job {hash}: the lease was lost"),
                        Err(e) => tracing::warn!("render job {hash}: renewing the lease: {e}"),
                    }
                }
            })
        };
        let result = render_and_store(worker, &job).await;
        renewing.abort();
        // A failure that may pass gives the job back; a render that failed fails it. A
        // database error here is only logged: the lease runs out and the job is taken
        // again.
        let recorded = match result {
            Ok(()) => db.finish_render(&job.hash, &options.id, Ok(())).await,
            Err(JobFailure::Render(why)) => {
                tracing::warn!(hash = %job.hash, "render job failed: {why}");
                db.finish_render(&job.hash, &options.id, Err(why)).await
            }
            Err(JobFailure::Passing(why)) => {
                tracing::warn!(hash = %job.hash, "render job given back: {why}");
                let r = db.release_render(&job.hash, &options.id).await;
                tokio::time::sleep(Duration::from_secs(1)).await;
                r
            }
        };
        match recorded {
            Ok(()) => finished += 1,
            Err(e) => tracing::warn!(hash = %job.hash, "recording the render job: {e}"),
        }
    }
}

/// Why a job was not done.
enum JobFailure {
    /// The render itself failed: another try would fail the same way.
    Render(String),
    /// Something that may pass (the store, a full queue): the job goes back.
    Passing(String),
}

/// Renders a job's stimulus here and makes sure the shared store holds it.
async fn render_and_store(worker: &RenderWorker, job: &crate::store::ClaimedJob) -> Result<(), JobFailure> {
    let spec = SceneSpec::from_json(&job.spec).map_err(|e| JobFailure::Render(format!("the job's scene: {e}")))?;
    let png = worker.render_here(&job.hash, &spec).await.map_err(|e| match e {
        StimulusError::Busy => JobFailure::Passing("the worker's queue is full".to_string()),
        StimulusError::NoRenderer => JobFailure::Passing("this worker has no renderer".to_string()),
        StimulusError::Failed(why) => JobFailure::Render(why),
    })?;
    let Some(store) = worker.store() else {
        return Err(JobFailure::Passing(
            "this worker has no shared stimulus store (--stimulus-store)".into(),
        ));
    };
    let manifest = tokio::fs::read(worker.cached_path(&job.hash).with_extension("json"))
        .await
        .unwrap_or_else(|_| b"{}".to_vec());
    // Written by the worker thread already, unless the store failed then: once more.
    store
        .put(&job.hash, &png, &manifest)
        .await
        .map_err(|e| JobFailure::Passing(e.to_string()))?;
    Ok(())
}

/// The `render_jobs_queued` notifications an idle worker waits on (none when the
/// connection cannot be made: then it polls).
struct QueuedListener {
    rx: tokio::sync::mpsc::Receiver<()>,
}

impl QueuedListener {
    fn start(url: String) -> QueuedListener {
        let (tx, rx) = tokio::sync::mpsc::channel(1);
        tokio::spawn(async move {
            loop {
                let r: Result<(), sqlx::Error> = async {
                    let mut l = sqlx::postgres::PgListener::connect(&url).await?;
                    l.listen(crate::store::QUEUED_CHANNEL).await?;
                    loop {
                        l.recv().await?;
                        if tx.is_closed() {
                            return Ok(());
                        }
                        let _ = tx.try_send(());
                    }
                }
                .await;
                if tx.is_closed() {
                    return;
                }
                if let Err(e) = r {
                    tracing::warn!("the render jobs' LISTEN connection: {e}; again in 1 s");
                }
                tokio::time::sleep(Duration::from_secs(1)).await;
            }
        });
        QueuedListener { rx }
    }

    /// Until a job is queued, or `at_most` passes.
    async fn next(&mut self, at_most: Duration) {
        let _ = tokio::time::timeout(at_most, self.rx.recv()).await;
    }
}

/// How long `prerender_through_jobs` waits without a job finishing before it gives up.
pub const PRERENDER_STALL: Duration = Duration::from_secs(600);

/// How `prerender_through_jobs` is getting on: (finished, failed, total).
pub type JobProgress = (usize, usize, usize);

/// `study prerender --through-jobs`: every stimulus of every cell of the study that the
/// shared store does not hold, queued as a prerender job (after any participant's) for
/// every worker to take, and waited for; `progress` hears whenever the count moves.
/// Returns how many stimuli the study has; a stimulus whose job failed is an error once
/// the rest are done.
pub async fn prerender_through_jobs(
    db: &Store,
    slug: &str,
    models: Arc<diaphane_renderer::ModelRoot>,
    stimuli: &super::StimulusStore,
    mut progress: impl FnMut(JobProgress),
) -> Result<usize, super::PrerenderError> {
    let package = db.study(slug).await?.package.clone();
    let every = tokio::task::spawn_blocking(move || diaphane_study::plan::every_stimulus(&package, &models))
        .await
        .map_err(|e| super::WorkerError::Thread(e.to_string()))??;
    let held: std::collections::HashSet<String> = stimuli
        .list()
        .await
        .map_err(|e| super::WorkerError::Cache(e.to_string()))?
        .into_iter()
        .map(|s| s.hash)
        .collect();
    let mut outstanding = Vec::new();
    for (hash, spec) in &every {
        db.remember_stimulus(hash, spec).await?;
        if !held.contains(hash) {
            let json = serde_json::to_string(spec).map_err(|e| super::WorkerError::Thread(e.to_string()))?;
            db.requeue_render(hash, &json, JobPriority::Prerender).await?;
            outstanding.push(hash.clone());
        }
    }
    let total = every.len();
    let mut failed: Vec<(String, String)> = Vec::new();
    let mut last = None;
    let mut moved = tokio::time::Instant::now();
    while !outstanding.is_empty() {
        let states: std::collections::HashMap<String, JobState> =
            db.render_states(&outstanding).await?.into_iter().collect();
        outstanding.retain(|h| match states.get(h) {
            Some(JobState::Done) => false,
            Some(JobState::Failed(why)) => {
                failed.push((h.clone(), why.clone()));
                false
            }
            _ => true,
        });
        let now = (total - outstanding.len() - failed.len(), failed.len(), total);
        if last != Some(now) {
            progress(now);
            last = Some(now);
            moved = tokio::time::Instant::now();
        } else if moved.elapsed() > PRERENDER_STALL {
            return Err(super::PrerenderError::Stimulus {
                hash: outstanding[0].clone(),
                error: StimulusError::Failed(format!(
                    "no render job finished in {} s: is a `diaphane worker` running on this database?",
                    PRERENDER_STALL.as_secs()
                )),
            });
        }
        if !outstanding.is_empty() {
            tokio::time::sleep(Duration::from_millis(200)).await;
        }
    }
    if let Some((hash, why)) = failed.into_iter().next() {
        return Err(super::PrerenderError::Stimulus {
            hash,
            error: StimulusError::Failed(why),
        });
    }
    Ok(total)
}
