//! [`Store::enter`]: joining, joining with consent, and resuming, in one transaction that
//! checks the study, the identity and the caps, and balances the cell.

use super::*;

impl Store {
    pub(super) async fn enter(&self, slug: &str, who: &Join, entry: Entry) -> Result<Option<Joined>, StoreError> {
        for (name, v) in [
            ("external id", &who.external_id),
            ("study id", &who.external_study),
            ("session id", &who.external_session),
        ] {
            if let Some(v) = v
                && (v.is_empty() || v.len() > MAX_EXTERNAL_ID || v.chars().any(char::is_control))
            {
                return Err(StoreError::Invalid(format!(
                    "the link's {name} is not valid (it must be 1–{MAX_EXTERNAL_ID} printable characters): \
                     please open the study again from the link you were given"
                )));
            }
        }
        if let Some(key) = &who.join_key
            && (!(16..=64).contains(&key.len())
                || !key.bytes().all(|b| b.is_ascii_alphanumeric() || b == b'-' || b == b'_'))
        {
            return Err(StoreError::Invalid(
                "the join key must be 16–64 letters, digits, '-' or '_'".into(),
            ));
        }
        // A link without a panel id (what a link preview or a crawler opens) resumes
        // nobody, and neither does a panel id the study does not take as proof (below):
        // answered from a plain read, without the study's lock, so that such GETs never
        // wait for, or hold up, joins and trial writes.
        if matches!(entry, Entry::Resume) {
            let study = sqlx::query(STUDY_TO_JOIN)
                .bind(slug)
                .fetch_optional(&self.pool)
                .await?
                .ok_or_else(|| StoreError::NotFound(format!("no study {slug:?}")))?;
            let prolific = check_study_to_join(&study, who)?;
            let provable = prolific.is_some() || who.external_session.is_some() || resumes_by_panel_id(&study)?;
            match &who.external_id {
                None => return Ok(None),
                Some(ext) if !provable => {
                    // Nobody is resumed, but someone who has taken part is told so
                    // rather than offered the consent again (their state is all it says).
                    let state: Option<String> =
                        sqlx::query_scalar("SELECT state FROM participants WHERE study_id = $1 AND external_id = $2")
                            .bind(study.try_get::<i64, _>("id")?)
                            .bind(ext)
                            .fetch_optional(&self.pool)
                            .await?;
                    return match state.as_deref().map(ParticipantState::parse).transpose()? {
                        Some(ParticipantState::Finished) => {
                            Err(StoreError::Finished("you have already taken part in this study".into()))
                        }
                        Some(ParticipantState::Excluded) => {
                            Err(StoreError::Finished("this participation has ended".into()))
                        }
                        _ => Ok(None),
                    };
                }
                Some(_) => {}
            }
        }
        let mut tx = crate::store::begin_write(&self.writes, self.backend).await?;
        let study = sqlx::query(match self.backend {
            Backend::Sqlite => STUDY_TO_JOIN,
            // Locks the study's row until the transaction ends: joins of one study are
            // serialised across connections and server processes.
            Backend::Postgres => concat!(study_to_join!(), " FOR UPDATE"),
        })
        .bind(slug)
        .fetch_optional(&mut *tx)
        .await?;
        let Some(study) = study else {
            return Err(StoreError::NotFound(format!("no study {slug:?}")));
        };
        let study_id: i64 = study.try_get("id")?;
        let prolific = check_study_to_join(&study, who)?;
        let rows: i64 = study.try_get("design_rows")?;
        let methods: i64 = study.try_get("design_methods")?;
        let timeout: i64 = study.try_get("active_timeout_s")?;
        let by_panel_id = resumes_by_panel_id(&study)?;

        // Who this is, if they have joined before: by panel id, or else by the page's
        // join key (only for the same panel id, or none: a second link opened in the
        // same browser is another participant).
        let mut known = None;
        if let Some(ext) = &who.external_id {
            known = sqlx::query(concat!(
                "SELECT ",
                participant_columns!(),
                ", external_session, join_key FROM participants WHERE study_id = $1 AND external_id = $2"
            ))
            .bind(study_id)
            .bind(ext)
            .fetch_optional(&mut *tx)
            .await?;
        }
        let mut join_key = who.join_key.as_ref();
        if known.is_none()
            && let Some(key) = join_key
        {
            let by_key = sqlx::query(concat!(
                "SELECT ",
                participant_columns!(),
                ", external_session, join_key FROM participants WHERE study_id = $1 AND join_key = $2"
            ))
            .bind(study_id)
            .bind(key)
            .fetch_optional(&mut *tx)
            .await?;
            if let Some(row) = by_key {
                if row.try_get::<Option<String>, _>("external_id")? == who.external_id {
                    known = Some(row);
                } else {
                    // Taken by another link's participant: this one joins without it.
                    join_key = None;
                }
            }
        }
        {
            if let Some(row) = known {
                let mut p = participant(&row)?;
                // Who has taken part is told so, whatever else they bring (it says no
                // more than that, and a panel id never takes part twice).
                match p.state {
                    ParticipantState::Finished => {
                        return Err(StoreError::Finished("you have already taken part in this study".into()));
                    }
                    ParticipantState::Excluded => {
                        return Err(StoreError::Finished("this participation has ended".into()));
                    }
                    ParticipantState::Started => {}
                }
                // Behind Prolific a panel id is not a secret (researchers see it, and it
                // travels in links); the session id of that participant's attempt is
                // what resumes it.
                if prolific.is_some() {
                    let joined_with: Option<String> = row.try_get("external_session")?;
                    if joined_with != who.external_session {
                        return Err(StoreError::Conflict(
                            "this Prolific id is taking part in another session; please return to the tab \
                             where you started, or contact the researcher"
                                .into(),
                        ));
                    }
                } else if !by_panel_id {
                    // Without a panel's proof, a panel id is no credential: only the
                    // session it joined with (a panel's session id, which only that
                    // participant's link carries) or the browser that joined (its join
                    // key) resumes. Anyone else is told the id is taking part, never
                    // given the participation.
                    let same = |column: &str, given: &Option<String>| -> Result<bool, StoreError> {
                        let joined_with: Option<String> = row.try_get(column)?;
                        Ok(joined_with.is_some() && joined_with.as_ref() == given.as_ref())
                    };
                    if !(same("external_session", &who.external_session)? || same("join_key", &who.join_key)?) {
                        return Err(StoreError::Conflict(ALREADY_TAKING_PART.into()));
                    }
                }
                let consent = matches!(entry, Entry::Join { consented: true });
                sqlx::query(
                    "UPDATE participants SET last_seen = $1, consented = CASE WHEN $2 = 1 THEN 1 ELSE consented END \
                     WHERE id = $3",
                )
                .bind(who.now)
                .bind(i64::from(consent))
                .bind(p.id)
                .execute(&mut *tx)
                .await?;
                tx.commit().await?;
                p.last_seen = who.now;
                p.consented |= consent;
                return Ok(Some(Joined::Resumed(p)));
            }
        }
        let Entry::Join { consented } = entry else {
            tx.rollback().await?;
            return Ok(None);
        };

        let cells = filled_cells(&mut *tx, study_id, rows, methods, who.now - timeout).await?;
        let Some((row, method)) = least_filled_cell(&cells) else {
            return Err(StoreError::Corrupt(format!("the study {slug:?} has no cells")));
        };
        let counts: Vec<i64> = cells.into_iter().flatten().collect();
        // A study with a cap takes no one beyond it: those holding a cell (finished, or
        // started and active) count; a resumed participant was let in above.
        if let Some(cap) = study.try_get::<Option<i64>, _>("max_participants")?
            && counts.iter().sum::<i64>() >= cap
        {
            return Err(StoreError::Full(
                "this study is full: it has all the participants it needs. Thank you for your interest".into(),
            ));
        }
        let token = random_token();
        let id: i64 = sqlx::query_scalar(
            "INSERT INTO participants (study_id, token, external_id, external_study, external_session, \
             row_index, method_index, state, created_at, last_seen, consented, join_key) \
             VALUES ($1, $2, $3, $4, $5, $6, $7, 'started', $8, $9, $10, $11) RETURNING id",
        )
        .bind(study_id)
        .bind(&token)
        .bind(&who.external_id)
        .bind(&who.external_study)
        .bind(&who.external_session)
        .bind(row)
        .bind(method)
        .bind(now_rfc3339())
        .bind(who.now)
        .bind(i64::from(consented))
        .bind(join_key)
        .fetch_one(&mut *tx)
        .await?;
        tx.commit().await?;
        Ok(Some(Joined::New(Participant {
            id,
            study_id,
            token,
            external_id: who.external_id.clone(),
            row,
            method,
            state: ParticipantState::Started,
            age: None,
            gender: None,
            consented,
            last_seen: who.now,
            pilot: false,
            withdrawn: false,
        })))
    }
}
