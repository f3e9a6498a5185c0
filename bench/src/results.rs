//! `diaphane bench results`: the dashboard's results page for a study of a million
//! trials, on a real database: the study's trials gathered from the store
//! (`Store::analysis_dataset`), the statistics (`Dataset::report`), and the whole page
//! as a browser gets it (`GET /admin/studies/{slug}/results` through the router, logged
//! in), each timed on its own. `bench analysis` times the same statistics from memory
//! and from `trials.csv`; this is the database's side of it.

use std::path::Path;
use std::sync::Arc;
use std::time::Instant;

use anyhow::{Context, Result, bail};
use axum::body::Body;
use axum::http::{Request, header};
use diaphane_generator::StudyPackage;
use diaphane_renderer::accuracy::median;
use diaphane_server::store::{NewTrial, Store, StudyStatus, TrialScores};
use diaphane_study::analysis::Options;
use serde::Serialize;
use tower::ServiceExt;

use crate::ingest::{app_state, join};

/// Trials per synthetic participant (about a real session's).
const TRIALS_PER_PARTICIPANT: usize = 40;

/// Participants filled at once: enough to keep the trial writer's batches full.
const FILLERS: usize = 128;

#[derive(Clone, Debug, Serialize)]
pub struct ResultsCase {
    pub backend: String,
    pub trials: usize,
    pub participants: usize,
    /// Filling the database through the trial path (not part of the page's time).
    pub fill_s: f64,
    pub runs: usize,
    /// Medians of `runs`, ms.
    pub gather_ms: f64,
    pub report_ms: f64,
    /// The first visit: the results cache is empty, so it reads every trial.
    pub page_cold_ms: f64,
    /// Later visits with nothing changed (median of `runs`).
    pub page_ms: f64,
    pub page_bytes: usize,
    /// The visit after one more participant's trials were stored.
    pub page_after_trials_ms: f64,
    /// From that visit until the mixed models of the new data were fitted.
    pub mixed_refresh_ms: f64,
    /// The visit after a participant was excluded.
    pub page_after_exclusion_ms: f64,
}

/// The value of the synthetic trial `i` of a participant: what `bench analysis` draws,
/// so that the report is like a real study's.
fn synthetic_trial(
    participant: usize,
    i: usize,
    uniform: &mut impl FnMut() -> f64,
    package: &StudyPackage,
) -> NewTrial {
    let (part, scores) = match i % TRIALS_PER_PARTICIPANT {
        0..=15 => {
            let tilt = 60.0 * (uniform() - 0.5);
            let slant = 30.0 * (uniform() - 0.5);
            (
                "shape",
                TrialScores {
                    angle_error_deg: Some(40.0 * uniform()),
                    tilt_error_deg: Some(tilt),
                    slant_error_deg: Some(slant),
                    ..TrialScores::default()
                },
            )
        }
        16..=31 => (
            "depth",
            TrialScores {
                depth_error: Some(i64::from(uniform() < 0.2)),
                ..TrialScores::default()
            },
        ),
        _ => (
            "text",
            TrialScores {
                text_error: Some(i64::from(uniform() < 0.05)),
                ..TrialScores::default()
            },
        ),
    };
    let model = &package.models[(i / 10) % package.models.len()].name;
    NewTrial {
        idempotency_key: format!("bench-results-{participant:08}-{i:03}"),
        trial_key: format!("bench:{i}"),
        part: part.into(),
        scene_id: format!("bench-{i}"),
        model: model.clone(),
        method: String::new(),
        practice: false,
        response: "{}".into(),
        time_ms: 800.0 + 4000.0 * uniform() * uniform(),
        scores,
        stimulus_hash: "0".repeat(64),
        renderer_version: diaphane_renderer::VERSION.into(),
        position: i as i64 + 1,
        gauge_start_deg: None,
        attention_check: false,
        signals: Default::default(),
    }
}

