//! Where rendered stimuli are kept for every process that serves them: a
//! [`StimulusStore`], chosen by `--stimulus-store URL`.
//!
//! - `file://DIR`: PNGs (and their manifests) in a directory, as the render cache has
//!   always kept them; the default, with DIR the `--cache` directory.
//! - `postgres`: the study database's `stored_stimuli` table (the PNG as `bytea`), so
//!   that every process on that database shares one store (SQLite keeps the file store:
//!   it has one machine anyway).
//! - `s3://BUCKET/PREFIX`: S3-compatible object storage through the `object_store`
//!   crate (AWS, MinIO, R2, moto…; credentials, region and endpoint from the usual
//!   `AWS_*` variables, `AWS_ENDPOINT_URL` and `AWS_ALLOW_HTTP=true` for a local server).
//!
//! A stimulus is named by its content hash and never changes, so a store needs no
//! invalidation, and any store can have a memory and a disk cache in front of it (the
//! render worker keeps both). It is written once: a second writer of the same hash finds
//! it present and writes nothing (the file and S3 stores check first, and two writers
//! racing past the check write the same bytes; Postgres inserts `ON CONFLICT DO
//! NOTHING`). The PNG is written after its manifest, so a PNG present is always complete
//! with its manifest.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use axum::body::Bytes;
use diaphane_renderer::files::write_atomically;
use futures_util::StreamExt;
use object_store::ObjectStore;

use crate::store::Store;

/// Why the store could not do what was asked.
#[derive(Debug, thiserror::Error)]
pub enum StimulusStoreError {
    #[error("the stimulus store URL {0:?}: {1}")]
    Url(String, String),
    #[error("{0:?} is not a stimulus hash (64 lowercase hexadecimal digits)")]
    BadHash(String),
    #[error("the stimulus store {store}: {message}")]
    Io { store: String, message: String },
}

/// A stimulus store (see the module's notes). Cheap to clone.
#[derive(Clone)]
pub enum StimulusStore {
    File(PathBuf),
    Database(Store),
    Object {
        store: Arc<dyn ObjectStore>,
        prefix: object_store::path::Path,
        url: String,
    },
}

/// A stimulus the store holds, for `diaphane stimuli gc`.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct StoredStimulus {
    pub hash: String,
    pub bytes: u64,
}

/// Whether `s` can name a stimulus: a blake3 hash in lowercase hex (also what keeps a
/// caller's string out of paths and object keys).
pub fn is_stimulus_hash(s: &str) -> bool {
    s.len() == 64 && s.bytes().all(|b| b.is_ascii_digit() || (b'a'..=b'f').contains(&b))
}

fn check(hash: &str) -> Result<(), StimulusStoreError> {
    if is_stimulus_hash(hash) {
        Ok(())
    } else {
        Err(StimulusStoreError::BadHash(crate::store::cut(hash, 80)))
    }
}

/// A whole PNG: the signature first and the IEND chunk last (a file cut short by a crash
/// is neither).
pub fn is_whole_png(bytes: &[u8]) -> bool {
    bytes.len() > 8 && bytes.starts_with(b"\x89PNG\r\n\x1a\n") && bytes.ends_with(b"IEND\xaeB`\x82")
}

impl StimulusStore {
    /// The store `url` names. `postgres` needs `database` to be on Postgres.
    pub fn open(url: &str, database: &Store) -> Result<StimulusStore, StimulusStoreError> {
        StimulusStore::open_with(url, database, &[])
    }

    /// [`StimulusStore::open`] with S3 settings given here rather than in `AWS_*`
    /// variables (`aws_endpoint`, `aws_allow_http`…, as object_store names them), which
    /// override the environment's.
    pub fn open_with(
        url: &str,
        database: &Store,
        s3_config: &[(String, String)],
    ) -> Result<StimulusStore, StimulusStoreError> {
        let bad = |why: &str| StimulusStoreError::Url(url.to_string(), why.to_string());
        if let Some(dir) = url.strip_prefix("file://") {
            if dir.is_empty() {
                return Err(bad("file:// needs a directory, e.g. file://data/stimuli"));
            }
            return Ok(StimulusStore::File(PathBuf::from(dir)));
        }
        if url == "postgres" {
            if database.backend() != crate::store::Backend::Postgres {
                return Err(bad(
                    "the postgres store is the study database's, and this database is SQLite: keep the file store (the default)",
                ));
            }
            return Ok(StimulusStore::Database(database.clone()));
        }
        if let Some(rest) = url.strip_prefix("s3://") {
            let (bucket, prefix) = rest.split_once('/').unwrap_or((rest, ""));
            if bucket.is_empty() {
                return Err(bad("s3:// needs a bucket, e.g. s3://my-bucket/stimuli"));
            }
            let mut builder = object_store::aws::AmazonS3Builder::from_env().with_bucket_name(bucket);
            for (key, value) in s3_config {
                let key: object_store::aws::AmazonS3ConfigKey =
                    key.parse().map_err(|e: object_store::Error| bad(&e.to_string()))?;
                builder = builder.with_config(key, value);
            }
            let store = builder.build().map_err(|e| bad(&e.to_string()))?;
            return Ok(StimulusStore::Object {
                store: Arc::new(store),
                prefix: object_store::path::Path::from(prefix.trim_matches('/')),
                url: url.to_string(),
            });
        }
        Err(bad("use file://DIR, postgres or s3://BUCKET/PREFIX"))
    }

