//! Participants: joining a study (assignment to the least-filled Latin-square cell),
//! resuming, registration, finishing, exclusion.

use sqlx::Row;
use sqlx::any::AnyRow;
use std::sync::PoisonError;

use super::{Backend, Store, StoreError, Study, now_rfc3339, random_token};

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ParticipantState {
    Started,
    Finished,
    Excluded,
}

impl ParticipantState {
    pub fn as_str(self) -> &'static str {
        match self {
            ParticipantState::Started => "started",
            ParticipantState::Finished => "finished",
            ParticipantState::Excluded => "excluded",
        }
    }

    pub(super) fn parse(s: &str) -> Result<ParticipantState, StoreError> {
        match s {
            "started" => Ok(ParticipantState::Started),
            "finished" => Ok(ParticipantState::Finished),
            "excluded" => Ok(ParticipantState::Excluded),
            other => Err(StoreError::Corrupt(format!("participant state {other:?}"))),
        }
    }
}

#[derive(Clone, Debug, PartialEq)]
pub struct Participant {
    pub id: i64,
    pub study_id: i64,
    pub token: String,
    pub external_id: Option<String>,
    /// 0-based row of the Latin square and index of the method.
    pub row: i64,
    pub method: i64,
    pub state: ParticipantState,
    pub age: Option<i64>,
    pub gender: Option<String>,
    pub consented: bool,
    pub last_seen: i64,
    /// A pilot run (an experimenter trying the study from the dashboard): holds no cell,
    /// and is left out of every statistic and of the default exports.
    pub pilot: bool,
    /// They withdrew (and kept their answers: one who chose deletion has no row).
    pub withdrawn: bool,
}

impl Participant {
    /// Age and gender given.
    pub fn registered(&self) -> bool {
        self.age.is_some() && self.gender.is_some()
    }

    /// Whether the participant may post trials (and finish): a session that is still
    /// started, with consent and registration done. The one rule; the guarded insert's
    /// SQL ([`may_post_sql!`]) states the same for a row.
    pub fn may_post(&self) -> Result<(), StoreError> {
        if self.withdrawn {
            return Err(StoreError::Withdrawn(
                "you withdrew from this study; nothing more is recorded".into(),
            ));
        }
        if self.state != ParticipantState::Started {
            return Err(StoreError::Finished("this participation has ended".into()));
        }
        if !(self.consented && self.registered()) {
            return Err(StoreError::Conflict(
                "consent and registration come before the trials".into(),
            ));
        }
        Ok(())
    }
}

/// [`Participant::may_post`] as a condition on a `participants` row (a macro so that
/// the statement stays `&'static str`).
macro_rules! may_post_sql {
    () => {
        "state = 'started' AND consented = 1 AND age IS NOT NULL AND gender IS NOT NULL"
    };
}

/// The columns [`participant`] reads; a macro so that queries stay `&'static str`
/// (sqlx refuses SQL built at run time unless it is audited).
macro_rules! participant_columns {
    () => {
        "id, study_id, token, external_id, row_index, method_index, state, age, gender, consented, last_seen, pilot, \
         withdrawn_at"
    };
}

fn participant(r: &AnyRow) -> Result<Participant, StoreError> {
    Ok(Participant {
        id: r.try_get("id")?,
        study_id: r.try_get("study_id")?,
        token: r.try_get("token")?,
        external_id: r.try_get("external_id")?,
        row: r.try_get("row_index")?,
        method: r.try_get("method_index")?,
        state: ParticipantState::parse(&r.try_get::<String, _>("state")?)?,
        age: r.try_get("age")?,
        gender: r.try_get("gender")?,
        consented: r.try_get::<i64, _>("consented")? != 0,
        last_seen: r.try_get("last_seen")?,
        pilot: r.try_get::<i64, _>("pilot")? != 0,
        withdrawn: r.try_get::<Option<String>, _>("withdrawn_at")?.is_some(),
    })
}

macro_rules! study_to_join {
    () => {
        "SELECT id, status, design_rows, design_methods, active_timeout_s, prolific_study_id, max_participants, \
         resume_by_panel_id \
         FROM studies \
         WHERE slug = $1"
    };
}

