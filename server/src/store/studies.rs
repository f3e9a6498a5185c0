//! Studies as the participant side reads them, and the stimuli table.

use diaphane_study::quality::ExclusionRules;
use std::sync::Arc;
use std::sync::PoisonError;

use diaphane_generator::StudyPackage;
use diaphane_renderer::spec::LayerStrategy;
use diaphane_renderer::{SceneSpec, StrategyChoice, StrategyKey};
use sqlx::Row;

use super::{Store, StoreError, now_rfc3339};

/// Parsed packages kept in memory: every open study's, for a server running a few.
pub const PACKAGES_KEPT: usize = 16;

/// Where a study is in its life: created (from a package or the dashboard), open to
/// participants, closed to new ones.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StudyStatus {
    Draft,
    Open,
    Closed,
}

impl StudyStatus {
    pub fn as_str(self) -> &'static str {
        match self {
            StudyStatus::Draft => "draft",
            StudyStatus::Open => "open",
            StudyStatus::Closed => "closed",
        }
    }

    /// A status as a person writes it (a form, the command line).
    pub fn parse(s: &str) -> Option<StudyStatus> {
        [StudyStatus::Draft, StudyStatus::Open, StudyStatus::Closed]
            .into_iter()
            .find(|x| x.as_str() == s)
    }

    /// A status as the `studies.status` column holds it.
    pub(crate) fn from_column(s: &str) -> Result<StudyStatus, StoreError> {
        StudyStatus::parse(s).ok_or_else(|| StoreError::Corrupt(format!("study status {s:?}")))
    }
}

impl std::fmt::Display for StudyStatus {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// An imported study with its package.
#[derive(Clone, Debug)]
pub struct Study {
    pub id: i64,
    pub slug: String,
    pub title: String,
    pub status: StudyStatus,
    pub consent_text: String,
    pub completion_code: String,
    pub redirect_url: Option<String>,
    pub active_timeout_s: i64,
    /// When set, joining needs Prolific's `PROLIFIC_PID`, `SESSION_ID` and this
    /// `STUDY_ID`, and a panel id resumes only with the session id it joined with.
    pub prolific_study_id: Option<String>,
    /// How to reach the researcher (shown with the consent text; empty: not given).
    pub contact_text: String,
    /// The smallest screen the study may be taken on, CSS pixels `[width, height]` in
    /// either orientation: a smaller screen is told so before consent.
    pub min_screen: [i64; 2],
    /// Part of the minimum screen: the smallest width (CSS pixels) a stimulus may be
    /// displayed at. A window or a rotation that leaves less room shows "turn your
    /// phone" or "make the window larger" instead of a trial, at any point of the
    /// session. (Never more than the stimulus's own width: a stimulus is never scaled up.)
    pub min_stimulus_px: i64,
    /// Joins one client address may make per 15 minutes (beyond: 429 + Retry-After). A
    /// lab whose computers share one NAT address raises it.
    pub joins_per_address: i64,
    /// The most participants the study takes (holding a cell: finished, or started and
    /// active); `None`: no cap. Beyond it a join is told the study is full.
    pub max_participants: Option<i64>,
    /// Whether a panel id alone (a link's `pid`, without Prolific's session proof)
    /// resumes its participant from any browser. Off by default: an id travels in links
    /// and researchers see it, so whoever knows or guesses one would take over that
    /// participation. Without it, a participant continues elsewhere with their resume
    /// code ([`Store::resume_with_code`]).
    pub resume_by_panel_id: bool,
    /// The exclusion rules the dashboard previews and applies (empty: none).
    pub exclusion_rules: ExclusionRules,
    /// Whether the page asks for fullscreen at the start of each part.
    pub fullscreen: bool,
    /// Days after closing at which every participant's identifiers are erased
    /// ([`Store::apply_retention`]); `None`: kept until erased by hand.
    pub retention_days: Option<i64>,
    /// When the study was last closed, and when retention erased its identifiers.
    pub closed_at: Option<String>,
    pub identifiers_erased_at: Option<String>,
    pub package: Arc<StudyPackage>,
}

impl Study {
    /// The language participants take the study in (its package's recipe says it).
    pub fn language(&self) -> diaphane_i18n::Language {
        self.package.generator.recipe.language
    }

