//! Group commit for trials: one writer task per store takes the trials that arrived
//! while its previous commit was in flight and stores them in one transaction, so that
//! a burst of trials costs one durable commit (one fsync) instead of one each. The
//! participants' `last_seen` updates go the same way: written on their own they took
//! SQLite's write lock between two batches, and a batch that found it taken slept in
//! SQLite's busy handler (measured: `bench ingest` at 100 participants, p99 450 ms with
//! them, 30 ms without).
//!
//! What does not change:
//! - **Durability.** A request is answered only after the transaction holding its
//!   trial has committed, at the store's durability (SQLite: WAL, `synchronous =
//!   FULL`; Postgres: `synchronous_commit = on`).
//! - **Idempotency.** Each trial goes through the same statement as before, `INSERT …
//!   SELECT … WHERE EXISTS (may post) ON CONFLICT DO NOTHING RETURNING`, now with many
//!   rows: a key stored before, or earlier in the same batch, inserts nothing, and the
//!   caller's slow path answers it like any repeat.
//! - **Failures are per request.** When a batch fails (a statement or its commit), it is
//!   rolled back and each of its trials is written again on its own, so that each
//!   request gets its own answer and one bad trial never fails its neighbours.
//!
//! Bounds: a batch holds at most [`MAX_BATCH_TRIALS`] trials and never waits for
//! company. It is what queued up during the previous commit, so the longest a trial
//! waits before its batch starts is one commit; at one participant a batch is one trial
//! and the latency is what it was. A batch of trials alone is one statement and so one
//! round trip (a statement commits on its own); with `last_seen` updates it is a
//! transaction. There is one prepared statement per batch size, 64 at most per
//! connection (within sqlx's cache of 100).

use std::collections::HashMap;
use std::sync::{Arc, Mutex, OnceLock, PoisonError};
use std::time::{Duration, Instant};

use sqlx::{AnyPool, Row};
use tokio::sync::{mpsc, oneshot};

use super::trials::{NewTrial, TRIAL_PARAMETERS, bind_trial};
use super::{Backend, StoreError};

/// The most trials (and `last_seen` updates) one transaction holds. Measured on the
/// 2-core VM (`bench ingest`, SQLite, 1,000 participants): batches of up to 256 took
/// 0.29 ms a row (70 ms a commit, 3,600 trials/s), batches of up to 64 took 0.17 ms a
/// row (11 ms, 5,900 trials/s). Most of what grew with the statement was binding its
/// `$N` parameters, quadratic in sqlx-sqlite, which SQLite's anonymous parameters have
/// since removed ([`chunk_sql`]); larger batches were not measured again. 64 × 31
/// parameters is far below both backends' limits (SQLite 32,766, Postgres 65,535).
pub const MAX_BATCH_TRIALS: usize = 64;

/// Trials waiting for the writer before a request's `send` waits (backpressure): a
/// few batches' worth.
const QUEUE_TRIALS: usize = 4 * MAX_BATCH_TRIALS;

/// Buckets of [`BatchStats::size_histogram`]: sizes 1, 2–3, 4–7, …, 64.
const SIZE_BUCKETS: usize = MAX_BATCH_TRIALS.trailing_zeros() as usize + 1;

/// What the writer has done since the store was opened ([`super::Store::batch_stats`]).
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct BatchStats {
    pub batches: u64,
    pub trials: u64,
    /// `last_seen` updates written in the batches.
    pub seen_updates: u64,
    pub largest: u64,
    /// Time from a batch's first statement to its commit, summed (ms).
    pub commit_ms_total: f64,
    pub commit_ms_max: f64,
    /// Batches that failed and were written again trial by trial.
    pub failed_batches: u64,
    /// Batches by size (trials and updates): 1, 2–3, 4–7, … (index ⌊log₂ size⌋).
    pub size_histogram: [u64; SIZE_BUCKETS],
}

impl BatchStats {
    /// What happened between `earlier` and `self` (both from the same store), for a
    /// benchmark run; the largest and slowest batch are the whole history's.
    pub fn since(&self, earlier: &BatchStats) -> BatchStats {
        let mut size_histogram = self.size_histogram;
        for (h, e) in size_histogram.iter_mut().zip(earlier.size_histogram) {
            *h -= e;
        }
        BatchStats {
            batches: self.batches - earlier.batches,
            trials: self.trials - earlier.trials,
            seen_updates: self.seen_updates - earlier.seen_updates,
            largest: self.largest,
            commit_ms_total: self.commit_ms_total - earlier.commit_ms_total,
            commit_ms_max: self.commit_ms_max,
            failed_batches: self.failed_batches - earlier.failed_batches,
            size_histogram,
        }
    }

    /// Mean trials per batch (0 before the first; updates not counted).
    pub fn mean_size(&self) -> f64 {
        if self.batches == 0 {
            0.0
        } else {
            self.trials as f64 / self.batches as f64
        }
    }

