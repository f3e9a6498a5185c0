//! The columns of the two files a study exports, `trials.csv` and `participants.csv`:
//! one table per file, from which everything about a column follows. The export writes
//! its header, formats its values by [`Kind`] and de-identifies them by [`Identifying`];
//! the store selects each stored column by its [`Source::Sql`] expression; the codebook
//! states its type, unit and meaning; and the readers (`diaphane analyze`, the exclusion
//! rules) find their columns by the same constants. A column added here is written,
//! selected, described and readable at once, and none of those can drift from the
//! others.
//!
//! The SQL expressions are text only here (this crate runs no query): the server's
//! export runs them, over `trials t JOIN participants p` for `trials.csv` and
//! `participants p` for `participants.csv`, in the table's order.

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

/// Where the export takes a column's values from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Source {
    /// A SQL expression over the file's tables, read as its [`Kind`] says (an integer,
    /// a real or a text; NULL is an empty field).
    Sql(&'static str),
    /// Not in the database as such: the export works it out.
    Derived(Derived),
}

/// The values the export works out rather than selects.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Derived {
    /// The study's slug.
    Study,
    /// The name of the participant's method, by its index in the study's package.
    Method,
    /// Whether an attention check was failed, by the thresholds of
    /// [`crate::quality::attention_failed_values`] (they live in Rust, not in SQL).
    AttentionFailed,
    /// The study's language.
    Language,
}

/// One exported column: its name, what it holds, its unit ("" when it has none), where
/// its values come from, what it means, and whether it identifies someone.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Column {
    pub name: &'static str,
    pub kind: Kind,
    pub unit: &'static str,
    pub source: Source,
    pub meaning: &'static str,
    pub identifying: Identifying,
}

const fn col(name: &'static str, kind: Kind, unit: &'static str, source: Source, meaning: &'static str) -> Column {
    Column {
        name,
        kind,
        unit,
        source,
        meaning,
        identifying: Identifying::No,
    }
}

impl Column {
    const fn identifying(self, identifying: Identifying) -> Column {
        Column { identifying, ..self }
    }

    /// Whether this is a file's `pilot` column, which only an export that includes pilot
    /// runs writes (a default export has none, and no column that says so).
    pub fn only_with_pilots(&self) -> bool {
        self.name == trials::PILOT.name
    }
}

/// Each column as a constant of its own (what the readers name), and the file's table
/// of them in order (what the export writes): one list, so that no column is defined and
/// left out of its file.
macro_rules! table {
    ($($id:ident = $column:expr,)*) => {
        $(pub const $id: Column = $column;)*
        /// The file's columns, in the order the export writes them.
        pub const COLUMNS: &[Column] = &[$($id),*];
    };
}

/// The columns of `trials.csv`: one row per trial.
pub mod trials {
    use super::Derived::*;
    use super::Kind::*;
    use super::Source::*;
    use super::{Column, Identifying, col};

