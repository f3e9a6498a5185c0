//! Participants' rights: withdrawal (keeping or deleting what was given), erasure by
//! the study's owner with a tombstone, the withdrawal code that lets a participant ask
//! for erasure without revealing anything else, and the retention that erases every
//! participant's identifiers some days after a study closes.
//!
//! One function deletes a participant's rows ([`erase_in`]): an erasure, a withdrawal
//! that chose deletion, and a pilot's deletion all go through it, in one transaction.

use sqlx::Row;
use std::sync::PoisonError;

use super::participants::ParticipantState;
use super::{Participant, Store, StoreError, now_rfc3339};

/// Who or what a request for erasure names.
#[derive(Clone, Debug, PartialEq)]
pub enum Selector {
    /// The participant's number (the dashboard's and the exports' `participant`).
    Participant(i64),
    /// The panel's id (Prolific's PID) they joined with.
    ExternalId(String),
    /// The withdrawal code the page showed them, as they typed it.
    WithdrawalCode(String),
}

impl std::fmt::Display for Selector {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Selector::Participant(n) => write!(f, "participant {n}"),
            Selector::ExternalId(_) => f.write_str("the participant with that panel id"),
            Selector::WithdrawalCode(_) => f.write_str("the participant with that withdrawal code"),
        }
    }
}

/// Why a participant's data were erased (the tombstone says it).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ErasureReason {
    /// They asked for it (GDPR art. 17), e.g. with their withdrawal code.
    ParticipantRequest,
    /// They withdrew and chose deletion.
    Withdrawn,
    /// An ethics board's decision.
    Ethics,
    Other,
}

impl ErasureReason {
    pub const ALL: [ErasureReason; 4] = [
        ErasureReason::ParticipantRequest,
        ErasureReason::Withdrawn,
        ErasureReason::Ethics,
        ErasureReason::Other,
    ];

    pub fn as_str(self) -> &'static str {
        match self {
            ErasureReason::ParticipantRequest => "participant-request",
            ErasureReason::Withdrawn => "withdrawn",
            ErasureReason::Ethics => "ethics",
            ErasureReason::Other => "other",
        }
    }

    pub fn parse(s: &str) -> Result<ErasureReason, StoreError> {
        ErasureReason::ALL
            .into_iter()
            .find(|r| r.as_str() == s.trim())
            .ok_or_else(|| {
                StoreError::Invalid(format!(
                    "an erasure's reason is one of participant-request, withdrawn, ethics or other, not {:?}",
                    super::cut(s, 40)
                ))
            })
    }
}

/// What an erasure of one participant deletes: shown before it is confirmed, and
/// returned once done.
#[derive(Clone, Debug, PartialEq)]
pub struct ErasurePlan {
    pub participant: i64,
    pub row: i64,
    pub method: i64,
    pub state: ParticipantState,
    pub pilot: bool,
    pub trials: i64,
    pub device_records: i64,
    pub problem_reports: i64,
    /// The identifiers held, by column name (`external_id`, `user_agent`…).
    pub identifiers: Vec<&'static str>,
}

impl ErasurePlan {
    /// What would go, in one line per kind, as the CLI and the dashboard list it.
    pub fn lines(&self) -> Vec<String> {
        let mut out = vec![
            format!(
                "participant {} (row {}, method {}, {}{})",
                self.participant,
                self.row + 1,
                self.method + 1,
                self.state.as_str(),
                if self.pilot { ", pilot" } else { "" }
            ),
            format!("{} trials (every answer and its scores)", self.trials),
            format!("{} device records (screen, window and user agent)", self.device_records),
            format!("{} problem reports", self.problem_reports),
        ];
        if self.identifiers.is_empty() {
            out.push("no identifier is held".into());
        } else {
            out.push(format!("identifiers: {}", self.identifiers.join(", ")));
        }
        out.push(if self.pilot {
            "a pilot leaves no tombstone".into()
        } else {
            "left behind: a tombstone with the number, the cell, when, by whom and why".into()
        });
        out
    }
}

