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

/// What a column holds, as the codebook states it and as the CSV writes it: numbers and
/// flags as they are, text protected against formula injection.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kind {
    /// A whole number.
    Integer,
    /// A real number, in its shortest round-trip form.
    Number,
    /// 0 or 1.
    Flag,
    /// One of a few fixed values (listed in the meaning).
    Category,
    /// Free or generated text.
    Text,
    /// RFC 3339, UTC (`2026-12-24T07:14:29Z`).
    Timestamp,
    /// A JSON document.
    Json,
}

impl Kind {
    pub fn as_str(self) -> &'static str {
        match self {
            Kind::Integer => "integer",
            Kind::Number => "number",
            Kind::Flag => "flag (0/1)",
            Kind::Category => "category",
            Kind::Text => "text",
            Kind::Timestamp => "timestamp (RFC 3339, UTC)",
            Kind::Json => "JSON",
        }
    }

    /// Written as it is (a number or nothing), never given a protecting `'`.
    pub fn is_numeric(self) -> bool {
        matches!(self, Kind::Integer | Kind::Number | Kind::Flag)
    }
}

/// Whether a column can identify a participant, and what a de-identified export (for
/// sharing: `--deidentify`, the dashboard's "for sharing" downloads) does to it. The rule
/// lives beside the column, so that a new column states it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Identifying {
    /// Identifies no one: written as it is.
    No,
    /// A panel's id: left out (`participant` stays the key).
    Dropped,
    /// The browser's user-agent text: browser family, major version and OS family.
    BrowserFamily,
    /// A clock time: seconds since the participant's consent.
    SinceConsent,
    /// The experimenter's free text: "excluded by the experimenter"; a rule's reason
    /// and a withdrawal's stay as they are.
    ExperimentersWords,
}

impl Identifying {
    /// The codebook's two columns: whether it identifies, and what sharing does.
    pub fn codebook(self) -> (&'static str, &'static str) {
        match self {
            Identifying::No => ("no", "kept"),
            Identifying::Dropped => ("yes", "dropped"),
            Identifying::BrowserFamily => (
                "yes (with other data)",
                "browser family, major version and OS family (e.g. Chrome 120 on Linux)",
            ),
            Identifying::SinceConsent => ("yes (with other data)", "seconds since the participant's consent"),
            Identifying::ExperimentersWords => (
                "may (free text)",
                "\"excluded by the experimenter\"; a rule's or a withdrawal's reason is kept",
            ),
        }
    }
}

/// One exported column: its name, what it holds, its unit ("" when it has none), what
/// it means, and whether it identifies someone. The one table that writes the CSV
/// headers and the codebook, so that the two cannot drift.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Column {
    pub name: &'static str,
    pub kind: Kind,
    pub unit: &'static str,
    pub meaning: &'static str,
    pub identifying: Identifying,
}

const fn col(name: &'static str, kind: Kind, unit: &'static str, meaning: &'static str) -> Column {
    Column {
        name,
        kind,
        unit,
        meaning,
        identifying: Identifying::No,
    }
}

impl Column {
    const fn identifying(self, identifying: Identifying) -> Column {
        Column { identifying, ..self }
    }

    /// Whether the export writes the column's values as numbers (a de-identified clock
    /// time is a number of seconds, which may be negative: never a protected text).
    pub fn is_numeric_in(&self, opts: ExportOptions) -> bool {
        self.kind.is_numeric() || (opts.deidentify && self.identifying == Identifying::SinceConsent)
    }