    table! {
        STUDY = col("study", Text, "", Derived(Study),
            "The study's slug."),
        PARTICIPANT = col("participant", Integer, "", Sql("p.id"),
            "The participant's number in this study (the key shared with participants.csv)."),
        EXTERNAL_ID = col("external_id", Text, "", Sql("p.external_id"),
            "The panel's participant id (Prolific's PROLIFIC_PID, or the link's pid); empty without one.")
            .identifying(Identifying::Dropped),
        METHOD = col("method", Text, "", Derived(Method),
            "The participant's method (the between-subject factor): a preset's name or a method of one's own."),
        MODEL = col("model", Text, "", Sql("t.model"),
            "The model the trial shows (the within-subject factor the Latin square orders)."),
        PART = col("part", Category, "", Sql("t.part"),
            "The task: shape (gauge orientation), depth (which label is closer) or text (retype a label)."),
        TRIAL = col("trial", Text, "", Sql("t.trial_key"),
            "The trial's key in the participant's plan (part:scene[:gauge])."),
        POSITION = col("position", Integer, "", Sql("t.position"),
            "The trial's 1-based place in the participant's session."),
        SCENE = col("scene", Text, "", Sql("t.scene_id"),
            "The package scene the stimulus was made from."),
        PRACTICE = col("practice", Flag, "", Sql("t.practice"),
            "1 for a practice trial (shown after the instructions with feedback; left out of the analysis)."),
        ATTENTION_CHECK = col("attention_check", Flag, "", Sql("t.attention_check"),
            "1 for an attention check: reported apart, left out of the analysis."),
        ATTENTION_FAILED = col("attention_failed", Flag, "", Derived(AttentionFailed),
            "Attention checks: 1 when it was failed; empty for other trials."),
        EXCLUDED = col("excluded", Flag, "", Sql("CASE WHEN p.state = 'excluded' THEN 1 ELSE 0 END"),
            "1 when the participant is excluded (their rows stay; the statistics leave them out)."),
        WITHDRAWN = col("withdrawn", Flag, "", Sql("CASE WHEN p.withdrawn_at IS NULL THEN 0 ELSE 1 END"),
            "1 when the participant withdrew and chose to keep their answers (then excluded as well): never analysed."),
        PILOT = col("pilot", Flag, "", Sql("p.pilot"),
            "1 for a pilot run (an experimenter trying the study); present only in exports that include pilots, and left out of the analysis."),
        STIMULUS = col("stimulus", Text, "", Sql("t.stimulus_hash"),
            "The stimulus's content hash (the PNG /stimuli/{hash}.png the participant saw)."),
        TIME_MS = col("time_ms", Number, "ms", Sql("t.time_ms"),
            "From the stimulus being painted to the answer."),
        TIMING_INVALID = col("timing_invalid", Flag, "", Sql("t.timing_invalid"),
            "1 when time_ms does not measure thinking (the analysis leaves the time out and keeps the answer)."),
        TIMING_INVALID_REASON = col("timing_invalid_reason", Text, "", Sql("t.timing_invalid_reason"),
            "Why time_ms does not count, comma-separated: hidden (page hidden or unfocused long enough), outage (server unreachable), resize (window resized or phone rotated)."),
        ANGLE_ERROR_DEG = col("angle_error_deg", Number, "deg", Sql("t.angle_error_deg"),
            "Shape trials: the angle between the set and the true surface normal, 0–180."),
        TILT_ERROR_DEG = col("tilt_error_deg", Number, "deg", Sql("t.tilt_error_deg"),
            "Shape trials: true minus set tilt (thesis eq. 2.12), wrapped to [-180, 180); empty where either slant is below 0.5° (the tilt is then undefined)."),
        SLANT_ERROR_DEG = col("slant_error_deg", Number, "deg", Sql("t.slant_error_deg"),
            "Shape trials: true minus set slant (thesis eq. 2.13): positive when the gauge was set flatter than the surface is."),
        ABS_TILT_ERROR_DEG = col("abs_tilt_error_deg", Number, "deg", Sql("t.abs_tilt_error_deg"),
            "Shape trials: |tilt_error_deg|, 0–180."),
        ABS_SLANT_ERROR_DEG = col("abs_slant_error_deg", Number, "deg", Sql("t.abs_slant_error_deg"),
            "Shape trials: |slant_error_deg|."),
        DEPTH_ERROR = col("depth_error", Flag, "", Sql("t.depth_error"),
            "Depth trials: 1 when the label chosen as closer is not the closer one."),
        TEXT_ERROR = col("text_error", Flag, "", Sql("t.text_error"),
            "Text trials: 1 when the typed text is not the label's (case, surrounding spaces and runs of spaces ignored), or for 'I can't read it'."),
        TEXT_UNREADABLE = col("text_unreadable", Flag, "", Sql("t.text_unreadable"),
            "Text trials: 1 when answered 'I can't read it' (text_error is then 1 too)."),
        GAUGE_INITIAL_SLANT_DEG = col("gauge_initial_slant_deg", Number, "deg", Sql("t.gauge_initial_slant_deg"),
            "Shape trials: the gauge's seeded starting slant."),
        GAUGE_INITIAL_TILT_DEG = col("gauge_initial_tilt_deg", Number, "deg", Sql("t.gauge_initial_tilt_deg"),
            "Shape trials: the gauge's seeded starting tilt."),
        STIMULUS_CSS_PX = col("stimulus_css_px", Number, "CSS px", Sql("t.stimulus_css_px"),
            "The stimulus's displayed width in CSS pixels (never scaled up)."),
        STIMULUS_DEVICE_PX = col("stimulus_device_px", Number, "device px", Sql("t.stimulus_device_px"),
            "The stimulus's displayed width in device pixels."),
        HIDDEN_MS = col("hidden_ms", Number, "ms", Sql("t.hidden_ms"),
            "Time the page was hidden or unfocused while the stimulus was shown."),
        FOCUS_LOSSES = col("focus_losses", Integer, "", Sql("t.focus_losses"),
            "How often the page lost focus or was hidden while the stimulus was shown."),
        FULLSCREEN_EXITS = col("fullscreen_exits", Integer, "", Sql("t.fullscreen_exits"),
            "How often fullscreen was left while the stimulus was shown (only when the study asks for fullscreen)."),
        RESPONSE = col("response", Json, "", Sql("t.response"),
            "What the browser posted: the answer, and shown_at / answered_at (ms since the page loaded)."),
        RENDERER_VERSION = col("renderer_version", Text, "", Sql("t.renderer_version"),
            "The Diaphane version that rendered the stimulus."),
        RECEIVED_AT = col("received_at", Timestamp, "", Sql("t.received_at"),
            "When the server stored the trial.")
            .identifying(Identifying::SinceConsent),
        IDEMPOTENCY_KEY = col("idempotency_key", Text, "", Sql("t.idempotency_key"),
            "The browser's key for this answer: a retried post is stored once."),
    }
}