/// What an erasure leaves: no answer and no identifier.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Tombstone {
    pub participant: i64,
    pub row: i64,
    pub method: i64,
    pub reason: String,
    pub erased_by: String,
    pub erased_at: String,
}

/// The outcome of a participant's withdrawal.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Withdrawal {
    /// Recorded now: kept (their rows stay, left out of every statistic), or deleted.
    Kept,
    Erased,
    /// They had withdrawn, finished or been excluded before: nothing changed.
    AlreadyEnded,
}

/// Characters of a withdrawal code (about 39.6 bits of [`super::random_code`]'s 31
/// letters and digits), shown `W-XXXX-XXXX`.
pub const WITHDRAWAL_CODE_LEN: usize = 8;

/// A withdrawal code as typed, in the form it is hashed: upper case, without the `W-`,
/// spaces or dashes; `None` when it cannot be one.
pub fn normalise_withdrawal_code(typed: &str) -> Option<String> {
    let t = typed.trim().to_ascii_uppercase();
    // The bare code first: W is in the alphabet, so a code may begin with one.
    super::resume::normalise_code(&t, WITHDRAWAL_CODE_LEN).or_else(|| {
        let rest = t.strip_prefix("W-").or_else(|| t.strip_prefix('W'))?;
        super::resume::normalise_code(rest, WITHDRAWAL_CODE_LEN)
    })
}

/// A code as shown: `W-ABCD-EFGH`.
pub fn display_withdrawal_code(code: &str) -> String {
    let (a, b) = code.split_at(code.len() / 2);
    format!("W-{a}-{b}")
}

/// The stored form: BLAKE3 in key-derivation mode, per study (as resume codes are).
fn withdrawal_hash(study_id: i64, code: &str) -> String {
    let mut h = blake3::Hasher::new_derive_key("diaphane withdrawal code v1");
    h.update(&study_id.to_le_bytes());
    h.update(code.as_bytes());
    h.finalize().to_hex().to_string()
}

/// Deletes everything that refers to the participant, in `tx`, and leaves the
/// tombstone when `tombstone` says who erased them and why (a pilot leaves none).
/// Returns the participant's token, for the caches of tokens.
pub(super) async fn erase_in(
    tx: &mut sqlx::Transaction<'_, sqlx::Any>,
    backend: super::Backend,
    study_id: i64,
    participant_id: i64,
    tombstone: Option<(ErasureReason, &str)>,
) -> Result<String, StoreError> {
    // The row locked first on Postgres (SQLite's write transaction holds the database):
    // two erasures of one participant, or an erasure and a finish, take turns.
    let select = match backend {
        super::Backend::Postgres => {
            "SELECT token, row_index, method_index FROM participants WHERE id = $1 AND study_id = $2 FOR UPDATE"
        }
        super::Backend::Sqlite => {
            "SELECT token, row_index, method_index FROM participants WHERE id = $1 AND study_id = $2"
        }
    };
    let row = sqlx::query(select)
        .bind(participant_id)
        .bind(study_id)
        .fetch_optional(&mut **tx)
        .await?
        .ok_or_else(|| StoreError::NotFound(format!("no participant {participant_id} in this study")))?;
    let token: String = row.try_get("token")?;
    if let Some((reason, by)) = tombstone {
        sqlx::query(
            "INSERT INTO erasures (study_id, participant, row_index, method_index, reason, erased_by, erased_at) \
             VALUES ($1, $2, $3, $4, $5, $6, $7)",
        )
        .bind(study_id)
        .bind(participant_id)
        .bind(row.try_get::<i64, _>("row_index")?)
        .bind(row.try_get::<i64, _>("method_index")?)
        .bind(reason.as_str())
        .bind(super::cut(by, 200))
        .bind(now_rfc3339())
        .execute(&mut **tx)
        .await?;
    }
    // Every table that refers to a participant (the foreign keys cascade too, but each
    // is named so that a table added later is a visible omission here and in the
    // erasure test, which scans every table for what was erased).
    for q in [
        "DELETE FROM trials WHERE participant_id = $1",
        "DELETE FROM device_records WHERE participant_id = $1",
        "DELETE FROM page_problems WHERE participant_id = $1",
        "DELETE FROM participants WHERE id = $1",
    ] {
        sqlx::query(q).bind(participant_id).execute(&mut **tx).await?;
    }
    Ok(token)
}

