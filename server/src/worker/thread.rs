//! The render thread: its loop over the lanes, renewing a broken engine, and failing
//! every waiter when it stops.

use super::*;

/// The worker thread's queue while it runs; when the thread ends — by request, or by a
/// panic that escaped — the queue is closed first (nothing more can be sent into it) and
/// then every waiting request is failed, so that none waits for ever.
pub(crate) struct Stopping<'a> {
    pub(crate) shared: &'a Shared,
    pub(crate) lanes: Arc<Lanes<Job>>,
}

impl Drop for Stopping<'_> {
    fn drop(&mut self) {
        self.lanes.close();
        self.shared.fail_pending("the render worker stopped; try again");
    }
}

/// A queued job's answer, or why there is none within [`JOB_TIMEOUT`].
pub(crate) async fn reply_within<T>(
    rx: oneshot::Receiver<Result<T, StimulusError>>,
    what: &str,
) -> Result<T, StimulusError> {
    match tokio::time::timeout(JOB_TIMEOUT, rx).await {
        Ok(Ok(r)) => r,
        Ok(Err(_)) => Err(StimulusError::Failed("the render worker dropped the job".into())),
        Err(_) => Err(StimulusError::Failed(format!("{what} took too long"))),
    }
}

/// Starts a worker thread with its own engine; returns its queue once the engine is
/// started (or why it could not be).
pub(crate) fn spawn_thread(
    shared: &Arc<Shared>,
    models: &Arc<ModelRoot>,
    choice: &EngineChoice,
    queue: usize,
) -> Result<Arc<Lanes<Job>>, WorkerError> {
    let lanes = Arc::new(Lanes::new(queue, STUDIO_QUEUE));
    let (tx, rx) = (lanes.clone(), lanes);
    let (ready_tx, ready_rx) = std::sync::mpsc::channel::<Result<(), diaphane_renderer::RenderError>>();
    let (shared, models, choice) = (shared.clone(), models.clone(), choice.clone());
    let thread_shared = shared.clone();
    let handle = std::thread::Builder::new()
        .name("render-worker".into())
        .spawn(move || {
            let shared = thread_shared;
            // The device is made and used on this thread only.
            let engine = match choice.start_with(shared.chooser.clone()) {
                Ok(e) => e,
                Err(e) => {
                    let _ = ready_tx.send(Err(e));
                    return;
                }
            };
            tracing::info!("render worker on {}", engine.describe());
            let _ = ready_tx.send(Ok(()));
            run(&shared, rx, &models, &choice, engine)
        })
        .map_err(|e| WorkerError::Thread(e.to_string()))?;
    shared
        .threads
        .lock()
        .unwrap_or_else(PoisonError::into_inner)
        .push(handle);
    match ready_rx.recv() {
        Ok(Ok(())) => Ok(tx),
        Ok(Err(e)) => Err(WorkerError::NoGpu(e)),
        Err(_) => Err(WorkerError::Thread("the render worker stopped while starting".into())),
    }
}

/// After a panic or a lost device (the adapter reset or went away), whatever job it was
/// (a stimulus, a studio frame, a measurement), the next job gets a new device; this one
/// fails with the reason. The CPU engine has no device to lose.
pub(crate) fn renew_if_broken(panicked: bool, engine: &mut Engine, choice: &EngineChoice, shared: &Shared) {
    let lost = engine.gpu_renderer().is_some_and(|g| g.is_lost());
    if (panicked || lost) && engine.gpu_renderer().is_some() {
        tracing::warn!(panicked, lost, "starting the GPU renderer afresh");
        match std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            choice.start_with(shared.chooser.clone())
        })) {
            Ok(Ok(e)) => *engine = e,
            Ok(Err(e)) => tracing::error!("making the GPU renderer again: {e}"),
            Err(_) => tracing::error!("making the GPU renderer again panicked"),
        }
    }
}

