//! Methods of one's own, saved from the studio under the experimenter's account.

use sqlx::Row;

use super::{Store, StoreError, conflict_if_taken, now_rfc3339};

/// A saved method.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct SavedMethod {
    pub id: i64,
    pub owner_id: i64,
    pub name: String,
    pub description: String,
    /// The scene spec as JSON.
    pub spec: String,
    pub created_at: String,
}

/// Longest name and description of a saved method: a saved method becomes a study's
/// method under its name, so it is named as a study's methods are.
pub const MAX_METHOD_NAME: usize = diaphane_renderer::method::MAX_METHOD_NAME;
pub const MAX_METHOD_DESCRIPTION: usize = 2_000;

/// Whether `name` may name a saved method: as a study's method
/// ([`diaphane_renderer::method::check_method_name`]: 1–40 characters of `[a-z0-9-]`,
/// not a preset's name, since one name must mean one appearance).
pub fn check_method_name(name: &str) -> Result<(), StoreError> {
    diaphane_renderer::method::check_method_name(name).map_err(|e| StoreError::Invalid(e.message))
}

fn saved(r: &sqlx::any::AnyRow) -> Result<SavedMethod, StoreError> {
    Ok(SavedMethod {
        id: r.try_get("id")?,
        owner_id: r.try_get("owner_id")?,
        name: r.try_get("name")?,
        description: r.try_get("description")?,
        spec: r.try_get("spec")?,
        created_at: r.try_get("created_at")?,
    })
}

impl Store {
    /// Saves a method under `owner`; a name the owner already uses is
    /// [`StoreError::Conflict`]. The spec must have been checked by the caller
    /// (`SceneSpec::from_json`); the name and description are checked here.
    pub async fn save_method(&self, owner: i64, name: &str, description: &str, spec: &str) -> Result<i64, StoreError> {
        check_method_name(name)?;
        if description.chars().count() > MAX_METHOD_DESCRIPTION || description.contains('\0') {
            return Err(StoreError::Invalid(format!(
                "a method's description has at most {MAX_METHOD_DESCRIPTION} characters, without NUL"
            )));
        }
        let r = sqlx::query_scalar(
            "INSERT INTO saved_methods (owner_id, name, description, spec, created_at) VALUES ($1, $2, $3, $4, $5) \
             RETURNING id",
        )
        .bind(owner)
        .bind(name)
        .bind(description)
        .bind(spec)
        .bind(now_rfc3339())
        .fetch_one(&self.writes)
        .await;
        conflict_if_taken(r, || format!("you already have a method named {name:?}"))
    }

    /// The methods `owner` saved, newest first.
    pub async fn methods_of(&self, owner: i64) -> Result<Vec<SavedMethod>, StoreError> {
        let rows = sqlx::query(
            "SELECT id, owner_id, name, description, spec, created_at FROM saved_methods WHERE owner_id = $1 \
             ORDER BY id DESC",
        )
        .bind(owner)
        .fetch_all(&self.pool)
        .await?;
        rows.iter().map(saved).collect()
    }

    /// One saved method, if `owner` saved it (anyone else's is [`StoreError::NotFound`],
    /// as one that does not exist).
    pub async fn method_of(&self, owner: i64, id: i64) -> Result<SavedMethod, StoreError> {
        let row = sqlx::query(
            "SELECT id, owner_id, name, description, spec, created_at FROM saved_methods WHERE id = $1 AND owner_id = $2",
        )
        .bind(id)
        .bind(owner)
        .fetch_optional(&self.pool)
        .await?
        .ok_or_else(|| StoreError::NotFound("no such saved method".into()))?;
        saved(&row)
    }
}

/// A study a saved method is shared with.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct MethodShare {
    pub method_id: i64,
    pub study_slug: String,
    pub study_title: String,
}

/// A method someone else shared with a study one is on.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct SharedMethod {
    pub method: SavedMethod,
    pub owner_email: String,
    pub study_slug: String,
}

/// Most studio states one account keeps (links to states too long for a fragment).
pub const MAX_STUDIO_STATES: i64 = 1_000;

impl Store {
    /// Shares `owner`'s method `method_id` with study `study_id` (the caller checks that
    /// `owner` is on the study). Sharing twice is one share. Someone else's method is
    /// [`StoreError::NotFound`].
    pub async fn share_method(&self, owner: i64, method_id: i64, study_id: i64) -> Result<(), StoreError> {
        self.method_of(owner, method_id).await?;
        sqlx::query(
            "INSERT INTO saved_method_shares (method_id, study_id, shared_at) VALUES ($1, $2, $3) \
             ON CONFLICT (method_id, study_id) DO NOTHING",
        )
        .bind(method_id)
        .bind(study_id)
        .bind(now_rfc3339())
        .execute(&self.writes)
        .await?;
        Ok(())
    }

    /// Stops sharing `owner`'s method with the study (not shared: nothing to do).
    pub async fn unshare_method(&self, owner: i64, method_id: i64, study_id: i64) -> Result<(), StoreError> {
        self.method_of(owner, method_id).await?;
        sqlx::query("DELETE FROM saved_method_shares WHERE method_id = $1 AND study_id = $2")
            .bind(method_id)
            .bind(study_id)
            .execute(&self.writes)
            .await?;
        Ok(())
    }