    /// Mean commit time of a batch, ms (0 without batches).
    pub fn mean_commit_ms(&self) -> f64 {
        self.commit_ms_total / (self.batches.max(1) as f64)
    }

    fn record(&mut self, trials: usize, updates: usize, commit: Duration, failed: bool) {
        let ms = commit.as_secs_f64() * 1e3;
        let size = trials + updates;
        self.batches += 1;
        self.trials += trials as u64;
        self.seen_updates += updates as u64;
        self.largest = self.largest.max(size as u64);
        self.commit_ms_total += ms;
        self.commit_ms_max = self.commit_ms_max.max(ms);
        self.failed_batches += u64::from(failed);
        self.size_histogram[(usize::BITS - 1 - size.leading_zeros()) as usize] += 1;
    }
}

/// One trial waiting for its batch, and where its answer goes: its id when stored,
/// `None` when the statement stored nothing (a repeat, or a participant who may not
/// post).
struct TrialJob {
    participant_id: i64,
    trial: NewTrial,
    done: oneshot::Sender<Result<Option<i64>, StoreError>>,
}

/// A started participant seen at `now` (`UPDATE participants SET last_seen`).
struct SeenJob {
    participant_id: i64,
    now: i64,
    done: oneshot::Sender<Result<(), StoreError>>,
}

/// The trial is boxed so that every slot of the queue, sized by the largest variant,
/// stays small.
enum Job {
    Trial(Box<TrialJob>),
    Seen(SeenJob),
}

/// The store's handle on its writer task.
#[derive(Clone)]
pub(crate) struct TrialWriter {
    queue: mpsc::Sender<Job>,
    stats: Arc<Mutex<BatchStats>>,
    /// Jobs in the batch being written (0 between batches).
    writing: Arc<std::sync::atomic::AtomicUsize>,
}

impl TrialWriter {
    /// Starts the writer task on the current Tokio runtime. It ends when every handle
    /// is dropped.
    pub(crate) fn start(pool: AnyPool, backend: Backend) -> TrialWriter {
        let (queue, jobs) = mpsc::channel(QUEUE_TRIALS);
        let stats = Arc::new(Mutex::new(BatchStats::default()));
        let writing = Arc::new(std::sync::atomic::AtomicUsize::new(0));
        tokio::spawn(run(pool, backend, jobs, stats.clone(), writing.clone()));
        TrialWriter { queue, stats, writing }
    }

    /// Stores the trial in the next batch; answers once that batch has committed.
    pub(crate) async fn insert(&self, participant_id: i64, trial: &NewTrial) -> Result<Option<i64>, StoreError> {
        let (done, answer) = oneshot::channel();
        let job = Job::Trial(Box::new(TrialJob {
            participant_id,
            trial: trial.clone(),
            done,
        }));
        self.queue.send(job).await.map_err(|_| gone())?;
        answer.await.map_err(|_| gone())?
    }

    /// Writes that a started participant was seen at `now`, in the next batch.
    pub(crate) async fn seen(&self, participant_id: i64, now: i64) -> Result<(), StoreError> {
        let (done, answer) = oneshot::channel();
        let job = Job::Seen(SeenJob {
            participant_id,
            now,
            done,
        });
        self.queue.send(job).await.map_err(|_| gone())?;
        answer.await.map_err(|_| gone())?
    }

    /// Trials sent to the writer that it has not taken into a batch yet.
    pub(crate) fn queued(&self) -> usize {
        self.queue.max_capacity() - self.queue.capacity()
    }

    /// Jobs (trials and updates) in the batch being written now.
    pub(crate) fn writing(&self) -> usize {
        self.writing.load(std::sync::atomic::Ordering::SeqCst)
    }

    pub(crate) fn stats(&self) -> BatchStats {
        self.stats.lock().unwrap_or_else(PoisonError::into_inner).clone()
    }
}

fn gone() -> StoreError {
    StoreError::Config("the trial writer has stopped (the store is closing)".into())
}

