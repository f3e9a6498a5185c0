//! Assignment and trials on both backends: race-free joins, abandoned and excluded
//! cells reused, resuming, trials stored exactly once.

use diaphane_server::store::{Join, Joined, NewTrial, Store, StoreError, TrialScores};
use diaphane_testkit::*;

/// The committed demo package: 4 test models (4 Latin-square rows) × 4 methods.
fn demo() -> diaphane_generator::StudyPackage {
    let text = std::fs::read_to_string(repo().join("studies/demo/study.json")).unwrap();
    diaphane_generator::StudyPackage::from_json(&text).unwrap()
}

/// Imports the demo package under `slug` and opens it.
async fn open_copy(store: &Store, slug: &str) {
    let mut p = demo();
    p.slug = slug.into();
    store.import(&p).await.unwrap();
    store
        .set_status(slug, diaphane_server::store::StudyStatus::Open)
        .await
        .unwrap();
}

async fn concurrent_joins_fill_cells_evenly(store: &Store) {
    let slug = "concurrent-joins-fill-cells-evenly";
    open_copy(store, slug).await;
    let t0 = 1_000_000;
    let mut tasks = Vec::new();
    for _ in 0..240 {
        let s = store.clone();
        tasks.push(tokio::spawn(async move { s.join(slug, &Join::at(t0)).await }));
    }
    let mut tokens = std::collections::BTreeSet::new();
    for t in tasks {
        let joined = t.await.unwrap().unwrap();
        assert!(matches!(joined, Joined::New(_)));
        assert!(tokens.insert(joined.participant().token.clone()), "tokens are unique");
    }
    let counts = store.cell_counts(slug, t0).await.unwrap();
    assert_eq!(counts.len(), 4, "rows");
    let flat: Vec<i64> = counts.iter().flatten().copied().collect();
    assert_eq!(flat.len(), 16);
    assert_eq!(flat.iter().sum::<i64>(), 240);
    let (min, max) = (flat.iter().min().unwrap(), flat.iter().max().unwrap());
    assert!(max - min <= 1, "cells differ by more than 1: {counts:?}");
}

async fn abandoned_and_excluded_cells_are_reused(store: &Store) {
    let slug = "abandoned-and-excluded-cells-are-reused";
    open_copy(store, slug).await;
    let t0 = 2_000_000;
    let mut people = Vec::new();
    for _ in 0..16 {
        people.push(store.join(slug, &Join::at(t0)).await.unwrap().participant().clone());
    }
    // One per cell, in the thesis's order: row 0 with methods 0..3, then row 1, ...
    for (i, p) in people.iter().enumerate() {
        assert_eq!((p.row, p.method), (i as i64 / 4, i as i64 % 4));
    }
    // All finish but the one in cell 5, who goes quiet.
    for (i, p) in people.iter().enumerate() {
        if i != 5 {
            store.finish(p.id).await.unwrap();
        }
    }
    // Within the timeout the quiet one still counts: every cell has one, the first wins.
    let soon = store.join(slug, &Join::at(t0 + 60)).await.unwrap();
    assert_eq!((soon.participant().row, soon.participant().method), (0, 0));
    store.finish(soon.participant().id).await.unwrap();
    // After the timeout (30 min) cell 5 is free again.
    let late = store.join(slug, &Join::at(t0 + 1801)).await.unwrap();
    assert_eq!((late.participant().row, late.participant().method), (1, 1));
    store.finish(late.participant().id).await.unwrap();
    // Excluding frees a cell; restoring takes it back.
    store.set_excluded(people[3].id, Some("test: excluded")).await.unwrap();
    let next = store.join(slug, &Join::at(t0 + 1900)).await.unwrap();
    assert_eq!((next.participant().row, next.participant().method), (0, 3));
    store.set_excluded(people[3].id, None).await.unwrap();
    let counts = store.cell_counts(slug, t0 + 1900).await.unwrap();
    assert_eq!(counts[0][3], 2);
}