// After the macros above: a macro_rules is in scope only below its definition.
mod join;
const STUDY_TO_JOIN: &str = study_to_join!();

/// Who is joining: the panel's ids when the link carried them, and the time.
#[derive(Clone, Debug, Default)]
pub struct Join {
    pub external_id: Option<String>,
    pub external_study: Option<String>,
    pub external_session: Option<String>,
    /// The page's own key for this browser's join (random, kept in its localStorage):
    /// a consent posted again — a retry whose answer was lost, a second tab — resumes
    /// the participant it created instead of creating another.
    pub join_key: Option<String>,
    /// Unix seconds.
    pub now: i64,
}

impl Join {
    /// A join at `now` (Unix seconds) with no panel ids and no key: an anonymous visitor.
    pub fn at(now: i64) -> Join {
        Join { now, ..Join::default() }
    }
}

#[derive(Clone, Debug, PartialEq)]
pub enum Joined {
    New(Participant),
    /// The external id has joined before and not finished: the same participant, same
    /// cell, resumes.
    Resumed(Participant),
}

impl Joined {
    pub fn participant(&self) -> &Participant {
        match self {
            Joined::New(p) | Joined::Resumed(p) => p,
        }
    }
}

/// Whether a study's row (`STUDY_TO_JOIN`) takes `who`: open, and, when it requires
/// Prolific's ids, given them with its study id. Its required Prolific study id.
fn check_study_to_join(study: &sqlx::any::AnyRow, who: &Join) -> Result<Option<String>, StoreError> {
    let status = super::StudyStatus::from_column(&study.try_get::<String, _>("status")?)?;
    if status != super::StudyStatus::Open {
        return Err(StoreError::NotOpen(format!(
            "this study is not taking participants at the moment (it is {status})"
        )));
    }
    let prolific: Option<String> = study.try_get("prolific_study_id")?;
    if let Some(required) = &prolific {
        // Prolific sends all three; a link without them did not come from the study on
        // Prolific (or was edited), and a participant is not created for it.
        let (Some(_), Some(study_id), Some(_)) = (&who.external_id, &who.external_study, &who.external_session) else {
            return Err(StoreError::Invalid(
                "this study is taken through Prolific: please open it from your Prolific study page".into(),
            ));
        };
        if study_id != required {
            return Err(StoreError::Invalid(
                "this link belongs to another Prolific study: please open the study from your Prolific page".into(),
            ));
        }
    }
    Ok(prolific)
}

/// What someone is told who joins with a panel id that is taking part from another
/// browser, in a study that does not take panel ids as proof.
pub const ALREADY_TAKING_PART: &str = "this id is already taking part in this study from another browser or device. \
     To continue here, enter the resume code you were shown when you agreed; or go back to the browser where \
     you started";

/// Whether a study's row (`STUDY_TO_JOIN`) lets a panel id alone resume.
fn resumes_by_panel_id(study: &sqlx::any::AnyRow) -> Result<bool, StoreError> {
    Ok(study.try_get::<i64, _>("resume_by_panel_id")? != 0)
}

/// What [`Store::enter`] may do for a link that nobody has joined with yet.
#[derive(Clone, Copy, Debug)]
enum Entry {
    /// Resume a known participant only.
    Resume,
    /// Resume, or create a participant in the least-filled cell.
    Join { consented: bool },
}

/// Longest reason for an exclusion, in characters.
pub const MAX_EXCLUSION_REASON: usize = 500;

/// Longest external id, study or session id kept (Prolific's are 24 characters).
pub const MAX_EXTERNAL_ID: usize = 128;

/// What never changes about a participant once they joined: their id, study and cell.
/// A trial needs only this (whether they may still post is checked by the insert itself,
/// `Store::insert_trial_if_registered`), so it is kept by token and a trial costs one
/// statement.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Identity {
    pub id: i64,
    pub study_id: i64,
    pub row: i64,
    pub method: i64,
    /// When `last_seen` was last written by this process.
    seen: i64,
}

