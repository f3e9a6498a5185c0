//! Tidy CSV of a study's results, streamed from the database row by row (a million
//! trials never sit in memory): `trials.csv`, one row per trial, and `participants.csv`,
//! one row per participant. UTF-8, a header row, RFC 4180 quoting, `\r\n` line ends,
//! empty fields where a value does not apply, numbers in their shortest round-trip form
//! — so R's `read.csv` and pandas' `read_csv` load them with the right types untouched.

use std::io::Write;

use futures_util::TryStreamExt;
use sqlx::Row;

use crate::analysis::{Dataset, Observation, Scale, VARIABLES};
use crate::store::{Store, StoreError, Study};

/// The columns of `trials.csv`, in order.
pub const TRIAL_COLUMNS: [&str; 23] = [
    "study",
    "participant",
    "external_id",
    "method",
    "model",
    "part",
    "trial",
    "scene",
    "practice",
    // 1 when the participant is excluded (the dashboard and `analyze` leave them out).
    "excluded",
    "stimulus",
    "time_ms",
    "angle_error_deg",
    "tilt_error_deg",
    "slant_error_deg",
    "abs_tilt_error_deg",
    "abs_slant_error_deg",
    "depth_error",
    "text_error",
    "response",
    "renderer_version",
    "received_at",
    "idempotency_key",
];

pub const PARTICIPANT_COLUMNS: [&str; 11] = [
    "study",
    "participant",
    "external_id",
    "row",
    "method",
    "state",
    "age",
    "gender",
    "consented",
    "created_at",
    "finished_at",
];

