//! The results page's cache (`Store::cached_report`) against a full recomputation
//! (`Store::analysis_dataset` → `Dataset::report`): after seeded random interleavings
//! of trials, exclusions, restores and erasures, on both backends, the two reports are
//! the same JSON, byte for byte, mixed models included; and a visit when nothing
//! changed reads no trial.

use diaphane_server::store::{ErasureReason, Join, NewTrial, Selector, Store, StudyStatus, TrialScores};
use diaphane_study::analysis::{Options, Unit};
use diaphane_testkit::*;

use diaphane_testkit::fuzz::Lcg;

/// A scored trial of part `part` (shape or depth) with seeded values.
fn scored(rng: &mut Lcg, n: u64, part: &str, model: &str) -> NewTrial {
    let shape = part == "shape";
    NewTrial {
        idempotency_key: format!("cache-{n:08}-0123456789abcdef"),
        trial_key: format!("{part}:{model}-{n}"),
        part: part.into(),
        scene_id: format!("{model}-{n}"),
        model: model.into(),
        method: "classic".into(),
        practice: rng.next(20) == 0,
        response: "{}".into(),
        time_ms: 400.0 + 4000.0 * rng.unit(),
        scores: TrialScores {
            angle_error_deg: shape.then(|| 60.0 * rng.unit()),
            slant_error_deg: shape.then(|| 40.0 * rng.unit() - 20.0),
            depth_error: (!shape).then(|| i64::from(rng.next(3) == 0)),
            ..TrialScores::default()
        },
        stimulus_hash: "ab".repeat(32),
        renderer_version: "0".into(),
        position: n as i64,
        gauge_start_deg: None,
        attention_check: rng.next(30) == 0,
        signals: Default::default(),
    }
}

async fn the_cache_equals_a_full_recomputation(url: &str) {
    ensure_models();
    let store = Store::open(url).await.unwrap();
    let package = small_package("cache");
    store.import(&package).await.unwrap();
    store.set_status("cache", StudyStatus::Open).await.unwrap();
    let mut rng = Lcg(2018);
    let mut participants: Vec<i64> = Vec::new();
    let mut excluded: Vec<i64> = Vec::new();
    let mut n = 0u64;
    let models = ["bunny", "adk", "gramicidin"];
    let options = [
        Options::default(),
        Options {
            unit: Unit::Trial,
            by_model: true,
            ..Options::default()
        },
    ];
    for step in 0..60 {
        match rng.next(10) {
            // Someone joins.
            0 | 1 if participants.len() < 24 => {
                let p = store
                    .join_consented(
                        "cache",
                        &Join {
                            external_id: Some(format!("cache-{step}")),
                            ..Join::at(10)
                        },
                    )
                    .await
                    .unwrap()
                    .participant()
                    .id;
                participants.push(p);
            }
            // Excluded, then perhaps restored later.
            2 if !participants.is_empty() => {
                let p = participants[rng.next(participants.len() as u64) as usize];
                store.set_excluded(p, Some("looked away")).await.unwrap();
                excluded.push(p);
            }
            3 if !excluded.is_empty() => {
                let p = excluded.remove(rng.next(excluded.len() as u64) as usize);
                store.set_excluded(p, None).await.unwrap();
            }
            // Erased, with all their trials.
            4 if participants.len() > 3 && rng.next(3) == 0 => {
                let p = participants.remove(rng.next(participants.len() as u64) as usize);
                excluded.retain(|x| *x != p);
                let study = store.study("cache").await.unwrap();
                store
                    .erase(study.id, &Selector::Participant(p), ErasureReason::Ethics, "test")
                    .await
                    .unwrap();
            }
            // Trials, from several participants, interleaved.
            _ if !participants.is_empty() => {
                for _ in 0..1 + rng.next(12) {
                    let p = participants[rng.next(participants.len() as u64) as usize];
                    let part = if rng.next(2) == 0 { "shape" } else { "depth" };
                    let model = models[rng.next(3) as usize];
                    n += 1;
                    let t = scored(&mut rng, n, part, model);
                    // An excluded participant's trial is stored too (the page goes on).
                    store.record_trial(p, &t).await.unwrap();
                }
            }
            _ => continue,
        }
        // Not every step is visited: changes pile up between visits too.
        if rng.next(3) == 0 {
            continue;
        }
        let study = store.study("cache").await.unwrap();
        for o in &options {
            let cached = store.cached_report_complete(&study, o).await.unwrap();
            let full = store.analysis_dataset(&study, o.by_model).await.unwrap();
            match full.report(o) {
                Ok(full) => assert_eq!(
                    serde_json::to_string(&*cached.report).unwrap(),
                    serde_json::to_string(&full).unwrap(),
                    "step {step}, {o:?}"
                ),
                Err(e) => panic!("step {step}: the full report failed: {e:?}"),
            }
        }
    }
    assert!(n > 50, "{n} trials");
    // Nothing changed: nothing is read again.
    let study = store.study("cache").await.unwrap();
    let o = Options::default();
    store.cached_report_complete(&study, &o).await.unwrap();
    let again = store.cached_report(&study, &o).await.unwrap();
    assert_eq!(again.trials_read, 0);
    assert!(!again.mixed_pending && again.mixed_fitted_at.is_some());
}

both_backends!(
    cache_on_sqlite,
    cache_on_postgres,
    the_cache_equals_a_full_recomputation
);