/// Identities kept (a few MB at most); beyond it the least recently seen are forgotten
/// (and read again from the database when their participant comes back).
pub const IDENTITIES_KEPT: usize = 100_000;

/// How stale `last_seen` may be (seconds): far below any activity timeout (minutes).
pub const LAST_SEEN_RESOLUTION_S: i64 = 15;

impl Store {
    /// Assigns a participant to the least-filled (row, method) cell of an open study,
    /// counting finished participants and those started and seen within the study's
    /// timeout (an abandoned cell is reused); ties go to the first cell in the thesis's
    /// order (fig. 5.4: row 1 with each method, then row 2, …). One transaction that
    /// holds the study's write lock (SQLite `BEGIN IMMEDIATE`; Postgres `SELECT … FOR
    /// UPDATE` on the study's row), so simultaneous joins — from any number of server
    /// processes on one database — are serialised and never fill a cell twice.
    pub async fn join(&self, slug: &str, who: &Join) -> Result<Joined, StoreError> {
        Ok(self
            .enter(slug, who, Entry::Join { consented: false })
            .await?
            .expect("joining always returns a participant"))
    }

    /// As [`Store::join`], for a participant who has just agreed to the consent text: a
    /// new participant is created consented, a resumed one is marked consented. The
    /// study page creates participants only this way (a GET of the link creates nobody).
    pub async fn join_consented(&self, slug: &str, who: &Join) -> Result<Joined, StoreError> {
        Ok(self
            .enter(slug, who, Entry::Join { consented: true })
            .await?
            .expect("joining always returns a participant"))
    }

    /// The participant an external id resumes, checked as [`Store::join`] checks it
    /// (the study open, Prolific's ids, the session id), or `None` when nobody has joined
    /// with it: creates nothing, so a link preview or a crawler holds no cell.
    pub async fn resume(&self, slug: &str, who: &Join) -> Result<Option<Participant>, StoreError> {
        Ok(self
            .enter(slug, who, Entry::Resume)
            .await?
            .map(|j| j.participant().clone()))
    }

    /// The participant holding `token`, seen now (`last_seen` updated when it is
    /// [`LAST_SEEN_RESOLUTION_S`] or more behind).
    pub async fn participant(&self, token: &str, now: i64) -> Result<Participant, StoreError> {
        let row = sqlx::query(concat!(
            "SELECT ",
            participant_columns!(),
            " FROM participants WHERE token = $1"
        ))
        .bind(token);
        Ok(self.seen_participant(row, now).await?.0)
    }

