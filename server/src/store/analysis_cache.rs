//! The results page's statistics at a cost that follows new data, not the study's size.
//!
//! Each study's analysis dataset ([`Dataset`]) is kept in memory, per process, and
//! brought up to date on each visit from what changed in the database:
//!
//! - the included participants (not excluded, not pilots) are read — one small query —
//!   and compared with those the dataset holds: one who left (excluded by hand or by a
//!   rule, erased, withdrawn with deletion) is taken out of it; one who came back
//!   (restored) has their trials read and added;
//! - the trials stored since the last visit are read by id (`t.id > mark`). Trials are
//!   never changed once stored, so nothing else can change.
//!
//! Trials are read in id order within each participant, as a full read does, and the
//! dataset's sums run per participant and then in participant rank order, so the report
//! is the same, bit for bit, as a full recomputation's (`server/tests/it/analysis_cache.rs`
//! checks this after random interleavings of trials, exclusions, restores and
//! erasures).
//!
//! On Postgres, several processes write trials, and a transaction can commit after a
//! later one whose ids are higher; so the id mark trails the highest id seen by
//! [`RECHECK_IDS`] and those ids are read again each visit (and skipped when already
//! held). SQLite serialises its writers, so ids commit in order there.
//!
//! The mixed models need every trial's row: they are fitted in the background
//! (`spawn_blocking`) on a copy of their inputs, once per change rather than per visit;
//! the page shows the last fit with when it was made, and says when a newer one is on
//! its way.

use std::collections::{HashMap, HashSet};
use std::sync::Arc;

use diaphane_study::analysis::{Dataset, MixedRow, Observation, Options, Report, Scale, VARIABLES, Var};
use futures_util::TryStreamExt;
use sqlx::Row;

use super::{Backend, Store, StoreError, Study};
use crate::export::{ExportError, method_name};

/// How far below the highest trial id seen the next visit reads again on Postgres: a
/// trial transaction still uncommitted while this many later trial ids were committed
/// would be missed until the dataset is rebuilt (a group commit writes at most
/// `MAX_BATCH_TRIALS` in one transaction; this covers 32 of them in flight at once).
pub const RECHECK_IDS: i64 = 32 * super::MAX_BATCH_TRIALS as i64;

/// Datasets kept at once (the least recently used goes first).
const DATASETS: usize = 8;

/// What a visit gets: the report (its `mixed` is the last fit's, possibly older), and
/// about that fit.
#[derive(Clone, Debug)]
pub struct CachedReport {
    pub report: Arc<Report>,
    /// When the mixed models shown were fitted (RFC 3339), if any were.
    pub mixed_fitted_at: Option<String>,
    /// The mixed models shown are of older data, or none are shown yet: a fit of the
    /// current data is running.
    pub mixed_pending: bool,
    /// Trials read from the database on this visit (0 when nothing changed).
    pub trials_read: u64,
}

pub(crate) struct AnalysisCache {
    entries: std::sync::Mutex<diaphane_cache::Lru<Key, Arc<tokio::sync::Mutex<Entry>>>>,
    /// Versions for every dataset of this store, never reused: a dataset rebuilt after an
    /// error never takes an old fit for its own.
    versions: std::sync::atomic::AtomicU64,
}

type Key = (i64, bool);

/// The options a report depends on, as a comparable key.
fn options_key(o: &Options) -> (u64, String, bool, &'static str) {
    (
        o.confidence.to_bits(),
        format!("{:?}", o.rate_interval),
        o.by_model,
        o.unit.name(),
    )
}

struct MixedFit {
    version: u64,
    confidence: u64,
    rows: Arc<Vec<MixedRow>>,
    at: String,
}

