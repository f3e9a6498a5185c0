//! The study store: one interface over SQLite (the default) and Postgres, through
//! sqlx's Any driver with runtime-checked queries (no database is needed to build).
//! Studies and their packages here; participants and their assignment in
//! `participants.rs`; trials in `trials.rs`; experimenters, sessions and roles in
//! `accounts.rs`.
//!
//! Opening a store applies the embedded migrations of its backend
//! (`migrations/sqlite`, `migrations/postgres`). SQLite runs in WAL mode with
//! `synchronous = FULL` (a committed transaction survives a power loss, not only a
//! crash of the process), foreign keys on and a busy timeout, so that concurrent
//! writers wait instead of failing.
//!
//! SQLite takes one writer at a time, and its busy handler is not a queue: a waiter
//! polls (every 100 ms at most) while a writer that commits and begins again at once
//! (the trial writer under load) keeps winning, until the waiter's busy timeout fails
//! it with "database is locked". So on SQLite every write of this process goes
//! through [`Store::writes`], a pool of one connection, whose waiters are served in
//! order; reads use the other connections (WAL readers never wait for the writer).
//! The busy timeout is left only for other processes (the CLI beside a server). On
//! Postgres both are the same pool.

use std::path::Path;
use std::time::Duration;

mod accounts;
mod analysis_cache;
mod export;
mod methods;
mod models;
#[macro_use]
mod participants;
mod problems;
mod quality;
mod render_jobs;
mod resume;
mod rights;
mod stimuli;
mod studies;
#[macro_use]
mod trials;
mod group_commit;

pub use accounts::{Experimenter, Role, Session, normalise_email};
pub use analysis_cache::{CachedReport, RECHECK_IDS};
pub use group_commit::{BatchStats, MAX_BATCH_TRIALS};
pub use methods::{
    MAX_METHOD_DESCRIPTION, MAX_METHOD_NAME, MAX_STUDIO_STATES, MethodShare, SavedMethod, SharedMethod,
    check_method_name,
};
pub use models::{MAX_MODEL_NAME, NewModel, UploadedModel, check_model_name, upload_file, upload_hash};
pub use participants::{
    ALREADY_TAKING_PART, Identity, Join, Joined, LAST_SEEN_RESOLUTION_S, MAX_EXCLUSION_REASON, Participant,
    ParticipantRow, ParticipantState, PilotCell,
};
pub use problems::{MAX_LOGGED_CHARS, MAX_PROBLEM_DETAIL, NewProblem, PROBLEM_KINDS, Problem, cut};
pub use quality::{ParticipantQuality, StudyQuality};
pub use render_jobs::{ClaimedJob, DONE_CHANNEL, JobPriority, JobState, MAX_JOB_ATTEMPTS, QUEUED_CHANNEL};
pub use resume::{RESUME_CODE_LEN, display_resume_code, normalise_resume_code};
pub use rights::{
    ErasurePlan, ErasureReason, Selector, Tombstone, WITHDRAWAL_CODE_LEN, Withdrawal, display_withdrawal_code,
    normalise_withdrawal_code,
};
pub use studies::{
    DEFAULT_JOINS_PER_ADDRESS, DEFAULT_MIN_STIMULUS_PX, MAX_JOINS_PER_ADDRESS, MAX_MIN_SCREEN, Study, StudySettings,
    StudyStatus,
};
pub use trials::{NewTrial, StoredTrial, TrialScores, check_idempotency_key, check_time_ms};

use diaphane_cache::Lru;
use diaphane_generator::StudyPackage;
use sqlx::any::{AnyConnectOptions, AnyPoolOptions};
use sqlx::{AnyPool, Executor, Row};