/// Fills `store` with `participants` registered participants of the package's study and
/// their trials, through the trial path the server uses (group commit), `FILLERS` at a
/// time.
async fn fill(store: &Store, package: &StudyPackage, first: usize, participants: usize) -> Result<()> {
    let next = Arc::new(std::sync::atomic::AtomicUsize::new(first));
    let mut tasks = Vec::new();
    for filler in 0..FILLERS {
        let (store, next, package) = (store.clone(), next.clone(), package.clone());
        tasks.push(tokio::spawn(async move {
            let mut state = 0x9e37_79b9_7f4a_7c15u64 ^ (filler as u64);
            let mut uniform = move || {
                state = state
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                ((state >> 11) as f64) / ((1u64 << 53) as f64)
            };
            loop {
                let n = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                if n >= first + participants {
                    return Ok::<_, anyhow::Error>(());
                }
                let p = store.join(&package.slug, &join()).await?.participant().clone();
                store.consent(p.id).await?;
                store.register(p.id, 30, "prefer-not-to-say").await?;
                for i in 0..TRIALS_PER_PARTICIPANT {
                    let t = synthetic_trial(n, i, &mut uniform, &package);
                    if store.insert_trial_if_registered(p.id, &t).await?.is_none() {
                        bail!("a synthetic trial was not stored");
                    }
                }
                if n % 2500 == 0 && participants > 1 {
                    eprintln!("  … {} of {participants} participants", n - first);
                }
            }
        }));
    }
    for t in tasks {
        t.await??;
    }
    Ok(())
}