impl Store {
    /// The participant of the study that `selector` names.
    pub async fn select_participant(&self, study_id: i64, selector: &Selector) -> Result<i64, StoreError> {
        let found: Option<i64> = match selector {
            Selector::Participant(n) => {
                sqlx::query_scalar("SELECT id FROM participants WHERE study_id = $1 AND id = $2")
                    .bind(study_id)
                    .bind(*n)
                    .fetch_optional(&self.pool)
                    .await?
            }
            Selector::ExternalId(x) => {
                sqlx::query_scalar("SELECT id FROM participants WHERE study_id = $1 AND external_id = $2")
                    .bind(study_id)
                    .bind(x.trim())
                    .fetch_optional(&self.pool)
                    .await?
            }
            Selector::WithdrawalCode(typed) => {
                let code = normalise_withdrawal_code(typed).ok_or_else(|| {
                    StoreError::Invalid("a withdrawal code looks like W-ABCD-EFGH (8 letters and digits)".into())
                })?;
                sqlx::query_scalar("SELECT id FROM participants WHERE study_id = $1 AND withdrawal_hash = $2")
                    .bind(study_id)
                    .bind(withdrawal_hash(study_id, &code))
                    .fetch_optional(&self.pool)
                    .await?
            }
        };
        match found {
            Some(id) => Ok(id),
            None => {
                // Already erased? Say so, rather than "no such participant".
                if let Selector::Participant(n) = selector {
                    let gone: Option<String> =
                        sqlx::query_scalar("SELECT erased_at FROM erasures WHERE study_id = $1 AND participant = $2")
                            .bind(study_id)
                            .bind(*n)
                            .fetch_optional(&self.pool)
                            .await?;
                    if let Some(at) = gone {
                        return Err(StoreError::NotFound(format!("participant {n} was erased at {at}")));
                    }
                }
                Err(StoreError::NotFound(format!("no {selector} in this study")))
            }
        }
    }

    /// What erasing the participant would delete.
    pub async fn erasure_plan(&self, study_id: i64, selector: &Selector) -> Result<ErasurePlan, StoreError> {
        let id = self.select_participant(study_id, selector).await?;
        let r = sqlx::query(
            "SELECT p.row_index, p.method_index, p.state, p.pilot, \
             p.external_id, p.external_study, p.external_session, p.join_key, p.user_agent, \
             (SELECT COUNT(*) FROM trials t WHERE t.participant_id = p.id) AS trials, \
             (SELECT COUNT(*) FROM device_records d WHERE d.participant_id = p.id) AS devices, \
             (SELECT COUNT(*) FROM page_problems q WHERE q.participant_id = p.id) AS problems \
             FROM participants p WHERE p.id = $1",
        )
        .bind(id)
        .fetch_one(&self.pool)
        .await?;
        let mut identifiers = Vec::new();
        for name in [
            "external_id",
            "external_study",
            "external_session",
            "join_key",
            "user_agent",
        ] {
            if r.try_get::<Option<String>, _>(name)?.is_some_and(|v| !v.is_empty()) {
                identifiers.push(name);
            }
        }
        Ok(ErasurePlan {
            participant: id,
            row: r.try_get("row_index")?,
            method: r.try_get("method_index")?,
            state: ParticipantState::parse(&r.try_get::<String, _>("state")?)?,
            pilot: r.try_get::<i64, _>("pilot")? != 0,
            trials: r.try_get("trials")?,
            device_records: r.try_get("devices")?,
            problem_reports: r.try_get("problems")?,
            identifiers,
        })
    }