    /// A study from a row whose study columns carry `prefix` (`study_` in a join).
    pub(super) fn from_row(
        r: &sqlx::any::AnyRow,
        prefix: &str,
        id: i64,
        package: Arc<StudyPackage>,
    ) -> Result<Study, StoreError> {
        let col = |name: &str| format!("{prefix}{name}");
        Ok(Study {
            id,
            slug: r.try_get(col("slug").as_str())?,
            title: r.try_get(col("title").as_str())?,
            status: StudyStatus::from_column(&r.try_get::<String, _>(col("status").as_str())?)?,
            consent_text: r.try_get(col("consent_text").as_str())?,
            completion_code: r.try_get(col("completion_code").as_str())?,
            redirect_url: r.try_get(col("redirect_url").as_str())?,
            active_timeout_s: r.try_get(col("active_timeout_s").as_str())?,
            prolific_study_id: r.try_get(col("prolific_study_id").as_str())?,
            contact_text: r.try_get(col("contact_text").as_str())?,
            min_screen: [
                r.try_get(col("min_screen_width").as_str())?,
                r.try_get(col("min_screen_height").as_str())?,
            ],
            min_stimulus_px: r.try_get(col("min_stimulus_px").as_str())?,
            joins_per_address: r.try_get(col("joins_per_address").as_str())?,
            max_participants: r.try_get(col("max_participants").as_str())?,
            resume_by_panel_id: r.try_get::<i64, _>(col("resume_by_panel_id").as_str())? != 0,
            exclusion_rules: ExclusionRules::from_json(&r.try_get::<String, _>(col("exclusion_rules").as_str())?)
                .map_err(|e| StoreError::Corrupt(format!("study {id}: {e}")))?,
            fullscreen: r.try_get::<i64, _>(col("fullscreen").as_str())? != 0,
            retention_days: r.try_get(col("retention_days").as_str())?,
            closed_at: r.try_get(col("closed_at").as_str())?,
            identifiers_erased_at: r.try_get(col("identifiers_erased_at").as_str())?,
            package,
        })
    }
}

/// The columns a [`Study`] is read from (a macro: sqlx wants `&'static str` SQL).
macro_rules! study_columns {
    () => {
        "SELECT id, slug, title, status, consent_text, completion_code, redirect_url, active_timeout_s, \
         prolific_study_id, contact_text, min_screen_width, min_screen_height, min_stimulus_px, joins_per_address, max_participants, resume_by_panel_id, \
         exclusion_rules, fullscreen, retention_days, closed_at, identifiers_erased_at FROM studies"
    };
}

impl Store {
    async fn study_where(&self, sql: &'static str, bind: StudyKey<'_>) -> Result<Study, StoreError> {
        let q = sqlx::query(sql);
        let q = match bind {
            StudyKey::Slug(s) => q.bind(s.to_string()),
            StudyKey::Id(i) => q.bind(i),
        };
        let r = q
            .fetch_optional(&self.pool)
            .await?
            .ok_or_else(|| StoreError::NotFound("no such study".into()))?;
        let id: i64 = r.try_get("id")?;
        Study::from_row(&r, "", id, self.package_of(id).await?)
    }

    /// A study's package, read and parsed once per study (the [`PACKAGES_KEPT`] most
    /// recently used are kept): every participant request
    /// reads its study, and fetching and parsing the package was most of that request's
    /// time (`diaphane bench ingest`). Safe to keep because a study's package never
    /// changes after import (no statement updates it) and study ids are never reused
    /// (`AUTOINCREMENT` / `BIGSERIAL`): a re-imported slug is a new id.
    pub async fn package_of(&self, id: i64) -> Result<Arc<StudyPackage>, StoreError> {
        if let Some(package) = self.packages.lock().unwrap_or_else(PoisonError::into_inner).get(&id) {
            return Ok(package.clone());
        }
        let text: String = sqlx::query_scalar("SELECT package FROM studies WHERE id = $1")
            .bind(id)
            .fetch_optional(&self.pool)
            .await?
            .ok_or_else(|| StoreError::NotFound("no such study".into()))?;
        let package = Arc::new(StudyPackage::from_json(&text).map_err(|e| StoreError::Corrupt(e.to_string()))?);
        let mut cache = self.packages.lock().unwrap_or_else(PoisonError::into_inner);
        if !cache.contains_key(&id) {
            cache.insert(id, package.clone());
        }
        Ok(package)
    }

    pub async fn study(&self, slug: &str) -> Result<Study, StoreError> {
        self.study_where(concat!(study_columns!(), " WHERE slug = $1"), StudyKey::Slug(slug))
            .await
    }

    pub async fn study_by_id(&self, id: i64) -> Result<Study, StoreError> {
        self.study_where(concat!(study_columns!(), " WHERE id = $1"), StudyKey::Id(id))
            .await
    }