/// Runs the benchmark on `database`, which must not hold the package's study yet.
pub async fn bench_results(
    database: &str,
    package: &StudyPackage,
    models: Arc<diaphane_renderer::ModelRoot>,
    trials: usize,
    runs: usize,
    scratch: &Path,
) -> Result<ResultsCase> {
    if package.models.is_empty() {
        bail!("the package has no models");
    }
    let store = Store::open(database).await?;
    let backend = format!("{:?}", store.backend()).to_lowercase();
    store
        .import(package)
        .await
        .context("importing the benchmark's study (use an empty database)")?;
    store.set_status(&package.slug, StudyStatus::Open).await?;
    let participants = trials.div_ceil(TRIALS_PER_PARTICIPANT);
    eprintln!("filling {backend} with {participants} participants' trials …");
    let start = Instant::now();
    fill(&store, package, 0, participants)
        .await
        .context("filling the database")?;
    let fill_s = start.elapsed().as_secs_f64();
    let stored = store.trials_stored().await.context("counting the stored trials")?;
    if stored != (participants * TRIALS_PER_PARTICIPANT) as i64 {
        bail!("{stored} trials stored, not {}", participants * TRIALS_PER_PARTICIPANT);
    }
    eprintln!("  {stored} trials in {fill_s:.0} s");

    // An admin's session, as a login makes it.
    let who = store
        .create_experimenter("bench@example.org", "not-a-password-hash", true)
        .await?;
    let token = diaphane_server::auth::new_token();
    store
        .create_session(
            who.id,
            &diaphane_server::auth::token_hash(&token),
            &diaphane_server::auth::new_token(),
            diaphane_server::store::unix_now() + 3600,
        )
        .await?;
    let state = app_state(&store, models, scratch)?;
    let router = diaphane_server::http::router(state);
    let study = store.study(&package.slug).await?;

    let (mut gather, mut report, mut page) = (Vec::new(), Vec::new(), Vec::new());
    let mut page_bytes = 0;
    let get_page = |expected: i64| {
        let router = router.clone();
        let (slug, token) = (package.slug.clone(), token.clone());
        async move {
            let start = Instant::now();
            let response = router
                .oneshot(
                    Request::get(format!("/admin/studies/{slug}/results"))
                        .header(
                            header::COOKIE,
                            format!("{}={token}", diaphane_server::http::admin::SESSION_COOKIE),
                        )
                        .body(Body::empty())?,
                )
                .await?;
            let status = response.status();
            let body = axum::body::to_bytes(response.into_body(), usize::MAX).await?;
            let ms = start.elapsed().as_secs_f64() * 1e3;
            if !status.is_success() {
                bail!("the results page answered {status}");
            }
            let html = String::from_utf8_lossy(&body);
            if !html.contains(&format!("<p id=\"trial-count\">{expected} trials analysed")) {
                bail!("the results page does not say that it analysed the {expected} trials");
            }
            Ok::<_, anyhow::Error>((ms, body.len()))
        }
    };
    // The first visit fills the results cache (a full read), and its mixed models are
    // fitted in the background: waited for, so that the visits below are "unchanged".
    let (page_cold_ms, _) = get_page(stored).await.context("the first visit")?;
    store
        .cached_report_complete(&study, &Options::default())
        .await
        .context("the first mixed fit")?;
    for _ in 0..runs.max(1) {
        let start = Instant::now();
        let data = store.analysis_dataset(&study, false).await?;
        gather.push(start.elapsed().as_secs_f64() * 1e3);
        let start = Instant::now();
        let r = data.report(&Options::default())?;
        report.push(start.elapsed().as_secs_f64() * 1e3);
        if r.summaries.is_empty() || r.trials != stored as u64 {
            bail!(
                "the report of {stored} stored trials analysed {} and has {} summaries",
                r.trials,
                r.summaries.len()
            );
        }
        let (ms, bytes) = get_page(stored).await.context("a visit with nothing changed")?;
        page.push(ms);
        page_bytes = bytes;
    }
    // A change: one more participant's trials, then a visit, then the new mixed fit.
    fill(&store, package, participants, 1)
        .await
        .context("one more participant")?;
    let now_stored = store.trials_stored().await?;
    let (page_after_trials_ms, _) = get_page(now_stored).await?;
    let start = Instant::now();
    store.cached_report_complete(&study, &Options::default()).await?;
    let mixed_refresh_ms = start.elapsed().as_secs_f64() * 1e3;
    // An exclusion: the first participant's trials leave the statistics.
    let first: i64 = store
        .participants_overview(study.id, diaphane_server::store::unix_now())
        .await?
        .first()
        .map(|p| p.id)
        .context("a participant")?;
    store
        .set_excluded(first, Some("benchmark"))
        .await
        .context("the exclusion")?;
    let (page_after_exclusion_ms, _) = get_page(now_stored - TRIALS_PER_PARTICIPANT as i64).await?;
    store.close().await;
    Ok(ResultsCase {
        backend,
        trials: stored as usize,
        participants,
        fill_s,
        runs: runs.max(1),
        gather_ms: median(gather),
        report_ms: median(report),
        page_cold_ms,
        page_ms: median(page),
        page_bytes,
        page_after_trials_ms,
        mixed_refresh_ms,
        page_after_exclusion_ms,
    })
}

pub fn markdown(cases: &[ResultsCase]) -> String {
    let mut s = String::from(
        "| database | trials | participants | runs | full read from the store ms | full report ms | first visit (cache empty) ms | visit, nothing changed ms | visit after +40 trials ms | mixed models refreshed after ms | visit after an exclusion ms | page KiB | filling it |\n|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n",
    );
    for c in cases {
        s.push_str(&format!(
            "| {} | {} | {} | {} | {:.0} | {:.0} | {:.0} | {:.0} | {:.0} | {:.0} | {:.0} | {:.0} | {:.1} s |\n",
            c.backend,
            c.trials,
            c.participants,
            c.runs,
            c.gather_ms,
            c.report_ms,
            c.page_cold_ms,
            c.page_ms,
            c.page_after_trials_ms,
            c.mixed_refresh_ms,
            c.page_after_exclusion_ms,
            c.page_bytes as f64 / 1024.0,
            c.fill_s
        ));
    }
    s
}
