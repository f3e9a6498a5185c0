//! Methods of one's own, saved from the studio under the experimenter's account.

use sqlx::Row;

use super::{Store, StoreError, now_rfc3339};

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

/// Longest name and description of a saved method.
pub const MAX_METHOD_NAME: usize = 64;
pub const MAX_METHOD_DESCRIPTION: usize = 2_000;

/// Whether `name` may name a saved method: 1–64 lower-case letters, digits and dashes,
/// starting with a letter, and not a preset's name (a study's conditions are named by
/// them, and one name must mean one appearance).
pub fn check_method_name(name: &str) -> Result<(), StoreError> {
    let ok = (1..=MAX_METHOD_NAME).contains(&name.len())
        && name.starts_with(|c: char| c.is_ascii_lowercase())
        && name
            .bytes()
            .all(|b| b.is_ascii_lowercase() || b.is_ascii_digit() || b == b'-');
    if !ok {
        return Err(StoreError::Invalid(format!(
            "a method's name is 1–{MAX_METHOD_NAME} lower-case letters, digits and dashes, starting with a letter"
        )));
    }
    if diaphane_renderer::spec::Method::ALL.iter().any(|m| m.name() == name) {
        return Err(StoreError::Invalid(format!(
            "{name:?} is a preset's name; choose another"
        )));
    }
    Ok(())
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
        .fetch_one(&self.pool)
        .await;
        match r {
            Ok(id) => Ok(id),
            Err(sqlx::Error::Database(d)) if d.is_unique_violation() => Err(StoreError::Conflict(format!(
                "you already have a method named {name:?}"
            ))),
            Err(e) => Err(e.into()),
        }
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn method_names_are_checked_at_their_edges() {
        for ok in ["my-fog", "a", "fog2", &format!("a{}", "b".repeat(MAX_METHOD_NAME - 1))] {
            assert!(check_method_name(ok).is_ok(), "{ok}");
        }
        for bad in [
            "",
            "My-fog",
            "2fog",
            "-fog",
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