#[derive(Default)]
struct Entry {
    data: Option<Dataset>,
    /// The participants whose trials the dataset holds (by id).
    included: HashSet<i64>,
    /// Every trial with an id up to this is in the dataset, or never will be.
    mark: i64,
    /// Trials above `mark` already in the dataset: id → participant.
    above_mark: HashMap<i64, i64>,
    highest: i64,
    /// Bumped whenever the dataset changes.
    version: u64,
    /// The last reports made, by version and options.
    reports: Vec<(u64, (u64, String, bool, &'static str), Arc<Report>)>,
    /// The last fit per confidence level (at most three).
    mixed: Vec<MixedFit>,
    /// A fit runs in the background now.
    fitting: bool,
}

/// One trial as the analysis reads it.
struct ReadTrial {
    id: i64,
    participant: i64,
    observation: Observation,
}

const SELECT: &str = "SELECT t.id, p.id AS participant, p.method_index, t.model, t.part, t.time_ms, \
     t.angle_error_deg, t.tilt_error_deg, t.slant_error_deg, t.abs_tilt_error_deg, t.abs_slant_error_deg, \
     t.depth_error, t.text_error, t.timing_invalid FROM trials t JOIN participants p ON p.id = t.participant_id \
     WHERE p.study_id = $1 AND t.practice = 0 AND t.attention_check = 0 AND p.state <> 'excluded' AND p.pilot = 0";

fn read_row(study: &Study, r: &sqlx::any::AnyRow) -> Result<ReadTrial, sqlx::Error> {
    let participant: i64 = r.try_get("participant")?;
    let mut o = Observation {
        participant: participant.to_string(),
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
    if r.try_get::<Option<i64>, _>("timing_invalid")? == Some(1) {
        // The answer stands; the time, spoilt (hidden, outage, resize), does not.
        o.values[VARIABLES
            .iter()
            .position(|v| v.var == Var::Time)
            .expect("time is a variable")] = None;
    }
    Ok(ReadTrial {
        id: r.try_get("id")?,
        participant,
        observation: o,
    })
}

impl Store {
    /// The study's analysis trials (practice, attention checks, the excluded and pilots
    /// left out) with `extra` added to the WHERE clause, in id order, each handed to
    /// `each` as it is read, on `conn` (the visit's snapshot).
    async fn stream_analysis_trials(
        conn: &mut sqlx::AnyConnection,
        study: &Study,
        extra: &str,
        bind: Option<i64>,
        mut each: impl FnMut(ReadTrial) -> Result<(), ExportError>,
    ) -> Result<(), ExportError> {
        let sql = format!("{SELECT}{extra} ORDER BY t.id");
        let mut q = sqlx::query(sqlx::AssertSqlSafe(sql)).bind(study.id);
        if let Some(b) = bind {
            q = q.bind(b);
        }
        let mut rows = q.fetch(conn);
        while let Some(r) = rows.try_next().await? {
            each(read_row(study, &r)?)?;
        }
        Ok(())
    }

    async fn read_analysis_trials(
        conn: &mut sqlx::AnyConnection,
        study: &Study,
        extra: &str,
        bind: Option<i64>,
    ) -> Result<Vec<ReadTrial>, ExportError> {
        let mut out = Vec::new();
        Self::stream_analysis_trials(conn, study, extra, bind, |t| {
            out.push(t);
            Ok(())
        })
        .await?;
        Ok(out)
    }

    /// Every analysis trial of the study into a dataset (a full read, as `diaphane
    /// analyze` reads `trials.csv`); with the highest trial id, and the ids (with their
    /// participants) within `recheck` of it.
    async fn full_read(
        conn: &mut sqlx::AnyConnection,
        study: &Study,
        by_model: bool,
        recheck: i64,
    ) -> Result<(Dataset, i64, Vec<(i64, i64)>), ExportError> {
        let mut data = Dataset::new(by_model);
        let mut tail: std::collections::VecDeque<(i64, i64)> = std::collections::VecDeque::new();
        let mut highest = 0;
        Self::stream_analysis_trials(conn, study, "", None, |t| {
            highest = highest.max(t.id);
            tail.push_back((t.id, t.participant));
            while tail.front().is_some_and(|(id, _)| *id <= highest - recheck) {
                tail.pop_front();
            }
            data.add(&t.observation)
                .map_err(|e| StoreError::Corrupt(format!("a stored trial: {e}")).into())
        })
        .await?;
        Ok((data, highest, tail.into_iter().collect()))
    }

    /// Every analysis trial of the study, read into a dataset: what the results page
    /// computed on every visit before its cache, and what the cache is tested against.
    pub async fn analysis_dataset(&self, study: &Study, by_model: bool) -> Result<Dataset, ExportError> {
        let mut conn = self.pool.acquire().await?;
        Ok(Self::full_read(&mut conn, study, by_model, 0).await?.0)
    }

    /// The results page's report of `study`, brought up to date with what changed since
    /// the last visit (see the module's notes); the mixed models are the last fit's, and
    /// a fit of the current data is started when none runs.
    pub async fn cached_report(&self, study: &Study, options: &Options) -> Result<CachedReport, ExportError> {
        self.report_from_cache(study, options, false).await
    }

    /// [`Store::cached_report`] with the mixed models of the current data, fitted now if
    /// they are not yet (what `results.json` answers, as `diaphane analyze` prints it).
    pub async fn cached_report_complete(&self, study: &Study, options: &Options) -> Result<CachedReport, ExportError> {
        self.report_from_cache(study, options, true).await
    }

    async fn report_from_cache(
        &self,
        study: &Study,
        options: &Options,
        complete: bool,
    ) -> Result<CachedReport, ExportError> {
        let entry = self.analysis.entry((study.id, options.by_model));
        let mut e = entry.lock().await;
        let trials_read = match self.bring_up_to_date(study, options.by_model, &mut e).await {
            Ok(n) => n,
            Err(err) => {
                // A half-applied change must not stand: the next visit rebuilds (with a
                // version above every earlier one: a fit of the old data is never taken
                // for one of the new).
                *e = Entry::default();
                return Err(err);
            }
        };
        let Some(data) = e.data.take() else {
            return Err(StoreError::Corrupt("the results cache lost its dataset".into()).into());
        };
        let key = options_key(options);
        let version = e.version;
        let cached = e
            .reports
            .iter()
            .find(|(v, k, _)| *v == version && *k == key)
            .map(|r| r.2.clone());
        let (data, report) = match cached {
            Some(r) => (data, r),
            None => {
                let opts = *options;
                // The dataset moves into the blocking task and back: a visit cancelled
                // meanwhile leaves none, and the next visit rebuilds.
                let (data, made) = tokio::task::spawn_blocking(move || {
                    let r = data.report_without_mixed(&opts);
                    (data, r)
                })
                .await
                .map_err(|j| StoreError::Corrupt(format!("the statistics: {j}")))?;
                let r = Arc::new(made.map_err(|n| StoreError::Corrupt(n.0))?);
                e.reports.retain(|(v, _, _)| *v == version);
                if e.reports.len() >= 4 {
                    e.reports.remove(0);
                }
                e.reports.push((version, key, r.clone()));
                (data, r)
            }
        };
        let confidence = options.confidence.to_bits();
        let fresh = |e: &Entry| {
            e.mixed
                .iter()
                .any(|m| m.version == version && m.confidence == confidence)
        };
        if complete && !fresh(&e) {
            let input = data.mixed_input();
            e.data = Some(data);
            let c = options.confidence;
            let rows = tokio::task::spawn_blocking(move || input.fit(c))
                .await
                .map_err(|j| StoreError::Corrupt(format!("the mixed models: {j}")))?;
            install(&mut e, version, confidence, rows);
        } else if !fresh(&e) && !e.fitting {
            // One fit at a time per dataset; the next visit after it starts the next.
            e.fitting = true;
            let input = data.mixed_input();
            e.data = Some(data);
            let (entry, c) = (entry.clone(), options.confidence);
            tokio::spawn(async move {
                let fitted = tokio::task::spawn_blocking(move || input.fit(c)).await;
                let mut e = entry.lock().await;
                e.fitting = false;
                match fitted {
                    Ok(rows) => install(&mut e, version, confidence, rows),
                    Err(j) => tracing::error!("fitting the mixed models: {j}"),
                }
            });
        } else {
            e.data = Some(data);
        }
        let shown = e.mixed.iter().find(|m| m.confidence == confidence);
        let mut report = report;
        if let Some(m) = shown {
            let mut with = (*report).clone();
            with.mixed = (*m.rows).clone();
            report = Arc::new(with);
        }
        Ok(CachedReport {
            report,
            mixed_fitted_at: shown.map(|m| m.at.clone()),
            mixed_pending: shown.is_none_or(|m| m.version != version),
            trials_read,
        })
    }

    /// Applies to `e` what changed in the database, all of it read in one snapshot (a
    /// read-only REPEATABLE READ transaction on Postgres; one read transaction on
    /// SQLite), so that the participants and the trials agree; how many trials it read.
    async fn bring_up_to_date(&self, study: &Study, by_model: bool, e: &mut Entry) -> Result<u64, ExportError> {
        let mut tx = self.pool.begin().await?;
        if self.backend == Backend::Postgres {
            sqlx::query("SET TRANSACTION ISOLATION LEVEL REPEATABLE READ, READ ONLY")
                .execute(&mut *tx)
                .await?;
        }
        let included: HashSet<i64> =
            sqlx::query_scalar("SELECT id FROM participants WHERE study_id = $1 AND state <> 'excluded' AND pilot = 0")
                .bind(study.id)
                .fetch_all(&mut *tx)
                .await?
                .into_iter()
                .collect();
        let recheck = if self.backend == Backend::Postgres {
            RECHECK_IDS
        } else {
            0
        };
        if e.data.is_none() {
            let (data, highest, above) = Self::full_read(&mut tx, study, by_model, recheck).await?;
            tx.commit().await?;
            let n = data.trials();
            let mark = (highest - recheck).max(0);
            *e = Entry {
                data: Some(data),
                included,
                mark,
                above_mark: above.into_iter().filter(|(id, _)| *id > mark).collect(),
                highest,
                version: self.analysis.next_version(),
                ..std::mem::take(e)
            };
            e.reports.clear();
            return Ok(n);
        }
        let left: Vec<i64> = e.included.difference(&included).copied().collect();
        let came: Vec<i64> = included.difference(&e.included).copied().collect();
        let mut new: Vec<ReadTrial> = Vec::new();
        for p in &came {
            new.extend(Self::read_analysis_trials(&mut tx, study, " AND p.id = $2", Some(*p)).await?);
        }
        // A trial read above (a participant back or new) is not added twice from the tail.
        let read: HashSet<i64> = new.iter().map(|t| t.id).collect();
        let tail = Self::read_analysis_trials(&mut tx, study, " AND t.id > $2", Some(e.mark)).await?;
        tx.commit().await?;
        new.extend(
            tail.into_iter()
                .filter(|t| !read.contains(&t.id) && !e.above_mark.contains_key(&t.id)),
        );
        // Each participant's trials in id order, as a full read has them.
        new.sort_by_key(|t| t.id);
        let n = new.len() as u64;
        let changed = !left.is_empty() || !new.is_empty();
        let Some(mut data) = e.data.take() else {
            return Err(StoreError::Corrupt("the results cache lost its dataset".into()).into());
        };
        if !left.is_empty() {
            let names: Vec<String> = left.iter().map(|p| p.to_string()).collect();
            data.remove_participants(names.iter().map(String::as_str));
            let left: HashSet<i64> = left.into_iter().collect();
            e.above_mark.retain(|_, p| !left.contains(p));
        }
        for t in &new {
            e.highest = e.highest.max(t.id);
            e.above_mark.insert(t.id, t.participant);
        }
        let data = if new.is_empty() {
            data
        } else {
            tokio::task::spawn_blocking(move || -> Result<Dataset, String> {
                for t in &new {
                    data.add(&t.observation).map_err(|b| format!("a stored trial: {b}"))?;
                }
                Ok(data)
            })
            .await
            .map_err(|j| StoreError::Corrupt(j.to_string()))?
            .map_err(StoreError::Corrupt)?
        };
        e.data = Some(data);
        e.included = included;
        e.mark = e.mark.max(e.highest - recheck);
        let mark = e.mark;
        e.above_mark.retain(|id, _| *id > mark);
        if changed {
            e.version = self.analysis.next_version();
        }
        Ok(n)
    }
}

/// Keeps a fit of `version` unless one of a later version (at the same confidence) is
/// kept already.
fn install(e: &mut Entry, version: u64, confidence: u64, rows: Vec<MixedRow>) {
    if let Some(m) = e.mixed.iter_mut().find(|m| m.confidence == confidence) {
        if m.version < version {
            *m = MixedFit {
                version,
                confidence,
                rows: Arc::new(rows),
                at: super::now_rfc3339(),
            };
        }
        return;
    }
    if e.mixed.len() >= 3 {
        e.mixed.remove(0);
    }
    e.mixed.push(MixedFit {
        version,
        confidence,
        rows: Arc::new(rows),
        at: super::now_rfc3339(),
    });
}

impl Default for AnalysisCache {
    fn default() -> Self {
        AnalysisCache {
            entries: std::sync::Mutex::new(diaphane_cache::Lru::new(DATASETS)),
            versions: Default::default(),
        }
    }
}

impl AnalysisCache {
    fn next_version(&self) -> u64 {
        self.versions.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1
    }

    /// The entry of `key`, made empty if new; the least recently used dropped beyond
    /// [`DATASETS`].
    fn entry(&self, key: Key) -> Arc<tokio::sync::Mutex<Entry>> {
        let mut entries = self.entries.lock().unwrap_or_else(|p| p.into_inner());
        if let Some(e) = entries.get(&key) {
            return e.clone();
        }
        let e = Arc::new(tokio::sync::Mutex::new(Entry::default()));
        entries.insert(key, e.clone());
        e
    }
}
