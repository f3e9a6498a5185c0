//! Data quality: the participants' device records, and the signals the study's
//! exclusion rules look at, gathered from the database for the dashboard.

use diaphane_study::Part;
use diaphane_study::quality::{
    DeviceRecord, ExclusionRules, ParticipantSignals, Preview, QualityAccumulator, TrialQuality,
    attention_failed_values, preview,
};
use futures_util::TryStreamExt;
use sqlx::Row;

use super::{Store, StoreError, Study, now_rfc3339, unix_now};

/// One participant as the data-quality page lists them.
#[derive(Clone, Debug)]
pub struct ParticipantQuality {
    pub id: i64,
    pub external_id: Option<String>,
    pub method: String,
    pub state: String,
    /// Started and seen within the study's activity timeout: still taking the study (an
    /// abandoned participant is not; their trials are in the results like anyone's).
    pub taking_part: bool,
    pub exclusion_reason: Option<String>,
    /// The device at consent (None for participants from before device records).
    pub device: Option<DeviceRecord>,
    /// Device records after consent: each a change seen with a trial.
    pub device_changes: u32,
    /// Restored by an experimenter: applying the rules leaves them alone.
    pub kept_despite_rules: bool,
    pub signals: ParticipantSignals,
}

/// A study's data quality: every participant, and what its rules say of them.
#[derive(Clone, Debug)]
pub struct StudyQuality {
    pub participants: Vec<ParticipantQuality>,
    /// Displayed stimulus widths (CSS px) over the counted trials that report one.
    pub stimulus_css_px: Vec<f64>,
    pub preview: Preview,
}

impl Store {
    /// Stores a device record: the one at consent (`trial_key` empty; it also fills the
    /// participant's device columns) or one seen with a trial. Once per participant and
    /// trial key: a retried post stores nothing more.
    pub async fn record_device(
        &self,
        participant_id: i64,
        trial_key: &str,
        d: &DeviceRecord,
    ) -> Result<(), StoreError> {
        let d = d.clone().checked().map_err(|e| StoreError::Invalid(e.0))?;
        let mut tx = super::begin_write(&self.writes, self.backend).await?;
        let insert = sqlx::query(
            "INSERT INTO device_records (participant_id, trial_key, recorded_at, screen_width, screen_height, \
             viewport_width, viewport_height, device_pixel_ratio, user_agent, pointer, stimulus_css_px, \
             stimulus_device_px) VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9, $10, $11, $12) ON CONFLICT DO NOTHING",
        )
        .bind(participant_id)
        .bind(trial_key)
        .bind(now_rfc3339());
        bind_device(insert, &d)
            .bind(d.stimulus_css_px)
            .bind(d.stimulus_device_px)
            .execute(&mut *tx)
            .await?;
        if trial_key.is_empty() {
            bind_device(
                sqlx::query(
                    "UPDATE participants SET screen_width = $1, screen_height = $2, viewport_width = $3, \
                     viewport_height = $4, device_pixel_ratio = $5, user_agent = $6, pointer = $7 \
                     WHERE id = $8 AND screen_width IS NULL",
                ),
                &d,
            )
            .bind(participant_id)
            .execute(&mut *tx)
            .await?;
        }
        tx.commit().await?;
        Ok(())
    }

    /// Every device record of a participant, in order (consent first).
    pub async fn device_records(&self, participant_id: i64) -> Result<Vec<(String, DeviceRecord)>, StoreError> {
        let rows = sqlx::query(
            "SELECT trial_key, screen_width, screen_height, viewport_width, viewport_height, device_pixel_ratio, \
             user_agent, pointer, stimulus_css_px, stimulus_device_px FROM device_records \
             WHERE participant_id = $1 ORDER BY id",
        )
        .bind(participant_id)
        .fetch_all(&self.pool)
        .await?;
        rows.iter()
            .map(|r| Ok((r.try_get("trial_key")?, device_of(r)?)))
            .collect()
    }