pub(crate) fn run(
    shared: &Shared,
    lanes: Arc<Lanes<Job>>,
    models: &ModelRoot,
    choice: &EngineChoice,
    mut engine: Engine,
) {
    let stopping = Stopping { shared, lanes };
    while let Some((lane, job)) = stopping.lanes.pop() {
        {
            let mut recent = shared.recent.lock().unwrap_or_else(PoisonError::into_inner);
            if recent.len() >= RECENT_JOBS {
                recent.pop_front();
            }
            recent.push_back((lane, job.name()));
        }
        let (hash, spec) = match job {
            Job::Render { hash, spec } => (hash, spec),
            Job::Measure {
                hash,
                spec,
                remember,
                reply,
            } => {
                let measured = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                    check_limits(&spec)?;
                    measure_spec(
                        &engine,
                        models,
                        &hash,
                        spec.method.map(|m| m.name()).unwrap_or(""),
                        &spec,
                        1,
                    )?
                    .ok_or(Failure::TooDeep)
                }));
                renew_if_broken(measured.is_err(), &mut engine, choice, shared);
                let measured = measured
                    .unwrap_or(Err(Failure::Panic))
                    .map(Arc::new)
                    .map_err(|f| f.to_string());
                if let Ok(m) = &measured
                    && remember
                {
                    shared
                        .measured
                        .lock()
                        .unwrap_or_else(PoisonError::into_inner)
                        .insert(hash, m.clone());
                }
                let _ = reply.send(measured.map_err(StimulusError::Failed));
                continue;
            }
            Job::Calibrate { spec, reply } => {
                let measured = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| -> Result<_, Failure> {
                    check_limits(&spec)?;
                    let scene = Scene::resolve((*spec).clone(), models)?;
                    Ok(engine.measure_strategies(&scene)?)
                }));
                renew_if_broken(measured.is_err(), &mut engine, choice, shared);
                let measured = measured
                    .unwrap_or(Err(Failure::Panic))
                    .map_err(|f| StimulusError::Failed(f.to_string()));
                let _ = reply.send(measured);
                continue;
            }
            Job::Frame { spec, encoding, reply } => {
                let framed = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| -> Result<_, Failure> {
                    check_limits(&spec)?;
                    Ok(stimulus::render_encoded(&spec, models, &engine, encoding)?)
                }));
                renew_if_broken(framed.is_err(), &mut engine, choice, shared);
                let framed = framed
                    .unwrap_or(Err(Failure::Panic))
                    .map(|(bytes, manifest)| Frame {
                        bytes,
                        encoding,
                        manifest,
                    })
                    .map_err(|f| StimulusError::Failed(f.to_string()));
                let _ = reply.send(framed);
                continue;
            }
            Job::Export { spec, dir, reply } => {
                let written = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| -> Result<_, Failure> {
                    check_limits(&spec)?;
                    let scene = Scene::resolve((*spec).clone(), models)?;
                    engine.render_to_dir(&scene, &dir, false)?;
                    Ok(())
                }));
                renew_if_broken(written.is_err(), &mut engine, choice, shared);
                let written = written
                    .unwrap_or(Err(Failure::Panic))
                    .map_err(|f| StimulusError::Failed(f.to_string()));
                let _ = reply.send(written);
                continue;
            }
            Job::Hold(until) => {
                let _ = until.recv();
                continue;
            }
            Job::Exit => {
                tracing::warn!("render worker exiting on request");
                return;
            }
        };
        // A panic in a render (a bug, a lost device) fails this stimulus, answers its
        // waiters and leaves the worker running for the next, with an engine started
        // afresh (the old device may be in any state).
        let rendered = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| -> Result<_, Failure> {
            check_limits(&spec)?;
            Ok(stimulus::render_png(&spec, models, &engine)?)
        }));
        renew_if_broken(rendered.is_err(), &mut engine, choice, shared);
        let result = rendered
            .unwrap_or(Err(Failure::Panic))
            .and_then(|(png, manifest)| {
                // The manifest first: a PNG in the cache always has its manifest beside it.
                let json = serde_json::to_vec_pretty(&manifest)?;
                write_atomically(&shared.cached_path(&hash).with_extension("json"), &json)?;
                write_atomically(&shared.cached_path(&hash), &png)?;
                shared.keep_in_store(&hash, &png, &json);
                Ok(png)
            })
            .map_err(|f| f.to_string());
        match &result {
            Ok(_) => {
                shared.renders.fetch_add(1, Ordering::Relaxed);
                shared
                    .failed
                    .lock()
                    .unwrap_or_else(PoisonError::into_inner)
                    .remove(&hash);
            }
            Err(why) => {
                shared
                    .failed
                    .lock()
                    .unwrap_or_else(PoisonError::into_inner)
                    .insert(hash.clone(), (std::time::Instant::now(), why.clone()));
            }
        }
        let result = result.map(Arc::new).map_err(StimulusError::Failed);
        if let Err(StimulusError::Failed(e)) = &result {
            tracing::warn!(
                "stimulus {hash} failed: {}",
                crate::store::cut(e, crate::store::MAX_LOGGED_CHARS)
            );
        }
        let waiters = shared
            .inflight
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .remove(&hash)
            .unwrap_or_default();
        for w in waiters {
            let _ = w.send(result.clone());
        }
    }
}