    /// Erases the participant: every row that refers to them, in one transaction, and
    /// a tombstone (not for a pilot). Their cell is free again as an exclusion's is, and
    /// their number is never given to anyone else. Returns what went.
    pub async fn erase(
        &self,
        study_id: i64,
        selector: &Selector,
        reason: ErasureReason,
        by: &str,
    ) -> Result<ErasurePlan, StoreError> {
        let plan = self.erasure_plan(study_id, selector).await?;
        let mut tx = super::begin_write(&self.writes, self.backend).await?;
        let token = erase_in(
            &mut tx,
            self.backend,
            study_id,
            plan.participant,
            (!plan.pilot).then_some((reason, by)),
        )
        .await?;
        tx.commit().await?;
        self.forget_erased(&token).await;
        tracing::info!(
            study_id,
            participant = plan.participant,
            reason = reason.as_str(),
            "a participant was erased"
        );
        Ok(plan)
    }

    /// After an erasure: the token answers 404 from now on, also in this process's
    /// memory, and SQLite's write-ahead log no longer holds the deleted pages.
    pub(super) async fn forget_erased(&self, token: &str) {
        self.identities
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .remove(token);
        if self.backend == super::Backend::Sqlite {
            // In the background: a checkpoint may wait for readers, and the withdrawal's
            // answer need not.
            let pool = self.writes.clone();
            tokio::spawn(async move {
                if let Err(e) = sqlx::query("PRAGMA wal_checkpoint(TRUNCATE)").execute(&pool).await {
                    tracing::warn!("checkpoint after an erasure: {e}");
                }
            });
        }
    }

    /// How many of the study's participants withdrew keeping their answers.
    pub async fn withdrawn_kept(&self, study_id: i64) -> Result<i64, StoreError> {
        Ok(sqlx::query_scalar(
            "SELECT COUNT(*) FROM participants WHERE study_id = $1 AND withdrawal_kept = 1 AND pilot = 0",
        )
        .bind(study_id)
        .fetch_one(&self.pool)
        .await?)
    }

    /// The study's tombstones, newest first.
    pub async fn tombstones(&self, study_id: i64) -> Result<Vec<Tombstone>, StoreError> {
        let rows = sqlx::query(
            "SELECT participant, row_index, method_index, reason, erased_by, erased_at FROM erasures \
             WHERE study_id = $1 ORDER BY id DESC",
        )
        .bind(study_id)
        .fetch_all(&self.pool)
        .await?;
        rows.iter()
            .map(|r| {
                Ok(Tombstone {
                    participant: r.try_get("participant")?,
                    row: r.try_get("row_index")?,
                    method: r.try_get("method_index")?,
                    reason: r.try_get("reason")?,
                    erased_by: r.try_get("erased_by")?,
                    erased_at: r.try_get("erased_at")?,
                })
            })
            .collect()
    }

    /// Issues the participant's withdrawal code, once: `None` when they have one already
    /// (it stays valid: only its hash is stored, so it cannot be shown again).
    pub async fn issue_withdrawal_code(&self, participant: &Participant) -> Result<Option<String>, StoreError> {
        let code = super::random_code(WITHDRAWAL_CODE_LEN);
        let set = sqlx::query("UPDATE participants SET withdrawal_hash = $1 WHERE id = $2 AND withdrawal_hash IS NULL")
            .bind(withdrawal_hash(participant.study_id, &code))
            .bind(participant.id)
            .execute(&self.writes)
            .await?
            .rows_affected();
        Ok((set == 1).then(|| display_withdrawal_code(&code)))
    }