/// What the store refuses or fails at, one variant per answer a caller gives (the HTTP
/// handlers: 404, 409, 410, 422, 500; the CLI: its message).
#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    #[error("{0}")]
    NotFound(String),
    #[error("{0}")]
    NotOpen(String),
    /// The participant has finished (or was excluded) and cannot start again.
    #[error("{0}")]
    Finished(String),
    /// The participant withdrew (keeping their answers): their token is dead.
    #[error("{0}")]
    Withdrawn(String),
    #[error("{0}")]
    Invalid(String),
    #[error("{0}")]
    Conflict(String),
    /// The study has all the participants its cap allows: nobody new joins.
    #[error("{0}")]
    Full(String),
    /// A study with this slug exists: nothing was imported.
    #[error("a study with the slug {0:?} exists already; change `slug` in the package (nothing was imported)")]
    AlreadyExists(String),
    /// A package that cannot become a study (or a stored one that no longer parses).
    #[error("{0}")]
    Package(#[from] diaphane_generator::GenerateError),
    /// A database URL that names no backend, or a SQLite file that cannot be made.
    #[error("{0}")]
    Config(String),
    /// The database could not be reached or migrated.
    #[error("opening the database {url}: {source}")]
    Open {
        url: String,
        #[source]
        source: sqlx::Error,
    },
    #[error("applying migrations: {0}")]
    Migrate(#[from] sqlx::migrate::MigrateError),
    /// A row that cannot be what the schema allows: a bug, not input.
    #[error("the database holds an unexpected value: {0}")]
    Corrupt(String),
    #[error("database: {0}")]
    Database(#[from] sqlx::Error),
}

pub type Result<T, E = StoreError> = std::result::Result<T, E>;

/// A write's result with a unique-constraint violation as the conflict `conflict` says
/// (someone's name taken, an address registered): the client's doing, not a fault.
pub(crate) fn conflict_if_taken<T>(
    r: std::result::Result<T, sqlx::Error>,
    conflict: impl FnOnce() -> String,
) -> Result<T> {
    match r {
        Err(sqlx::Error::Database(d)) if d.is_unique_violation() => Err(StoreError::Conflict(conflict())),
        r => r.map_err(StoreError::Database),
    }
}

/// Where `diaphane` keeps its data unless `--database` or `DATABASE_URL` says
/// otherwise.
pub const DEFAULT_DATABASE_URL: &str = "sqlite://data/diaphane.db";

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Backend {
    Sqlite,
    Postgres,
}

#[derive(Clone)]
pub struct Store {
    /// Reads (and, on Postgres, writes).
    pool: AnyPool,
    /// Every write: on SQLite a pool of one connection, so that this process's writers
    /// queue in order instead of racing for SQLite's lock (module doc); on Postgres
    /// `pool` itself.
    writes: AnyPool,
    backend: Backend,
    /// Parsed study packages by study id, at most [`studies::PACKAGES_KEPT`] (see
    /// `studies.rs`).
    packages: std::sync::Arc<std::sync::Mutex<Lru<i64, std::sync::Arc<StudyPackage>>>>,
    /// What never changes about a participant, by token, at most
    /// [`participants::IDENTITIES_KEPT`] (see `participants.rs`).
    identities: std::sync::Arc<std::sync::Mutex<Lru<String, Identity>>>,
    /// The one task that writes participants' trials, in group commits
    /// (`group_commit.rs`).
    trial_writer: group_commit::TrialWriter,
    /// The URL it was opened with (with its password: never shown), for the render jobs'
    /// LISTEN connection (`render_jobs.rs`).
    url: std::sync::Arc<str>,
    /// Each study's analysis dataset, kept up to date by visits (`analysis_cache.rs`).
    analysis: std::sync::Arc<analysis_cache::AnalysisCache>,
}

/// How [`Store::open_with`] opens a store.
#[derive(Clone, Debug)]
pub struct OpenOptions {
    /// How long a SQLite write waits for another process's write lock before it fails
    /// with "database is locked" (this process's writers queue instead: module doc).
    pub sqlite_busy_timeout: Duration,
    /// How long a query waits for a free connection before it fails.
    pub acquire_timeout: Duration,
}

impl Default for OpenOptions {
    fn default() -> OpenOptions {
        OpenOptions {
            sqlite_busy_timeout: Duration::from_secs(10),
            acquire_timeout: Duration::from_secs(30),
        }
    }
}

/// What the store holds under a package's slug ([`Store::holds`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Holds {
    Absent,
    /// This very package.
    Same,
    /// Another package.
    Different,
}

/// A study as listed.
#[derive(Clone, Debug, PartialEq)]
pub struct StudySummary {
    pub slug: String,
    pub title: String,
    pub status: StudyStatus,
    pub scenes: i64,
    pub created_at: String,
}

impl Store {
    /// Opens (creating a SQLite file and its folder if needed) and migrates.
    pub async fn open(url: &str) -> Result<Store> {
        Store::open_with(url, &OpenOptions::default()).await
    }

    /// [`Store::open`] with `options`.
    pub async fn open_with(url: &str, options: &OpenOptions) -> Result<Store> {
        sqlx::any::install_default_drivers();
        let backend = if url.starts_with("sqlite:") {
            Backend::Sqlite
        } else if url.starts_with("postgres:") || url.starts_with("postgresql:") {
            Backend::Postgres
        } else {
            return Err(StoreError::Config(format!(
                "unsupported database URL {url:?}: use sqlite://FILE or postgres://…"
            )));
        };
        let url = match backend {
            Backend::Sqlite => sqlite_url(url)?,
            Backend::Postgres => url.to_string(),
        };
        let connect: AnyConnectOptions = url.parse().map_err(|e| StoreError::Open {
            url: redact(&url),
            source: e,
        })?;
        let busy_ms = options.sqlite_busy_timeout.as_millis().min(i32::MAX as u128);
        let pool_options = |connections: u32| {
            let mut pool_options = AnyPoolOptions::new()
                .max_connections(connections)
                .acquire_timeout(options.acquire_timeout);
            if backend == Backend::Sqlite {
                pool_options = pool_options.after_connect(move |conn, _| {
                    Box::pin(async move {
                        conn.execute("PRAGMA journal_mode = WAL").await?;
                        conn.execute("PRAGMA synchronous = FULL").await?;
                        conn.execute("PRAGMA foreign_keys = ON").await?;
                        // An erasure overwrites what it deletes instead of leaving it in free
                        // pages (docs/study-server.md, "Participants' rights").
                        conn.execute("PRAGMA secure_delete = ON").await?;
                        sqlx::query(sqlx::AssertSqlSafe(format!("PRAGMA busy_timeout = {busy_ms}")))
                            .execute(&mut *conn)
                            .await?;
                        Ok(())
                    })
                });
            }
            pool_options
        };
        let open_error = |e| StoreError::Open {
            url: redact(&url),
            source: e,
        };
        let (pool, writes) = match backend {
            Backend::Sqlite => {
                // The writer first: it creates the file and sets WAL mode, which readers
                // then find.
                let writes = pool_options(1)
                    .connect_with(connect.clone())
                    .await
                    .map_err(open_error)?;
                (pool_options(8).connect_with(connect).await.map_err(open_error)?, writes)
            }
            Backend::Postgres => {
                let pool = pool_options(16).connect_with(connect).await.map_err(open_error)?;
                (pool.clone(), pool)
            }
        };
        let migrator = match backend {
            Backend::Sqlite => sqlx::migrate!("../migrations/sqlite"),
            Backend::Postgres => sqlx::migrate!("../migrations/postgres"),
        };
        migrator.run(&writes).await?;
        Ok(Store {
            trial_writer: group_commit::TrialWriter::start(writes.clone(), backend),
            pool,
            writes,
            backend,
            packages: std::sync::Arc::new(std::sync::Mutex::new(Lru::new(studies::PACKAGES_KEPT))),
            identities: std::sync::Arc::new(std::sync::Mutex::new(Lru::new(participants::IDENTITIES_KEPT))),
            url: url.as_str().into(),
            analysis: Default::default(),
        })
    }

    pub fn backend(&self) -> Backend {
        self.backend
    }

    pub async fn close(&self) {
        self.pool.close().await;
        self.writes.close().await;
    }

    /// Creates a study from a checked package, in one transaction: a slug that exists
    /// already is refused and nothing is written. Image paths are left out of the
    /// stored package (stimuli are rendered on demand; pre-rendered images are a
    /// cache, not part of the study). Returns the study's id.
    pub async fn import(&self, package: &StudyPackage) -> Result<i64> {
        self.import_owned(package, None).await
    }

    /// [`Store::import`], with `owner` (an experimenter) made the study's owner in the
    /// same transaction: a study created from the dashboard is never without one.
    pub async fn import_owned(&self, package: &StudyPackage, owner: Option<i64>) -> Result<i64> {
        package.check()?;
        let mut package = package.clone();
        for s in &mut package.scenes {
            s.methods.clear();
            s.normal_map = None;
        }
        let text = String::from_utf8_lossy(&package.to_json_bytes()).into_owned();
        let hash = blake3::hash(text.as_bytes()).to_hex().to_string();
        // The write lock first, so that a concurrent import waits.
        let mut tx = begin_write(&self.writes, self.backend).await?;
        let exists: Option<i64> = sqlx::query_scalar("SELECT id FROM studies WHERE slug = $1")
            .bind(&package.slug)
            .fetch_optional(&mut *tx)
            .await?;
        if exists.is_some() {
            return Err(StoreError::AlreadyExists(package.slug.clone()));
        }
        let rows = diaphane_study::plan::latin_rows(&package)
            .map_err(|e| StoreError::Invalid(e.to_string()))?
            .len();
        let id: i64 = sqlx::query_scalar(
            "INSERT INTO studies (slug, title, package, package_blake3, design_rows, design_methods, consent_text, \
             completion_code, created_at) VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9) RETURNING id",
        )
        .bind(&package.slug)
        .bind(&package.title)
        .bind(&text)
        .bind(&hash)
        .bind(rows as i64)
        .bind(package.methods.len() as i64)
        .bind(default_consent(package.generator.recipe.language))
        .bind(random_code(8))
        .bind(now_rfc3339())
        .fetch_one(&mut *tx)
        .await
        .map_err(|e| match &e {
            // Postgres: a concurrent import of the same slug won the race.
            sqlx::Error::Database(d) if d.is_unique_violation() => StoreError::AlreadyExists(package.slug.clone()),
            _ => StoreError::Database(e),
        })?;
        for (position, s) in package.scenes.iter().enumerate() {
            sqlx::query(
                "INSERT INTO scenes (study_id, scene_id, position, task, practice, model, spec, truth) \
                 VALUES ($1, $2, $3, $4, $5, $6, $7, $8)",
            )
            .bind(id)
            .bind(&s.id)
            .bind(position as i64)
            .bind(match s.task {
                diaphane_generator::Task::Shape => "shape",
                diaphane_generator::Task::Depth => "depth",
                diaphane_generator::Task::Text => "text",
            })
            .bind(i64::from(s.practice))
            .bind(&s.model_name)
            .bind(json(&s.spec)?)
            .bind(json(&s.truth)?)
            .execute(&mut *tx)
            .await?;
        }
        if let Some(owner) = owner {
            sqlx::query("INSERT INTO study_members (study_id, experimenter_id, role) VALUES ($1, $2, 'owner')")
                .bind(id)
                .bind(owner)
                .execute(&mut *tx)
                .await?;
        }
        tx.commit().await?;
        Ok(id)
    }

    /// Whether a study with the package's slug exists, and holds this very package
    /// (image paths aside, which are not stored): what `study import --skip-existing`
    /// (and so `make run`, on every start) decides by.
    pub async fn holds(&self, package: &StudyPackage) -> Result<Holds> {
        let existing = match self.export(&package.slug).await {
            Ok(p) => p,
            Err(StoreError::NotFound(_)) => return Ok(Holds::Absent),
            Err(e) => return Err(e),
        };
        let mut incoming = package.clone();
        for s in &mut incoming.scenes {
            s.methods.clear();
            s.normal_map = None;
        }
        Ok(if existing.to_json_bytes() == incoming.to_json_bytes() {
            Holds::Same
        } else {
            Holds::Different
        })
    }

    /// The study's package as stored (canonical `study.json` bytes).
    pub async fn export(&self, slug: &str) -> Result<StudyPackage> {
        let text: Option<String> = sqlx::query_scalar("SELECT package FROM studies WHERE slug = $1")
            .bind(slug)
            .fetch_optional(&self.pool)
            .await?;
        let Some(text) = text else {
            return Err(no_study(slug));
        };
        Ok(StudyPackage::from_json(&text)?)
    }

    /// Opens or closes a study for participants.
    pub async fn set_status(&self, slug: &str, status: StudyStatus) -> Result<()> {
        // closed_at is when retention counts from: closing sets it, and opening again
        // clears it (a reopened study is not due for retention).
        // Closing a closed study keeps its closed_at; opening one clears what retention
        // did, so that those who join after are erased in their turn.
        let done = sqlx::query(
            "UPDATE studies SET status = $1, \
             closed_at = CASE WHEN $1 = 'closed' THEN COALESCE(closed_at, $2) ELSE NULL END, \
             identifiers_erased_at = CASE WHEN $1 = 'closed' THEN identifiers_erased_at ELSE NULL END \
             WHERE slug = $3",
        )
        .bind(status.as_str())
        .bind(now_rfc3339())
        .bind(slug)
        .execute(&self.writes)
        .await?;
        if done.rows_affected() == 0 {
            return Err(no_study(slug));
        }
        Ok(())
    }

    pub async fn list(&self) -> Result<Vec<StudySummary>, StoreError> {
        let rows = sqlx::query(
            "SELECT s.slug, s.title, s.status, s.created_at, \
                    (SELECT COUNT(*) FROM scenes c WHERE c.study_id = s.id) AS scenes \
             FROM studies s ORDER BY s.id",
        )
        .fetch_all(&self.pool)
        .await?;
        rows.iter().map(study_summary).collect()
    }
}

/// The error of a slug that names no study.
pub(crate) fn no_study(slug: &str) -> StoreError {
    StoreError::NotFound(format!("no study with the slug {slug:?} (see `diaphane study list`)"))
}

/// A value as the JSON text a column stores.
fn json(v: &impl serde::Serialize) -> Result<String> {
    serde_json::to_string(v).map_err(|e| StoreError::Corrupt(format!("a value does not serialise: {e}")))
}

pub(crate) fn study_summary(r: &sqlx::any::AnyRow) -> Result<StudySummary, StoreError> {
    Ok(StudySummary {
        slug: r.try_get("slug")?,
        title: r.try_get("title")?,
        status: StudyStatus::from_column(&r.try_get::<String, _>("status")?)?,
        created_at: r.try_get("created_at")?,
        scenes: r.try_get("scenes")?,
    })
}

/// Shown on the consent page until an experimenter writes their own, in the study's
/// language (`default-consent` in `locales/*/server.ftl`).
pub fn default_consent(language: diaphane_i18n::Language) -> String {
    diaphane_i18n::message(language, "default-consent", &[])
}

/// A transaction that will write: on SQLite it takes the write lock at BEGIN
/// (`BEGIN IMMEDIATE`), so that it waits for another writer (busy timeout) instead of
/// failing later when its read snapshot has gone stale; Postgres needs nothing special.
pub(crate) async fn begin_write(
    pool: &AnyPool,
    backend: Backend,
) -> Result<sqlx::Transaction<'static, sqlx::Any>, sqlx::Error> {
    match backend {
        Backend::Sqlite => pool.begin_with("BEGIN IMMEDIATE").await,
        Backend::Postgres => pool.begin().await,
    }
}

