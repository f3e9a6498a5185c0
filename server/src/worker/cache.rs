//! What the worker keeps: encoded PNGs in memory (bounded), and whole files on disk.

use std::path::Path;

use diaphane_cache::Lru;

/// The most bytes of PNGs kept in memory (a demo study's 88 stimuli take about 3 MiB).
pub const MEMORY_CACHE_BYTES: usize = 256 << 20;

/// PNGs by hash, at most [`MEMORY_CACHE_BYTES`] of them, the least recently used
/// forgotten first.
pub(super) fn memory_cache() -> Lru<String, axum::body::Bytes> {
    Lru::weighed(MEMORY_CACHE_BYTES, |png| png.len())
}

/// A cached PNG, if it is there and whole (a file cut short by a crash is removed).
pub(super) async fn read_png(path: &Path) -> Option<Vec<u8>> {
    let bytes = tokio::fs::read(path).await.ok()?;
    if super::store::is_whole_png(&bytes) {
        Some(bytes)
    } else {
        let _ = tokio::fs::remove_file(path).await;
        None
    }
}
