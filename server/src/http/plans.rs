//! Plans by Latin-square cell, computed once. A cell's plan resolves every stimulus of
//! the participant's session for its content hash (models loaded, labels laid out): CPU
//! work of about half a second. Every participant of a cell has the same plan, so it is
//! computed once per (study, row, method) and kept: concurrent first requests (a restart
//! under load) wait for the one computation in flight instead of each making its own
//! copy, and a server warms every open study's plans at start ([`spawn_warming`]), while
//! `/healthz` answers 503 "warming". The cache is bounded: beyond its capacity the least
//! recently used plans go (a plan is recomputed when asked for again).

use diaphane_cache::Lru;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex, PoisonError};

use diaphane_generator::StudyPackage;
use tokio::sync::OnceCell;

use super::{ApiError, AppState, Planned};
use crate::store::StudyStatus;

/// (study id, Latin-square row, method index).
pub type CellKey = (i64, i64, i64);
type Plan = Arc<Vec<Planned>>;

/// Plans kept at most (a study of 16 methods × 37 rows has 592 cells).
pub const PLAN_CAPACITY: usize = 4096;

/// A cell's plan, or its computation in flight (callers that come meanwhile wait on
/// it). A computation evicted before it ends still answers its callers; only its plan
/// is not kept.
type Entry = Arc<OnceCell<Plan>>;

/// The plans of cells, each computed once at a time ([`PlanCache::get_or_compute`]).
pub struct PlanCache {
    cells: Mutex<Lru<CellKey, Entry>>,
    computed: AtomicU64,
    warming: AtomicBool,
    /// Plans computed at once, whoever asks (warming or participants of different
    /// cells): a herd over every cell would otherwise resolve them all together, each
    /// on its own blocking thread, and the process's memory would balloon.
    computing: tokio::sync::Semaphore,
    /// Content hashes of the specs already resolved (spec JSON → hash): cells of one
    /// method share their stimuli in another order, so each is resolved once.
    hashes: Arc<Mutex<Lru<String, String>>>,
}

/// Most spec → hash pairs kept (the least recently used forgotten first).
const MAX_KNOWN_HASHES: usize = 100_000;

impl Default for PlanCache {
    fn default() -> Self {
        PlanCache::with_capacity(PLAN_CAPACITY)
    }
}

impl PlanCache {
    pub fn with_capacity(capacity: usize) -> PlanCache {
        PlanCache {
            cells: Mutex::new(Lru::new(capacity)),
            computed: AtomicU64::new(0),
            warming: AtomicBool::new(false),
            computing: tokio::sync::Semaphore::new(std::thread::available_parallelism().map_or(2, |n| n.get())),
            hashes: Arc::new(Mutex::new(Lru::new(MAX_KNOWN_HASHES))),
        }
    }

    /// The plan of `key`, computed by `compute` if nobody has it yet; a caller that
    /// comes while it is computed waits for that computation. A failed computation is
    /// not kept (the next caller tries again).
    pub async fn get_or_compute<F, Fut>(&self, key: CellKey, compute: F) -> Result<Plan, ApiError>
    where
        F: FnOnce() -> Fut,
        Fut: std::future::Future<Output = Result<Plan, ApiError>>,
    {
        let cell = {
            let mut cells = self.cells.lock().unwrap_or_else(PoisonError::into_inner);
            match cells.get(&key) {
                Some(plan) => plan.clone(),
                None => {
                    let plan = Arc::new(OnceCell::new());
                    cells.insert(key, plan.clone());
                    plan
                }
            }
        };
        cell.get_or_try_init(|| async {
            let _turn = self
                .computing
                .acquire()
                .await
                .map_err(|_| ApiError::Internal("the plan cache is closed".into()))?;
            self.computed.fetch_add(1, Ordering::Relaxed);
            compute().await
        })
        .await
        .cloned()
    }

    /// How many plans were computed since the start (each cell once, unless evicted).
    pub fn computed(&self) -> u64 {
        self.computed.load(Ordering::Relaxed)
    }

