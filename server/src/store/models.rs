//! Models of one's own: OBJ files uploaded under an account. The file itself lives
//! content-addressed under the model root (`models/uploads/<blake3>.obj`, written by
//! [`crate::models`]); this is its metadata, who may use it, and which studies do.

use sqlx::Row;

use super::{Experimenter, Store, StoreError, conflict_if_taken, now_rfc3339};

/// Longest name of an uploaded model: it names the model in the package, its scenes'
/// ids and the CSV, so it is short and plain.
pub const MAX_MODEL_NAME: usize = 40;

/// An uploaded model as the dashboard lists it.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct UploadedModel {
    pub id: i64,
    pub owner_id: Option<i64>,
    pub owner_email: Option<String>,
    pub name: String,
    pub blake3: String,
    pub bytes: i64,
    pub vertices: i64,
    pub triangles: i64,
    pub meshes: i64,
    /// What the loader set aside (JSON list of `{what, count, first_line}`).
    pub ignored: String,
    pub created_at: String,
    /// Slugs of the studies that use it.
    pub used_by: Vec<String>,
}

impl UploadedModel {
    /// The file under the model root, as a package's `models[].file` names it.
    pub fn file(&self) -> String {
        upload_file(&self.blake3)
    }
}

/// The file of an upload with this content hash, relative to the model root.
pub fn upload_file(blake3: &str) -> String {
    format!("models/uploads/{blake3}.obj")
}

/// The content hash of a model-root path that names an upload, if it does.
pub fn upload_hash(file: &str) -> Option<&str> {
    let hash = file.strip_prefix("models/uploads/")?.strip_suffix(".obj")?;
    (hash.len() == 64 && hash.bytes().all(|b| b.is_ascii_hexdigit() && !b.is_ascii_uppercase())).then_some(hash)
}

/// Whether `name` may name an uploaded model: 1–40 of `a-z`, `0-9`, `-` and `_`.
pub fn check_model_name(name: &str) -> Result<(), StoreError> {
    let ok = (1..=MAX_MODEL_NAME).contains(&name.len())
        && name
            .bytes()
            .all(|b| b.is_ascii_lowercase() || b.is_ascii_digit() || b == b'-' || b == b'_');
    if ok {
        Ok(())
    } else {
        Err(StoreError::Invalid(format!(
            "a model's name is 1–{MAX_MODEL_NAME} of a–z, 0–9, - and _; got {:?}",
            super::cut(name, 60)
        )))
    }
}

/// What an upload found in the file, to be recorded.
#[derive(Clone, Debug)]
pub struct NewModel<'a> {
    pub name: &'a str,
    pub blake3: &'a str,
    pub bytes: i64,
    pub vertices: i64,
    pub triangles: i64,
    pub meshes: i64,
    pub ignored: &'a str,
}

/// The uploaded models `$2` may use (`$1` = 1 for an administrator): their owner,
/// administrators, and members of a study that uses one.
macro_rules! visible_models {
    () => {
        "SELECT m.id, m.owner_id, e.email, m.name, m.blake3, m.bytes, m.vertices, m.triangles, m.meshes, \
         m.ignored, m.created_at FROM uploaded_models m LEFT JOIN experimenters e ON e.id = m.owner_id \
         WHERE ($1 = 1 OR m.owner_id = $2 OR EXISTS (SELECT 1 FROM study_uploaded_models u \
         JOIN study_members sm ON sm.study_id = u.study_id \
         WHERE u.model_id = m.id AND sm.experimenter_id = $2))"
    };
}