    /// Records the spec of a stimulus hash (once; the hash names the spec exactly).
    pub async fn remember_stimulus(&self, hash: &str, spec: &SceneSpec) -> Result<(), StoreError> {
        sqlx::query("INSERT INTO stimuli (hash, spec, created_at) VALUES ($1, $2, $3) ON CONFLICT DO NOTHING")
            .bind(hash)
            .bind(serde_json::to_string(spec).map_err(|e| StoreError::Corrupt(e.to_string()))?)
            .bind(now_rfc3339())
            .execute(&self.writes)
            .await?;
        Ok(())
    }

    pub async fn stimulus_spec(&self, hash: &str) -> Result<SceneSpec, StoreError> {
        let text: Option<String> = sqlx::query_scalar("SELECT spec FROM stimuli WHERE hash = $1")
            .bind(hash)
            .fetch_optional(&self.pool)
            .await?;
        let text = text.ok_or_else(|| StoreError::NotFound(format!("no stimulus {hash}")))?;
        SceneSpec::from_json(&text).map_err(|e| StoreError::Corrupt(e.to_string()))
    }
}

/// Settings an experimenter may change on an imported study (absent: unchanged).
#[derive(Clone, Debug, Default)]
pub struct StudySettings {
    pub title: Option<String>,
    pub consent_text: Option<String>,
    pub completion_code: Option<String>,
    /// `Some(None)` removes the redirect.
    pub redirect_url: Option<Option<String>>,
    pub active_timeout_s: Option<i64>,
    /// `Some(None)` stops requiring Prolific's ids.
    pub prolific_study_id: Option<Option<String>>,
    pub contact_text: Option<String>,
    /// `[width, height]`, CSS pixels.
    pub min_screen: Option<[i64; 2]>,
    /// The minimum screen's smallest displayed stimulus, CSS pixels.
    pub min_stimulus_px: Option<i64>,
    pub joins_per_address: Option<i64>,
    /// `Some(None)` removes the cap.
    pub max_participants: Option<Option<i64>>,
    pub resume_by_panel_id: Option<bool>,
    pub exclusion_rules: Option<ExclusionRules>,
    pub fullscreen: Option<bool>,
    /// Days after closing at which every participant's identifiers are erased;
    /// `Some(None)`: none (kept until erased by hand, the default).
    pub retention_days: Option<Option<i64>>,
}

/// The longest retention a study may set (days after closing): a hundred years.
pub const MAX_RETENTION_DAYS: i64 = 36_500;

/// The largest minimum screen side a study may ask for (CSS pixels).
pub const MAX_MIN_SCREEN: i64 = 4096;
/// The default smallest displayed stimulus (CSS pixels): below about 300 px a 512 px
/// stimulus's labels and gauge are too small to read or set on a phone.
pub const DEFAULT_MIN_STIMULUS_PX: i64 = 300;
/// The most a study may raise its joins per address to (per 15 minutes).
pub const MAX_JOINS_PER_ADDRESS: i64 = 100_000;
/// Joins one address may make per 15 minutes unless the study says otherwise: a few
/// people sharing a household's or an office's address, not a script.
pub const DEFAULT_JOINS_PER_ADDRESS: i64 = 30;

impl Store {
    pub async fn update_settings(&self, slug: &str, s: &StudySettings) -> Result<(), StoreError> {
        let bad = |m: String| Err(StoreError::Invalid(m));
        if let Some(t) = &s.title {
            diaphane_generator::check_title(t).map_err(|e| StoreError::Invalid(e.to_string()))?;
        }
        if let Some(c) = &s.consent_text
            && (c.trim().is_empty() || c.chars().count() > 20_000 || c.contains('\0'))
        {
            return bad("the consent text must have 1–20000 characters, without NUL".into());
        }
        if let Some(c) = &s.completion_code
            && (c.is_empty() || c.len() > 64 || !c.bytes().all(|b| b.is_ascii_alphanumeric() || b == b'-' || b == b'_'))
        {
            return bad("a completion code is 1–64 letters, digits, '-' or '_'".into());
        }
        if let Some(Some(u)) = &s.redirect_url
            && (!(u.starts_with("https://") || u.starts_with("http://")) || u.chars().any(char::is_control))
        {
            return bad(format!(
                "the redirect URL must start with https:// or http://, got {u:?}"
            ));
        }
        if let Some(t) = s.active_timeout_s
            && !(60..=7 * 86_400).contains(&t)
        {
            return bad(format!("the active timeout must be 60 s to 7 days, got {t} s"));
        }
        if let Some(Some(id)) = &s.prolific_study_id
            && (id.is_empty()
                || id.len() > super::participants::MAX_EXTERNAL_ID
                || !id.bytes().all(|b| b.is_ascii_alphanumeric()))
        {
            return bad(format!(
                "a Prolific study id is 1–{} letters and digits, got {id:?}",
                super::participants::MAX_EXTERNAL_ID
            ));
        }
        if let Some(c) = &s.contact_text
            && (c.chars().count() > 2_000 || c.contains('\0'))
        {
            return bad("the researcher's contact must have at most 2000 characters, without NUL".into());
        }
        if let Some([w, h]) = s.min_screen
            && !((0..=MAX_MIN_SCREEN).contains(&w) && (0..=MAX_MIN_SCREEN).contains(&h))
        {
            return bad(format!(
                "a minimum screen size is 0–{MAX_MIN_SCREEN} pixels on each side, got {w} × {h}"
            ));
        }
        if let Some(px) = s.min_stimulus_px
            && !(0..=MAX_MIN_SCREEN).contains(&px)
        {
            return bad(format!(
                "a minimum stimulus size is 0–{MAX_MIN_SCREEN} pixels, got {px}"
            ));
        }
        if let Some(n) = s.joins_per_address
            && !(1..=MAX_JOINS_PER_ADDRESS).contains(&n)
        {
            return bad(format!(
                "joins per address are 1–{MAX_JOINS_PER_ADDRESS} per 15 minutes, got {n}"
            ));
        }
        if let Some(Some(n)) = s.max_participants
            && n < 1
        {
            return bad(format!("a participant cap is at least 1, got {n}"));
        }
        if let Some(r) = &s.exclusion_rules {
            r.check().map_err(|e| StoreError::Invalid(e.0))?;
        }
        if let Some(Some(d)) = s.retention_days
            && !(0..=MAX_RETENTION_DAYS).contains(&d)
        {
            return bad(format!(
                "retention is 0–{MAX_RETENTION_DAYS} days after the study closes (or none), got {d}"
            ));
        }
        let study = self.study(slug).await?;
        let [min_w, min_h] = s.min_screen.unwrap_or(study.min_screen);
        let rules = s.exclusion_rules.clone().unwrap_or(study.exclusion_rules);
        let fullscreen = s.fullscreen.unwrap_or(study.fullscreen);
        sqlx::query(
            "UPDATE studies SET title = $1, consent_text = $2, completion_code = $3, redirect_url = $4, \
             active_timeout_s = COALESCE($5, active_timeout_s), prolific_study_id = $6, contact_text = $7, \
             min_screen_width = $8, min_screen_height = $9, exclusion_rules = $10, fullscreen = $11, \
             min_stimulus_px = $12, joins_per_address = $13, max_participants = $14, resume_by_panel_id = $15, \
             retention_days = $16 WHERE id = $17",
        )
        .bind(s.title.clone().unwrap_or(study.title))
        .bind(s.consent_text.clone().unwrap_or(study.consent_text))
        .bind(s.completion_code.clone().unwrap_or(study.completion_code))
        .bind(s.redirect_url.clone().unwrap_or(study.redirect_url))
        .bind(s.active_timeout_s)
        .bind(s.prolific_study_id.clone().unwrap_or(study.prolific_study_id))
        .bind(s.contact_text.clone().unwrap_or(study.contact_text))
        .bind(min_w)
        .bind(min_h)
        .bind(rules.to_json())
        .bind(i64::from(fullscreen))
        .bind(s.min_stimulus_px.unwrap_or(study.min_stimulus_px))
        .bind(s.joins_per_address.unwrap_or(study.joins_per_address))
        .bind(s.max_participants.unwrap_or(study.max_participants))
        .bind(i64::from(s.resume_by_panel_id.unwrap_or(study.resume_by_panel_id)))
        .bind(s.retention_days.unwrap_or(study.retention_days))
        .bind(study.id)
        .execute(&self.writes)
        .await?;
        Ok(())
    }
}

enum StudyKey<'a> {
    Slug(&'a str),
    Id(i64),
}

impl Store {
    /// Deletes a draft study nobody has joined (a generator run that was not wanted);
    /// an opened or closed study, or one with participants, keeps its data.
    pub async fn delete_draft(&self, study_id: i64) -> Result<(), StoreError> {
        let mut tx = super::begin_write(&self.writes, self.backend).await?;
        let status: Option<String> = sqlx::query_scalar("SELECT status FROM studies WHERE id = $1")
            .bind(study_id)
            .fetch_optional(&mut *tx)
            .await?;
        let status = StudyStatus::from_column(&status.ok_or_else(|| StoreError::NotFound("no such study".into()))?)?;
        let joined: i64 = sqlx::query_scalar("SELECT COUNT(*) FROM participants WHERE study_id = $1 AND pilot = 0")
            .bind(study_id)
            .fetch_one(&mut *tx)
            .await?;
        if status != StudyStatus::Draft || joined > 0 {
            return Err(StoreError::Conflict(format!(
                "only a draft study that nobody has joined can be deleted (this one is {status}, with {joined} participants)"
            )));
        }
        // Its pilot runs go with it (the confirmation page said how many).
        let pilots: Vec<i64> = sqlx::query_scalar("SELECT id FROM participants WHERE study_id = $1 AND pilot = 1")
            .bind(study_id)
            .fetch_all(&mut *tx)
            .await?;
        for id in pilots {
            super::rights::erase_in(&mut tx, self.backend, study_id, id, None).await?;
        }
        for q in [
            "DELETE FROM study_members WHERE study_id = $1",
            "DELETE FROM consent_versions WHERE study_id = $1",
            "DELETE FROM erasures WHERE study_id = $1",
            "DELETE FROM scenes WHERE study_id = $1",
            "DELETE FROM studies WHERE id = $1",
        ] {
            sqlx::query(q).bind(study_id).execute(&mut *tx).await?;
        }
        tx.commit().await?;
        Ok(())
    }
}

impl Store {
    /// Keeps a measured layer-strategy choice (a later measurement of the same kind
    /// replaces it).
    pub async fn save_strategy_choice(&self, c: &StrategyChoice) -> Result<(), StoreError> {
        sqlx::query(
            "INSERT INTO render_strategies \
             (adapter, model_hash, width, height, budget, strategy, lists_ms, peeling_ms, measured_at) \
             VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9) \
             ON CONFLICT (adapter, model_hash, width, height, budget) DO UPDATE SET \
             strategy = excluded.strategy, lists_ms = excluded.lists_ms, \
             peeling_ms = excluded.peeling_ms, measured_at = excluded.measured_at",
        )
        .bind(&c.key.adapter)
        .bind(&c.key.model_hash)
        .bind(c.key.width as i64)
        .bind(c.key.height as i64)
        .bind(c.key.budget as i64)
        .bind(strategy_text(c.strategy))
        .bind(c.lists_ms)
        .bind(c.peeling_ms)
        .bind(now_rfc3339())
        .execute(&self.writes)
        .await?;
        Ok(())
    }

