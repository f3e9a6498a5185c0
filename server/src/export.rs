//! Tidy CSV of a study's results, streamed from the database row by row (a million
//! trials never sit in memory): `trials.csv`, one row per trial, and `participants.csv`,
//! one row per participant. UTF-8, a header row, RFC 4180 quoting, `\r\n` line ends,
//! empty fields where a value does not apply, numbers in their shortest round-trip form
//! — so R's `read.csv` and pandas' `read_csv` load them with the right types untouched.
//! Text cells that a spreadsheet would run as a formula (they begin with `=`, `+`, `-`,
//! `@`, tab or CR) get a leading `'` ([`diaphane_study::analysis::protect_cell`]);
//! numeric columns are written as they are.

use std::io::Write;

use futures_util::TryStreamExt;

use crate::store::{StoreError, Study};

/// The columns of `trials.csv`, in order.
pub const TRIAL_COLUMNS: [&str; 36] = [
    "study",
    "participant",
    "external_id",
    "method",
    "model",
    "part",
    "trial",
    // The trial's 1-based place in the participant's session.
    "position",
    "scene",
    "practice",
    // 1 for an attention check (reported apart, left out of the analysis), and then
    // whether it was failed (diaphane_study::quality::attention_failed).
    "attention_check",
    "attention_failed",
    // 1 when the participant is excluded (the dashboard and `analyze` leave them out).
    "excluded",
    "stimulus",
    "time_ms",
    // 1 when time_ms does not measure thinking (the analysis leaves the time out, and
    // keeps the answer), and why: comma-separated, of hidden (the page hidden or
    // unfocused long enough), outage (the server unreachable while the stimulus was
    // shown), resize (the window resized or the phone rotated then). Empty when it counts.
    "timing_invalid",
    "timing_invalid_reason",
    "angle_error_deg",
    "tilt_error_deg",
    "slant_error_deg",
    "abs_tilt_error_deg",
    "abs_slant_error_deg",
    "depth_error",
    "text_error",
    // Text trials: 1 when answered "I can't read it" (text_error is then 1 too).
    "text_unreadable",
    // Shape trials: the gauge's seeded starting orientation, in degrees.
    "gauge_initial_slant_deg",
    "gauge_initial_tilt_deg",
    // The stimulus's displayed width (CSS and device pixels), and while it was shown:
    // the time the page was hidden or unfocused, how often, and fullscreen exits.
    "stimulus_css_px",
    "stimulus_device_px",
    "hidden_ms",
    "focus_losses",
    "fullscreen_exits",
    "response",
    "renderer_version",
    "received_at",
    "idempotency_key",
];

pub const PARTICIPANT_COLUMNS: [&str; 23] = [
    "study",
    "participant",
    "external_id",
    "row",
    "method",
    "state",
    // Why the experimenter excluded them (empty unless excluded).
    "exclusion_reason",
    "age",
    "gender",
    "consented",
    "created_at",
    "finished_at",
    // The device at consent (CSS pixels), and how many times it changed after.
    "screen_width",
    "screen_height",
    "viewport_width",
    "viewport_height",
    "device_pixel_ratio",
    "pointer",
    "user_agent",
    "device_changes",
    // The smallest screen recorded, at consent or with any trial (by its shorter side,
    // then its area): what the "screen below the minimum" rule looks at.
    "smallest_screen_width",
    "smallest_screen_height",
    // 1 once an experimenter restored them after an exclusion: the exclusion rules,
    // applied again, leave them alone.
    "kept_despite_rules",
];

