//! Trials: stored once per idempotency key, with the server's own scores.

use sqlx::Row;

use super::{Store, StoreError, now_rfc3339};

/// The scores the server computed from ground truth (`diaphane_study::scoring::score`).
pub use diaphane_study::quality::TrialSignals;
pub use diaphane_study::scoring::TrialScores;

/// A trial's time: a finite positive number of milliseconds (a completion time is
/// summarised on the log scale). The one rule, for the HTTP handler and the store alike.
/// A time that is a number but cannot be a person's (below 50 ms, above 30 minutes:
/// `diaphane_study::quality::plausible_time_ms`) is stored, answer and all, and marked
/// `timing_invalid` with reason `implausible`: the page must never lose an answer.
pub fn check_time_ms(time_ms: f64) -> Result<(), StoreError> {
    if time_ms.is_finite() && time_ms > 0.0 {
        Ok(())
    } else {
        Err(StoreError::Invalid(format!(
            "time_ms must be a finite positive number of milliseconds, got {time_ms}"
        )))
    }
}

/// An idempotency key: 16–64 characters (a UUID is 36), no control characters.
pub fn check_idempotency_key(key: &str) -> Result<(), StoreError> {
    // Characters, as the API documents it (a UUID is 36 of them).
    if (16..=64).contains(&key.chars().count()) && !key.chars().any(char::is_control) {
        Ok(())
    } else {
        Err(StoreError::Invalid(
            "the idempotency key must have 16–64 characters, none of them control characters".into(),
        ))
    }
}

#[derive(Clone, Debug, PartialEq)]
pub struct NewTrial {
    pub idempotency_key: String,
    pub trial_key: String,
    pub part: String,
    pub scene_id: String,
    pub model: String,
    pub method: String,
    pub practice: bool,
    /// The participant's response as posted (JSON text).
    pub response: String,
    pub time_ms: f64,
    pub scores: TrialScores,
    pub stimulus_hash: String,
    pub renderer_version: String,
    /// The trial's 1-based place in the participant's session (the order of their plan).
    pub position: i64,
    /// Shape trials: the gauge's starting orientation, `[slant, tilt]` in degrees.
    pub gauge_start_deg: Option<[f64; 2]>,
    /// An attention check (reported apart, left out of the analysis).
    pub attention_check: bool,
    /// What the page measured while the stimulus was shown (checked by the caller).
    pub signals: TrialSignals,
}

#[derive(Clone, Debug, PartialEq)]
pub struct StoredTrial {
    pub id: i64,
    pub trial_key: String,
    /// False when the post repeated a trial already stored (same idempotency key, or
    /// the same trial answered again): the first answer stands.
    pub created: bool,
}

/// How many columns [`bind_trial`] binds per trial.
pub(super) const TRIAL_PARAMETERS: usize = 32;

/// The head of both trial inserts: the [`TRIAL_PARAMETERS`] columns [`bind_trial`]
/// binds, in order (a macro: sqlx wants `&'static str` SQL).
macro_rules! insert_trial_into {
    () => {
        "INSERT INTO trials (participant_id, idempotency_key, trial_key, part, scene_id, model, method, practice, \
         response, time_ms, angle_error_deg, tilt_error_deg, slant_error_deg, abs_tilt_error_deg, \
         abs_slant_error_deg, depth_error, text_error, stimulus_hash, renderer_version, received_at, position, \
         gauge_initial_slant_deg, gauge_initial_tilt_deg, text_unreadable, attention_check, stimulus_css_px, \
         stimulus_device_px, hidden_ms, focus_losses, fullscreen_exits, timing_invalid, timing_invalid_reason) "
    };
}

/// Binds a trial's [`TRIAL_PARAMETERS`] columns, in the order both inserts list them.
pub(super) fn bind_trial<'q>(
    q: sqlx::query::Query<'q, sqlx::Any, sqlx::any::AnyArguments>,
    participant_id: i64,
    t: &'q NewTrial,
) -> sqlx::query::Query<'q, sqlx::Any, sqlx::any::AnyArguments> {
    let s = &t.scores;
    // A time out of the plausible range is stored (the answer counts) and marked.
    let timing = diaphane_study::quality::trial_timing(t.time_ms, &t.signals);
    q.bind(participant_id)
        .bind(&t.idempotency_key)
        .bind(&t.trial_key)
        .bind(&t.part)
        .bind(&t.scene_id)
        .bind(&t.model)
        .bind(&t.method)
        .bind(i64::from(t.practice))
        .bind(&t.response)
        .bind(t.time_ms)
        .bind(s.angle_error_deg)
        .bind(s.tilt_error_deg)
        .bind(s.slant_error_deg)
        .bind(s.tilt_error_deg.map(f64::abs))
        .bind(s.slant_error_deg.map(f64::abs))
        .bind(s.depth_error)
        .bind(s.text_error)
        .bind(&t.stimulus_hash)
        .bind(&t.renderer_version)
        .bind(now_rfc3339())
        .bind(t.position)
        .bind(t.gauge_start_deg.map(|g| g[0]))
        .bind(t.gauge_start_deg.map(|g| g[1]))
        .bind(s.text_unreadable)
        .bind(i64::from(t.attention_check))
        .bind(t.signals.stimulus_css_px)
        .bind(t.signals.stimulus_device_px)
        .bind(t.signals.hidden_ms)
        .bind(t.signals.focus_losses.map(i64::from))
        .bind(t.signals.fullscreen_exits.map(i64::from))
        .bind(timing.0.map(i64::from))
        .bind(timing.1)
}

