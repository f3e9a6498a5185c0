//! The `postgres` stimulus store: rendered PNGs in the study database's
//! `stored_stimuli`, shared by every process on it (`worker::StimulusStore`). The table
//! exists on SQLite too, so that both dialects keep one schema, but a SQLite server
//! keeps the file store.

use super::{Result, Store, now_rfc3339};

impl Store {
    /// The PNG stored under `hash`, if any.
    pub async fn stored_stimulus(&self, hash: &str) -> Result<Option<Vec<u8>>> {
        Ok(sqlx::query_scalar("SELECT png FROM stored_stimuli WHERE hash = $1")
            .bind(hash)
            .fetch_optional(&self.pool)
            .await?)
    }

    /// The manifest stored with `hash`, if any.
    pub async fn stored_stimulus_manifest(&self, hash: &str) -> Result<Option<Vec<u8>>> {
        let text: Option<String> = sqlx::query_scalar("SELECT manifest FROM stored_stimuli WHERE hash = $1")
            .bind(hash)
            .fetch_optional(&self.pool)
            .await?;
        Ok(text.map(String::into_bytes))
    }

    /// Stores `png` under `hash` unless a row has it already (a stimulus is written
    /// once; the second writer's insert does nothing): true when this call wrote it.
    pub async fn store_stimulus(&self, hash: &str, png: &[u8], manifest: &[u8]) -> Result<bool> {
        let written = sqlx::query(
            "INSERT INTO stored_stimuli (hash, png, manifest, bytes, stored_at) VALUES ($1, $2, $3, $4, $5) \
             ON CONFLICT (hash) DO NOTHING",
        )
        .bind(hash)
        .bind(png.to_vec())
        .bind(String::from_utf8_lossy(manifest).into_owned())
        .bind(png.len() as i64)
        .bind(now_rfc3339())
        .execute(&self.writes)
        .await?
        .rows_affected();
        Ok(written == 1)
    }

    /// Every stored stimulus with its PNG's size, in hash order.
    pub async fn stored_stimuli(&self) -> Result<Vec<(String, u64)>> {
        let rows: Vec<(String, i64)> = sqlx::query_as("SELECT hash, bytes FROM stored_stimuli ORDER BY hash")
            .fetch_all(&self.pool)
            .await?;
        Ok(rows.into_iter().map(|(h, b)| (h, b.max(0) as u64)).collect())
    }

    pub async fn delete_stored_stimulus(&self, hash: &str) -> Result<()> {
        sqlx::query("DELETE FROM stored_stimuli WHERE hash = $1")
            .bind(hash)
            .execute(&self.writes)
            .await?;
        Ok(())
    }
}