/// The columns of `participants.csv`: one row per participant.
pub mod participants {
    use super::Derived::*;
    use super::Kind::*;
    use super::Source::*;
    use super::{Column, Identifying, col};

    /// The value of [`STATE`] for an excluded participant.
    pub const EXCLUDED: &str = "excluded";

    table! {
        STUDY = col("study", Text, "", Derived(Study),
            "The study's slug."),
        PARTICIPANT = col("participant", Integer, "", Sql("p.id"),
            "The participant's number in this study (the key shared with trials.csv)."),
        EXTERNAL_ID = col("external_id", Text, "", Sql("p.external_id"),
            "The panel's participant id; empty without one.")
            .identifying(Identifying::Dropped),
        ROW = col("row", Integer, "", Sql("p.row_index + 1"),
            "The participant's Williams row over the models (1-based): the order the models are shown in."),
        METHOD = col("method", Text, "", Derived(Method),
            "The participant's method (the between-subject factor)."),
        STATE = col("state", Category, "", Sql("p.state"),
            "started, finished or excluded."),
        EXCLUSION_REASON = col("exclusion_reason", Text, "", Sql("p.exclusion_reason"),
            "Why they were excluded: the experimenter's words, the rules that applied, or their withdrawal; empty unless excluded.")
            .identifying(Identifying::ExperimentersWords),
        WITHDRAWN_AT = col("withdrawn_at", Timestamp, "", Sql("p.withdrawn_at"),
            "When they withdrew, keeping their answers (then excluded); empty if they did not.")
            .identifying(Identifying::SinceConsent),
        PILOT = col("pilot", Flag, "", Sql("p.pilot"),
            "1 for a pilot run; present only in exports that include pilots."),
        AGE = col("age", Integer, "years", Sql("p.age"),
            "As the participant gave it."),
        GENDER = col("gender", Category, "", Sql("p.gender"),
            "female, male, other or prefer-not-to-say, as the participant gave it."),
        CONSENTED = col("consented", Flag, "", Sql("p.consented"),
            "1 once they agreed to the consent text."),
        CREATED_AT = col("created_at", Timestamp, "", Sql("p.created_at"),
            "When they joined (agreed, or were created as a pilot).")
            .identifying(Identifying::SinceConsent),
        FINISHED_AT = col("finished_at", Timestamp, "", Sql("p.finished_at"),
            "When they finished; empty if they did not.")
            .identifying(Identifying::SinceConsent),
        SCREEN_WIDTH = col("screen_width", Integer, "CSS px", Sql("p.screen_width"),
            "The screen at consent."),
        SCREEN_HEIGHT = col("screen_height", Integer, "CSS px", Sql("p.screen_height"),
            "The screen at consent."),
        VIEWPORT_WIDTH = col("viewport_width", Integer, "CSS px", Sql("p.viewport_width"),
            "The browser window's inner size at consent."),
        VIEWPORT_HEIGHT = col("viewport_height", Integer, "CSS px", Sql("p.viewport_height"),
            "The browser window's inner size at consent."),
        DEVICE_PIXEL_RATIO = col("device_pixel_ratio", Number, "device px per CSS px", Sql("p.device_pixel_ratio"),
            "At consent."),
        POINTER = col("pointer", Category, "", Sql("p.pointer"),
            "The primary pointer at consent: mouse, touch or none."),
        USER_AGENT = col("user_agent", Text, "", Sql("p.user_agent"),
            "The browser's user-agent string at consent.")
            .identifying(Identifying::BrowserFamily),
        DEVICE_CHANGES = col("device_changes", Integer, "", Sql("(SELECT COUNT(*) FROM device_records d WHERE d.participant_id = p.id AND d.trial_key <> '')"),
            "How many times the device record changed after consent (resize, rotation, another screen)."),
        SMALLEST_SCREEN_WIDTH = col("smallest_screen_width", Integer, "CSS px", Sql("(SELECT d.screen_width FROM device_records d WHERE d.participant_id = p.id ORDER BY \
             CASE WHEN d.screen_width < d.screen_height THEN d.screen_width ELSE d.screen_height END, \
             d.screen_width * d.screen_height, d.id LIMIT 1)"),
            "The smallest screen recorded at consent or with any trial (by its shorter side, then area): what the minimum-screen rule looks at."),
        SMALLEST_SCREEN_HEIGHT = col("smallest_screen_height", Integer, "CSS px", Sql("(SELECT d.screen_height FROM device_records d WHERE d.participant_id = p.id ORDER BY \
             CASE WHEN d.screen_width < d.screen_height THEN d.screen_width ELSE d.screen_height END, \
             d.screen_width * d.screen_height, d.id LIMIT 1)"),
            "The height of that smallest screen."),
        KEPT_DESPITE_RULES = col("kept_despite_rules", Flag, "", Sql("p.kept_despite_rules"),
            "1 once an experimenter restored them after an exclusion: the rules, applied again, leave them alone."),
        CONSENT_VERSION = col("consent_version", Text, "", Sql("p.consent_version"),
            "The consent screen they agreed to: the hash of its text, list, contact and language (the dashboard's \
         Consent versions page has each text); empty for those who joined before versions were kept."),
        LANGUAGE = col("language", Category, "", Derived(Language),
            "The language they took the study in: en or cs."),
    }
}