fn check_trial(t: &NewTrial) -> Result<(), StoreError> {
    check_idempotency_key(&t.idempotency_key)?;
    check_time_ms(t.time_ms)?;
    t.signals.check().map_err(|e| StoreError::Invalid(e.0))
}

impl Store {
    /// Stores a trial of `participant_id` exactly once. A repeated idempotency key of the
    /// same participant, or a second answer to the same trial, stores nothing and
    /// returns the stored trial; a key that belongs to another participant is refused.
    pub async fn record_trial(&self, participant_id: i64, t: &NewTrial) -> Result<StoredTrial, StoreError> {
        check_trial(t)?;
        if let Some(id) = self.insert_trial(participant_id, t).await? {
            // New under every unique key: nothing else to check.
            return Ok(StoredTrial {
                id,
                trial_key: t.trial_key.clone(),
                created: true,
            });
        }
        let by_key = sqlx::query("SELECT id, participant_id, trial_key FROM trials WHERE idempotency_key = $1")
            .bind(&t.idempotency_key)
            .fetch_optional(&self.pool)
            .await?;
        if let Some(r) = by_key {
            let owner: i64 = r.try_get("participant_id")?;
            let key: String = r.try_get("trial_key")?;
            if owner != participant_id || key != t.trial_key {
                return Err(StoreError::Conflict(
                    "this idempotency key was used for another trial; generate a new key per trial".into(),
                ));
            }
            return Ok(StoredTrial {
                id: r.try_get("id")?,
                trial_key: key,
                created: false,
            });
        }
        // Not stored under this key: the trial was answered before under another key.
        let r = sqlx::query("SELECT id FROM trials WHERE participant_id = $1 AND trial_key = $2")
            .bind(participant_id)
            .bind(&t.trial_key)
            .fetch_one(&self.pool)
            .await?;
        Ok(StoredTrial {
            id: r.try_get("id")?,
            trial_key: t.trial_key.clone(),
            created: false,
        })
    }

    /// The plain insert of a trial, its id when stored (nothing is stored on a conflict):
    /// `record_trial`'s first statement, and for a new trial its only one — which is why
    /// `diaphane bench ingest` times `record_trial` of new trials as the database's
    /// ceiling.
    pub(crate) async fn insert_trial(&self, participant_id: i64, t: &NewTrial) -> Result<Option<i64>, StoreError> {
        Ok(bind_trial(
            sqlx::query(concat!(
                insert_trial_into!(),
                "VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9, $10, $11, $12, $13, $14, $15, $16, $17, $18, $19, $20, \
             $21, $22, $23, $24, $25, $26, $27, $28, $29, $30, $31, $32) \
             ON CONFLICT DO NOTHING RETURNING id"
            )),
            participant_id,
            t,
        )
        .fetch_optional(&self.pool)
        .await?
        .map(|r| r.try_get::<i64, _>("id"))
        .transpose()?)
    }

    /// The trial path's one statement: inserts the trial if the participant may post
    /// (started, consented, registered) and it is new under every unique key; its id,
    /// or `None` (then [`Store::record_trial`] tells a repeat from a refusal). The
    /// statement runs in the trial writer's next group commit, many trials to one
    /// transaction, and this returns once that has committed (`group_commit.rs`).
    pub async fn insert_trial_if_registered(
        &self,
        participant_id: i64,
        t: &NewTrial,
    ) -> Result<Option<i64>, StoreError> {
        check_trial(t)?;
        self.trial_writer.insert(participant_id, t).await
    }

    /// What the trial writer has done since the store was opened: batches, their sizes
    /// and commit times (`diaphane bench ingest` reports them per run).
    pub fn batch_stats(&self) -> super::BatchStats {
        self.trial_writer.stats()
    }

    /// Trials waiting for the writer's next batch.
    pub fn trials_queued(&self) -> usize {
        self.trial_writer.queued()
    }

    /// Trials and updates in the batch the writer is writing now (0 between batches).
    pub fn trials_writing(&self) -> usize {
        self.trial_writer.writing()
    }

    /// Trials stored, in every study (what `bench ingest` counts).
    pub async fn trials_stored(&self) -> Result<i64, StoreError> {
        Ok(sqlx::query_scalar("SELECT COUNT(*) FROM trials")
            .fetch_one(&self.pool)
            .await?)
    }

    /// The trial keys a participant has answered (their progress through the sequence).
    pub async fn answered(&self, participant_id: i64) -> Result<Vec<String>, StoreError> {
        let rows = sqlx::query("SELECT trial_key FROM trials WHERE participant_id = $1 ORDER BY id")
            .bind(participant_id)
            .fetch_all(&self.pool)
            .await?;
        rows.iter().map(|r| Ok(r.try_get("trial_key")?)).collect()
    }
}

impl Store {
    /// The times (ms) of the study's most recent `limit` trials of a part whose time
    /// counts (pilot runs included): what the consent's duration estimate takes its
    /// median from.
    pub async fn recent_times_ms(&self, study_id: i64, part: &str, limit: i64) -> Result<Vec<f64>, StoreError> {
        Ok(sqlx::query_scalar(
            "SELECT t.time_ms FROM trials t JOIN participants p ON p.id = t.participant_id \
             WHERE p.study_id = $1 AND t.part = $2 AND t.attention_check = 0 \
             AND (t.timing_invalid IS NULL OR t.timing_invalid = 0) ORDER BY t.id DESC LIMIT $3",
        )
        .bind(study_id)
        .bind(part)
        .bind(limit)
        .fetch_all(&self.pool)
        .await?)
    }
}