    /// What the store is, for logs and reports (no secret: S3 credentials come from the
    /// environment, not the URL).
    pub fn describe(&self) -> String {
        match self {
            StimulusStore::File(dir) => format!("file://{}", dir.display()),
            StimulusStore::Database(_) => "postgres (the study database's stored_stimuli)".into(),
            StimulusStore::Object { url, .. } => url.clone(),
        }
    }

    /// Whether this is the file store in `dir`: then a disk cache in `dir` would only be
    /// the store again.
    pub fn is_dir(&self, dir: &Path) -> bool {
        matches!(self, StimulusStore::File(d) if d == dir)
    }

    fn io(&self, e: impl std::fmt::Display) -> StimulusStoreError {
        StimulusStoreError::Io {
            store: self.describe(),
            message: e.to_string(),
        }
    }

    fn key(prefix: &object_store::path::Path, hash: &str, ext: &str) -> object_store::path::Path {
        let name = format!("{hash}.{ext}");
        if prefix.as_ref().is_empty() {
            object_store::path::Path::from(name)
        } else {
            prefix.child(name)
        }
    }

    /// The PNG of `hash`, if the store holds it whole.
    pub async fn get(&self, hash: &str) -> Result<Option<Bytes>, StimulusStoreError> {
        check(hash)?;
        let bytes = match self {
            StimulusStore::File(dir) => match tokio::fs::read(dir.join(format!("{hash}.png"))).await {
                Ok(b) => Some(Bytes::from(b)),
                Err(e) if e.kind() == std::io::ErrorKind::NotFound => None,
                Err(e) => return Err(self.io(e)),
            },
            StimulusStore::Database(db) => db.stored_stimulus(hash).await.map_err(|e| self.io(e))?.map(Bytes::from),
            StimulusStore::Object { store, prefix, .. } => match store.get(&Self::key(prefix, hash, "png")).await {
                Ok(r) => Some(r.bytes().await.map_err(|e| self.io(e))?),
                Err(object_store::Error::NotFound { .. }) => None,
                Err(e) => return Err(self.io(e)),
            },
        };
        // A torn file (a crash mid-write of an older version) is as good as absent: the
        // caller renders it again and the write replaces it.
        Ok(bytes.filter(|b| is_whole_png(b)))
    }

    /// Keeps `png` (with its `manifest`, JSON) under `hash`, unless the store holds it
    /// already: true when this call wrote it.
    pub async fn put(&self, hash: &str, png: &[u8], manifest: &[u8]) -> Result<bool, StimulusStoreError> {
        check(hash)?;
        if !is_whole_png(png) {
            return Err(self.io(format!("refusing to keep {hash}: not a whole PNG")));
        }
        match self {
            StimulusStore::File(dir) => {
                let path = dir.join(format!("{hash}.png"));
                if tokio::fs::read(&path).await.is_ok_and(|b| is_whole_png(&b)) {
                    return Ok(false);
                }
                let (dir, png, manifest) = (dir.clone(), png.to_vec(), manifest.to_vec());
                let hash = hash.to_string();
                tokio::task::spawn_blocking(move || -> Result<(), String> {
                    std::fs::create_dir_all(&dir).map_err(|e| e.to_string())?;
                    write_atomically(&dir.join(format!("{hash}.json")), &manifest).map_err(|e| e.to_string())?;
                    write_atomically(&dir.join(format!("{hash}.png")), &png).map_err(|e| e.to_string())
                })
                .await
                .map_err(|e| self.io(e))?
                .map_err(|e| self.io(e))?;
                Ok(true)
            }
            StimulusStore::Database(db) => db.store_stimulus(hash, png, manifest).await.map_err(|e| self.io(e)),
            StimulusStore::Object { store, prefix, .. } => {
                let png_key = Self::key(prefix, hash, "png");
                match store.head(&png_key).await {
                    Ok(_) => return Ok(false),
                    Err(object_store::Error::NotFound { .. }) => {}
                    Err(e) => return Err(self.io(e)),
                }
                store
                    .put(&Self::key(prefix, hash, "json"), manifest.to_vec().into())
                    .await
                    .map_err(|e| self.io(e))?;
                store.put(&png_key, png.to_vec().into()).await.map_err(|e| self.io(e))?;
                Ok(true)
            }
        }
    }