    /// The participant withdraws from their page. `keep`: excluded (their cell is free
    /// again), the reason saying it was their withdrawal, the time kept, their answers
    /// kept and left out of every statistic; otherwise erased, with a tombstone whose
    /// reason is `withdrawn`. A pilot's withdrawal with deletion deletes the pilot.
    pub async fn withdraw(&self, participant: &Participant, why: &str, keep: bool) -> Result<Withdrawal, StoreError> {
        if participant.state != ParticipantState::Started {
            return Ok(Withdrawal::AlreadyEnded);
        }
        if keep {
            let reason = super::cut(&format!("withdrew from the page: {}", why.replace('\0', "")), 500);
            let done = sqlx::query(
                "UPDATE participants SET state = 'excluded', exclusion_reason = $1, withdrawn_at = $2, \
                 withdrawal_kept = 1, kept_despite_rules = 0 WHERE id = $3 AND state = 'started'",
            )
            .bind(reason)
            .bind(now_rfc3339())
            .bind(participant.id)
            .execute(&self.writes)
            .await?
            .rows_affected();
            if done == 1 {
                // The token is dead from now on (410): also in this process's memory.
                self.identities
                    .lock()
                    .unwrap_or_else(PoisonError::into_inner)
                    .remove(&participant.token);
                return Ok(Withdrawal::Kept);
            }
            return Ok(Withdrawal::AlreadyEnded);
        }
        let mut tx = super::begin_write(&self.writes, self.backend).await?;
        let select = match self.backend {
            super::Backend::Postgres => "SELECT state FROM participants WHERE id = $1 FOR UPDATE",
            super::Backend::Sqlite => "SELECT state FROM participants WHERE id = $1",
        };
        let still: Option<String> = sqlx::query_scalar(select)
            .bind(participant.id)
            .fetch_optional(&mut *tx)
            .await?;
        if still.as_deref() != Some("started") {
            return Ok(Withdrawal::AlreadyEnded);
        }
        let tombstone = (!participant.pilot).then_some((ErasureReason::Withdrawn, "participant"));
        let token = erase_in(&mut tx, self.backend, participant.study_id, participant.id, tombstone).await?;
        tx.commit().await?;
        self.forget_erased(&token).await;
        Ok(Withdrawal::Erased)
    }

    /// Retention: for every closed study whose `retention_days` have passed since it
    /// closed (at `now`, Unix seconds), erases every participant's identifiers (panel
    /// ids, join keys, resume codes, user agents), once. The study's row is claimed
    /// first, inside the transaction, so two servers running it at once erase once.
    /// Returns the studies it erased, with how many participants each.
    pub async fn apply_retention(&self, now: i64) -> Result<Vec<(String, u64)>, StoreError> {
        let due = sqlx::query(
            "SELECT id, slug, closed_at, retention_days FROM studies \
             WHERE status = 'closed' AND retention_days IS NOT NULL AND closed_at IS NOT NULL \
             AND identifiers_erased_at IS NULL",
        )
        .fetch_all(&self.pool)
        .await?;
        let mut done = Vec::new();
        for r in due {
            let (id, slug): (i64, String) = (r.try_get("id")?, r.try_get("slug")?);
            let closed_at: String = r.try_get("closed_at")?;
            let days: i64 = r.try_get("retention_days")?;
            let Some(closed) = super::parse_rfc3339(&closed_at) else {
                tracing::warn!(study = %slug, "retention: closed_at {closed_at:?} is not a time; skipped");
                continue;
            };
            if now < closed.saturating_add(days.saturating_mul(86_400)) {
                continue;
            }
            let mut tx = super::begin_write(&self.writes, self.backend).await?;
            let claimed = sqlx::query(
                "UPDATE studies SET identifiers_erased_at = $1 WHERE id = $2 AND identifiers_erased_at IS NULL",
            )
            .bind(super::rfc3339(now))
            .bind(id)
            .execute(&mut *tx)
            .await?
            .rows_affected();
            if claimed == 0 {
                continue;
            }
            let n = sqlx::query(
                "UPDATE participants SET external_id = NULL, external_study = NULL, external_session = NULL, \
                 join_key = NULL, resume_hash = NULL, user_agent = NULL WHERE study_id = $1",
            )
            .bind(id)
            .execute(&mut *tx)
            .await?
            .rows_affected();
            sqlx::query(
                "UPDATE device_records SET user_agent = '' \
                 WHERE participant_id IN (SELECT id FROM participants WHERE study_id = $1)",
            )
            .bind(id)
            .execute(&mut *tx)
            .await?;
            tx.commit().await?;
            tracing::info!(study = %slug, participants = n, "retention: identifiers erased");
            done.push((slug, n));
        }
        Ok(done)
    }