/// The columns of `device-records.csv`, one participant's screens and browsers as each
/// answer found them: what `diaphane study copy-of` writes beside their other rows
/// (GDPR art. 15). Its statement reads `device_records d`.
pub mod device_records {
    use super::Kind::*;
    use super::Source::*;
    use super::{Column, Identifying, col};

    table! {
        TRIAL = col("trial", Text, "", Sql("d.trial_key"),
            "The trial whose answer brought the record (its key in the plan); empty for the record at consent."),
        RECORDED_AT = col("recorded_at", Timestamp, "", Sql("d.recorded_at"),
            "When the server stored the record.")
            .identifying(Identifying::SinceConsent),
        SCREEN_WIDTH = col("screen_width", Integer, "CSS px", Sql("d.screen_width"),
            "The screen."),
        SCREEN_HEIGHT = col("screen_height", Integer, "CSS px", Sql("d.screen_height"),
            "The screen."),
        VIEWPORT_WIDTH = col("viewport_width", Integer, "CSS px", Sql("d.viewport_width"),
            "The browser window's inner size."),
        VIEWPORT_HEIGHT = col("viewport_height", Integer, "CSS px", Sql("d.viewport_height"),
            "The browser window's inner size."),
        DEVICE_PIXEL_RATIO = col("device_pixel_ratio", Number, "device px per CSS px", Sql("d.device_pixel_ratio"),
            "The display's pixel ratio."),
        POINTER = col("pointer", Category, "", Sql("d.pointer"),
            "The primary pointer: mouse, touch or none."),
        USER_AGENT = col("user_agent", Text, "", Sql("d.user_agent"),
            "The browser's user-agent string.")
            .identifying(Identifying::BrowserFamily),
        STIMULUS_CSS_PX = col("stimulus_css_px", Number, "CSS px", Sql("d.stimulus_css_px"),
            "The stimulus's displayed width in CSS pixels, with a trial's record."),
        STIMULUS_DEVICE_PX = col("stimulus_device_px", Number, "device px", Sql("d.stimulus_device_px"),
            "The stimulus's displayed width in device pixels, with a trial's record."),
    }
}