/// The 31 letters and digits of codes people type: no 0/O, 1/I/L look-alikes.
pub(crate) const CODE_ALPHABET: &[u8] = b"23456789ABCDEFGHJKMNPQRSTUVWXYZ";

/// `n` random characters of [`CODE_ALPHABET`].
pub fn random_code(n: usize) -> String {
    const ALPHABET: &[u8] = CODE_ALPHABET;
    let mut bytes = vec![0u8; n * 2];
    getrandom::fill(&mut bytes).expect("the operating system provides random bytes");
    bytes
        .chunks(2)
        .map(|c| ALPHABET[(u16::from_le_bytes([c[0], c[1]]) as usize) % ALPHABET.len()] as char)
        .collect()
}

/// Whether `s` has the shape of a [`random_token`] (32 hex digits): what anything
/// reads from a request before it is looked up, so that a malformed one is answered
/// as unknown without a query.
pub fn is_token(s: &str) -> bool {
    s.len() == 32 && s.bytes().all(|b| b.is_ascii_hexdigit())
}

/// 128 random bits as 32 hex digits: participant tokens, never guessable.
pub fn random_token() -> String {
    let mut bytes = [0u8; 16];
    getrandom::fill(&mut bytes).expect("the operating system provides random bytes");
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

/// Seconds since the Unix epoch.
pub fn unix_now() -> i64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs() as i64)
        .unwrap_or(0)
}