    /// Records a consent version the first time someone agrees to it (one copy each).
    pub async fn record_consent_version(
        &self,
        study_id: i64,
        v: &crate::consent::ConsentVersion,
    ) -> Result<(), StoreError> {
        sqlx::query(
            "INSERT INTO consent_versions (study_id, version, language, consent_text, recorded, contact_text, \
             first_consent_at) VALUES ($1, $2, $3, $4, $5, $6, $7) ON CONFLICT DO NOTHING",
        )
        .bind(study_id)
        .bind(&v.version)
        .bind(v.language.code())
        .bind(&v.consent)
        .bind(v.recorded.join("\n"))
        .bind(&v.contact)
        // The day only: with a tombstone, a time would date an erased participant's join.
        .bind(now_rfc3339()[..10].to_string())
        .execute(&self.writes)
        .await?;
        Ok(())
    }

    /// Records which consent version the participant agreed to.
    pub async fn set_consent_version(&self, participant_id: i64, version: &str) -> Result<(), StoreError> {
        sqlx::query("UPDATE participants SET consent_version = $1 WHERE id = $2")
            .bind(version)
            .bind(participant_id)
            .execute(&self.writes)
            .await?;
        Ok(())
    }

    /// The consent versions of a study that someone agreed to, oldest first:
    /// `(version, language, consent, recorded lines, contact, first consent)`.
    pub async fn consent_versions(
        &self,
        study_id: i64,
    ) -> Result<Vec<(String, String, String, String, String, String)>, StoreError> {
        let rows = sqlx::query(
            "SELECT version, language, consent_text, recorded, contact_text, first_consent_at FROM consent_versions \
             WHERE study_id = $1 ORDER BY first_consent_at, version",
        )
        .bind(study_id)
        .fetch_all(&self.pool)
        .await?;
        rows.iter()
            .map(|r| {
                Ok((
                    r.try_get("version")?,
                    r.try_get("language")?,
                    r.try_get("consent_text")?,
                    r.try_get("recorded")?,
                    r.try_get("contact_text")?,
                    r.try_get("first_consent_at")?,
                ))
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn withdrawal_codes_read_as_people_type_them() {
        assert_eq!(normalise_withdrawal_code("W-ABCD-EFGH").as_deref(), Some("ABCDEFGH"));
        assert_eq!(normalise_withdrawal_code(" w-abcd efgh ").as_deref(), Some("ABCDEFGH"));
        assert_eq!(normalise_withdrawal_code("abcdefgh").as_deref(), Some("ABCDEFGH"));
        // A code that begins with W, typed without the prefix.
        assert_eq!(normalise_withdrawal_code("WXYZ2345").as_deref(), Some("WXYZ2345"));
        assert_eq!(normalise_withdrawal_code("W-WXYZ-2345").as_deref(), Some("WXYZ2345"));
        // Too short with the prefix or without it. (A shown code missing its last
        // character, W-ABCD-EFG, reads as the code WABCDEFG: it then names nobody.)
        assert_eq!(normalise_withdrawal_code("W-ABCD-EF"), None);
        assert_eq!(normalise_withdrawal_code("W-ABCD-EFG").as_deref(), Some("WABCDEFG"));
        // 0, O, 1, I and L are never in a code.
        assert_eq!(normalise_withdrawal_code("W-ABCD-EFG0"), None);
        assert_eq!(normalise_withdrawal_code(""), None);
        assert_eq!(display_withdrawal_code("ABCDEFGH"), "W-ABCD-EFGH");
        assert_ne!(withdrawal_hash(1, "ABCDEFGH"), withdrawal_hash(2, "ABCDEFGH"));
    }

    #[test]
    fn erasure_reasons_are_the_four() {
        for r in ErasureReason::ALL {
            assert_eq!(ErasureReason::parse(r.as_str()).unwrap(), r);
        }
        assert!(
            ErasureReason::parse("because")
                .unwrap_err()
                .to_string()
                .contains("participant-request")
        );
    }
}