    /// The one participant a token query finds, seen now, with its row.
    async fn seen_participant<'q>(
        &self,
        query: sqlx::query::Query<'q, sqlx::Any, sqlx::any::AnyArguments>,
        now: i64,
    ) -> Result<(Participant, AnyRow), StoreError> {
        let Some(row) = query.fetch_optional(&self.pool).await? else {
            return Err(StoreError::NotFound("unknown participant".into()));
        };
        let mut p = participant(&row)?;
        self.seen(&mut p, now).await?;
        Ok((p, row))
    }

    /// The identity of the participant holding `token` (seen now, as
    /// [`Store::participant`]): from memory after the first request, so that a trial
    /// reads nothing before its insert.
    pub async fn identity(&self, token: &str, now: i64) -> Result<Identity, StoreError> {
        let kept = self
            .identities
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .get(token)
            .cloned();
        if let Some(mut who) = kept {
            if now - who.seen >= LAST_SEEN_RESOLUTION_S {
                self.write_seen(who.id, now).await?;
                who.seen = now;
                if let Some(w) = self
                    .identities
                    .lock()
                    .unwrap_or_else(PoisonError::into_inner)
                    .get_mut(token)
                {
                    w.seen = now;
                }
            }
            return Ok(who);
        }
        let p = self.participant(token, now).await?;
        let who = Identity {
            id: p.id,
            study_id: p.study_id,
            row: p.row,
            method: p.method,
            seen: p.last_seen,
        };
        self.identities
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .insert(token.to_string(), who.clone());
        Ok(who)
    }

    /// The participant holding `token` and their study, in one query: every
    /// participant request needs both (seen now, as [`Store::participant`]).
    pub async fn participant_and_study(&self, token: &str, now: i64) -> Result<(Participant, Study), StoreError> {
        let row = sqlx::query(
            "SELECT p.id, p.study_id, p.token, p.external_id, p.row_index, p.method_index, p.state, p.age, \
             p.gender, p.consented, p.last_seen, p.pilot, p.withdrawn_at, s.slug AS study_slug, s.title AS study_title, \
             s.status AS study_status, s.consent_text AS study_consent_text, \
             s.completion_code AS study_completion_code, s.redirect_url AS study_redirect_url, \
             s.active_timeout_s AS study_active_timeout_s, s.prolific_study_id AS study_prolific_study_id, \
             s.contact_text AS study_contact_text, s.min_screen_width AS study_min_screen_width, \
             s.min_screen_height AS study_min_screen_height, s.min_stimulus_px AS study_min_stimulus_px, \
             s.joins_per_address AS study_joins_per_address, s.max_participants AS study_max_participants, \
             s.resume_by_panel_id AS study_resume_by_panel_id, \
             s.exclusion_rules AS study_exclusion_rules, \
             s.fullscreen AS study_fullscreen, \
             s.retention_days AS study_retention_days, s.closed_at AS study_closed_at, \
             s.identifiers_erased_at AS study_identifiers_erased_at \
             FROM participants p JOIN studies s ON s.id = p.study_id WHERE p.token = $1",
        )
        .bind(token);
        let (p, row) = self.seen_participant(row, now).await?;
        let study = Study::from_row(&row, "study_", p.study_id, self.package_of(p.study_id).await?)?;
        Ok((p, study))
    }

    /// Records that a started participant was seen at `now`: written at most every
    /// LAST_SEEN_RESOLUTION_S, since otherwise every trial would cost a second durable
    /// write (measured: `diaphane bench ingest`).
    async fn seen(&self, p: &mut Participant, now: i64) -> Result<(), StoreError> {
        if p.state == ParticipantState::Started && now - p.last_seen >= LAST_SEEN_RESOLUTION_S {
            self.write_seen(p.id, now).await?;
            p.last_seen = now;
        }
        Ok(())
    }

    /// Through the trial writer, in its next batch: on its own it would take the
    /// database's write lock between two batches of trials (`group_commit.rs`).
    async fn write_seen(&self, participant_id: i64, now: i64) -> Result<(), StoreError> {
        self.trial_writer.seen(participant_id, now).await
    }

    pub async fn consent(&self, participant_id: i64) -> Result<(), StoreError> {
        sqlx::query("UPDATE participants SET consented = 1 WHERE id = $1 AND state = 'started'")
            .bind(participant_id)
            .execute(&self.writes)
            .await?;
        Ok(())
    }

    /// Age in 16..=120; gender one of female, male, other, prefer-not-to-say.
    pub async fn register(&self, participant_id: i64, age: i64, gender: &str) -> Result<(), StoreError> {
        if !(16..=120).contains(&age) {
            return Err(StoreError::Invalid(format!(
                "age must be between 16 and 120, got {age}"
            )));
        }
        if !["female", "male", "other", "prefer-not-to-say"].contains(&gender) {
            return Err(StoreError::Invalid(format!(
                "gender must be female, male, other or prefer-not-to-say, got {gender:?}"
            )));
        }
        // Once a trial is stored, the registration it was answered under is part of the
        // record: the same values again are a retry (fine), other values a conflict.
        let updated = sqlx::query(
            "UPDATE participants SET age = $1, gender = $2 WHERE id = $3 AND state = 'started' \
             AND (NOT EXISTS (SELECT 1 FROM trials WHERE participant_id = $3) OR (age = $1 AND gender = $2))",
        )
        .bind(age)
        .bind(gender)
        .bind(participant_id)
        .execute(&self.writes)
        .await?
        .rows_affected();
        if updated == 0 {
            // Either the participation has ended (finished or excluded meanwhile), or the
            // values differ from those the trials were answered under.
            let state: Option<String> = sqlx::query_scalar("SELECT state FROM participants WHERE id = $1")
                .bind(participant_id)
                .fetch_optional(&self.writes)
                .await?;
            return Err(match state.as_deref() {
                None => StoreError::NotFound("no such participant".into()),
                Some("started") => StoreError::Conflict(
                    "your age and gender were recorded with your first answer and cannot change now".into(),
                ),
                Some(_) => StoreError::Finished("this participation has ended".into()),
            });
        }
        Ok(())
    }

    pub async fn finish(&self, participant_id: i64) -> Result<(), StoreError> {
        sqlx::query("UPDATE participants SET state = 'finished', finished_at = $1 WHERE id = $2 AND state = 'started'")
            .bind(now_rfc3339())
            .bind(participant_id)
            .execute(&self.writes)
            .await?;
        Ok(())
    }

    /// Excludes a participant with the experimenter's `reason` (their cell is free
    /// again; the reason is kept and exported), or, with `None`, restores them (they
    /// count again: `finished` if they finished, else `started`; the reason is cleared).
    pub async fn set_excluded(&self, participant_id: i64, reason: Option<&str>) -> Result<(), StoreError> {
        let done =
            match reason {
                Some(reason) => {
                    let reason = reason.trim();
                    if reason.is_empty() || reason.chars().count() > MAX_EXCLUSION_REASON || reason.contains('\0') {
                        return Err(StoreError::Invalid(format!(
                            "an exclusion needs a reason of 1–{MAX_EXCLUSION_REASON} characters"
                        )));
                    }
                    // The rules' reasons begin so, and the methods paragraph counts them
                    // per rule by it: an experimenter's own reason may not pass for one.
                    // Nor for a participant's own withdrawal, which a shared export keeps
                    // word for word (an experimenter's words it replaces).
                    if reason
                        .to_lowercase()
                        .starts_with(crate::export::WITHDRAWAL_REASON_PREFIX)
                    {
                        return Err(StoreError::Invalid(format!(
                            "a reason may not begin with {:?}: that is how a participant's withdrawal is recorded",
                            crate::export::WITHDRAWAL_REASON_PREFIX
                        )));
                    }
                    if reason
                        .to_lowercase()
                        .starts_with(diaphane_study::quality::RULES_REASON_PREFIX.trim_end())
                    {
                        return Err(StoreError::Invalid(format!(
                            "a reason may not begin with {:?}: that is how the exclusion rules' own reasons begin",
                            diaphane_study::quality::RULES_REASON_PREFIX.trim_end()
                        )));
                    }
                    // A person's exclusion replaces an earlier restore: the rules may
                    // name them again after a later restore only.
                    sqlx::query(
                        "UPDATE participants SET state = 'excluded', exclusion_reason = $1, kept_despite_rules = 0 \
                         WHERE id = $2",
                    )
                    .bind(reason)
                    .bind(participant_id)
                    .execute(&self.writes)
                    .await?
                }
                None => sqlx::query(
                    "UPDATE participants SET state = CASE WHEN finished_at IS NULL THEN 'started' ELSE 'finished' END, \
                     exclusion_reason = NULL, kept_despite_rules = 1 WHERE id = $1 AND state = 'excluded' \
                     AND withdrawn_at IS NULL",
                )
                .bind(participant_id)
                .execute(&self.writes)
                .await?,
            };
        if done.rows_affected() == 0 {
            let withdrawn: Option<Option<String>> =
                sqlx::query_scalar("SELECT withdrawn_at FROM participants WHERE id = $1")
                    .bind(participant_id)
                    .fetch_optional(&self.pool)
                    .await?;
            match withdrawn {
                None if reason.is_some() => {
                    return Err(StoreError::NotFound(format!("no participant {participant_id}")));
                }
                Some(Some(_)) if reason.is_none() => {
                    return Err(StoreError::Conflict(format!(
                        "participant {participant_id} withdrew: their withdrawal is theirs, and cannot be undone here"
                    )));
                }
                _ => {}
            }
        }
        Ok(())
    }

    /// How many participants count toward each (row, method) cell now, row-major.
    pub async fn cell_counts(&self, slug: &str, now: i64) -> Result<Vec<Vec<i64>>, StoreError> {
        let study =
            sqlx::query("SELECT id, design_rows, design_methods, active_timeout_s FROM studies WHERE slug = $1")
                .bind(slug)
                .fetch_optional(&self.pool)
                .await?
                .ok_or_else(|| StoreError::NotFound(format!("no study {slug:?}")))?;
        let (id, rows, methods, timeout): (i64, i64, i64, i64) = (
            study.try_get("id")?,
            study.try_get("design_rows")?,
            study.try_get("design_methods")?,
            study.try_get("active_timeout_s")?,
        );
        let counts = filled_cells(&self.pool, id, rows, methods, now - timeout).await?;
        Ok(counts)
    }
}