    /// The column's unit in a de-identified export (a clock time becomes seconds).
    pub fn unit_in(&self, opts: ExportOptions) -> &'static str {
        if opts.deidentify && self.identifying == Identifying::SinceConsent {
            "s"
        } else {
            self.unit
        }
    }

    /// A value of this column as a de-identified export writes it (`consented_at`: the
    /// participant's consent, Unix seconds).
    pub fn deidentified(&self, value: String, consented_at: Option<i64>) -> String {
        match self.identifying {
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

use Kind::{Category, Flag, Integer, Json, Number, Text, Timestamp};

/// The columns of `trials.csv`, in order.
pub const TRIAL_COLUMNS: &[Column] = &[
    col("study", Text, "", "The study's slug."),
    col(
        "participant",
        Integer,
        "",
        "The participant's number in this study (the key shared with participants.csv).",
    ),
    col(
        "external_id",
        Text,
        "",
        "The panel's participant id (Prolific's PROLIFIC_PID, or the link's pid); empty without one.",
    )
    .identifying(Identifying::Dropped),
    col(
        "method",
        Text,
        "",
        "The participant's method (the between-subject factor): a preset's name or a method of one's own.",
    ),
    col(
        "model",
        Text,
        "",
        "The model the trial shows (the within-subject factor the Latin square orders).",
    ),
    col(
        "part",
        Category,
        "",
        "The task: shape (gauge orientation), depth (which label is closer) or text (retype a label).",
    ),
    col(
        "trial",
        Text,
        "",
        "The trial's key in the participant's plan (part:scene[:gauge]).",
    ),
    col(
        "position",
        Integer,
        "",
        "The trial's 1-based place in the participant's session.",
    ),
    col("scene", Text, "", "The package scene the stimulus was made from."),
    col(
        "practice",
        Flag,
        "",
        "1 for a practice trial (shown after the instructions with feedback; left out of the analysis).",
    ),
    col(
        "attention_check",
        Flag,
        "",
        "1 for an attention check: reported apart, left out of the analysis.",
    ),
    col(
        "attention_failed",
        Flag,
        "",
        "Attention checks: 1 when it was failed; empty for other trials.",
    ),
    col(
        "excluded",
        Flag,
        "",
        "1 when the participant is excluded (their rows stay; the statistics leave them out).",
    ),
    col(
        "withdrawn",
        Flag,
        "",
        "1 when the participant withdrew and chose to keep their answers (then excluded as well): never analysed.",
    ),
    col(
        "pilot",
        Flag,
        "",
        "1 for a pilot run (an experimenter trying the study); present only in exports that include pilots, and left out of the analysis.",
    ),
    col(
        "stimulus",
        Text,
        "",
        "The stimulus's content hash (the PNG /stimuli/{hash}.png the participant saw).",
    ),
    col(
        "time_ms",
        Number,
        "ms",
        "From the stimulus being painted to the answer.",
    ),
    col(
        "timing_invalid",
        Flag,
        "",
        "1 when time_ms does not measure thinking (the analysis leaves the time out and keeps the answer).",
    ),
    col(
        "timing_invalid_reason",
        Text,
        "",
        "Why time_ms does not count, comma-separated: hidden (page hidden or unfocused long enough), outage (server unreachable), resize (window resized or phone rotated).",
    ),
    col(
        "angle_error_deg",
        Number,
        "deg",
        "Shape trials: the angle between the set and the true surface normal, 0–180.",
    ),
    col(
        "tilt_error_deg",
        Number,
        "deg",
        "Shape trials: true minus set tilt (thesis eq. 2.12), wrapped to [-180, 180); empty where either slant is below 0.5° (the tilt is then undefined).",
    ),
    col(
        "slant_error_deg",
        Number,
        "deg",
        "Shape trials: true minus set slant (thesis eq. 2.13): positive when the gauge was set flatter than the surface is.",
    ),
    col(
        "abs_tilt_error_deg",
        Number,
        "deg",
        "Shape trials: |tilt_error_deg|, 0–180.",
    ),
    col("abs_slant_error_deg", Number, "deg", "Shape trials: |slant_error_deg|."),
    col(
        "depth_error",
        Flag,
        "",
        "Depth trials: 1 when the label chosen as closer is not the closer one.",
    ),
    col(
        "text_error",
        Flag,
        "",
        "Text trials: 1 when the typed text is not the label's (case, surrounding spaces and runs of spaces ignored), or for 'I can't read it'.",
    ),
    col(
        "text_unreadable",
        Flag,
        "",
        "Text trials: 1 when answered 'I can't read it' (text_error is then 1 too).",
    ),
    col(
        "gauge_initial_slant_deg",
        Number,
        "deg",
        "Shape trials: the gauge's seeded starting slant.",
    ),
    col(
        "gauge_initial_tilt_deg",
        Number,
        "deg",
        "Shape trials: the gauge's seeded starting tilt.",
    ),
    col(
        "stimulus_css_px",
        Number,
        "CSS px",
        "The stimulus's displayed width in CSS pixels (never scaled up).",
    ),
    col(
        "stimulus_device_px",
        Number,
        "device px",
        "The stimulus's displayed width in device pixels.",
    ),
    col(
        "hidden_ms",
        Number,
        "ms",
        "Time the page was hidden or unfocused while the stimulus was shown.",
    ),
    col(
        "focus_losses",
        Integer,
        "",
        "How often the page lost focus or was hidden while the stimulus was shown.",
    ),
    col(
        "fullscreen_exits",
        Integer,
        "",
        "How often fullscreen was left while the stimulus was shown (only when the study asks for fullscreen).",
    ),
    col(
        "response",
        Json,
        "",
        "What the browser posted: the answer, and shown_at / answered_at (ms since the page loaded).",
    ),
    col(
        "renderer_version",
        Text,
        "",
        "The Diaphane version that rendered the stimulus.",
    ),
    col("received_at", Timestamp, "", "When the server stored the trial.").identifying(Identifying::SinceConsent),
    col(
        "idempotency_key",
        Text,
        "",
        "The browser's key for this answer: a retried post is stored once.",
    ),
];

/// The columns of `participants.csv`, in order.
pub const PARTICIPANT_COLUMNS: &[Column] = &[
    col("study", Text, "", "The study's slug."),
    col(
        "participant",
        Integer,
        "",
        "The participant's number in this study (the key shared with trials.csv).",
    ),
    col(
        "external_id",
        Text,
        "",
        "The panel's participant id; empty without one.",
    )
    .identifying(Identifying::Dropped),
    col(
        "row",
        Integer,
        "",
        "The participant's Williams row over the models (1-based): the order the models are shown in.",
    ),
    col(
        "method",
        Text,
        "",
        "The participant's method (the between-subject factor).",
    ),
    col("state", Category, "", "started, finished or excluded."),
    col(
        "exclusion_reason",
        Text,
        "",
        "Why they were excluded: the experimenter's words, the rules that applied, or their withdrawal; empty unless excluded.",
    )
    .identifying(Identifying::ExperimentersWords),
    col(
        "withdrawn_at",
        Timestamp,
        "",
        "When they withdrew, keeping their answers (then excluded); empty if they did not.",
    )
    .identifying(Identifying::SinceConsent),
    col(
        "pilot",
        Flag,
        "",
        "1 for a pilot run; present only in exports that include pilots.",
    ),
    col("age", Integer, "years", "As the participant gave it."),
    col(
        "gender",
        Category,
        "",
        "female, male, other or prefer-not-to-say, as the participant gave it.",
    ),
    col("consented", Flag, "", "1 once they agreed to the consent text."),
    col(
        "created_at",
        Timestamp,
        "",
        "When they joined (agreed, or were created as a pilot).",
    )
    .identifying(Identifying::SinceConsent),
    col(
        "finished_at",
        Timestamp,
        "",
        "When they finished; empty if they did not.",
    )
    .identifying(Identifying::SinceConsent),
    col("screen_width", Integer, "CSS px", "The screen at consent."),
    col("screen_height", Integer, "CSS px", "The screen at consent."),
    col(
        "viewport_width",
        Integer,
        "CSS px",
        "The browser window's inner size at consent.",
    ),
    col(
        "viewport_height",
        Integer,
        "CSS px",
        "The browser window's inner size at consent.",
    ),
    col("device_pixel_ratio", Number, "device px per CSS px", "At consent."),
    col(
        "pointer",
        Category,
        "",
        "The primary pointer at consent: mouse, touch or none.",
    ),
    col("user_agent", Text, "", "The browser's user-agent string at consent.").identifying(Identifying::BrowserFamily),
    col(
        "device_changes",
        Integer,
        "",
        "How many times the device record changed after consent (resize, rotation, another screen).",
    ),
    col(
        "smallest_screen_width",
        Integer,
        "CSS px",
        "The smallest screen recorded at consent or with any trial (by its shorter side, then area): what the minimum-screen rule looks at.",
    ),
    col(
        "smallest_screen_height",
        Integer,
        "CSS px",
        "The height of that smallest screen.",
    ),
    col(
        "kept_despite_rules",
        Flag,
        "",
        "1 once an experimenter restored them after an exclusion: the rules, applied again, leave them alone.",
    ),
    col(
        "consent_version",
        Text,
        "",
        "The consent screen they agreed to: the hash of its text, list, contact and language (the dashboard's \
         Consent versions page has each text); empty for those who joined before versions were kept.",
    ),
    col("language", Category, "", "The language they took the study in: en or cs."),
];

/// Whether the column `name` (of either file) holds numbers, written as they are.
pub fn is_numeric_column(name: &str) -> bool {
    TRIAL_COLUMNS
        .iter()
        .chain(PARTICIPANT_COLUMNS)
        .any(|c| c.name == name && c.kind.is_numeric())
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
        .filter(|c| opts.include_pilots || c.name != "pilot")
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
    let numeric: Vec<bool> = columns.iter().map(|c| c.is_numeric_in(opts)).collect();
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