    /// Every participant's signals and the study's rules applied to them (`rules`: the
    /// study's own, or ones being tried in the dashboard).
    pub async fn study_quality(&self, study: &Study, rules: &ExclusionRules) -> Result<StudyQuality, StoreError> {
        let now = unix_now();
        let mut acc = QualityAccumulator::new();
        let people = sqlx::query(
            "SELECT id, external_id, method_index, state, exclusion_reason, screen_width, screen_height, \
             viewport_width, viewport_height, device_pixel_ratio, user_agent, pointer, kept_despite_rules, last_seen, \
             (SELECT COUNT(*) FROM device_records d WHERE d.participant_id = p.id AND d.trial_key <> '') AS changes \
             FROM participants p WHERE study_id = $1 AND pilot = 0 ORDER BY id",
        )
        .bind(study.id)
        .fetch_all(&self.pool)
        .await?;
        let mut listed = Vec::with_capacity(people.len());
        for r in &people {
            let id: i64 = r.try_get("id")?;
            acc.participant(&id.to_string());
            let device = match r.try_get::<Option<i64>, _>("screen_width")? {
                Some(_) => Some(device_of(r)?),
                None => None,
            };
            let method: i64 = r.try_get("method_index")?;
            let state: String = r.try_get("state")?;
            let taking_part = state == "started" && r.try_get::<i64, _>("last_seen")? >= now - study.active_timeout_s;
            listed.push(ParticipantQuality {
                id,
                external_id: r.try_get("external_id")?,
                method: study
                    .package
                    .methods
                    .get(method as usize)
                    .map(|m| m.name().to_string())
                    .unwrap_or_default(),
                state,
                taking_part,
                exclusion_reason: r.try_get("exclusion_reason")?,
                device,
                device_changes: r.try_get::<i64, _>("changes")? as u32,
                kept_despite_rules: r.try_get::<i64, _>("kept_despite_rules")? != 0,
                signals: ParticipantSignals::default(),
            });
        }
        let mut screens = sqlx::query(
            "SELECT d.participant_id, d.screen_width, d.screen_height FROM device_records d \
             JOIN participants p ON p.id = d.participant_id WHERE p.study_id = $1 AND p.pilot = 0",
        )
        .bind(study.id)
        .fetch(&self.pool);
        while let Some(r) = screens.try_next().await? {
            let (w, h): (i64, i64) = (r.try_get("screen_width")?, r.try_get("screen_height")?);
            acc.screen(&r.try_get::<i64, _>("participant_id")?.to_string(), w as u32, h as u32);
        }
        drop(screens);
        let mut stimulus_css_px = Vec::new();
        let mut trials = sqlx::query(
            "SELECT t.participant_id, t.part, t.practice, t.attention_check, t.time_ms, t.angle_error_deg, \
             t.depth_error, t.hidden_ms, t.focus_losses, t.timing_invalid, t.fullscreen_exits, t.stimulus_css_px \
             FROM trials t JOIN participants p ON p.id = t.participant_id WHERE p.study_id = $1 AND p.pilot = 0 \
             ORDER BY t.id",
        )
        .bind(study.id)
        .fetch(&self.pool);
        while let Some(r) = trials.try_next().await? {
            let part = Part::parse(&r.try_get::<String, _>("part")?)
                .ok_or_else(|| StoreError::Corrupt("a stored trial of no part".into()))?;
            let attention_check = r.try_get::<i64, _>("attention_check")? != 0;
            let practice = r.try_get::<i64, _>("practice")? != 0;
            let t = TrialQuality {
                practice,
                attention_check,
                failed: if attention_check {
                    attention_failed_values(
                        part,
                        r.try_get::<Option<f64>, _>("angle_error_deg")?,
                        r.try_get::<Option<i64>, _>("depth_error")?.map(|e| e as f64),
                    )
                } else {
                    None
                },
                time_ms: r.try_get("time_ms")?,
                hidden_ms: r.try_get("hidden_ms")?,
                focus_losses: r.try_get::<Option<i64>, _>("focus_losses")?.map(|v| v as u32),
                timing_invalid: r.try_get::<Option<i64>, _>("timing_invalid")? == Some(1),
                fullscreen_exits: r.try_get::<Option<i64>, _>("fullscreen_exits")?.map(|v| v as u32),
            };
            if !practice
                && !attention_check
                && let Some(px) = r.try_get::<Option<f64>, _>("stimulus_css_px")?
            {
                stimulus_css_px.push(px);
            }
            acc.trial(&r.try_get::<i64, _>("participant_id")?.to_string(), &t);
        }
        drop(trials);
        let signals = acc.finish();
        let min = [study.min_screen[0].max(0) as u32, study.min_screen[1].max(0) as u32];
        let preview = preview(rules, &signals, min);
        let mut by_id: std::collections::BTreeMap<String, ParticipantSignals> =
            signals.into_iter().map(|s| (s.participant.clone(), s)).collect();
        for p in &mut listed {
            p.signals = by_id.remove(&p.id.to_string()).unwrap_or_default();
        }
        Ok(StudyQuality {
            participants: listed,
            stimulus_css_px,
            preview,
        })
    }