/// A participant as the dashboard's monitor lists them.
#[derive(Clone, Debug, PartialEq)]
pub struct ParticipantRow {
    pub id: i64,
    pub external_id: Option<String>,
    /// 0-based row and method index.
    pub row: i64,
    pub method: i64,
    pub state: ParticipantState,
    /// What the monitor shows: `started` (no trial yet), `in progress`, `abandoned`
    /// (started, not seen within the study's timeout: the cell is free again),
    /// `finished` or `excluded`.
    pub activity: &'static str,
    pub age: Option<i64>,
    pub gender: Option<String>,
    pub created_at: String,
    /// Unix seconds.
    pub last_seen: i64,
    pub finished_at: Option<String>,
    /// Trials stored, practice included.
    pub answered: i64,
    /// Why they were excluded (while excluded).
    pub exclusion_reason: Option<String>,
    /// A pilot run (listed as such; deleted with one click).
    pub pilot: bool,
    /// They withdrew, keeping their answers (cannot be restored).
    pub withdrawn: bool,
}

impl Store {
    /// Every participant of the study with their state and progress, newest first.
    pub async fn participants_overview(&self, study_id: i64, now: i64) -> Result<Vec<ParticipantRow>, StoreError> {
        let timeout: i64 = sqlx::query_scalar("SELECT active_timeout_s FROM studies WHERE id = $1")
            .bind(study_id)
            .fetch_optional(&self.pool)
            .await?
            .ok_or_else(|| StoreError::NotFound(format!("no study {study_id}")))?;
        let rows = sqlx::query(
            "SELECT p.id, p.external_id, p.row_index, p.method_index, p.state, p.age, p.gender, p.created_at,              p.last_seen, p.finished_at, p.exclusion_reason, p.pilot, p.withdrawn_at, (SELECT COUNT(*) FROM trials t WHERE t.participant_id = p.id) AS answered              FROM participants p WHERE p.study_id = $1 ORDER BY p.id DESC",
        )
        .bind(study_id)
        .fetch_all(&self.pool)
        .await?;
        rows.iter()
            .map(|r| {
                let state = ParticipantState::parse(&r.try_get::<String, _>("state")?)?;
                let last_seen: i64 = r.try_get("last_seen")?;
                let answered: i64 = r.try_get("answered")?;
                let activity = match state {
                    ParticipantState::Excluded => "excluded",
                    ParticipantState::Finished => "finished",
                    ParticipantState::Started if last_seen < now - timeout => "abandoned",
                    ParticipantState::Started if answered == 0 => "started",
                    ParticipantState::Started => "in progress",
                };
                Ok(ParticipantRow {
                    id: r.try_get("id")?,
                    external_id: r.try_get("external_id")?,
                    row: r.try_get("row_index")?,
                    method: r.try_get("method_index")?,
                    state,
                    activity,
                    age: r.try_get("age")?,
                    gender: r.try_get("gender")?,
                    created_at: r.try_get("created_at")?,
                    last_seen,
                    finished_at: r.try_get("finished_at")?,
                    answered,
                    exclusion_reason: r.try_get("exclusion_reason")?,
                    pilot: r.try_get::<i64, _>("pilot")? != 0,
                    withdrawn: r.try_get::<Option<String>, _>("withdrawn_at")?.is_some(),
                })
            })
            .collect()
    }

