//! Render jobs through Postgres (`render_jobs`): web processes that render nothing
//! (`serve --render remote`) queue a stimulus here, and `diaphane worker` processes take
//! jobs with `FOR UPDATE SKIP LOCKED`, render, store the PNG in the shared stimulus
//! store and mark the job done, which `NOTIFY render_jobs_done` tells every waiting
//! process. One row per stimulus hash: any number of requests for one stimulus, from any
//! number of processes, are one job.
//!
//! A worker holds a job under a lease that it renews while it renders; a job whose
//! worker died (its lease expired) is taken again, at most [`MAX_JOB_ATTEMPTS`] times in
//! all; a render that fails fails its job at once (a render is deterministic: another
//! try would fail the same way), with the error for the participant's page.
//!
//! Why a table of our own rather than a queue crate: see docs/study-server.md,
//! "Deployment" (apalis-postgres 1.0 and sqlxmq 0.6 were looked at).

use super::{Backend, Result, Store, StoreError};

/// How many times a job is taken (by workers that then died) before it is failed.
pub const MAX_JOB_ATTEMPTS: i64 = 3;

/// The NOTIFY channel a finished (or failed) job's hash is sent on.
pub const DONE_CHANNEL: &str = "render_jobs_done";
/// The NOTIFY channel that tells idle workers a job was queued.
pub const QUEUED_CHANNEL: &str = "render_jobs_queued";

/// Participants' stimuli go before prerendering.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum JobPriority {
    Participant = 0,
    Prerender = 1,
}

/// Where a job is.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum JobState {
    Queued,
    Running,
    Done,
    /// Failed for good, with why.
    Failed(String),
}

/// A job a worker took.
#[derive(Clone, Debug)]
pub struct ClaimedJob {
    pub hash: String,
    pub spec: String,
    pub attempts: i64,
}

/// Now, in milliseconds since the epoch, by the database's clock: every process's
/// leases are measured on one clock, so that machines whose clocks differ do not take
/// each other's live jobs.
const NOW_MS: &str = "CAST(EXTRACT(EPOCH FROM clock_timestamp()) * 1000 AS BIGINT)";

impl Store {
    fn need_postgres(&self) -> Result<()> {
        match self.backend {
            Backend::Postgres => Ok(()),
            Backend::Sqlite => Err(StoreError::Config(
                "render jobs need Postgres (serve --render remote|both, diaphane worker); SQLite renders in the server process (--render local)".into(),
            )),
        }
    }

    /// The database URL this store was opened with (for a LISTEN connection).
    pub(crate) fn url(&self) -> &str {
        &self.url
    }

    /// Queues the stimulus `hash` (its spec as JSON) unless a job for it exists; a job
    /// that exists keeps its state and takes the higher priority of the two. A failed
    /// job is queued again once `retry_failed_after_ms` has passed since it failed (a
    /// fixed model, a restarted GPU), so that a failure is not for ever.
    pub async fn queue_render(
        &self,
        hash: &str,
        spec: &str,
        priority: JobPriority,
        retry_failed_after_ms: i64,
    ) -> Result<()> {
        let retry = format!("render_jobs.state = 'failed' AND render_jobs.updated_ms < {NOW_MS} - $4");
        let on_conflict = format!(
            "state = CASE WHEN {retry} THEN 'queued' ELSE render_jobs.state END, \
             attempts = CASE WHEN {retry} THEN 0 ELSE render_jobs.attempts END, \
             updated_ms = CASE WHEN {retry} THEN {NOW_MS} ELSE render_jobs.updated_ms END"
        );
        self.upsert_job(hash, spec, priority, &on_conflict, Some(retry_failed_after_ms))
            .await
    }

    /// Queues `hash` again whatever became of its job, unless one is queued or running:
    /// a job done whose PNG the store no longer holds (a gc, a bucket emptied), or a
    /// failed one a prerender asks for again.
    pub async fn requeue_render(&self, hash: &str, spec: &str, priority: JobPriority) -> Result<()> {
        let busy = "render_jobs.state IN ('queued', 'running')";
        let on_conflict = format!(
            "state = CASE WHEN {busy} THEN render_jobs.state ELSE 'queued' END, \
             attempts = CASE WHEN {busy} THEN render_jobs.attempts ELSE 0 END, \
             error = CASE WHEN {busy} THEN render_jobs.error ELSE NULL END, \
             updated_ms = {NOW_MS}"
        );
        self.upsert_job(hash, spec, priority, &on_conflict, None).await
    }