/// `sqlite://path` with the file created if missing (`mode=rwc`) and its folder made.
fn sqlite_url(url: &str) -> Result<String> {
    let rest = url.trim_start_matches("sqlite://").trim_start_matches("sqlite:");
    let (path, query) = rest.split_once('?').unwrap_or((rest, ""));
    if path.is_empty() || path == ":memory:" {
        return Err(StoreError::Config(format!(
            "use a file for the SQLite database (sqlite://data/diaphane.db), not {url:?}"
        )));
    }
    if let Some(dir) = Path::new(path).parent()
        && !dir.as_os_str().is_empty()
    {
        std::fs::create_dir_all(dir).map_err(|e| StoreError::Config(format!("creating {}: {e}", dir.display())))?;
    }
    let mut q: Vec<&str> = query
        .split('&')
        .filter(|p| !p.is_empty() && !p.starts_with("mode="))
        .collect();
    q.push("mode=rwc");
    Ok(format!("sqlite://{path}?{}", q.join("&")))
}

/// The URL without its password, for error messages.
pub fn redact(url: &str) -> String {
    match (url.find("://"), url.rfind('@')) {
        (Some(s), Some(at)) if at > s => {
            let creds = &url[s + 3..at];
            match creds.split_once(':') {
                Some((user, _)) => format!("{}{user}:***{}", &url[..s + 3], &url[at..]),
                None => url.to_string(),
            }
        }
        _ => url.to_string(),
    }
}