    /// Every layer-strategy choice measured so far (on any adapter: each engine looks up
    /// its own).
    pub async fn strategy_choices(&self) -> Result<Vec<StrategyChoice>, StoreError> {
        type Row = (String, String, i64, i64, i64, String, Option<f64>, f64);
        let rows: Vec<Row> = sqlx::query_as(
            "SELECT adapter, model_hash, width, height, budget, strategy, lists_ms, peeling_ms FROM render_strategies",
        )
        .fetch_all(&self.pool)
        .await?;
        let mut choices = rows
            .into_iter()
            .map(
                |(adapter, model_hash, width, height, budget, strategy, lists_ms, peeling_ms)| {
                    let dim =
                        |v: i64| u32::try_from(v).map_err(|_| StoreError::Corrupt(format!("render_strategies: {v}")));
                    Ok(StrategyChoice {
                        key: StrategyKey {
                            adapter,
                            model_hash,
                            width: dim(width)?,
                            height: dim(height)?,
                            budget: dim(budget)?,
                        },
                        strategy: match strategy.as_str() {
                            "fragment-list" => LayerStrategy::FragmentList,
                            "depth-peeling" => LayerStrategy::DepthPeeling,
                            other => return Err(StoreError::Corrupt(format!("render_strategies: strategy {other:?}"))),
                        },
                        lists_ms,
                        peeling_ms,
                    })
                },
            )
            .collect::<Result<Vec<_>, StoreError>>()?;
        // Sorted here, not by SQL: Postgres would order text by the cluster's locale.
        choices.sort_by(|a, b| {
            let k = |c: &StrategyChoice| {
                (
                    c.key.adapter.clone(),
                    c.key.model_hash.clone(),
                    c.key.width,
                    c.key.height,
                    c.key.budget,
                )
            };
            k(a).cmp(&k(b))
        });
        Ok(choices)
    }
}

fn strategy_text(s: LayerStrategy) -> &'static str {
    match s {
        LayerStrategy::FragmentList => "fragment-list",
        _ => "depth-peeling",
    }
}