    /// The study a participant (by id) belongs to.
    pub async fn participant_study(&self, participant_id: i64) -> Result<i64, StoreError> {
        sqlx::query_scalar("SELECT study_id FROM participants WHERE id = $1")
            .bind(participant_id)
            .fetch_optional(&self.pool)
            .await?
            .ok_or_else(|| StoreError::NotFound(format!("no participant {participant_id}")))
    }
}

/// The (row, method) cell the next participant joins: the least filled, the first in
/// row-major order among equals. Methods vary fastest, so at any moment the methods'
/// counts differ by at most one, and within each method the Latin-square rows do too.
pub(crate) fn least_filled_cell(counts: &[Vec<i64>]) -> Option<(i64, i64)> {
    let methods = counts.first()?.len();
    let (cell, _) = counts.iter().flatten().enumerate().min_by_key(|(i, n)| (**n, *i))?;
    Some(((cell / methods) as i64, (cell % methods) as i64))
}

/// How many participants count toward each (row, method) cell, row-major: those who
/// finished and those started and seen at or after `seen_since`. The one definition of a
/// cell's fill, for assignment (inside its transaction) and for monitoring.
async fn filled_cells<'e, E>(
    executor: E,
    study_id: i64,
    rows: i64,
    methods: i64,
    seen_since: i64,
) -> Result<Vec<Vec<i64>>, StoreError>
where
    E: sqlx::Executor<'e, Database = sqlx::Any>,
{
    let mut counts = vec![vec![0i64; methods.max(0) as usize]; rows.max(0) as usize];
    let filled = sqlx::query(
        "SELECT row_index, method_index, COUNT(*) AS n FROM participants \
         WHERE study_id = $1 AND pilot = 0 AND (state = 'finished' OR (state = 'started' AND last_seen >= $2)) \
         GROUP BY row_index, method_index",
    )
    .bind(study_id)
    .bind(seen_since)
    .fetch_all(executor)
    .await?;
    for r in &filled {
        let (row, method, n): (i64, i64, i64) = (r.try_get("row_index")?, r.try_get("method_index")?, r.try_get("n")?);
        if let Some(c) = counts.get_mut(row as usize).and_then(|r| r.get_mut(method as usize)) {
            *c = n;
        }
    }
    Ok(counts)
}

