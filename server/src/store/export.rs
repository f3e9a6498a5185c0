//! The SQL behind the CSV exports and the dashboard's analysis: trials and participants
//! read row by row from the database, formatted by [`crate::export`].

use std::io::Write;

use diaphane_study::Part;
use diaphane_study::quality::attention_failed_values;
use sqlx::Row;

use super::Store;
use crate::export::{
    Column, CsvSink, ExportError, ExportOptions, Identifying, PARTICIPANT_COLUMNS, TRIAL_COLUMNS, WriteSink,
    columns_of, method_name, opt_f64, opt_i64, stream_csv,
};

/// Which of a table's columns a row leaves out: worked out once per export, so that a
/// row costs one index test per field (a million rows are written in one call).
fn left_out(table: &[Column], columns: &[&Column]) -> Vec<bool> {
    table
        .iter()
        .map(|c| !columns.iter().any(|k| k.name == c.name))
        .collect()
}

/// The fields of one row in the export's order: `all` holds every column of the table,
/// and those `out` marks (`pilot`, without pilots) are dropped.
/// The row's fields as the export writes them: de-identified where `opts` says so (for
/// each column by its rule; `consented_at`: the participant's consent, Unix seconds),
/// then without the columns left out.
fn chosen(
    table: &[Column],
    out: &[bool],
    mut all: Vec<String>,
    opts: ExportOptions,
    consented_at: Option<i64>,
) -> Vec<String> {
    if opts.deidentify {
        for (c, v) in table.iter().zip(all.iter_mut()) {
            if c.identifying != Identifying::No {
                *v = c.deidentified(std::mem::take(v), consented_at);
            }
        }
    }
    if out.iter().any(|o| *o) {
        let mut i = 0;
        all.retain(|_| {
            i += 1;
            !out[i - 1]
        });
    }
    all
}

impl Store {
    /// Writes `trials.csv` of the study, without pilot runs; returns the number of rows.
    pub async fn export_trials(&self, slug: &str, out: &mut (impl Write + Send)) -> Result<u64, ExportError> {
        self.export_trials_to(slug, &mut WriteSink(out), ExportOptions::default())
            .await
    }

    /// Writes `participants.csv` of the study, without pilot runs; returns the number of
    /// rows.
    pub async fn export_participants(&self, slug: &str, out: &mut (impl Write + Send)) -> Result<u64, ExportError> {
        self.export_participants_to(slug, &mut WriteSink(out), ExportOptions::default())
            .await
    }