    /// Inserts a queued job for `hash`, or sets `on_conflict` on the job that exists
    /// (whose priority becomes the higher of the two), and tells the workers. `$4`, if
    /// `on_conflict` reads it, is `param`.
    async fn upsert_job(
        &self,
        hash: &str,
        spec: &str,
        priority: JobPriority,
        on_conflict: &str,
        param: Option<i64>,
    ) -> Result<()> {
        self.need_postgres()?;
        let sql = format!(
            "INSERT INTO render_jobs (hash, spec, priority, state, attempts, renders, queued_ms, updated_ms) \
             VALUES ($1, $2, $3, 'queued', 0, 0, {NOW_MS}, {NOW_MS}) \
             ON CONFLICT (hash) DO UPDATE SET \
               priority = LEAST(render_jobs.priority, EXCLUDED.priority), {on_conflict}"
        );
        let mut q = sqlx::query(sqlx::AssertSqlSafe(sql))
            .bind(hash)
            .bind(spec)
            .bind(priority as i64);
        if let Some(p) = param {
            q = q.bind(p);
        }
        q.execute(&self.writes).await?;
        self.notify(QUEUED_CHANNEL, hash).await
    }

    /// The jobs of `hashes` that exist, with their states (queried 500 at a time).
    pub async fn render_states(&self, hashes: &[String]) -> Result<Vec<(String, JobState)>> {
        let mut out = Vec::with_capacity(hashes.len());
        for chunk in hashes.chunks(500) {
            let marks: Vec<String> = (1..=chunk.len()).map(|i| format!("${i}")).collect();
            // Only placeholders are formatted into the text; the hashes are bound.
            let sql = format!(
                "SELECT hash, state, error FROM render_jobs WHERE hash IN ({})",
                marks.join(", ")
            );
            let mut q = sqlx::query_as::<_, (String, String, Option<String>)>(sqlx::AssertSqlSafe(sql));
            for h in chunk {
                q = q.bind(h);
            }
            for (hash, state, error) in q.fetch_all(&self.pool).await? {
                out.push((hash, job_state(&state, error)));
            }
        }
        Ok(out)
    }

    /// Takes the most urgent job that is queued, or whose worker's lease has expired,
    /// for `worker` until `lease_ms` from now. A job whose lease expired after its last
    /// allowed attempt is failed instead (and its waiters told).
    pub async fn claim_render(&self, worker: &str, lease_ms: i64) -> Result<Option<ClaimedJob>> {
        self.need_postgres()?;
        let given_up: Vec<String> = sqlx::query_scalar(sqlx::AssertSqlSafe(format!(
            "UPDATE render_jobs SET state = 'failed', updated_ms = {NOW_MS}, \
               error = 'the render worker stopped ' || attempts || ' times while rendering it' \
             WHERE state = 'running' AND lease_until_ms < {NOW_MS} AND attempts >= $1 RETURNING hash"
        )))
        .bind(MAX_JOB_ATTEMPTS)
        .fetch_all(&self.writes)
        .await?;
        for hash in given_up {
            self.notify_done(&hash).await?;
        }
        let row: Option<(String, String, i64)> = sqlx::query_as(sqlx::AssertSqlSafe(format!(
            "UPDATE render_jobs SET state = 'running', worker = $1, lease_until_ms = {NOW_MS} + $2, \
               attempts = attempts + 1, updated_ms = {NOW_MS} \
             WHERE hash = (SELECT hash FROM render_jobs \
                           WHERE state = 'queued' OR (state = 'running' AND lease_until_ms < {NOW_MS}) \
                           ORDER BY priority, queued_ms, hash LIMIT 1 FOR UPDATE SKIP LOCKED) \
             RETURNING hash, spec, attempts"
        )))
        .bind(worker)
        .bind(lease_ms)
        .fetch_optional(&self.writes)
        .await?;
        Ok(row.map(|(hash, spec, attempts)| ClaimedJob { hash, spec, attempts }))
    }