#[cfg(test)]
mod balance {
    use super::least_filled_cell;

    /// Methods are between subjects, and each method's participants get Williams rows
    /// over the models: for every number of methods up to the most a package may have,
    /// and square sizes from 1 to 6 models, each prefix of joins keeps every method's
    /// count within one of the others', and every row within one inside each method.
    #[test]
    fn rows_times_methods_stay_balanced_for_every_number_of_methods() {
        for methods in 1..=diaphane_generator::MAX_METHODS {
            for models in 1..=6usize {
                let rows = diaphane_study::design::williams(models).unwrap().len();
                let mut counts = vec![vec![0i64; methods]; rows];
                for joined in 1..=(3 * rows * methods) {
                    let (r, m) = least_filled_cell(&counts).unwrap();
                    counts[r as usize][m as usize] += 1;
                    let per_method: Vec<i64> = (0..methods).map(|m| counts.iter().map(|r| r[m]).sum()).collect();
                    let spread = |v: &[i64]| v.iter().max().unwrap() - v.iter().min().unwrap();
                    assert!(
                        spread(&per_method) <= 1,
                        "{methods} methods, {models} models, {joined} joined"
                    );
                    for m in 0..methods {
                        let by_row: Vec<i64> = counts.iter().map(|r| r[m]).collect();
                        assert!(spread(&by_row) <= 1, "method {m} of {methods}, {models} models");
                    }
                }
                assert!(counts.iter().flatten().all(|&n| n == 3));
            }
        }
        assert_eq!(least_filled_cell(&[]), None);
        assert_eq!(least_filled_cell(&[vec![]]), None);
    }
}

/// Which cell a pilot run takes: one the experimenter chose, or one at random.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PilotCell {
    Chosen { row: i64, method: i64 },
    Random,
}

