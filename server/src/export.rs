//! Tidy CSV of a study's results, streamed from the database row by row (a million
//! trials never sit in memory): `trials.csv`, one row per trial, and `participants.csv`,
//! one row per participant. UTF-8, a header row, RFC 4180 quoting, `\r\n` line ends,
//! empty fields where a value does not apply, numbers in their shortest round-trip form
//! — so R's `read.csv` and pandas' `read_csv` load them with the right types untouched.
//! Text cells that a spreadsheet would run as a formula (they begin with `=`, `+`, `-`,
//! `@`, tab or CR) get a leading `'` ([`diaphane_study::analysis::protect_cell`]);
//! numeric columns are written as they are. Which columns, in what order, of what kind
//! and from where: [`diaphane_study::columns`], the one table of each file.

use std::io::Write;

use futures_util::TryStreamExt;

use crate::store::{StoreError, Study};

pub use diaphane_study::columns::{
    Column, Derived, Identifying, Kind, PARTICIPANT_COLUMNS, Source, TRIAL_COLUMNS, is_numeric_column,
};

/// Whether the export writes the column's values as numbers (a de-identified clock time
/// is a number of seconds, which may be negative: never a protected text).
pub fn is_numeric_in(column: &Column, opts: ExportOptions) -> bool {
    column.kind.is_numeric() || (opts.deidentify && column.identifying == Identifying::SinceConsent)
}

/// A value of `column` as a de-identified export writes it (`consented_at`: the
/// participant's consent, Unix seconds).
pub fn deidentified(column: &Column, value: String, consented_at: Option<i64>) -> String {
    match column.identifying {
        Identifying::No | Identifying::Dropped => value,
        Identifying::BrowserFamily => browser_family(&value),
        Identifying::SinceConsent => match (crate::store::parse_rfc3339(&value), consented_at) {
            (Some(t), Some(c)) => (t - c).to_string(),
            _ => String::new(),
        },
        Identifying::ExperimentersWords => {
            let rules = diaphane_study::quality::RULES_REASON_PREFIX.trim_end();
            if value.is_empty() || value.starts_with(rules) || value.starts_with(WITHDRAWAL_REASON_PREFIX) {
                value
            } else {
                "excluded by the experimenter".into()
            }
        }
    }
}

/// How a withdrawal's exclusion reason begins ([`crate::store::Store::withdraw`]).
pub const WITHDRAWAL_REASON_PREFIX: &str = "withdrew from the page";

/// What an export writes: with pilot runs or without (the default), whole or
/// de-identified for sharing.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ExportOptions {
    pub include_pilots: bool,
    pub deidentify: bool,
    /// Only this participant's rows (a copy for them: GDPR art. 15).
    pub participant: Option<i64>,
}

/// A user-agent text as "browser major (OS)", from the `woothee` parser's families:
/// `Chrome 120 (Linux)`; empty stays empty, and what it cannot read is "unknown".
pub fn browser_family(user_agent: &str) -> String {
    if user_agent.trim().is_empty() {
        return String::new();
    }
    let Some(r) = woothee::parser::Parser::new().parse(user_agent) else {
        return "unknown".into();
    };
    let major = r.version.split('.').next().unwrap_or("");
    let browser = if major.is_empty() || major == "UNKNOWN" {
        r.name.to_string()
    } else {
        format!("{} {major}", r.name)
    };
    format!("{browser} ({})", r.os)
}

/// The names of a table's columns as a default export (without pilots) writes them.
pub fn names_of(table: &'static [Column]) -> Vec<&'static str> {
    columns_of(table, ExportOptions::default())
        .iter()
        .map(|c| c.name)
        .collect()
}

/// Which of a table's columns an export writes: every column, but `pilot` only where the
/// export includes pilots (a default export has none, and no column that says so), and
/// no dropped identifier in a de-identified one.
pub fn columns_of(table: &'static [Column], opts: ExportOptions) -> Vec<&'static Column> {
    table
        .iter()
        .filter(|c| opts.include_pilots || !c.only_with_pilots())
        .filter(|c| !(opts.deidentify && c.identifying == Identifying::Dropped))
        .collect()
}

/// The codebook: every column of both files with its type, unit, meaning, whether it
/// identifies someone and what a de-identified export does to it, as CSV (`file,
/// column, type, unit, meaning, identifying, for_sharing`), from the same table that
/// writes the files.
pub fn codebook_csv() -> Vec<u8> {
    let mut out = Vec::new();
    let header: Vec<String> = [
        "file",
        "column",
        "type",
        "unit",
        "meaning",
        "identifying",
        "for_sharing",
    ]
    .map(String::from)
    .to_vec();
    line(&mut out, &header, &[]);
    for (file, table) in [("trials.csv", TRIAL_COLUMNS), ("participants.csv", PARTICIPANT_COLUMNS)] {
        for c in table {
            let (identifying, sharing) = c.identifying.codebook();
            let fields = [file, c.name, c.kind.as_str(), c.unit, c.meaning, identifying, sharing]
                .map(String::from)
                .to_vec();
            line(&mut out, &fields, &[]);
        }
    }
    out
}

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
    columns: &[&Column],
    opts: ExportOptions,
    mut rows: futures_util::stream::BoxStream<'_, Result<sqlx::any::AnyRow, sqlx::Error>>,
    fields: impl Fn(&sqlx::any::AnyRow) -> Result<Vec<String>, ExportError>,
) -> Result<u64, ExportError> {
    let mut out = Vec::with_capacity(CHUNK + 4096);
    let header: Vec<String> = columns.iter().map(|c| c.name.to_string()).collect();
    line(&mut out, &header, &[]);
    let numeric: Vec<bool> = columns.iter().map(|c| is_numeric_in(c, opts)).collect();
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
    opts: ExportOptions,
) -> Result<u64, ExportError> {
    async fn into(
        store: &crate::store::Store,
        slug: &str,
        table: Table,
        w: &mut (impl Write + Send),
        opts: ExportOptions,
    ) -> Result<u64, ExportError> {
        let sink = &mut WriteSink(w);
        match table {
            Table::Trials => store.export_trials_to(slug, sink, opts).await,
            Table::Participants => store.export_participants_to(slug, sink, opts).await,
        }
    }
    if out.as_os_str() == "-" {
        let mut w = std::io::BufWriter::new(std::io::stdout());
        let n = into(store, slug, table, &mut w, opts).await?;
        w.flush()?;
        return Ok(n);
    }
    let mut file = diaphane_renderer::files::AtomicFile::create(out).map_err(std::io::Error::other)?;
    let n = into(store, slug, table, &mut file, opts).await?;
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