async fn external_ids_resume_and_finished_ones_cannot_restart(store: &Store) {
    let slug = "external-ids-resume-and-finished-ones-ca";
    open_copy(store, slug).await;
    let t0 = 3_000_000;
    let who = Join {
        external_id: Some("5f1d0c7e9a8b7c6d5e4f3a2b".into()),
        external_study: Some("study-1".into()),
        external_session: Some("session-1".into()),
        ..Join::at(t0)
    };
    let first = store.join(slug, &who).await.unwrap();
    assert!(matches!(first, Joined::New(_)));
    let again = store
        .join(
            slug,
            &Join {
                now: t0 + 5,
                ..who.clone()
            },
        )
        .await
        .unwrap();
    match &again {
        Joined::Resumed(p) => assert_eq!(p.token, first.participant().token),
        other => panic!("expected a resume, got {other:?}"),
    }
    store.finish(first.participant().id).await.unwrap();
    let e = store.join(slug, &who).await.unwrap_err();
    assert!(matches!(e, StoreError::Finished(_)), "{e}");
    // Bad ids and closed studies are refused with a reason.
    let bad = Join {
        external_id: Some("x\u{7}".into()),
        ..Join::at(t0)
    };
    assert!(matches!(store.join(slug, &bad).await, Err(StoreError::Invalid(_))));
    assert!(matches!(
        store.join("nope", &Join::at(t0)).await,
        Err(StoreError::NotFound(_))
    ));
    store
        .set_status(slug, diaphane_server::store::StudyStatus::Closed)
        .await
        .unwrap();
    assert!(matches!(
        store.join(slug, &Join::at(t0)).await,
        Err(StoreError::NotOpen(_))
    ));
    store
        .set_status(slug, diaphane_server::store::StudyStatus::Open)
        .await
        .unwrap();
}

fn trial(key: &str, trial_key: &str) -> NewTrial {
    NewTrial {
        idempotency_key: key.into(),
        trial_key: trial_key.into(),
        part: "depth".into(),
        scene_id: "adk-v1-depth-1".into(),
        model: "adk".into(),
        method: "ghosting".into(),
        practice: false,
        response: r#"{"choice":"left"}"#.into(),
        time_ms: 1234.5,
        scores: TrialScores {
            depth_error: Some(0),
            ..TrialScores::default()
        },
        stimulus_hash: "0".repeat(64),
        renderer_version: "0.1.0".into(),
        position: 1,
        gauge_start_deg: None,
        attention_check: false,
        signals: Default::default(),
    }
}

async fn trials_are_stored_exactly_once(store: &Store) {
    let slug = "trials-are-stored-exactly-once";
    open_copy(store, slug).await;
    let a = store
        .join(slug, &Join::at(4_000_000))
        .await
        .unwrap()
        .participant()
        .clone();
    let b = store
        .join(slug, &Join::at(4_000_000))
        .await
        .unwrap()
        .participant()
        .clone();
    let t = trial("key-0123456789abcdef", "depth:adk-v1-depth-1");
    let first = store.record_trial(a.id, &t).await.unwrap();
    assert!(first.created);
    let retry = store.record_trial(a.id, &t).await.unwrap();
    assert_eq!((retry.id, retry.created), (first.id, false));
    // The same trial answered again under a new key: the first answer stands.
    let twice = store
        .record_trial(a.id, &trial("key-fedcba9876543210", "depth:adk-v1-depth-1"))
        .await
        .unwrap();
    assert_eq!((twice.id, twice.created), (first.id, false));
    // Another participant cannot claim the key.
    let e = store.record_trial(b.id, &t).await.unwrap_err();
    assert!(matches!(e, StoreError::Conflict(_)), "{e}");
    let mut bad = trial("key-aaaaaaaaaaaaaaaa", "depth:x");
    bad.time_ms = f64::NAN;
    assert!(matches!(
        store.record_trial(a.id, &bad).await,
        Err(StoreError::Invalid(_))
    ));
    assert!(matches!(
        store.record_trial(a.id, &trial("short", "depth:y")).await,
        Err(StoreError::Invalid(_))
    ));
    assert_eq!(
        store.answered(a.id).await.unwrap(),
        vec!["depth:adk-v1-depth-1".to_string()]
    );
    assert!(store.answered(b.id).await.unwrap().is_empty());
}