impl Store {
    /// The models of `rows`, each with the slugs of the studies that use it (one query
    /// for all of them, not one per model).
    async fn with_uses(&self, rows: Vec<sqlx::any::AnyRow>) -> Result<Vec<UploadedModel>, StoreError> {
        let mut uses: std::collections::HashMap<i64, Vec<String>> = std::collections::HashMap::new();
        if !rows.is_empty() {
            let all = sqlx::query(
                "SELECT u.model_id, s.slug FROM study_uploaded_models u JOIN studies s ON s.id = u.study_id \
                 ORDER BY s.slug",
            )
            .fetch_all(&self.pool)
            .await?;
            for u in &all {
                uses.entry(u.try_get("model_id")?).or_default().push(u.try_get("slug")?);
            }
        }
        let mut out = Vec::with_capacity(rows.len());
        for r in &rows {
            let id: i64 = r.try_get("id")?;
            let used_by = uses.remove(&id).unwrap_or_default();
            out.push(UploadedModel {
                id,
                owner_id: r.try_get("owner_id")?,
                owner_email: r.try_get("email")?,
                name: r.try_get("name")?,
                blake3: r.try_get("blake3")?,
                bytes: r.try_get("bytes")?,
                vertices: r.try_get("vertices")?,
                triangles: r.try_get("triangles")?,
                meshes: r.try_get("meshes")?,
                ignored: r.try_get("ignored")?,
                created_at: r.try_get("created_at")?,
                used_by,
            });
        }
        Ok(out)
    }

    /// The uploaded models `who` may use, their own first, then by name.
    pub async fn visible_models(&self, who: &Experimenter) -> Result<Vec<UploadedModel>, StoreError> {
        let rows = sqlx::query(concat!(
            visible_models!(),
            " ORDER BY CASE WHEN m.owner_id = $2 THEN 0 ELSE 1 END, m.name, m.id"
        ))
        .bind(i64::from(who.is_admin))
        .bind(who.id)
        .fetch_all(&self.pool)
        .await?;
        self.with_uses(rows).await
    }

    /// One uploaded model `who` may use (any other: [`StoreError::NotFound`], as one
    /// that does not exist).
    pub async fn visible_model(&self, who: &Experimenter, id: i64) -> Result<UploadedModel, StoreError> {
        let rows = sqlx::query(concat!(visible_models!(), " AND m.id = $3"))
            .bind(i64::from(who.is_admin))
            .bind(who.id)
            .bind(id)
            .fetch_all(&self.pool)
            .await?;
        self.with_uses(rows)
            .await?
            .pop()
            .ok_or_else(|| StoreError::NotFound("no such model".into()))
    }

    /// Whether `who` may use the uploaded file with this content hash.
    pub async fn may_use_upload(&self, who: &Experimenter, hash: &str) -> Result<bool, StoreError> {
        let row = sqlx::query(concat!(visible_models!(), " AND m.blake3 = $3 LIMIT 1"))
            .bind(i64::from(who.is_admin))
            .bind(who.id)
            .bind(hash)
            .fetch_optional(&self.pool)
            .await?;
        Ok(row.is_some())
    }

    /// What a recipe's `upload:<name>` names for `who`: their own model of that name,
    /// else the one visible model of that name (several: which one is ambiguous).
    pub async fn model_by_name(&self, who: &Experimenter, name: &str) -> Result<UploadedModel, StoreError> {
        let all = self.visible_models(who).await?;
        if let Some(own) = all.iter().find(|m| m.name == name && m.owner_id == Some(who.id)) {
            return Ok(own.clone());
        }
        let mut named: Vec<&UploadedModel> = all.iter().filter(|m| m.name == name).collect();
        match named.len() {
            0 => Err(StoreError::NotFound(format!(
                "no uploaded model named {:?} that you may use",
                super::cut(name, 60)
            ))),
            1 => Ok(named.remove(0).clone()),
            _ => Err(StoreError::Conflict(format!(
                "several models you may use are named {name:?}; upload your own copy under this name"
            ))),
        }
    }