/// The columns that hold numbers (or nothing): written as they are, never protected.
pub const NUMERIC_COLUMNS: [&str; 35] = [
    "participant",
    "practice",
    "excluded",
    "time_ms",
    "angle_error_deg",
    "tilt_error_deg",
    "slant_error_deg",
    "abs_tilt_error_deg",
    "abs_slant_error_deg",
    "depth_error",
    "text_error",
    "position",
    "text_unreadable",
    "gauge_initial_slant_deg",
    "gauge_initial_tilt_deg",
    "row",
    "age",
    "consented",
    "attention_check",
    "attention_failed",
    "timing_invalid",
    "stimulus_css_px",
    "stimulus_device_px",
    "hidden_ms",
    "focus_losses",
    "fullscreen_exits",
    "screen_width",
    "screen_height",
    "viewport_width",
    "viewport_height",
    "device_pixel_ratio",
    "device_changes",
    "smallest_screen_width",
    "smallest_screen_height",
    "kept_despite_rules",
];

/// One CSV field, quoted when it must be (RFC 4180: a comma, a quote, CR or LF).
pub fn field(s: &str) -> String {
    if s.contains([',', '"', '\r', '\n']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

pub(crate) fn opt_f64(v: Option<f64>) -> String {
    v.filter(|x| x.is_finite()).map(|x| x.to_string()).unwrap_or_default()
}

pub(crate) fn opt_i64(v: Option<i64>) -> String {
    v.map(|x| x.to_string()).unwrap_or_default()
}

/// One record: text cells protected against formula injection, numbers as they are,
/// every field quoted where RFC 4180 needs it.
fn line(out: &mut Vec<u8>, fields: &[String], numeric: &[bool]) {
    let joined: Vec<String> = fields
        .iter()
        .enumerate()
        .map(|(i, f)| {
            if numeric.get(i).copied().unwrap_or(false) {
                field(f)
            } else {
                field(&diaphane_study::analysis::protect_cell(f))
            }
        })
        .collect();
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
pub(crate) fn method_name(study: &Study, index: i64) -> &str {
    usize::try_from(index)
        .ok()
        .and_then(|i| study.package.methods.get(i))
        .map(|m| m.name())
        .unwrap_or("")
}

/// Writes the header and one line per row of `rows` (as `fields` makes it) into the
/// sink, a chunk at a time; returns the number of rows.
pub(crate) async fn stream_csv(
    sink: &mut impl CsvSink,
    columns: &[&str],
    mut rows: futures_util::stream::BoxStream<'_, Result<sqlx::any::AnyRow, sqlx::Error>>,
    fields: impl Fn(&sqlx::any::AnyRow) -> Result<Vec<String>, ExportError>,
) -> Result<u64, ExportError> {
    let mut out = Vec::with_capacity(CHUNK + 4096);
    let header: Vec<String> = columns.iter().map(|s| s.to_string()).collect();
    line(&mut out, &header, &[]);
    let numeric: Vec<bool> = columns.iter().map(|c| NUMERIC_COLUMNS.contains(c)).collect();
    let mut n = 0u64;
    while let Some(r) = rows.try_next().await? {
        line(&mut out, &fields(&r)?, &numeric);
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

/// Which table of a study to export.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Table {
    Trials,
    Participants,
}

/// Writes a study's table to `out`, whole or not at all (a failed export leaves no half
/// file: it is written beside and renamed), or to standard output for `-`. Returns the
/// number of rows.
pub async fn export_to(
    store: &crate::store::Store,
    slug: &str,
    table: Table,
    out: &std::path::Path,
) -> Result<u64, ExportError> {
    async fn into(
        store: &crate::store::Store,
        slug: &str,
        table: Table,
        w: &mut (impl Write + Send),
    ) -> Result<u64, ExportError> {
        match table {
            Table::Trials => store.export_trials(slug, w).await,
            Table::Participants => store.export_participants(slug, w).await,
        }
    }
    if out.as_os_str() == "-" {
        let mut w = std::io::BufWriter::new(std::io::stdout());
        let n = into(store, slug, table, &mut w).await?;
        w.flush()?;
        return Ok(n);
    }
    let mut file = diaphane_renderer::files::AtomicFile::create(out).map_err(std::io::Error::other)?;
    let n = into(store, slug, table, &mut file).await?;
    file.commit().map_err(std::io::Error::other)?;
    Ok(n)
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