/// Now, in UTC, as RFC 3339 with seconds (no date crate: civil-from-days, Hinnant).
pub fn now_rfc3339() -> String {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs() as i64)
        .unwrap_or(0);
    rfc3339(secs)
}

/// Unix seconds of an RFC 3339 UTC time as [`rfc3339`] writes it
/// (`YYYY-MM-DDTHH:MM:SSZ`), or `None` for anything else (days from civil, Hinnant).
pub fn parse_rfc3339(s: &str) -> Option<i64> {
    let b = s.as_bytes();
    if b.len() != 20 || b[4] != b'-' || b[7] != b'-' || b[10] != b'T' || b[13] != b':' || b[16] != b':' || b[19] != b'Z'
    {
        return None;
    }
    let num = |r: std::ops::Range<usize>| -> Option<i64> {
        let t = s.get(r)?;
        t.bytes().all(|c| c.is_ascii_digit()).then(|| t.parse().ok())?
    };
    let (y, m, d) = (num(0..4)?, num(5..7)?, num(8..10)?);
    let (hh, mm, ss) = (num(11..13)?, num(14..16)?, num(17..19)?);
    if !(1..=12).contains(&m) || !(1..=31).contains(&d) || hh > 23 || mm > 59 || ss > 60 {
        return None;
    }
    let y = if m <= 2 { y - 1 } else { y };
    let era = y.div_euclid(400);
    let yoe = y.rem_euclid(400);
    let mp = if m > 2 { m - 3 } else { m + 9 };
    let doy = (153 * mp + 2) / 5 + d - 1;
    let doe = yoe * 365 + yoe / 4 - yoe / 100 + doy;
    let days = era * 146_097 + doe - 719_468;
    Some(days * 86_400 + hh * 3600 + mm * 60 + ss)
}