    /// The manifest kept with `hash` (how it was rendered: the path, layers, times).
    pub async fn manifest(&self, hash: &str) -> Result<Option<Vec<u8>>, StimulusStoreError> {
        check(hash)?;
        match self {
            StimulusStore::File(dir) => match tokio::fs::read(dir.join(format!("{hash}.json"))).await {
                Ok(b) => Ok(Some(b)),
                Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
                Err(e) => Err(self.io(e)),
            },
            StimulusStore::Database(db) => db.stored_stimulus_manifest(hash).await.map_err(|e| self.io(e)),
            StimulusStore::Object { store, prefix, .. } => match store.get(&Self::key(prefix, hash, "json")).await {
                Ok(r) => Ok(Some(r.bytes().await.map_err(|e| self.io(e))?.to_vec())),
                Err(object_store::Error::NotFound { .. }) => Ok(None),
                Err(e) => Err(self.io(e)),
            },
        }
    }

    /// Every stimulus the store holds (its PNG), in hash order.
    pub async fn list(&self) -> Result<Vec<StoredStimulus>, StimulusStoreError> {
        let mut out = Vec::new();
        match self {
            StimulusStore::File(dir) => {
                let mut entries = match tokio::fs::read_dir(dir).await {
                    Ok(e) => e,
                    Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(out),
                    Err(e) => return Err(self.io(e)),
                };
                while let Some(e) = entries.next_entry().await.map_err(|e| self.io(e))? {
                    let name = e.file_name();
                    let Some(hash) = name.to_str().and_then(|n| n.strip_suffix(".png")) else {
                        continue;
                    };
                    if is_stimulus_hash(hash) {
                        let bytes = e.metadata().await.map_err(|e| self.io(e))?.len();
                        out.push(StoredStimulus {
                            hash: hash.to_string(),
                            bytes,
                        });
                    }
                }
            }
            StimulusStore::Database(db) => {
                out = db
                    .stored_stimuli()
                    .await
                    .map_err(|e| self.io(e))?
                    .into_iter()
                    .map(|(hash, bytes)| StoredStimulus { hash, bytes })
                    .collect();
            }
            StimulusStore::Object { store, prefix, .. } => {
                let prefix = (!prefix.as_ref().is_empty()).then_some(prefix);
                let mut listing = store.list(prefix);
                while let Some(meta) = listing.next().await {
                    let meta = meta.map_err(|e| self.io(e))?;
                    let Some(hash) = meta.location.filename().and_then(|n| n.strip_suffix(".png")) else {
                        continue;
                    };
                    if is_stimulus_hash(hash) {
                        out.push(StoredStimulus {
                            hash: hash.to_string(),
                            bytes: meta.size,
                        });
                    }
                }
            }
        }
        out.sort_by(|a, b| a.hash.cmp(&b.hash));
        Ok(out)
    }

    /// Removes `hash` (its PNG first, then its manifest) if the store holds it.
    pub async fn delete(&self, hash: &str) -> Result<(), StimulusStoreError> {
        check(hash)?;
        match self {
            StimulusStore::File(dir) => {
                for ext in ["png", "json"] {
                    match tokio::fs::remove_file(dir.join(format!("{hash}.{ext}"))).await {
                        Ok(()) => {}
                        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
                        Err(e) => return Err(self.io(e)),
                    }
                }
                Ok(())
            }
            StimulusStore::Database(db) => db.delete_stored_stimulus(hash).await.map_err(|e| self.io(e)),
            StimulusStore::Object { store, prefix, .. } => {
                for ext in ["png", "json"] {
                    match store.delete(&Self::key(prefix, hash, ext)).await {
                        Ok(()) | Err(object_store::Error::NotFound { .. }) => {}
                        Err(e) => return Err(self.io(e)),
                    }
                }
                Ok(())
            }
        }
    }
}