/// Applying the exclusion rules excludes the participants they name who finished or
/// abandoned the study, with the rules' reason; it leaves alone one still taking part
/// (their median is not complete) and one an experimenter restored (a person's decision
/// outranks a rule), and applying again changes nothing.
async fn exclusion_rules_apply_to_finished_unrestored_participants(store: &Store) {
    let slug = "exclusion-rules-apply-to-finished-unrestored";
    open_copy(store, slug).await;
    let now = diaphane_server::store::unix_now();
    let study = store.study(slug).await.unwrap();
    let mut people = Vec::new();
    // Joined (and last seen) long ago, long ago, long ago and now.
    for (n, joined) in [5_000_000, 5_000_000, 5_000_000, now].into_iter().enumerate() {
        let p = store.join(slug, &Join::at(joined)).await.unwrap().participant().clone();
        store
            .record_trial(
                p.id,
                &trial(&format!("rules-{n}-0123456789abcdef"), "depth:adk-v1-depth-1"),
            )
            .await
            .unwrap();
        people.push(p);
    }
    assert!(
        now - 5_000_000 > study.active_timeout_s,
        "the first three are not active"
    );
    let (finished, restored, abandoned, taking_part) = (people[0].id, people[1].id, people[2].id, people[3].id);
    store.finish(finished).await.unwrap();
    store.finish(restored).await.unwrap();
    store.set_excluded(restored, Some("looked away")).await.unwrap();
    store.set_excluded(restored, None).await.unwrap();
    let mut study = study;
    study.exclusion_rules = diaphane_study::quality::ExclusionRules {
        median_time_below_ms: Some(10_000.0),
        ..Default::default()
    };
    let state_of = |id: i64| {
        let (store, study) = (store.clone(), study.clone());
        async move {
            let q = store.study_quality(&study, &study.exclusion_rules).await.unwrap();
            assert_eq!(q.preview.excluded.len(), 4, "the rule names all four");
            let p = q.participants.into_iter().find(|p| p.id == id).unwrap();
            let applies = p.applies_now();
            (p.state, p.exclusion_reason, applies)
        }
    };
    assert!(state_of(finished).await.2);
    assert!(
        state_of(abandoned).await.2,
        "abandoned: their trials count, so the rules apply"
    );
    assert!(!state_of(restored).await.2, "kept by an experimenter");
    assert!(!state_of(taking_part).await.2, "still taking part");
    assert_eq!(store.apply_exclusion_rules(&study).await.unwrap(), 2);
    for id in [finished, abandoned] {
        let (state, reason, _) = state_of(id).await;
        assert_eq!(state, "excluded");
        assert!(
            reason
                .as_deref()
                .unwrap()
                .starts_with("exclusion rule: median trial time"),
            "{reason:?}"
        );
    }
    assert_eq!(state_of(restored).await.0, "finished");
    assert_eq!(state_of(taking_part).await.0, "started");
    assert_eq!(store.apply_exclusion_rules(&study).await.unwrap(), 0, "nothing new");
    // Once the last one finishes, the rule applies to them too.
    store.finish(taking_part).await.unwrap();
    assert_eq!(store.apply_exclusion_rules(&study).await.unwrap(), 1);
    assert_eq!(state_of(taking_part).await.0, "excluded");
    assert_eq!(state_of(restored).await.0, "finished");
    // An experimenter's reason may not pass for a rule's; excluding by hand again clears
    // the restore, so a later restore is what keeps them.
    assert!(matches!(
        store.set_excluded(restored, Some("Exclusion rule: looked away")).await,
        Err(StoreError::Invalid(_))
    ));
    store.set_excluded(restored, Some("looked away again")).await.unwrap();
    let q = store.study_quality(&study, &study.exclusion_rules).await.unwrap();
    assert!(
        !q.participants
            .iter()
            .find(|p| p.id == restored)
            .unwrap()
            .kept_despite_rules
    );
}

async fn assignment_and_trials(url: &str) {
    let store = Store::open(url).await.unwrap();
    concurrent_joins_fill_cells_evenly(&store).await;
    abandoned_and_excluded_cells_are_reused(&store).await;
    external_ids_resume_and_finished_ones_cannot_restart(&store).await;
    trials_are_stored_exactly_once(&store).await;
    exclusion_rules_apply_to_finished_unrestored_participants(&store).await;
    store.close().await;
}

both_backends!(assignment_and_trials);