    /// Plans held (computed or being computed).
    pub fn len(&self) -> usize {
        self.cells.lock().unwrap_or_else(PoisonError::into_inner).len()
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Whether the server is still computing the open studies' plans at start.
    pub fn warming(&self) -> bool {
        self.warming.load(Ordering::Relaxed)
    }

    fn known_hashes(&self) -> Arc<Mutex<Lru<String, String>>> {
        self.hashes.clone()
    }
}

/// The plan of a cell (computing it at most once at a time, off the async threads), with
/// every stimulus's spec recorded for `/stimuli/{hash}.png`.
pub async fn plan_of_cell(
    state: &Arc<AppState>,
    study_id: i64,
    package: &Arc<StudyPackage>,
    row: i64,
    method: i64,
) -> Result<Plan, ApiError> {
    state
        .plans
        .get_or_compute((study_id, row, method), || async {
            let package = package.clone();
            let models = state.models.clone();
            let known = state.plans.known_hashes();
            let (row, method) = (row as usize, method as usize);
            let planned = tokio::task::spawn_blocking(move || {
                diaphane_study::plan::stimuli_known(&package, row, method, &models, &known)
            })
            .await
            .map_err(|e| ApiError::Internal(e.to_string()))?
            .map_err(|e| ApiError::Internal(e.to_string()))?;
            let mut seen = std::collections::BTreeSet::new();
            for t in &planned {
                if seen.insert(t.hash.clone()) {
                    state.store.remember_stimulus(&t.hash, &t.trial.spec).await?;
                }
            }
            Ok(Arc::new(planned))
        })
        .await
}

/// Marks the server as warming and computes every open study's plans in the
/// background, as many cells at once as there are cores; `/healthz` answers 503
/// "warming" until they are done. A participant's request meanwhile waits only for its
/// own cell's plan (computed once, by whichever comes first).
pub fn spawn_warming(state: &Arc<AppState>) -> tokio::task::JoinHandle<()> {
    state.plans.warming.store(true, Ordering::Relaxed);
    let state = state.clone();
    tokio::spawn(async move {
        let started = std::time::Instant::now();
        let cells = match open_cells(&state).await {
            Ok(c) => c,
            Err(e) => {
                tracing::error!("warming the plans: {e}");
                state.plans.warming.store(false, Ordering::Relaxed);
                return;
            }
        };
        let at_once = std::thread::available_parallelism().map_or(2, |n| n.get());
        let total = cells.len();
        let mut pending = cells.into_iter();
        let mut running = tokio::task::JoinSet::new();
        loop {
            while running.len() < at_once
                && let Some((id, package, row, method)) = pending.next()
            {
                let state = state.clone();
                running.spawn(async move {
                    if let Err(e) = plan_of_cell(&state, id, &package, row, method).await {
                        tracing::error!(study = id, row, method, "warming a plan: {e}");
                    }
                });
            }
            if running.join_next().await.is_none() {
                break;
            }
        }
        state.plans.warming.store(false, Ordering::Relaxed);
        tracing::info!(
            cells = total,
            "the open studies' plans are warm after {:.2} s",
            started.elapsed().as_secs_f64()
        );
    })
}

/// Every cell of every open study.
async fn open_cells(state: &AppState) -> Result<Vec<(i64, Arc<StudyPackage>, i64, i64)>, ApiError> {
    let mut out = Vec::new();
    for summary in state.store.list().await? {
        if summary.status != StudyStatus::Open {
            continue;
        }
        let study = state.store.study(&summary.slug).await?;
        let package = study.package.clone();
        let rows = diaphane_study::plan::latin_rows(&package)
            .map_err(|e| ApiError::Internal(e.to_string()))?
            .len();
        for row in 0..rows {
            for method in 0..package.methods.len() {
                out.push((study.id, package.clone(), row as i64, method as i64));
            }
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn plan() -> Plan {
        Arc::new(Vec::new())
    }

    #[tokio::test]
    async fn concurrent_first_requests_compute_once() {
        let cache = Arc::new(PlanCache::default());
        let mut tasks = Vec::new();
        for _ in 0..50 {
            let cache = cache.clone();
            tasks.push(tokio::spawn(async move {
                cache
                    .get_or_compute((1, 0, 0), || async {
                        tokio::time::sleep(std::time::Duration::from_millis(50)).await;
                        Ok(plan())
                    })
                    .await
                    .unwrap()
            }));
        }
        for t in tasks {
            t.await.unwrap();
        }
        assert_eq!(cache.computed(), 1);
    }

    #[tokio::test]
    async fn a_failure_is_not_kept_and_the_cache_is_bounded() {
        let cache = PlanCache::with_capacity(2);
        let failed = cache
            .get_or_compute((1, 0, 0), || async { Err(ApiError::Internal("no".into())) })
            .await;
        assert!(failed.is_err());
        cache.get_or_compute((1, 0, 0), || async { Ok(plan()) }).await.unwrap();
        assert_eq!(cache.computed(), 2, "tried again after the failure");
        cache.get_or_compute((1, 0, 1), || async { Ok(plan()) }).await.unwrap();
        // (1, 0, 0) is used again: (1, 0, 1) is now the least recently used.
        cache.get_or_compute((1, 0, 0), || async { Ok(plan()) }).await.unwrap();
        cache.get_or_compute((1, 0, 2), || async { Ok(plan()) }).await.unwrap();
        assert_eq!(cache.len(), 2);
        assert_eq!(cache.computed(), 4);
        cache.get_or_compute((1, 0, 0), || async { Ok(plan()) }).await.unwrap();
        assert_eq!(cache.computed(), 4, "the recently used plan stayed");
        cache.get_or_compute((1, 0, 1), || async { Ok(plan()) }).await.unwrap();
        assert_eq!(cache.computed(), 5, "the evicted plan is computed again");
    }
}