/// The columns of `trials.csv`, in order.
pub const TRIAL_COLUMNS: &[Column] = trials::COLUMNS;

/// The columns of `participants.csv`, in order.
pub const PARTICIPANT_COLUMNS: &[Column] = participants::COLUMNS;

/// Whether the column `name` (of either file) holds numbers, written as they are.
pub fn is_numeric_column(name: &str) -> bool {
    TRIAL_COLUMNS
        .iter()
        .chain(PARTICIPANT_COLUMNS)
        .any(|c| c.name == name && c.kind.is_numeric())
}

/// The place of `column` among the stored ([`Source::Sql`]) columns of `table`: its index
/// in the rows of a statement that selects them in the table's order. Meant for a
/// `const`, where a column that `table` does not store is a compile error, not a panic
/// at run time.
pub const fn stored_index(table: &[Column], column: &Column) -> usize {
    let mut i = 0;
    let mut stored = 0;
    while i < table.len() {
        let here = &table[i];
        if let Source::Sql(_) = here.source {
            if same(here.name, column.name) {
                return stored;
            }
            stored += 1;
        }
        i += 1;
    }
    panic!("the table stores no such column")
}

/// `a == b`, for a `const fn`.
const fn same(a: &str, b: &str) -> bool {
    let (a, b) = (a.as_bytes(), b.as_bytes());
    if a.len() != b.len() {
        return false;
    }
    let mut i = 0;
    while i < a.len() {
        if a[i] != b[i] {
            return false;
        }
        i += 1;
    }
    true
}