impl Store {
    /// Starts a pilot run of a draft or open study: a participant marked `pilot`, in the
    /// given cell (or one drawn at random), not yet consented, so that it goes through
    /// the same consent and registration screens as anyone. It takes no cell from the
    /// Latin square and counts against no cap; the study need not be open.
    pub async fn start_pilot(&self, study_id: i64, cell: PilotCell) -> Result<Participant, StoreError> {
        let study = sqlx::query("SELECT status, design_rows, design_methods FROM studies WHERE id = $1")
            .bind(study_id)
            .fetch_optional(&self.pool)
            .await?
            .ok_or_else(|| StoreError::NotFound(format!("no study {study_id}")))?;
        let status = super::StudyStatus::from_column(&study.try_get::<String, _>("status")?)?;
        if status == super::StudyStatus::Closed {
            return Err(StoreError::Conflict(
                "a closed study takes no pilot runs: open it again, or pilot a new draft".into(),
            ));
        }
        let (rows, methods): (i64, i64) = (study.try_get("design_rows")?, study.try_get("design_methods")?);
        let (row, method) = match cell {
            PilotCell::Chosen { row, method } => {
                if !(0..rows).contains(&row) || !(0..methods).contains(&method) {
                    return Err(StoreError::Invalid(format!(
                        "no cell (row {}, method {}): the study has rows 1–{rows} and methods 1–{methods}",
                        row + 1,
                        method + 1
                    )));
                }
                (row, method)
            }
            PilotCell::Random => {
                let cells = (rows * methods).max(1) as u64;
                let mut bytes = [0u8; 8];
                getrandom::fill(&mut bytes).expect("the operating system provides random bytes");
                let k = (u64::from_le_bytes(bytes) % cells) as i64;
                (k / methods.max(1), k % methods.max(1))
            }
        };
        let token = random_token();
        let now = super::unix_now();
        let id: i64 = sqlx::query_scalar(
            "INSERT INTO participants (study_id, token, row_index, method_index, state, created_at, last_seen, \
             consented, pilot) VALUES ($1, $2, $3, $4, 'started', $5, $6, 0, 1) RETURNING id",
        )
        .bind(study_id)
        .bind(&token)
        .bind(row)
        .bind(method)
        .bind(now_rfc3339())
        .bind(now)
        .fetch_one(&self.writes)
        .await?;
        Ok(Participant {
            id,
            study_id,
            token,
            external_id: None,
            row,
            method,
            state: ParticipantState::Started,
            age: None,
            gender: None,
            consented: false,
            last_seen: now,
            pilot: true,
            withdrawn: false,
        })
    }

    /// Deletes a pilot run of the study with everything it recorded. Only a pilot: a
    /// participant's data is never deleted from here.
    pub async fn delete_pilot(&self, study_id: i64, participant_id: i64) -> Result<(), StoreError> {
        // The write lock first (SQLite): trials keep arriving while an owner deletes.
        let mut tx = super::begin_write(&self.writes, self.backend).await?;
        let row = sqlx::query("SELECT pilot, token FROM participants WHERE id = $1 AND study_id = $2")
            .bind(participant_id)
            .bind(study_id)
            .fetch_optional(&mut *tx)
            .await?;
        let Some(row) = row else {
            return Err(StoreError::NotFound(format!(
                "no participant {participant_id} in this study"
            )));
        };
        let token: String = row.try_get("token")?;
        if row.try_get::<i64, _>("pilot")? == 0 {
            return Err(StoreError::Conflict(format!(
                "participant {participant_id} is not a pilot run: a participant's data is excluded, not deleted"
            )));
        }
        // The same deletion as an erasure's, without the tombstone.
        super::rights::erase_in(&mut tx, self.backend, study_id, participant_id, None).await?;
        tx.commit().await?;
        self.forget_erased(&token).await;
        Ok(())
    }

    /// How many pilot runs the study has.
    pub async fn pilot_count(&self, study_id: i64) -> Result<i64, StoreError> {
        Ok(
            sqlx::query_scalar("SELECT COUNT(*) FROM participants WHERE study_id = $1 AND pilot = 1")
                .bind(study_id)
                .fetch_one(&self.pool)
                .await?,
        )
    }
}