/// One writer per store: SQLite has one writer at a time whatever the tasks. (Three
/// writers on Postgres, each taking what queued while the others committed, were
/// measured on the 2-core VM: faster at 1,000 participants, 20 times slower at 100, with
/// batches of 1.4 trials; not understood, so not kept.)
async fn run(
    pool: AnyPool,
    backend: Backend,
    mut jobs: mpsc::Receiver<Job>,
    stats: Arc<Mutex<BatchStats>>,
    writing: Arc<std::sync::atomic::AtomicUsize>,
) {
    let mut batch = Vec::with_capacity(MAX_BATCH_TRIALS);
    while jobs.recv_many(&mut batch, MAX_BATCH_TRIALS).await > 0 {
        writing.store(batch.len(), std::sync::atomic::Ordering::SeqCst);
        let mut trials = Vec::with_capacity(batch.len());
        let mut seen = Vec::new();
        for job in batch.drain(..) {
            match job {
                Job::Trial(t) => trials.push(*t),
                Job::Seen(s) => seen.push(s),
            }
        }
        let started = Instant::now();
        let written = write_batch(&pool, backend, &trials, &seen).await;
        let elapsed = started.elapsed();
        let failed = written.is_err();
        let (trial_answers, seen_answers) = match written {
            Ok(ids) => (ids.into_iter().map(Ok).collect(), seen.iter().map(|_| Ok(())).collect()),
            Err(e) => {
                tracing::warn!(
                    trials = trials.len(),
                    updates = seen.len(),
                    error = %super::cut(&e.to_string(), super::MAX_LOGGED_CHARS),
                    "a batch failed; writing its trials and updates one by one"
                );
                let mut trial_answers: Vec<Result<Option<i64>, StoreError>> = Vec::with_capacity(trials.len());
                for job in &trials {
                    trial_answers.push(
                        insert_chunk(&pool, backend, std::slice::from_ref(job))
                            .await
                            .map(|ids| ids[0]),
                    );
                }
                let mut seen_answers: Vec<Result<(), StoreError>> = Vec::with_capacity(seen.len());
                for job in &seen {
                    seen_answers.push(write_seen(&pool, job).await);
                }
                (trial_answers, seen_answers)
            }
        };
        stats
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .record(trials.len(), seen.len(), elapsed, failed);
        tracing::debug!(
            trials = trials.len(),
            updates = seen.len(),
            commit_ms = elapsed.as_secs_f64() * 1e3,
            failed,
            "batch committed"
        );
        // A request that gave up (its client left) no longer listens: its trial is
        // stored all the same, and a retry is answered as a repeat.
        for (job, answer) in trials.into_iter().zip(trial_answers) {
            let _ = job.done.send(answer);
        }
        for (job, answer) in seen.into_iter().zip(seen_answers) {
            let _ = job.done.send(answer);
        }
        writing.store(0, std::sync::atomic::Ordering::SeqCst);
    }
}

/// Writes a batch: one statement when it is trials alone or a lone update, a
/// transaction otherwise; each trial's id, or `None` where it stored nothing.
async fn write_batch(
    pool: &AnyPool,
    backend: Backend,
    trials: &[TrialJob],
    seen: &[SeenJob],
) -> Result<Vec<Option<i64>>, StoreError> {
    // A statement commits on its own: one round trip instead of three.
    match (trials.len(), seen) {
        (_, []) => return insert_chunk(pool, backend, trials).await,
        (0, [only]) => return write_seen(pool, only).await.map(|()| Vec::new()),
        _ => {}
    }
    let mut tx = super::begin_write(pool, backend).await?;
    for job in seen {
        write_seen(&mut *tx, job).await?;
    }
    let ids = if trials.is_empty() {
        Vec::new()
    } else {
        insert_chunk(&mut *tx, backend, trials).await?
    };
    tx.commit().await?;
    Ok(ids)
}

async fn write_seen<'e>(db: impl sqlx::Executor<'e, Database = sqlx::Any>, job: &SeenJob) -> Result<(), StoreError> {
    sqlx::query("UPDATE participants SET last_seen = $1 WHERE id = $2 AND state = 'started'")
        .bind(job.now)
        .bind(job.participant_id)
        .execute(db)
        .await?;
    Ok(())
}

/// One multi-row insert of `chunk` (1 to [`MAX_BATCH_TRIALS`] trials).
async fn insert_chunk<'e>(
    db: impl sqlx::Executor<'e, Database = sqlx::Any>,
    backend: Backend,
    chunk: &[TrialJob],
) -> Result<Vec<Option<i64>>, StoreError> {
    let mut q = sqlx::query(chunk_sql(backend, chunk.len()));
    for job in chunk {
        q = bind_trial(q, job.participant_id, &job.trial);
    }
    let rows = q.fetch_all(db).await?;
    // The unique index on the key means one row per key at most; which of several jobs
    // with that key stored it is the first whose trial the row is.
    let mut stored: HashMap<String, (i64, i64, String)> = HashMap::with_capacity(rows.len());
    for r in &rows {
        stored.insert(
            r.try_get("idempotency_key")?,
            (r.try_get("id")?, r.try_get("participant_id")?, r.try_get("trial_key")?),
        );
    }
    Ok(chunk
        .iter()
        .map(|job| {
            let t = &job.trial;
            match stored.get(&t.idempotency_key) {
                Some((id, owner, key)) if *owner == job.participant_id && *key == t.trial_key => {
                    let id = *id;
                    stored.remove(&t.idempotency_key);
                    Some(id)
                }
                _ => None,
            }
        })
        .collect())
}