pub fn rfc3339(secs: i64) -> String {
    let days = secs.div_euclid(86_400);
    let tod = secs.rem_euclid(86_400);
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + if m <= 2 { 1 } else { 0 };
    format!(
        "{y:04}-{m:02}-{d:02}T{:02}:{:02}:{:02}Z",
        tod / 3600,
        tod / 60 % 60,
        tod % 60
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_token_is_32_hex_digits_and_nothing_else() {
        assert!(is_token(&random_token()));
        assert!(is_token("0123456789abcdefABCDEF0123456789"));
        for not in [
            "",
            "0123456789abcdef0123456789abcde",
            "0123456789abcdef0123456789abcdef0",
            "0123456789abcdef0123456789abcdeg",
            "0123456789abcdef0123456789abcdé",
        ] {
            assert!(!is_token(not), "{not:?}");
        }
    }

    #[test]
    fn rfc3339_of_known_instants() {
        assert_eq!(rfc3339(0), "1970-01-01T00:00:00Z");
        assert_eq!(rfc3339(951_782_400), "2000-02-29T00:00:00Z");
        assert_eq!(rfc3339(1_781_568_000 + 3661), "2026-06-16T01:01:01Z");
        assert_eq!(rfc3339(-1), "1969-12-31T23:59:59Z");
    }

    #[test]
    fn rfc3339_parses_back() {
        assert_eq!(parse_rfc3339("2000-02-29T00:00:00Z"), Some(951_782_400));
        assert_eq!(parse_rfc3339("1969-12-31T23:59:59Z"), Some(-1));
        for bad in [
            "",
            "2000-02-29",
            "2000-13-01T00:00:00Z",
            "2000-02-29T24:00:00Z",
            "2000-02-29T00:00:00+01:00",
            "20x0-02-29T00:00:00Z",
            "2000-02-29 00:00:00Z",
        ] {
            assert_eq!(parse_rfc3339(bad), None, "{bad:?}");
        }
    }

    proptest::proptest! {
        #[test]
        fn rfc3339_round_trips(secs in -62_135_596_800i64..253_402_300_799) {
            proptest::prop_assert_eq!(parse_rfc3339(&rfc3339(secs)), Some(secs));
        }
    }

    #[test]
    fn sqlite_urls_create_their_file_and_folder() {
        let tmp = tempfile::tempdir().unwrap();
        let path = tmp.path().join("a/b/x.db");
        let url = sqlite_url(&format!("sqlite://{}?cache=shared&mode=ro", path.display())).unwrap();
        assert!(url.ends_with("?cache=shared&mode=rwc"), "{url}");
        assert!(tmp.path().join("a/b").is_dir());
        assert!(sqlite_url("sqlite::memory:").is_err());
    }

    #[test]
    fn passwords_never_reach_messages() {
        assert_eq!(redact("postgres://me:secret@db:5432/x"), "postgres://me:***@db:5432/x");
        assert_eq!(redact("sqlite://data/x.db"), "sqlite://data/x.db");
    }
}