    /// Applies the study's rules: excludes, with the rules' reason, every participant
    /// they name who is not excluded yet, finished or abandoned, unless an experimenter
    /// restored them before ([`ParticipantQuality::kept_despite_rules`]). Someone still
    /// taking the study is left alone (their median and checks are not complete, and an
    /// exclusion would end their session); applying again once they finish or abandon
    /// takes them too. Nobody is deleted, and nobody restored. Returns how many were
    /// excluded now.
    pub async fn apply_exclusion_rules(&self, study: &Study) -> Result<usize, StoreError> {
        let quality = self.study_quality(study, &study.exclusion_rules).await?;
        // The preview names participants by their id's text: looked up once each, not
        // by a scan of every participant per name.
        let by_id: std::collections::HashMap<String, &ParticipantQuality> =
            quality.participants.iter().map(|p| (p.id.to_string(), p)).collect();
        let mut done = 0;
        for (who, hits) in &quality.preview.excluded {
            let Some(p) = by_id.get(who) else {
                continue;
            };
            if !p.applies_now() {
                continue;
            }
            // Checked again in the update itself: someone who came back, or whom an
            // experimenter restored, since the signals were read is left alone.
            let excluded = sqlx::query(
                "UPDATE participants SET state = 'excluded', exclusion_reason = $1 WHERE id = $2 \
                 AND state <> 'excluded' AND pilot = 0 AND kept_despite_rules = 0 AND NOT (state = 'started' AND last_seen >= $3)",
            )
            .bind(ExclusionRules::reason(hits))
            .bind(p.id)
            .bind(unix_now() - study.active_timeout_s)
            .execute(&self.writes)
            .await?
            .rows_affected();
            done += excluded as usize;
        }
        Ok(done)
    }
}

impl ParticipantQuality {
    /// Whether applying the rules would exclude this participant now if they named them:
    /// not excluded, not taking part now, not kept by an experimenter.
    pub fn applies_now(&self) -> bool {
        self.state != "excluded" && !self.taking_part && !self.kept_despite_rules
    }
}

/// Binds the seven device columns a device record and its participant share, in the
/// order both statements list them.
fn bind_device<'q>(
    q: sqlx::query::Query<'q, sqlx::Any, sqlx::any::AnyArguments>,
    d: &'q DeviceRecord,
) -> sqlx::query::Query<'q, sqlx::Any, sqlx::any::AnyArguments> {
    q.bind(i64::from(d.screen_width))
        .bind(i64::from(d.screen_height))
        .bind(i64::from(d.viewport_width))
        .bind(i64::from(d.viewport_height))
        .bind(d.device_pixel_ratio)
        .bind(&d.user_agent)
        .bind(&d.pointer)
}

fn device_of(r: &sqlx::any::AnyRow) -> Result<DeviceRecord, StoreError> {
    let px =
        |name: &str| -> Result<u32, StoreError> { Ok(r.try_get::<i64, _>(name)?.clamp(0, u32::MAX as i64) as u32) };
    Ok(DeviceRecord {
        screen_width: px("screen_width")?,
        screen_height: px("screen_height")?,
        viewport_width: px("viewport_width")?,
        viewport_height: px("viewport_height")?,
        device_pixel_ratio: r.try_get("device_pixel_ratio")?,
        user_agent: r.try_get("user_agent")?,
        pointer: r.try_get("pointer")?,
        stimulus_css_px: r.try_get("stimulus_css_px").ok().flatten(),
        stimulus_device_px: r.try_get("stimulus_device_px").ok().flatten(),
    })
}
