//! Rendering every stimulus of a study ahead of its participants, with the layer
//! strategies measured first.

use super::*;

/// What [`prerender`] reports as it goes.
pub enum Progress<'a> {
    /// A layer strategy measured for the kind of `spec` (and saved in the store).
    Strategy {
        spec: &'a SceneSpec,
        choice: &'a StrategyChoice,
    },
    Stimulus(Prerendered<'a>),
}

/// One stimulus rendered (or found cached) by [`prerender`].
pub struct Prerendered<'a> {
    pub index: usize,
    pub total: usize,
    pub spec: &'a SceneSpec,
    /// None when it was in the cache already.
    pub render_ms: Option<f64>,
}

/// Why a study could not be prerendered.
#[derive(Debug, thiserror::Error)]
pub enum PrerenderError {
    #[error(transparent)]
    Store(#[from] crate::store::StoreError),
    #[error(transparent)]
    Plan(#[from] diaphane_study::plan::PlanError),
    #[error(transparent)]
    Worker(#[from] WorkerError),
    #[error("stimulus {hash}: {error:?}")]
    Stimulus { hash: String, error: StimulusError },
}

/// Renders every stimulus of every cell of the study into the cache (so that no
/// participant waits for a render), each one recorded in the store's stimuli table;
/// `progress` hears of each. Returns how many there are.
pub async fn prerender(
    store: &crate::store::Store,
    slug: &str,
    models: Arc<ModelRoot>,
    cache: PathBuf,
    stimuli_store: Option<StimulusStore>,
    engine: EngineChoice,
    mut progress: impl FnMut(Progress<'_>),
) -> Result<usize, PrerenderError> {
    let study = store.study(slug).await?;
    let package = study.package.clone();
    let planning = models.clone();
    let stimuli = tokio::task::spawn_blocking(move || diaphane_study::plan::every_stimulus(&package, &planning))
        .await
        .map_err(|e| WorkerError::Thread(e.to_string()))??;
    let worker = RenderWorker::start_with_store(models, cache, stimuli_store, 4, engine)?;
    // Strategy choices first (kept in the store), so that neither these renders nor a
    // participant's ever wait for a measurement.
    worker.remember_strategies(store.strategy_choices().await?);
    for (hash, spec) in &stimuli {
        let choice = worker.calibrate(spec).await.map_err(|error| PrerenderError::Stimulus {
            hash: hash.clone(),
            error,
        })?;
        if let Some(c) = choice {
            store.save_strategy_choice(&c).await?;
            progress(Progress::Strategy { spec, choice: &c });
        }
    }
    let total = stimuli.len();
    for (index, (hash, spec)) in stimuli.iter().enumerate() {
        store.remember_stimulus(hash, spec).await?;
        let cached = worker.is_kept(hash).await;
        let start = std::time::Instant::now();
        worker.get(hash, spec).await.map_err(|error| PrerenderError::Stimulus {
            hash: hash.clone(),
            error,
        })?;
        progress(Progress::Stimulus(Prerendered {
            index,
            total,
            spec,
            render_ms: (!cached).then(|| start.elapsed().as_secs_f64() * 1e3),
        }));
    }
    Ok(total)
}
