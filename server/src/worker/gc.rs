//! `diaphane stimuli gc`: the stimuli a store holds that no study refers to any more
//! (deleted drafts, regenerated packages), reported before anything is deleted.

use std::collections::BTreeSet;
use std::sync::Arc;

use diaphane_renderer::ModelRoot;

use super::{StimulusStore, StimulusStoreError, StoredStimulus};
use crate::store::{Store, StoreError};

/// What a collection would delete and keep.
#[derive(Debug)]
pub struct Collection {
    /// Stimuli no study refers to, in hash order.
    pub unreferenced: Vec<StoredStimulus>,
    /// Stimuli kept: some study's plan shows them.
    pub kept: usize,
    pub kept_bytes: u64,
    /// The studies whose plans were read (every study of the database, whatever its
    /// status: a closed study's stimuli are still what its results were measured on).
    pub studies: usize,
}

impl Collection {
    pub fn unreferenced_bytes(&self) -> u64 {
        self.unreferenced.iter().map(|s| s.bytes).sum()
    }
}

#[derive(Debug, thiserror::Error)]
pub enum GcError {
    #[error(transparent)]
    Store(#[from] StoreError),
    #[error(transparent)]
    Stimuli(#[from] StimulusStoreError),
    /// A study whose plan cannot be computed (a model missing): its stimuli cannot be
    /// told apart, so nothing is collected.
    #[error(
        "the plan of study {slug:?} cannot be computed ({why}), so which stimuli it refers to is unknown: nothing was deleted"
    )]
    Plan { slug: String, why: String },
}

/// Which stimuli of `stimuli` no study of `store` refers to: every study's every cell is
/// planned (as `study prerender` does) and its hashes kept.
pub async fn survey(store: &Store, stimuli: &StimulusStore, models: Arc<ModelRoot>) -> Result<Collection, GcError> {
    // The store is listed first: a study imported (and prerendered) while the plans are
    // read below has its stimuli in neither list, rather than listed as unreferenced.
    let held = stimuli.list().await?;
    let mut referenced = BTreeSet::new();
    let studies = store.list().await?;
    for s in &studies {
        let package = store.study(&s.slug).await?.package.clone();
        let models = models.clone();
        let hashes = tokio::task::spawn_blocking(move || diaphane_study::plan::every_stimulus(&package, &models))
            .await
            .map_err(|e| GcError::Plan {
                slug: s.slug.clone(),
                why: e.to_string(),
            })?
            .map_err(|e| GcError::Plan {
                slug: s.slug.clone(),
                why: e.to_string(),
            })?;
        referenced.extend(hashes.into_iter().map(|(h, _)| h));
    }
    let mut c = Collection {
        unreferenced: Vec::new(),
        kept: 0,
        kept_bytes: 0,
        studies: studies.len(),
    };
    for s in held {
        if referenced.contains(&s.hash) {
            c.kept += 1;
            c.kept_bytes += s.bytes;
        } else {
            c.unreferenced.push(s);
        }
    }
    Ok(c)
}

/// Deletes what `survey` found unreferenced; how many were deleted.
pub async fn collect(stimuli: &StimulusStore, c: &Collection) -> Result<usize, GcError> {
    for s in &c.unreferenced {
        stimuli.delete(&s.hash).await?;
    }
    Ok(c.unreferenced.len())
}
