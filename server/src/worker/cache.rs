//! What the worker keeps: encoded PNGs in memory (bounded), and whole files on disk.

use std::collections::HashMap;
use std::path::Path;

/// The most bytes of PNGs kept in memory (a demo study's 88 stimuli take about 3 MiB).
pub const MEMORY_CACHE_BYTES: usize = 256 << 20;

/// PNGs by hash, dropping the oldest inserted when full.
#[derive(Default)]
pub(super) struct MemoryCache {
    pub(super) files: HashMap<String, axum::body::Bytes>,
    order: std::collections::VecDeque<String>,
    bytes: usize,
}

impl MemoryCache {
    pub(super) fn insert(&mut self, hash: &str, png: axum::body::Bytes) {
        if png.len() > MEMORY_CACHE_BYTES || self.files.contains_key(hash) {
            return;
        }
        while self.bytes + png.len() > MEMORY_CACHE_BYTES {
            let Some(old) = self.order.pop_front() else { break };
            if let Some(b) = self.files.remove(&old) {
                self.bytes -= b.len();
            }
        }
        self.bytes += png.len();
        self.order.push_back(hash.to_string());
        self.files.insert(hash.to_string(), png);
    }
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