    /// `trials.csv` into a sink, streamed from the database; with `include_pilots`, the
    /// pilot runs' trials too, and a `pilot` column that tells them apart.
    pub async fn export_trials_to(
        &self,
        slug: &str,
        sink: &mut impl CsvSink,
        opts: ExportOptions,
    ) -> Result<u64, ExportError> {
        let study = self.study(slug).await?;
        let rows = sqlx::query(
            "SELECT p.id AS participant, p.external_id, p.created_at AS consented_at, p.withdrawn_at, p.method_index, t.model, t.part, t.trial_key, t.scene_id, \
             t.practice, p.state, t.stimulus_hash, t.time_ms, t.angle_error_deg, t.tilt_error_deg, t.slant_error_deg, \
             t.abs_tilt_error_deg, t.abs_slant_error_deg, t.depth_error, t.text_error, t.response, \
             t.renderer_version, t.received_at, t.idempotency_key, t.position, t.text_unreadable, \
             t.gauge_initial_slant_deg, t.gauge_initial_tilt_deg, t.attention_check, t.timing_invalid, \
             t.timing_invalid_reason, t.stimulus_css_px, t.stimulus_device_px, t.hidden_ms, t.focus_losses, t.fullscreen_exits, \
             p.pilot FROM trials t JOIN participants p ON p.id = t.participant_id \
             WHERE p.study_id = $1 AND (p.pilot = 0 OR $2 = 1) AND ($3 = 0 OR p.id = $3) ORDER BY t.id",
        )
        .bind(study.id)
        .bind(i64::from(opts.include_pilots))
        .bind(opts.participant.unwrap_or(0))
        .fetch(&self.pool);
        let columns = columns_of(TRIAL_COLUMNS, opts);
        let out = left_out(TRIAL_COLUMNS, &columns);
        stream_csv(sink, &columns, opts, rows, |r| {
            let part: String = r.try_get("part")?;
            let check = r.try_get::<i64, _>("attention_check")?;
            let failed = match (check, Part::parse(&part)) {
                (1, Some(p)) => attention_failed_values(
                    p,
                    r.try_get("angle_error_deg")?,
                    r.try_get::<Option<i64>, _>("depth_error")?.map(|e| e as f64),
                ),
                _ => None,
            };
            let all = vec![
                study.slug.clone(),
                r.try_get::<i64, _>("participant")?.to_string(),
                r.try_get::<Option<String>, _>("external_id")?.unwrap_or_default(),
                method_name(&study, r.try_get("method_index")?).to_string(),
                r.try_get("model")?,
                part.clone(),
                r.try_get("trial_key")?,
                opt_i64(r.try_get("position")?),
                r.try_get("scene_id")?,
                r.try_get::<i64, _>("practice")?.to_string(),
                check.to_string(),
                opt_i64(failed.map(i64::from)),
                if r.try_get::<String, _>("state")? == "excluded" {
                    "1"
                } else {
                    "0"
                }
                .to_string(),
                i64::from(r.try_get::<Option<String>, _>("withdrawn_at")?.is_some()).to_string(),
                r.try_get::<i64, _>("pilot")?.to_string(),
                r.try_get("stimulus_hash")?,
                r.try_get::<f64, _>("time_ms")?.to_string(),
                opt_i64(r.try_get("timing_invalid")?),
                r.try_get::<Option<String>, _>("timing_invalid_reason")?
                    .unwrap_or_default(),
                opt_f64(r.try_get("angle_error_deg")?),
                opt_f64(r.try_get("tilt_error_deg")?),
                opt_f64(r.try_get("slant_error_deg")?),
                opt_f64(r.try_get("abs_tilt_error_deg")?),
                opt_f64(r.try_get("abs_slant_error_deg")?),
                opt_i64(r.try_get("depth_error")?),
                opt_i64(r.try_get("text_error")?),
                opt_i64(r.try_get("text_unreadable")?),
                opt_f64(r.try_get("gauge_initial_slant_deg")?),
                opt_f64(r.try_get("gauge_initial_tilt_deg")?),
                opt_f64(r.try_get("stimulus_css_px")?),
                opt_f64(r.try_get("stimulus_device_px")?),
                opt_f64(r.try_get("hidden_ms")?),
                opt_i64(r.try_get("focus_losses")?),
                opt_i64(r.try_get("fullscreen_exits")?),
                r.try_get("response")?,
                r.try_get("renderer_version")?,
                r.try_get("received_at")?,
                r.try_get("idempotency_key")?,
            ];
            let consented_at = crate::store::parse_rfc3339(&r.try_get::<String, _>("consented_at")?);
            Ok(chosen(TRIAL_COLUMNS, &out, all, opts, consented_at))
        })
        .await
    }