/// Where the column `name` is in a CSV header, a byte-order mark at the start of a name
/// ignored (Excel writes one before the first when it saves UTF-8): how every reader
/// finds its columns.
pub fn position<'h>(header: impl IntoIterator<Item = &'h str>, name: &str) -> Option<usize> {
    header
        .into_iter()
        .position(|h| h.strip_prefix('\u{feff}').unwrap_or(h) == name)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_file_names_each_column_once() {
        for table in [TRIAL_COLUMNS, PARTICIPANT_COLUMNS, device_records::COLUMNS] {
            let mut names: Vec<&str> = table.iter().map(|c| c.name).collect();
            names.sort_unstable();
            let before = names.len();
            names.dedup();
            assert_eq!(names.len(), before, "a column name twice in one file");
            assert!(table.iter().all(|c| !c.name.is_empty() && !c.meaning.is_empty()));
        }
    }

    #[test]
    fn every_variable_is_a_numeric_trial_column() {
        for v in crate::part::VARIABLES {
            let c = TRIAL_COLUMNS.iter().find(|c| c.name == v.name);
            assert!(
                c.is_some_and(|c| c.kind.is_numeric()),
                "{} is no numeric column",
                v.name
            );
        }
    }

    /// Whether the SQL expression `e` names the table alias `alias` (`t.` or `p.` not
    /// inside a longer name such as `d.participant_id`).
    fn names_alias(e: &str, alias: char) -> bool {
        let b = e.as_bytes();
        (0..b.len().saturating_sub(1)).any(|i| {
            b[i] == alias as u8
                && b[i + 1] == b'.'
                && (i == 0 || !(b[i - 1].is_ascii_alphanumeric() || b[i - 1] == b'_'))
        })
    }

    #[test]
    fn stored_columns_select_over_their_file_s_tables() {
        // trials.csv reads `trials t JOIN participants p`, participants.csv only
        // `participants p` (and its subqueries): no expression may name a table its
        // file's statement does not have.
        assert!(names_alias("t.x", 't') && names_alias("(p.id)", 'p') && !names_alias("d.participant_id", 't'));
        for c in TRIAL_COLUMNS {
            if let Source::Sql(e) = c.source {
                assert!(names_alias(e, 't') || names_alias(e, 'p'), "{}: {e}", c.name);
            }
        }
        for c in PARTICIPANT_COLUMNS {
            if let Source::Sql(e) = c.source {
                assert!(names_alias(e, 'p') && !names_alias(e, 't'), "{}: {e}", c.name);
            }
        }
        for c in device_records::COLUMNS {
            if let Source::Sql(e) = c.source {
                assert!(
                    names_alias(e, 'd') && !names_alias(e, 'p') && !names_alias(e, 't'),
                    "{}: {e}",
                    c.name
                );
            }
        }
    }

    #[test]
    fn the_derived_columns_are_the_four_the_export_works_out() {
        let derived: Vec<(&str, Derived)> = TRIAL_COLUMNS
            .iter()
            .chain(PARTICIPANT_COLUMNS)
            .filter_map(|c| match c.source {
                Source::Derived(d) => Some((c.name, d)),
                Source::Sql(_) => None,
            })
            .collect();
        assert_eq!(
            derived,
            [
                ("study", Derived::Study),
                ("method", Derived::Method),
                ("attention_failed", Derived::AttentionFailed),
                ("study", Derived::Study),
                ("method", Derived::Method),
                ("language", Derived::Language),
            ]
        );
    }

    #[test]
    fn a_stored_column_s_index_counts_only_stored_columns() {
        // `study` and `method` are derived: `participant` is the first stored column,
        // `model` the third.
        assert_eq!(stored_index(TRIAL_COLUMNS, &trials::PARTICIPANT), 0);
        assert_eq!(stored_index(TRIAL_COLUMNS, &trials::MODEL), 2);
        let last = TRIAL_COLUMNS
            .iter()
            .filter(|c| matches!(c.source, Source::Sql(_)))
            .count()
            - 1;
        assert_eq!(stored_index(TRIAL_COLUMNS, &trials::IDEMPOTENCY_KEY), last);
        assert!(same("", "") && !same("a", "ab") && !same("ab", "ac"));
    }

    #[test]
    fn a_header_is_read_past_its_byte_order_mark() {
        let header = ["\u{feff}participant", "part", "time_ms"];
        assert_eq!(position(header, "participant"), Some(0));
        assert_eq!(position(header, "time_ms"), Some(2));
        assert_eq!(position(header, "\u{feff}part"), None, "a mark is no part of a name");
        assert_eq!(position(header, "method"), None);
        assert_eq!(position([] as [&str; 0], "part"), None);
    }

    #[test]
    fn only_the_pilot_columns_wait_for_pilots() {
        assert!(trials::PILOT.only_with_pilots() && participants::PILOT.only_with_pilots());
        let others = TRIAL_COLUMNS
            .iter()
            .chain(PARTICIPANT_COLUMNS)
            .filter(|c| c.only_with_pilots());
        assert_eq!(others.count(), 2);
        assert!(is_numeric_column("time_ms") && !is_numeric_column("user_agent") && !is_numeric_column("nope"));
    }
}