/// One CSV field, quoted when it must be (RFC 4180: a comma, a quote, CR or LF).
pub fn field(s: &str) -> String {
    if s.contains([',', '"', '\r', '\n']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

fn opt_f64(v: Option<f64>) -> String {
    v.filter(|x| x.is_finite()).map(|x| x.to_string()).unwrap_or_default()
}

fn opt_i64(v: Option<i64>) -> String {
    v.map(|x| x.to_string()).unwrap_or_default()
}

fn line(out: &mut Vec<u8>, fields: &[String]) {
    let joined: Vec<String> = fields.iter().map(|f| field(f)).collect();
    out.extend_from_slice(joined.join(",").as_bytes());
    out.extend_from_slice(b"\r\n");
}

/// Where CSV bytes go, in chunks of about [`CHUNK`]: a file or stdout (the CLI), or an
/// HTTP response body (the dashboard), which waits while the client is slow.
pub trait CsvSink: Send {
    fn send(&mut self, bytes: Vec<u8>) -> impl Future<Output = std::io::Result<()>> + Send;
}

pub const CHUNK: usize = 64 * 1024;

/// A [`CsvSink`] over anything written synchronously.
pub struct WriteSink<W: Write + Send>(pub W);

impl<W: Write + Send> CsvSink for WriteSink<W> {
    fn send(&mut self, bytes: Vec<u8>) -> impl Future<Output = std::io::Result<()>> + Send {
        std::future::ready(self.0.write_all(&bytes))
    }
}

/// A [`CsvSink`] into a bounded channel (an HTTP body stream): back-pressure, not memory.
/// A client that takes no chunk for [`ChannelSink::STALL`] is dropped, so that a stalled
/// download does not hold its database connection for ever.
pub struct ChannelSink(pub tokio::sync::mpsc::Sender<Result<axum::body::Bytes, std::io::Error>>);

impl ChannelSink {
    pub const STALL: std::time::Duration = std::time::Duration::from_secs(60);
}

impl CsvSink for ChannelSink {
    async fn send(&mut self, bytes: Vec<u8>) -> std::io::Result<()> {
        match tokio::time::timeout(Self::STALL, self.0.send(Ok(axum::body::Bytes::from(bytes)))).await {
            Ok(Ok(())) => Ok(()),
            Ok(Err(_)) => Err(std::io::Error::new(
                std::io::ErrorKind::BrokenPipe,
                "the client went away",
            )),
            Err(_) => Err(std::io::Error::new(
                std::io::ErrorKind::TimedOut,
                "the client read nothing for a minute",
            )),
        }
    }
}

/// The name of the study's method by its index in the package ("" for an index the
/// package does not have: a row is never dropped for it).
fn method_name(study: &Study, index: i64) -> &'static str {
    usize::try_from(index)
        .ok()
        .and_then(|i| study.package.methods.get(i))
        .map(|m| m.name())
        .unwrap_or("")
}

/// Writes the header and one line per row of `rows` (as `fields` makes it) into the
/// sink, a chunk at a time; returns the number of rows.
async fn stream_csv(
    sink: &mut impl CsvSink,
    columns: &[&str],
    mut rows: futures_util::stream::BoxStream<'_, Result<sqlx::any::AnyRow, sqlx::Error>>,
    fields: impl Fn(&sqlx::any::AnyRow) -> Result<Vec<String>, ExportError>,
) -> Result<u64, ExportError> {
    let mut out = Vec::with_capacity(CHUNK + 4096);
    let header: Vec<String> = columns.iter().map(|s| s.to_string()).collect();
    line(&mut out, &header);
    let mut n = 0u64;
    while let Some(r) = rows.try_next().await? {
        line(&mut out, &fields(&r)?);
        flush(sink, &mut out, false).await?;
        n += 1;
    }
    flush(sink, &mut out, true).await?;
    Ok(n)
}

/// Sends the buffer once it holds a chunk (or, `last`, whatever it holds).
async fn flush(sink: &mut impl CsvSink, buf: &mut Vec<u8>, last: bool) -> std::io::Result<()> {
    if buf.len() >= CHUNK || (last && !buf.is_empty()) {
        sink.send(std::mem::replace(buf, Vec::with_capacity(CHUNK + 4096)))
            .await?;
    }
    Ok(())
}

#[derive(Debug, thiserror::Error)]
pub enum ExportError {
    #[error(transparent)]
    Store(#[from] StoreError),
    #[error("database: {0}")]
    Database(#[from] sqlx::Error),
    #[error("writing: {0}")]
    Io(#[from] std::io::Error),
}

impl Store {
    /// Writes `trials.csv` of the study; returns the number of rows.
    pub async fn export_trials(&self, slug: &str, out: &mut (impl Write + Send)) -> Result<u64, ExportError> {
        self.export_trials_to(slug, &mut WriteSink(out)).await
    }

    /// Writes `participants.csv` of the study; returns the number of rows.
    pub async fn export_participants(&self, slug: &str, out: &mut (impl Write + Send)) -> Result<u64, ExportError> {
        self.export_participants_to(slug, &mut WriteSink(out)).await
    }

    /// `trials.csv` into a sink, streamed from the database.
    pub async fn export_trials_to(&self, slug: &str, sink: &mut impl CsvSink) -> Result<u64, ExportError> {
        let study = self.study(slug).await?;
        let rows = sqlx::query(
            "SELECT p.id AS participant, p.external_id, p.method_index, t.model, t.part, t.trial_key, t.scene_id, \
             t.practice, p.state, t.stimulus_hash, t.time_ms, t.angle_error_deg, t.tilt_error_deg, t.slant_error_deg, \
             t.abs_tilt_error_deg, t.abs_slant_error_deg, t.depth_error, t.text_error, t.response, \
             t.renderer_version, t.received_at, t.idempotency_key \
             FROM trials t JOIN participants p ON p.id = t.participant_id \
             WHERE p.study_id = $1 ORDER BY t.id",
        )
        .bind(study.id)
        .fetch(self.pool());
        stream_csv(sink, &TRIAL_COLUMNS, rows, |r| {
            Ok(vec![
                study.slug.clone(),
                r.try_get::<i64, _>("participant")?.to_string(),
                r.try_get::<Option<String>, _>("external_id")?.unwrap_or_default(),
                method_name(&study, r.try_get("method_index")?).to_string(),
                r.try_get("model")?,
                r.try_get("part")?,
                r.try_get("trial_key")?,
                r.try_get("scene_id")?,
                r.try_get::<i64, _>("practice")?.to_string(),
                if r.try_get::<String, _>("state")? == "excluded" {
                    "1"
                } else {
                    "0"
                }
                .to_string(),
                r.try_get("stimulus_hash")?,
                r.try_get::<f64, _>("time_ms")?.to_string(),
                opt_f64(r.try_get("angle_error_deg")?),
                opt_f64(r.try_get("tilt_error_deg")?),
                opt_f64(r.try_get("slant_error_deg")?),
                opt_f64(r.try_get("abs_tilt_error_deg")?),
                opt_f64(r.try_get("abs_slant_error_deg")?),
                opt_i64(r.try_get("depth_error")?),
                opt_i64(r.try_get("text_error")?),
                r.try_get("response")?,
                r.try_get("renderer_version")?,
                r.try_get("received_at")?,
                r.try_get("idempotency_key")?,
            ])
        })
        .await
    }

    /// The study's trials as the analysis reads them: the same rows `trials.csv` holds,
    /// with practice trials and excluded participants left out (as `analyze` does).
    pub async fn analysis_dataset(&self, study: &Study, by_model: bool) -> Result<Dataset, ExportError> {
        let mut rows = sqlx::query(
            "SELECT p.id AS participant, p.method_index, t.model, t.part, t.time_ms, t.angle_error_deg, \
             t.tilt_error_deg, t.slant_error_deg, t.abs_tilt_error_deg, t.abs_slant_error_deg, t.depth_error, \
             t.text_error FROM trials t JOIN participants p ON p.id = t.participant_id \
             WHERE p.study_id = $1 AND t.practice = 0 AND p.state <> 'excluded' ORDER BY t.id",
        )
        .bind(study.id)
        .fetch(self.pool());
        let mut data = Dataset::new(by_model);
        while let Some(r) = rows.try_next().await? {
            let mut o = Observation {
                participant: r.try_get::<i64, _>("participant")?.to_string(),
                method: method_name(study, r.try_get("method_index")?).to_string(),
                model: r.try_get("model")?,
                part: r.try_get("part")?,
                values: [None; VARIABLES.len()],
            };
            for (i, v) in VARIABLES.iter().enumerate() {
                o.values[i] = match v.scale {
                    Scale::Rate => r.try_get::<Option<i64>, _>(v.name)?.map(|x| x as f64),
                    _ => r.try_get::<Option<f64>, _>(v.name)?,
                };
            }
            data.add(&o)
                .map_err(|e| StoreError::Corrupt(format!("a stored trial: {e}")))?;
        }
        Ok(data)
    }

    /// `participants.csv` into a sink, streamed from the database.
    pub async fn export_participants_to(&self, slug: &str, sink: &mut impl CsvSink) -> Result<u64, ExportError> {
        let study = self.study(slug).await?;
        let rows = sqlx::query(
            "SELECT id, external_id, row_index, method_index, state, age, gender, consented, created_at, finished_at \
             FROM participants WHERE study_id = $1 ORDER BY id",
        )
        .bind(study.id)
        .fetch(self.pool());
        stream_csv(sink, &PARTICIPANT_COLUMNS, rows, |r| {
            Ok(vec![
                study.slug.clone(),
                r.try_get::<i64, _>("id")?.to_string(),
                r.try_get::<Option<String>, _>("external_id")?.unwrap_or_default(),
                // 1-based, as the thesis numbers rows.
                (r.try_get::<i64, _>("row_index")? + 1).to_string(),
                method_name(&study, r.try_get("method_index")?).to_string(),
                r.try_get("state")?,
                opt_i64(r.try_get("age")?),
                r.try_get::<Option<String>, _>("gender")?.unwrap_or_default(),
                r.try_get::<i64, _>("consented")?.to_string(),
                r.try_get("created_at")?,
                r.try_get::<Option<String>, _>("finished_at")?.unwrap_or_default(),
            ])
        })
        .await
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fields_are_quoted_only_when_they_must_be() {
        assert_eq!(field("plain"), "plain");
        assert_eq!(field("a,b"), "\"a,b\"");
        assert_eq!(field("say \"hi\""), "\"say \"\"hi\"\"\"");
        assert_eq!(field("two\nlines"), "\"two\nlines\"");
        assert_eq!(field("r\rn"), "\"r\rn\"");
        assert_eq!(field(""), "");
        assert_eq!(opt_f64(Some(f64::NAN)), "");
        assert_eq!(opt_f64(Some(0.1)), "0.1");
        assert_eq!(opt_i64(None), "");
    }
}
