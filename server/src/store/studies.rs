//! Studies as the participant side reads them, and the stimuli table.

use std::sync::Arc;

use diaphane_generator::StudyPackage;
use diaphane_renderer::SceneSpec;
use sqlx::Row;

use super::{Store, StoreError, now_rfc3339};

/// An imported study with its package.
#[derive(Clone, Debug)]
pub struct Study {
    pub id: i64,
    pub slug: String,
    pub title: String,
    pub status: String,
    pub consent_text: String,
    pub completion_code: String,
    pub redirect_url: Option<String>,
    pub package: Arc<StudyPackage>,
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
        let text: String = r.try_get("package")?;
        let package = StudyPackage::from_json(&text).map_err(|e| StoreError::Corrupt(e.to_string()))?;
        Ok(Study {
            id: r.try_get("id")?,
            slug: r.try_get("slug")?,
            title: r.try_get("title")?,
            status: r.try_get("status")?,
            consent_text: r.try_get("consent_text")?,
            completion_code: r.try_get("completion_code")?,
            redirect_url: r.try_get("redirect_url")?,
            package: Arc::new(package),
        })
    }

    pub async fn study(&self, slug: &str) -> Result<Study, StoreError> {
        self.study_where(
            "SELECT id, slug, title, status, consent_text, completion_code, redirect_url, package FROM studies WHERE slug = $1",
            StudyKey::Slug(slug),
        )
        .await
    }

    pub async fn study_by_id(&self, id: i64) -> Result<Study, StoreError> {
        self.study_where(
            "SELECT id, slug, title, status, consent_text, completion_code, redirect_url, package FROM studies WHERE id = $1",
            StudyKey::Id(id),
        )
        .await
    }

    /// Records the spec of a stimulus hash (once; the hash names the spec exactly).
    pub async fn remember_stimulus(&self, hash: &str, spec: &SceneSpec) -> Result<(), StoreError> {
        sqlx::query("INSERT INTO stimuli (hash, spec, created_at) VALUES ($1, $2, $3) ON CONFLICT DO NOTHING")
            .bind(hash)
            .bind(serde_json::to_string(spec).map_err(|e| StoreError::Corrupt(e.to_string()))?)
            .bind(now_rfc3339())
            .execute(&self.pool)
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

enum StudyKey<'a> {
    Slug(&'a str),
    Id(i64),
}