/// The statement that inserts `n` trials (1 to [`MAX_BATCH_TRIALS`]), each only if its
/// participant may post: built once per backend and size.
///
/// SQLite gets anonymous `?` parameters, bound in order, where Postgres needs `$N`:
/// for every parameter sqlx-sqlite asks `sqlite3_bind_parameter_name`, which scans the
/// statement's list of named parameters, so `$N` made binding a batch quadratic in its
/// 64 × 32 parameters (27 % of the CPU while filling a database with `bench results`,
/// `perf record`); an anonymous parameter has no name to scan for.
fn chunk_sql(backend: Backend, n: usize) -> &'static str {
    static SQL: OnceLock<[Vec<&'static str>; 2]> = OnceLock::new();
    let all = SQL.get_or_init(|| {
        [Backend::Sqlite, Backend::Postgres].map(|backend| {
            (1..=MAX_BATCH_TRIALS)
                .map(|n| {
                    let rows: Vec<String> = (0..n)
                        .map(|r| {
                            let params: Vec<String> = (1..=TRIAL_PARAMETERS)
                                .map(|c| match backend {
                                    Backend::Sqlite => "?".to_string(),
                                    Backend::Postgres => format!("${}", r * TRIAL_PARAMETERS + c),
                                })
                                .collect();
                            format!("({})", params.join(", "))
                        })
                        .collect();
                    let columns: Vec<String> = (1..=TRIAL_PARAMETERS).map(|c| format!("v.column{c}")).collect();
                    // Built once per size and kept for the process's life: sqlx takes
                    // `&'static str` as SQL it may trust, and every parameter is bound.
                    String::leak(format!(
                        "{} SELECT {} FROM (VALUES {}) AS v WHERE EXISTS (SELECT 1 FROM participants WHERE id = v.column1 AND {}) \
                         ON CONFLICT DO NOTHING RETURNING id, idempotency_key, participant_id, trial_key",
                        insert_trial_into!(),
                        columns.join(", "),
                        rows.join(", "),
                        may_post_sql!()
                    )) as &'static str
                })
                .collect()
        })
    });
    let of_backend = match backend {
        Backend::Sqlite => &all[0],
        Backend::Postgres => &all[1],
    };
    of_backend[n - 1]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_statement_per_batch_size() {
        assert_eq!(SIZE_BUCKETS, 7);
        let pg = |n| chunk_sql(Backend::Postgres, n);
        assert!(pg(1).contains("($1, $2,"));
        assert!(!pg(1).contains(&format!("${}", TRIAL_PARAMETERS + 1)));
        for n in [1, 2, 37, MAX_BATCH_TRIALS] {
            assert!(pg(n).contains(&format!("${}", n * TRIAL_PARAMETERS)));
            assert!(!pg(n).contains(&format!("${}", n * TRIAL_PARAMETERS + 1)));
            // The same statement with anonymous parameters, as many of them.
            let sqlite = chunk_sql(Backend::Sqlite, n);
            assert!(!sqlite.contains('$'));
            assert_eq!(sqlite.matches('?').count(), n * TRIAL_PARAMETERS);
            assert_eq!(sqlite.replace('?', ""), without_parameter_names(pg(n)));
        }
    }

    /// `sql` without its `$N` parameters' names (the `$` and the digits).
    fn without_parameter_names(sql: &str) -> String {
        let mut out = String::new();
        let mut chars = sql.chars().peekable();
        while let Some(c) = chars.next() {
            if c == '$' {
                while chars.peek().is_some_and(char::is_ascii_digit) {
                    chars.next();
                }
            } else {
                out.push(c);
            }
        }
        out
    }

    #[test]
    fn stats_histogram_and_difference() {
        let mut s = BatchStats::default();
        s.record(1, 0, Duration::from_millis(2), false);
        let before = s.clone();
        s.record(2, 1, Duration::from_millis(4), false);
        s.record(64, 0, Duration::from_millis(8), true);
        assert_eq!(s.size_histogram[0], 1);
        assert_eq!(s.size_histogram[1], 1);
        assert_eq!(s.size_histogram[6], 1);
        let d = s.since(&before);
        assert_eq!((d.batches, d.trials, d.failed_batches, d.largest), (2, 66, 1, 64));
        assert_eq!(d.seen_updates, 1);
        assert_eq!(d.size_histogram[0], 0);
        assert!((d.commit_ms_total - 12.0).abs() < 1e-9);
        assert!((d.mean_size() - 33.0).abs() < 1e-12);
        assert_eq!(BatchStats::default().mean_size(), 0.0);
        assert!((d.mean_commit_ms() - 6.0).abs() < 1e-12);
        assert_eq!(BatchStats::default().mean_commit_ms(), 0.0);
    }
}