    /// Extends `worker`'s lease on `hash`; false when the job is no longer its own (the
    /// lease expired and another worker took it).
    pub async fn renew_render(&self, hash: &str, worker: &str, lease_ms: i64) -> Result<bool> {
        let n = sqlx::query(sqlx::AssertSqlSafe(format!(
            "UPDATE render_jobs SET lease_until_ms = {NOW_MS} + $1 WHERE hash = $2 AND worker = $3 AND state = 'running'"
        )))
        .bind(lease_ms)
        .bind(hash)
        .bind(worker)
        .execute(&self.writes)
        .await?
        .rows_affected();
        Ok(n == 1)
    }

    /// Gives `worker`'s job back to the queue without a verdict: it could not be done for
    /// a reason that may pass (the shared store failed, the worker's queue was full).
    pub async fn release_render(&self, hash: &str, worker: &str) -> Result<()> {
        self.need_postgres()?;
        sqlx::query(sqlx::AssertSqlSafe(format!(
            "UPDATE render_jobs SET state = 'queued', worker = NULL, lease_until_ms = NULL, updated_ms = {NOW_MS} \
             WHERE hash = $1 AND worker = $2 AND state = 'running'"
        )))
        .bind(hash)
        .bind(worker)
        .execute(&self.writes)
        .await?;
        self.notify(QUEUED_CHANNEL, hash).await
    }

    /// Marks `worker`'s job done (its PNG is in the shared store) and tells the waiters.
    pub async fn finish_render(&self, hash: &str, worker: &str, result: std::result::Result<(), String>) -> Result<()> {
        match result {
            Ok(()) => {
                sqlx::query(sqlx::AssertSqlSafe(format!(
                    "UPDATE render_jobs SET state = 'done', renders = renders + 1, error = NULL, updated_ms = {NOW_MS} \
                     WHERE hash = $1 AND worker = $2"
                )))
                .bind(hash)
                .bind(worker)
                .execute(&self.writes)
                .await?;
            }
            Err(why) => {
                sqlx::query(sqlx::AssertSqlSafe(format!(
                    "UPDATE render_jobs SET state = 'failed', error = $1, updated_ms = {NOW_MS} WHERE hash = $2 AND worker = $3"
                )))
                    .bind(super::cut(&why, 2000))
                    .bind(hash)
                    .bind(worker)
                    .execute(&self.writes)
                    .await?;
            }
        }
        self.notify_done(hash).await
    }

    async fn notify_done(&self, hash: &str) -> Result<()> {
        self.notify(DONE_CHANNEL, hash).await
    }

    async fn notify(&self, channel: &str, hash: &str) -> Result<()> {
        sqlx::query("SELECT pg_notify($1, $2)")
            .bind(channel)
            .bind(hash)
            .execute(&self.pool)
            .await?;
        Ok(())
    }

    /// The job of `hash`, if there is one.
    pub async fn render_state(&self, hash: &str) -> Result<Option<JobState>> {
        let row: Option<(String, Option<String>)> =
            sqlx::query_as("SELECT state, error FROM render_jobs WHERE hash = $1")
                .bind(hash)
                .fetch_optional(&self.pool)
                .await?;
        Ok(row.map(|(state, error)| job_state(&state, error)))
    }

    /// Per state, how many jobs; and the renders done in all (each job's count of
    /// renders: 1 per stimulus unless a worker died after storing it).
    pub async fn render_job_counts(&self) -> Result<(Vec<(String, i64)>, i64)> {
        let states: Vec<(String, i64)> =
            sqlx::query_as("SELECT state, COUNT(*) FROM render_jobs GROUP BY state ORDER BY state")
                .fetch_all(&self.pool)
                .await?;
        let renders: Option<i64> = sqlx::query_scalar("SELECT CAST(SUM(renders) AS BIGINT) FROM render_jobs")
            .fetch_one(&self.pool)
            .await?;
        Ok((states, renders.unwrap_or(0)))
    }
}

fn job_state(state: &str, error: Option<String>) -> JobState {
    match state {
        "queued" => JobState::Queued,
        "running" => JobState::Running,
        "done" => JobState::Done,
        _ => JobState::Failed(error.unwrap_or_else(|| "the render failed".into())),
    }
}