    /// The studies `owner`'s methods are shared with, by method.
    pub async fn shares_of(&self, owner: i64) -> Result<Vec<MethodShare>, StoreError> {
        let rows = sqlx::query(
            "SELECT s.method_id, st.slug, st.title FROM saved_method_shares s \
             JOIN saved_methods m ON m.id = s.method_id JOIN studies st ON st.id = s.study_id \
             WHERE m.owner_id = $1 ORDER BY st.slug",
        )
        .bind(owner)
        .fetch_all(&self.pool)
        .await?;
        rows.iter()
            .map(|r| {
                Ok(MethodShare {
                    method_id: r.try_get("method_id")?,
                    study_slug: r.try_get("slug")?,
                    study_title: r.try_get("title")?,
                })
            })
            .collect()
    }

    /// Methods others shared with the studies `who` is on, newest first.
    pub async fn methods_shared_with(&self, who: i64) -> Result<Vec<SharedMethod>, StoreError> {
        let rows = sqlx::query(
            "SELECT m.id, m.owner_id, m.name, m.description, m.spec, m.created_at, e.email, st.slug \
             FROM saved_method_shares s JOIN saved_methods m ON m.id = s.method_id \
             JOIN study_members sm ON sm.study_id = s.study_id AND sm.experimenter_id = $1 \
             JOIN studies st ON st.id = s.study_id JOIN experimenters e ON e.id = m.owner_id \
             WHERE m.owner_id <> $1 ORDER BY m.id DESC, st.slug",
        )
        .bind(who)
        .fetch_all(&self.pool)
        .await?;
        rows.iter()
            .map(|r| {
                Ok(SharedMethod {
                    method: saved(r)?,
                    owner_email: r.try_get("email")?,
                    study_slug: r.try_get("slug")?,
                })
            })
            .collect()
    }

    /// A saved method `who` may open: their own, or one shared with a study they are on
    /// (anything else is [`StoreError::NotFound`], as one that does not exist).
    pub async fn method_for(&self, who: i64, id: i64) -> Result<SavedMethod, StoreError> {
        let row = sqlx::query(
            "SELECT id, owner_id, name, description, spec, created_at FROM saved_methods m WHERE m.id = $1 AND \
             (m.owner_id = $2 OR EXISTS (SELECT 1 FROM saved_method_shares s JOIN study_members sm \
              ON sm.study_id = s.study_id WHERE s.method_id = m.id AND sm.experimenter_id = $2))",
        )
        .bind(id)
        .bind(who)
        .fetch_optional(&self.pool)
        .await?
        .ok_or_else(|| StoreError::NotFound("no such saved method".into()))?;
        saved(&row)
    }

    /// Keeps a studio state (a spec's text) and returns its id: 32 hex digits of its
    /// BLAKE3 hash, the same for the same text. An account keeps at most
    /// [`MAX_STUDIO_STATES`].
    pub async fn save_studio_state(&self, owner: i64, spec: &str) -> Result<String, StoreError> {
        let id = blake3::hash(spec.as_bytes()).to_hex()[..32].to_string();
        let exists: Option<String> = sqlx::query_scalar("SELECT id FROM studio_states WHERE id = $1")
            .bind(&id)
            .fetch_optional(&self.pool)
            .await?;
        if exists.is_some() {
            return Ok(id);
        }
        let kept: i64 = sqlx::query_scalar("SELECT COUNT(*) FROM studio_states WHERE owner_id = $1")
            .bind(owner)
            .fetch_one(&self.pool)
            .await?;
        if kept >= MAX_STUDIO_STATES {
            return Err(StoreError::Conflict(format!(
                "this account keeps at most {MAX_STUDIO_STATES} studio states; save the design as a method instead"
            )));
        }
        sqlx::query(
            "INSERT INTO studio_states (id, owner_id, spec, created_at) VALUES ($1, $2, $3, $4) \
             ON CONFLICT (id) DO NOTHING",
        )
        .bind(&id)
        .bind(owner)
        .bind(spec)
        .bind(now_rfc3339())
        .execute(&self.writes)
        .await?;
        Ok(id)
    }

    /// A kept studio state's spec text.
    pub async fn studio_state(&self, id: &str) -> Result<String, StoreError> {
        sqlx::query_scalar("SELECT spec FROM studio_states WHERE id = $1")
            .bind(id)
            .fetch_optional(&self.pool)
            .await?
            .ok_or_else(|| StoreError::NotFound("no such studio state".into()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn method_names_are_checked_at_their_edges() {
        for ok in [
            "my-fog",
            "a",
            "fog2",
            "2fog",
            &format!("a{}", "b".repeat(MAX_METHOD_NAME - 1)),
        ] {
            assert!(check_method_name(ok).is_ok(), "{ok}");
        }
        for bad in [
            "",
            "My-fog",
            "fog fog",
            "föhn",
            "classic",
            "ghosting",
            &"a".repeat(MAX_METHOD_NAME + 1),
        ] {
            assert!(check_method_name(bad).is_err(), "{bad}");
        }
    }
}
