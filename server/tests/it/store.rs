//! The study store on both backends: migrations, import, export, refusals.

use diaphane_server::store::{Backend, Store};
use diaphane_testkit::*;

#[test]
fn migrations_of_both_backends_stay_in_step() {
    let names = |b: &str| {
        let mut v: Vec<String> = std::fs::read_dir(repo().join("migrations").join(b))
            .unwrap()
            .flatten()
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    };
    assert_eq!(names("sqlite"), names("postgres"));
    assert!(!names("sqlite").is_empty());
}

async fn round_trip(url: &str, backend: Backend) {
    let store = Store::open(url).await.unwrap();
    assert_eq!(store.backend(), backend);
    let package = small_package("bunny-check");
    store.import(&package).await.unwrap();
    // Export gives back the very bytes of study.json.
    let back = store.export("bunny-check").await.unwrap();
    assert_eq!(back.to_json_bytes(), package.to_json_bytes());
    // A second import of the same slug is refused and changes nothing.
    let e = store.import(&package).await.unwrap_err().to_string();
    assert!(e.contains("exists already"), "{e}");
    let list = store.list().await.unwrap();
    assert_eq!(list.len(), 1);
    assert_eq!(list[0].slug, "bunny-check");
    assert_eq!(list[0].status, diaphane_server::store::StudyStatus::Draft);
    assert_eq!(list[0].scenes as usize, package.scenes.len());
    let e = store.export("nope").await.unwrap_err().to_string();
    assert!(e.contains("no study"), "{e}");
    // Opening again (migrations already applied) keeps the data.
    store.close().await;
    let again = Store::open(url).await.unwrap();
    assert_eq!(again.list().await.unwrap().len(), 1);
    again.close().await;
}

/// The round trip on the backend the URL names.
async fn import_and_export_round_trip(url: &str) {
    let backend = if url.starts_with("sqlite:") {
        Backend::Sqlite
    } else {
        Backend::Postgres
    };
    round_trip(url, backend).await;
}

both_backends!(import_and_export_round_trip);

/// A SQLite file in a folder that does not exist yet: the folder is made.
#[tokio::test]
async fn a_sqlite_store_makes_its_folder() {
    let tmp = tempfile::tempdir().unwrap();
    let url = format!("sqlite://{}/sub/studies.db", tmp.path().display());
    round_trip(&url, Backend::Sqlite).await;
    assert!(tmp.path().join("sub/studies.db").exists());
}

#[tokio::test]
async fn unsupported_urls_say_what_is_supported() {
    let e = Store::open("mysql://x").await.err().unwrap().to_string();
    assert!(e.contains("sqlite://") && e.contains("postgres://"), "{e}");
}

/// The monitor's states, derived from the stored state, the trials and last seen:
/// started (no trial), in progress, abandoned (not seen within the timeout — the edge
/// itself still counts as active), finished, excluded.
async fn activity(url: &str) {
    use diaphane_server::store::Join;
    let store = Store::open(url).await.unwrap();
    let package = small_package("states");
    let id = store.import(&package).await.unwrap();
    store
        .set_status("states", diaphane_server::store::StudyStatus::Open)
        .await
        .unwrap();
    let join = |pid: &str| Join {
        external_id: Some(pid.into()),
        ..Join::at(1_000)
    };
    let a = store.join("states", &join("a")).await.unwrap().participant().clone();
    let b = store.join("states", &join("b")).await.unwrap().participant().clone();
    let c = store.join("states", &join("c")).await.unwrap().participant().clone();
    let states = |rows: Vec<diaphane_server::store::ParticipantRow>| -> Vec<(i64, &'static str, i64)> {
        let mut v: Vec<_> = rows.into_iter().map(|r| (r.id, r.activity, r.answered)).collect();
        v.sort();
        v
    };
    let all_started = states(store.participants_overview(id, 1_000).await.unwrap());
    assert_eq!(
        all_started,
        vec![(a.id, "started", 0), (b.id, "started", 0), (c.id, "started", 0)]
    );
    store.consent(a.id).await.unwrap();
    store.register(a.id, 30, "other").await.unwrap();
    store
        .record_trial(a.id, &depth_trial("states-key-0123456789", "x"))
        .await
        .unwrap();
    store.finish(b.id).await.unwrap();
    store.set_excluded(c.id, Some("test: excluded")).await.unwrap();
    // At the timeout's edge (seen 1800 s ago) a started participant is still active.
    let edge = states(store.participants_overview(id, 1_000 + 1_800).await.unwrap());
    assert_eq!(
        edge,
        vec![(a.id, "in progress", 1), (b.id, "finished", 0), (c.id, "excluded", 0)]
    );
    let later = states(store.participants_overview(id, 1_000 + 1_801).await.unwrap());
    assert_eq!(later[0], (a.id, "abandoned", 1));
    assert_eq!(
        (later[1].1, later[2].1),
        ("finished", "excluded"),
        "only the started ones lapse"
    );
    assert!(store.participants_overview(id + 100, 0).await.is_err(), "no such study");

    // Being seen is written at most every LAST_SEEN_RESOLUTION_S (a trial must not cost
    // a second durable write), and then exactly.
    use diaphane_server::store::LAST_SEEN_RESOLUTION_S as R;
    let d = store.join("states", &join("d")).await.unwrap().participant().clone();
    assert_eq!(
        store.participant(&d.token, 1_000 + R - 1).await.unwrap().last_seen,
        1_000
    );
    assert_eq!(
        store.participant(&d.token, 1_000 + R - 1).await.unwrap().last_seen,
        1_000,
        "not written"
    );
    assert_eq!(
        store.participant(&d.token, 1_000 + R).await.unwrap().last_seen,
        1_000 + R
    );
    let d_row = |rows: Vec<diaphane_server::store::ParticipantRow>| rows.into_iter().find(|r| r.id == d.id).unwrap();
    assert_eq!(
        d_row(store.participants_overview(id, 1_000 + R).await.unwrap()).last_seen,
        1_000 + R,
        "stored"
    );
    store.close().await;
}