    /// Records an upload under `owner`. A name the owner already uses is
    /// [`StoreError::Conflict`] unless `replace`, which points the name at the new file,
    /// and is refused while a study uses the old one (it keeps its file and hash).
    pub async fn add_model(&self, owner: Option<i64>, m: &NewModel<'_>, replace: bool) -> Result<i64, StoreError> {
        check_model_name(m.name)?;
        let existing: Option<i64> = sqlx::query_scalar(
            "SELECT id FROM uploaded_models WHERE name = $1 AND \
             ((owner_id IS NULL AND $2 IS NULL) OR owner_id = $2)",
        )
        .bind(m.name)
        .bind(owner)
        .fetch_optional(&self.pool)
        .await?;
        let taken = || {
            format!(
                "you already have a model named {:?}: replace it, or upload under another name",
                m.name
            )
        };
        if let Some(id) = existing {
            if !replace {
                return Err(StoreError::Conflict(taken()));
            }
            let used: i64 = sqlx::query_scalar("SELECT COUNT(*) FROM study_uploaded_models WHERE model_id = $1")
                .bind(id)
                .fetch_one(&self.pool)
                .await?;
            if used > 0 {
                return Err(StoreError::Conflict(format!(
                    "the model {:?} is used by a study and cannot be replaced: upload under another name",
                    m.name
                )));
            }
        }
        self.record_model(existing, owner, m, taken).await
    }

