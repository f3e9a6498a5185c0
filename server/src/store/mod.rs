//! The study store: one interface over SQLite (the default) and Postgres, through
//! sqlx's Any driver with runtime-checked queries (no database is needed to build).
//!
//! Opening a store applies the embedded migrations of its backend
//! (`migrations/sqlite`, `migrations/postgres`). SQLite runs in WAL mode with
//! `synchronous = FULL` (a committed transaction survives a power loss, not only a
//! crash of the process), foreign keys on and a busy timeout, so that concurrent
//! writers wait instead of failing.

use std::path::Path;
use std::time::Duration;

use anyhow::{Context, Result, bail};
use diaphane_generator::StudyPackage;
use sqlx::any::{AnyConnectOptions, AnyPoolOptions};
use sqlx::{AnyPool, Executor, Row};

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
    pool: AnyPool,
    backend: Backend,
}

/// A study as listed.
#[derive(Clone, Debug, PartialEq)]
pub struct StudySummary {
    pub slug: String,
    pub title: String,
    pub status: String,
    pub scenes: i64,
    pub created_at: String,
}

impl Store {
    /// Opens (creating a SQLite file and its folder if needed) and migrates.
    pub async fn open(url: &str) -> Result<Store> {
        sqlx::any::install_default_drivers();
        let backend = if url.starts_with("sqlite:") {
            Backend::Sqlite
        } else if url.starts_with("postgres:") || url.starts_with("postgresql:") {
            Backend::Postgres
        } else {
            bail!("unsupported database URL {url:?}: use sqlite://FILE or postgres://…");
        };
        let url = match backend {
            Backend::Sqlite => sqlite_url(url)?,
            Backend::Postgres => url.to_string(),
        };
        let options: AnyConnectOptions = url.parse().with_context(|| format!("database URL {url:?}"))?;
        let mut pool_options = AnyPoolOptions::new()
            .max_connections(if backend == Backend::Sqlite { 8 } else { 16 })
            .acquire_timeout(Duration::from_secs(30));
        if backend == Backend::Sqlite {
            pool_options = pool_options.after_connect(|conn, _| {
                Box::pin(async move {
                    conn.execute("PRAGMA journal_mode = WAL").await?;
                    conn.execute("PRAGMA synchronous = FULL").await?;
                    conn.execute("PRAGMA foreign_keys = ON").await?;
                    conn.execute("PRAGMA busy_timeout = 10000").await?;
                    Ok(())
                })
            });
        }
        let pool = pool_options
            .connect_with(options)
            .await
            .with_context(|| format!("opening the database {}", redact(&url)))?;
        let migrator = match backend {
            Backend::Sqlite => sqlx::migrate!("../migrations/sqlite"),
            Backend::Postgres => sqlx::migrate!("../migrations/postgres"),
        };
        migrator.run(&pool).await.context("applying migrations")?;
        Ok(Store { pool, backend })
    }

    pub fn backend(&self) -> Backend {
        self.backend
    }

    pub async fn close(&self) {
        self.pool.close().await;
    }

    /// Creates a study from a checked package, in one transaction: a slug that exists
    /// already is refused and nothing is written. Image paths are left out of the
    /// stored package (stimuli are rendered on demand; pre-rendered images are a
    /// cache, not part of the study). Returns the study's id.
    pub async fn import(&self, package: &StudyPackage) -> Result<i64> {
        package.check()?;
        let mut package = package.clone();
        for s in &mut package.scenes {
            s.methods.clear();
            s.normal_map = None;
        }
        let text = String::from_utf8(package.to_json_bytes()).expect("JSON is UTF-8");
        let hash = blake3::hash(text.as_bytes()).to_hex().to_string();
        let mut tx = self.pool.begin().await?;
        let exists: Option<i64> = sqlx::query_scalar("SELECT id FROM studies WHERE slug = $1")
            .bind(&package.slug)
            .fetch_optional(&mut *tx)
            .await?;
        if exists.is_some() {
            bail!(
                "a study with the slug {:?} exists already; change `slug` in the package (nothing was imported)",
                package.slug
            );
        }
        let id: i64 = sqlx::query_scalar(
            "INSERT INTO studies (slug, title, package, package_blake3, created_at) VALUES ($1, $2, $3, $4, $5) RETURNING id",
        )
        .bind(&package.slug)
        .bind(&package.title)
        .bind(&text)
        .bind(&hash)
        .bind(now_rfc3339())
        .fetch_one(&mut *tx)
        .await
        .context("inserting the study")?;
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
            })
            .bind(s.practice as i32)
            .bind(&s.model_name)
            .bind(serde_json::to_string(&s.spec)?)
            .bind(serde_json::to_string(&s.truth)?)
            .execute(&mut *tx)
            .await
            .with_context(|| format!("inserting scene {}", s.id))?;
        }
        tx.commit().await?;
        Ok(id)
    }

    /// The study's package as stored (canonical `study.json` bytes).
    pub async fn export(&self, slug: &str) -> Result<StudyPackage> {
        let text: Option<String> = sqlx::query_scalar("SELECT package FROM studies WHERE slug = $1")
            .bind(slug)
            .fetch_optional(&self.pool)
            .await?;
        let Some(text) = text else {
            bail!("no study with the slug {slug:?} (see `diaphane study list`)");
        };
        Ok(StudyPackage::from_json(&text)?)
    }

    pub async fn list(&self) -> Result<Vec<StudySummary>> {
        let rows = sqlx::query(
            "SELECT s.slug, s.title, s.status, s.created_at, \
                    (SELECT COUNT(*) FROM scenes c WHERE c.study_id = s.id) AS scenes \
             FROM studies s ORDER BY s.slug",
        )
        .fetch_all(&self.pool)
        .await?;
        rows.iter()
            .map(|r| {
                Ok(StudySummary {
                    slug: r.try_get("slug")?,
                    title: r.try_get("title")?,
                    status: r.try_get("status")?,
                    created_at: r.try_get("created_at")?,
                    scenes: r.try_get("scenes")?,
                })
            })
            .collect()
    }
}

/// `sqlite://path` with the file created if missing (`mode=rwc`) and its folder made.
fn sqlite_url(url: &str) -> Result<String> {
    let rest = url.trim_start_matches("sqlite://").trim_start_matches("sqlite:");
    let (path, query) = rest.split_once('?').unwrap_or((rest, ""));
    if path.is_empty() || path == ":memory:" {
        bail!("use a file for the SQLite database (sqlite://data/diaphane.db), not {url:?}");
    }
    if let Some(dir) = Path::new(path).parent()
        && !dir.as_os_str().is_empty()
    {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    let mut q: Vec<&str> = query
        .split('&')
        .filter(|p| !p.is_empty() && !p.starts_with("mode="))
        .collect();
    q.push("mode=rwc");
    Ok(format!("sqlite://{path}?{}", q.join("&")))
}

/// The URL without its password, for error messages.
fn redact(url: &str) -> String {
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
    fn rfc3339_of_known_instants() {
        assert_eq!(rfc3339(0), "1970-01-01T00:00:00Z");
        assert_eq!(rfc3339(951_782_400), "2000-02-29T00:00:00Z");
        assert_eq!(rfc3339(1_781_568_000 + 3661), "2026-06-16T01:01:01Z");
        assert_eq!(rfc3339(-1), "1969-12-31T23:59:59Z");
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