both_backends!(participant_states_on_sqlite, participant_states_on_postgres, activity);

/// Packages are kept parsed per study id; a slug deleted and imported again is a new id
/// (ids are never reused), so it reads the new package, never the kept old one.
async fn reimported_slug_reads_its_new_package(url: &str) {
    let store = Store::open(url).await.unwrap();
    let mut first = small_package("again");
    first.methods.truncate(1);
    let old_id = store.import(&first).await.unwrap();
    assert_eq!(store.study("again").await.unwrap().package.methods.len(), 1);
    store.delete_draft(old_id).await.unwrap();
    let second = small_package("again");
    assert!(second.methods.len() > 1);
    let new_id = store.import(&second).await.unwrap();
    assert_ne!(new_id, old_id);
    let study = store.study("again").await.unwrap();
    assert_eq!(study.package.methods.len(), second.methods.len());
    assert_eq!(store.study_by_id(new_id).await.unwrap().package.methods, second.methods);
    assert!(store.study_by_id(old_id).await.is_err(), "the deleted study is gone");
    store.close().await;
}

both_backends!(reimported_slug_reads_its_new_package);

/// The trial path's one statement stores only for a participant who may post, and only
/// a new trial; the identity it needs is kept by token across state changes.
async fn guarded_insert(url: &str) {
    use diaphane_server::store::Join;
    let store = Store::open(url).await.unwrap();
    store.import(&small_package("guarded")).await.unwrap();
    store
        .set_status("guarded", diaphane_server::store::StudyStatus::Open)
        .await
        .unwrap();
    let p = store
        .join("guarded", &Join::at(1_000))
        .await
        .unwrap()
        .participant()
        .clone();
    let me = store.identity(&p.token, 1_000).await.unwrap();
    assert_eq!(
        (me.id, me.study_id, me.row, me.method),
        (p.id, p.study_id, p.row, p.method)
    );
    let trial = |n: u32| depth_trial(&format!("guarded-key-{n:08}"), &format!("s{n}"));
    assert_eq!(
        store.insert_trial_if_registered(me.id, &trial(0)).await.unwrap(),
        None,
        "no consent"
    );
    store.consent(p.id).await.unwrap();
    assert_eq!(
        store.insert_trial_if_registered(me.id, &trial(0)).await.unwrap(),
        None,
        "not registered"
    );
    store.register(p.id, 30, "other").await.unwrap();
    assert!(
        store
            .insert_trial_if_registered(me.id, &trial(0))
            .await
            .unwrap()
            .is_some()
    );
    assert_eq!(
        store.insert_trial_if_registered(me.id, &trial(0)).await.unwrap(),
        None,
        "a repeat"
    );
    store.set_excluded(p.id, Some("test: excluded")).await.unwrap();
    assert_eq!(store.identity(&p.token, 1_001).await.unwrap(), me, "kept");
    assert_eq!(
        store.insert_trial_if_registered(me.id, &trial(1)).await.unwrap(),
        None,
        "excluded"
    );
    store.set_excluded(p.id, None).await.unwrap();
    assert!(
        store
            .insert_trial_if_registered(me.id, &trial(1))
            .await
            .unwrap()
            .is_some(),
        "restored"
    );
    store.finish(p.id).await.unwrap();
    assert_eq!(
        store.insert_trial_if_registered(me.id, &trial(2)).await.unwrap(),
        None,
        "finished"
    );
    assert!(store.identity(&"0".repeat(32), 1_000).await.is_err(), "unknown token");
    store.close().await;
}

both_backends!(guarded_insert);

/// Layer-strategy choices survive a restart (`study prerender` saves them, `serve`
/// loads them), a later measurement of a kind replaces the earlier, and unfit fragment
/// lists (no time) come back as such.
async fn strategy_choices(url: &str) {
    use diaphane_renderer::spec::LayerStrategy;
    use diaphane_renderer::{StrategyChoice, StrategyKey};
    let store = Store::open(url).await.unwrap();
    assert!(store.strategy_choices().await.unwrap().is_empty());
    let key = |adapter: &str, width| StrategyKey {
        adapter: adapter.into(),
        model_hash: "ab".repeat(32),
        width,
        height: 64,
        budget: 8,
    };
    let lists = StrategyChoice {
        key: key("llvmpipe", 64),
        strategy: LayerStrategy::FragmentList,
        lists_ms: Some(3.25),
        peeling_ms: 7.5,
    };
    let unfit = StrategyChoice {
        key: key("NVIDIA H100", 4096),
        strategy: LayerStrategy::DepthPeeling,
        lists_ms: None,
        peeling_ms: 1.5,
    };
    store.save_strategy_choice(&lists).await.unwrap();
    store.save_strategy_choice(&unfit).await.unwrap();
    let remeasured = StrategyChoice {
        strategy: LayerStrategy::DepthPeeling,
        lists_ms: Some(9.0),
        peeling_ms: 2.0,
        ..lists.clone()
    };
    store.save_strategy_choice(&remeasured).await.unwrap();
    store.close().await;
    let again = Store::open(url).await.unwrap();
    let kept = again.strategy_choices().await.unwrap();
    assert_eq!(kept, vec![unfit, remeasured]);
    again.close().await;
}

both_backends!(strategy_choices);