    /// `participants.csv` into a sink, streamed from the database; with
    /// `include_pilots`, the pilot runs too, and a `pilot` column.
    pub async fn export_participants_to(
        &self,
        slug: &str,
        sink: &mut impl CsvSink,
        opts: ExportOptions,
    ) -> Result<u64, ExportError> {
        let study = self.study(slug).await?;
        let rows = sqlx::query(
            "SELECT id, external_id, row_index, method_index, state, exclusion_reason, age, gender, consented, \
             created_at, finished_at, screen_width, screen_height, viewport_width, viewport_height, \
             device_pixel_ratio, pointer, user_agent, kept_despite_rules, pilot, withdrawn_at, consent_version, \
             (SELECT COUNT(*) FROM device_records d WHERE d.participant_id = participants.id AND d.trial_key <> '') \
             AS changes, \
             (SELECT d.screen_width FROM device_records d WHERE d.participant_id = participants.id ORDER BY \
              CASE WHEN d.screen_width < d.screen_height THEN d.screen_width ELSE d.screen_height END, \
              d.screen_width * d.screen_height, d.id LIMIT 1) AS smallest_w, \
             (SELECT d.screen_height FROM device_records d WHERE d.participant_id = participants.id ORDER BY \
              CASE WHEN d.screen_width < d.screen_height THEN d.screen_width ELSE d.screen_height END, \
              d.screen_width * d.screen_height, d.id LIMIT 1) AS smallest_h \
             FROM participants WHERE study_id = $1 AND (pilot = 0 OR $2 = 1) AND ($3 = 0 OR id = $3) ORDER BY id",
        )
        .bind(study.id)
        .bind(i64::from(opts.include_pilots))
        .bind(opts.participant.unwrap_or(0))
        .fetch(&self.pool);
        let columns = columns_of(PARTICIPANT_COLUMNS, opts);
        let out = left_out(PARTICIPANT_COLUMNS, &columns);
        let language = study.language().code().to_string();
        stream_csv(sink, &columns, opts, rows, |r| {
            let all = vec![
                study.slug.clone(),
                r.try_get::<i64, _>("id")?.to_string(),
                r.try_get::<Option<String>, _>("external_id")?.unwrap_or_default(),
                // 1-based, as the thesis numbers rows.
                (r.try_get::<i64, _>("row_index")? + 1).to_string(),
                method_name(&study, r.try_get("method_index")?).to_string(),
                r.try_get("state")?,
                r.try_get::<Option<String>, _>("exclusion_reason")?.unwrap_or_default(),
                r.try_get::<Option<String>, _>("withdrawn_at")?.unwrap_or_default(),
                r.try_get::<i64, _>("pilot")?.to_string(),
                opt_i64(r.try_get("age")?),
                r.try_get::<Option<String>, _>("gender")?.unwrap_or_default(),
                r.try_get::<i64, _>("consented")?.to_string(),
                r.try_get("created_at")?,
                r.try_get::<Option<String>, _>("finished_at")?.unwrap_or_default(),
                opt_i64(r.try_get("screen_width")?),
                opt_i64(r.try_get("screen_height")?),
                opt_i64(r.try_get("viewport_width")?),
                opt_i64(r.try_get("viewport_height")?),
                opt_f64(r.try_get("device_pixel_ratio")?),
                r.try_get::<Option<String>, _>("pointer")?.unwrap_or_default(),
                r.try_get::<Option<String>, _>("user_agent")?.unwrap_or_default(),
                r.try_get::<i64, _>("changes")?.to_string(),
                opt_i64(r.try_get("smallest_w")?),
                opt_i64(r.try_get("smallest_h")?),
                r.try_get::<i64, _>("kept_despite_rules")?.to_string(),
                r.try_get::<Option<String>, _>("consent_version")?.unwrap_or_default(),
                language.clone(),
            ];
            let consented_at = crate::store::parse_rfc3339(&r.try_get::<String, _>("created_at")?);
            Ok(chosen(PARTICIPANT_COLUMNS, &out, all, opts, consented_at))
        })
        .await
    }

    /// One participant's device records as CSV (`trial, recorded_at, screen_width,
    /// screen_height, viewport_width, viewport_height, device_pixel_ratio, pointer,
    /// user_agent, stimulus_css_px, stimulus_device_px`): with their trials and their
    /// participants.csv row, everything the study holds about them (GDPR art. 15).
    pub async fn export_device_records(
        &self,
        participant: i64,
        out: &mut (impl Write + Send),
    ) -> Result<u64, ExportError> {
        let rows = sqlx::query(
            "SELECT trial_key, recorded_at, screen_width, screen_height, viewport_width, viewport_height, \
             device_pixel_ratio, pointer, user_agent, stimulus_css_px, stimulus_device_px FROM device_records \
             WHERE participant_id = $1 ORDER BY id",
        )
        .bind(participant)
        .fetch_all(&self.pool)
        .await?;
        let header = "trial,recorded_at,screen_width,screen_height,viewport_width,viewport_height,device_pixel_ratio,\
                      pointer,user_agent,stimulus_css_px,stimulus_device_px\r\n";
        out.write_all(header.as_bytes())?;
        for r in &rows {
            let fields = [
                r.try_get::<String, _>("trial_key")?,
                r.try_get("recorded_at")?,
                r.try_get::<i64, _>("screen_width")?.to_string(),
                r.try_get::<i64, _>("screen_height")?.to_string(),
                r.try_get::<i64, _>("viewport_width")?.to_string(),
                r.try_get::<i64, _>("viewport_height")?.to_string(),
                r.try_get::<f64, _>("device_pixel_ratio")?.to_string(),
                r.try_get("pointer")?,
                r.try_get("user_agent")?,
                opt_f64(r.try_get("stimulus_css_px")?),
                opt_f64(r.try_get("stimulus_device_px")?),
            ];
            let line: Vec<String> = fields
                .iter()
                .map(|f| crate::export::field(&diaphane_study::analysis::protect_cell(f)))
                .collect();
            out.write_all(line.join(",").as_bytes())?;
            out.write_all(b"\r\n")?;
        }
        Ok(rows.len() as u64)
    }
}