    /// Writes the upload's record: a replacement (`existing`) keeps the record, and its
    /// id, and points it at the new file. A record deleted since the caller looked
    /// (`existing` no longer there) leaves the name free, so the upload becomes a new
    /// record rather than an error; a name an owner took meanwhile is
    /// [`StoreError::Conflict`]. (Owner-less uploads, `diaphane models add` without an
    /// account, are not unique by name in the database: `UNIQUE (owner_id, name)` lets
    /// NULL owners repeat, so only `add_model`'s look-up guards them.)
    async fn record_model(
        &self,
        existing: Option<i64>,
        owner: Option<i64>,
        m: &NewModel<'_>,
        taken: impl Fn() -> String,
    ) -> Result<i64, StoreError> {
        let bind = |sql: &'static str| {
            sqlx::query_scalar::<_, i64>(sql)
                .bind(owner)
                .bind(m.name)
                .bind(m.blake3)
                .bind(m.bytes)
                .bind(m.vertices)
                .bind(m.triangles)
                .bind(m.meshes)
                .bind(m.ignored)
                .bind(now_rfc3339())
        };
        if let Some(id) = existing {
            let replaced = bind(
                "UPDATE uploaded_models SET owner_id = $1, name = $2, blake3 = $3, bytes = $4, vertices = $5, \
                 triangles = $6, meshes = $7, ignored = $8, created_at = $9 WHERE id = $10 RETURNING id",
            )
            .bind(id)
            .fetch_optional(&self.writes)
            .await;
            if let Some(id) = conflict_if_taken(replaced, &taken)? {
                return Ok(id);
            }
        }
        let inserted = bind(
            "INSERT INTO uploaded_models (owner_id, name, blake3, bytes, vertices, triangles, meshes, ignored, \
             created_at) VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9) RETURNING id",
        )
        .fetch_one(&self.writes)
        .await;
        conflict_if_taken(inserted, taken)
    }

    /// Deletes an uploaded model: its owner or an administrator, and only while no
    /// study uses it. Answers whether another record still holds the same file (then
    /// the file stays).
    pub async fn delete_model(&self, who: &Experimenter, id: i64) -> Result<(String, bool), StoreError> {
        let m = self.visible_model(who, id).await?;
        if !(who.is_admin || m.owner_id == Some(who.id)) {
            return Err(StoreError::NotFound("no such model".into()));
        }
        if !m.used_by.is_empty() {
            return Err(StoreError::Conflict(format!(
                "the model {:?} is used by {} and cannot be deleted",
                m.name,
                m.used_by.join(", ")
            )));
        }
        let deleted = sqlx::query(
            "DELETE FROM uploaded_models WHERE id = $1 AND NOT EXISTS \
             (SELECT 1 FROM study_uploaded_models WHERE model_id = $1)",
        )
        .bind(id)
        .execute(&self.writes)
        .await?;
        if deleted.rows_affected() == 0 {
            return Err(StoreError::Conflict(format!(
                "the model {:?} is now used by a study and cannot be deleted",
                m.name
            )));
        }
        let shared: i64 = sqlx::query_scalar("SELECT COUNT(*) FROM uploaded_models WHERE blake3 = $1")
            .bind(&m.blake3)
            .fetch_one(&self.pool)
            .await?;
        Ok((m.blake3, shared > 0))
    }

    /// The uploaded models a package's files name, each checked visible to `who`:
    /// a package may use only uploads its importer may use. Returns their ids.
    pub async fn uploads_of_package(
        &self,
        who: &Experimenter,
        package: &diaphane_generator::StudyPackage,
    ) -> Result<Vec<i64>, StoreError> {
        let visible = self.visible_models(who).await?;
        let mut ids = Vec::new();
        for info in &package.models {
            if !info.file.starts_with("models/uploads/") {
                continue;
            }
            let hash = upload_hash(&info.file)
                .ok_or_else(|| StoreError::Invalid(format!("models: {:?} is no uploaded model's file", info.file)))?;
            let m = visible.iter().find(|m| m.blake3 == hash).ok_or_else(|| {
                StoreError::Invalid(format!(
                    "models: {:?} ({}) is no uploaded model you may use",
                    info.name, info.file
                ))
            })?;
            if !ids.contains(&m.id) {
                ids.push(m.id);
            }
        }
        Ok(ids)
    }

    /// Records that study `slug` uses these uploaded models.
    pub async fn link_uploads(&self, slug: &str, ids: &[i64]) -> Result<(), StoreError> {
        if ids.is_empty() {
            return Ok(());
        }
        let study: i64 = sqlx::query_scalar("SELECT id FROM studies WHERE slug = $1")
            .bind(slug)
            .fetch_one(&self.pool)
            .await?;
        for id in ids {
            sqlx::query(
                "INSERT INTO study_uploaded_models (study_id, model_id) VALUES ($1, $2) \
                 ON CONFLICT (study_id, model_id) DO NOTHING",
            )
            .bind(study)
            .bind(id)
            .execute(&self.writes)
            .await?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_and_upload_paths_at_their_edges() {
        for ok in ["a", "bunny-scan", "my_model_2", &"x".repeat(MAX_MODEL_NAME)] {
            assert!(check_model_name(ok).is_ok(), "{ok}");
        }
        for bad in ["", "Bunny", "a b", "../x", "a/b", "é", &"x".repeat(MAX_MODEL_NAME + 1)] {
            assert!(check_model_name(bad).is_err(), "{bad}");
        }
        let h = "a".repeat(64);
        assert_eq!(upload_hash(&upload_file(&h)), Some(h.as_str()));
        assert_eq!(upload_hash("models/uploads/../x.obj"), None);
        assert_eq!(upload_hash(&format!("models/uploads/{}.obj", "A".repeat(64))), None);
        assert_eq!(upload_hash("models/bunny.obj"), None);
    }

    /// The race `add_model` met: the record it found was deleted before its UPDATE. The
    /// name is free then, and the upload becomes a new record (before: RowNotFound, a
    /// 500); a name taken again meanwhile is a conflict, not a second record.
    #[tokio::test]
    async fn a_replacement_whose_record_was_deleted_meanwhile_is_a_new_record() {
        let dir = tempfile::tempdir().unwrap();
        let store = Store::open(&format!("sqlite://{}", dir.path().join("m.db").display()))
            .await
            .unwrap();
        let h = "b".repeat(64);
        let m = NewModel {
            name: "scan",
            blake3: &h,
            bytes: 10,
            vertices: 3,
            triangles: 1,
            meshes: 1,
            ignored: "[]",
        };
        let owner = Some(store.create_experimenter("e@example.org", "x", false).await.unwrap().id);
        let taken = || "taken".to_string();
        let gone = 4242;
        let id = store.record_model(Some(gone), owner, &m, taken).await.unwrap();
        assert_ne!(id, gone);
        let named: Vec<i64> = sqlx::query_scalar("SELECT id FROM uploaded_models WHERE name = 'scan'")
            .fetch_all(&store.pool)
            .await
            .unwrap();
        assert_eq!(named, [id]);
        // The same owner's name, taken by then: refused, and still one record.
        let again = store.record_model(Some(gone + 1), owner, &m, taken).await;
        assert!(
            matches!(again, Err(StoreError::Conflict(ref t)) if t == "taken"),
            "{again:?}"
        );
        // A live replacement keeps its id.
        assert_eq!(store.record_model(Some(id), owner, &m, taken).await.unwrap(), id);
    }
}
