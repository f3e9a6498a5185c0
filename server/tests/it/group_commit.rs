//! Group commit of trials, on both backends: trials that queue up while a commit is in
//! flight share the next transaction, a key repeated within one batch stores once and
//! is answered like any repeat, and a batch that fails fails no request but its own.
//!
//! The batches are made deterministic by holding the database's write lock from another
//! connection: the writer's first trial waits on it alone, every later trial queues (the
//! test waits until the writer's queue holds exactly them), and the lock's release lets
//! the writer take them all at once.

use std::sync::Arc;
use std::time::{Duration, Instant};

use diaphane_server::store::{Join, NewTrial, Store, StoreError, StudyStatus};
use diaphane_testkit::*;
use sqlx::{Connection, Executor};
use tokio::task::JoinHandle;

/// A registered participant of a fresh open study.
async fn participant(store: &Store, slug: &str) -> i64 {
    let p = store.join(slug, &Join::at(1_000)).await.unwrap().participant().clone();
    store.consent(p.id).await.unwrap();
    store.register(p.id, 30, "other").await.unwrap();
    p.id
}

/// Another connection holding the write lock on trials until dropped.
struct WriteLock(sqlx::AnyConnection);

impl WriteLock {
    async fn take(url: &str) -> WriteLock {
        let mut c = sqlx::AnyConnection::connect(url).await.unwrap();
        if url.starts_with("sqlite:") {
            c.execute("BEGIN IMMEDIATE").await.unwrap();
        } else {
            c.execute("BEGIN").await.unwrap();
            c.execute("LOCK TABLE trials IN SHARE ROW EXCLUSIVE MODE")
                .await
                .unwrap();
        }
        WriteLock(c)
    }

    async fn release(mut self) {
        self.0.execute("ROLLBACK").await.unwrap();
        self.0.close().await.unwrap();
    }
}

type Pending = JoinHandle<Result<Option<i64>, StoreError>>;

/// Sends one trial to the writer and waits until it is where it should be: with
/// `queued` = 0, taken alone into the batch the writer is writing (held by the lock);
/// otherwise in the queue with `queued` trials, so that trials queue in the order they
/// are sent.
async fn send(store: &Arc<Store>, participant: i64, t: NewTrial, queued: usize) -> Pending {
    let s = store.clone();
    let pending = tokio::spawn(async move { s.insert_trial_if_registered(participant, &t).await });
    let until = Instant::now() + Duration::from_secs(5);
    let there = || store.trials_writing() == 1 && store.trials_queued() == queued;
    while !there() {
        assert!(
            Instant::now() < until,
            "the writer never held 1 trial with {queued} queued"
        );
        tokio::time::sleep(Duration::from_millis(2)).await;
    }
    pending
}

async fn open(url: &str, slug: &str) -> Arc<Store> {
    let store = Store::open(url).await.unwrap();
    store.import(&small_package(slug)).await.unwrap();
    store.set_status(slug, StudyStatus::Open).await.unwrap();
    Arc::new(store)
}

async fn one_batch_with_repeats(url: &str) {
    let store = open(url, "batched").await;
    let a = participant(&store, "batched").await;
    let b = participant(&store, "batched").await;
    let lock = WriteLock::take(url).await;
    // The writer takes this one alone and waits for the lock with it.
    let first = send(&store, a, depth_trial("batch-key-first-000", "s-first"), 0).await;
    let mut queued = Vec::new();
    let plan: Vec<(i64, NewTrial)> = [
        (a, depth_trial("batch-key-repeated-01", "s-repeated")),
        // The same post again (a retry), in the same batch.
        (a, depth_trial("batch-key-repeated-01", "s-repeated")),
        // The same trial answered again under another key.
        (a, depth_trial("batch-key-other-0002", "s-repeated")),
        // Another participant's post under a key already taken in this batch.
        (b, depth_trial("batch-key-repeated-01", "s-repeated")),
    ]
    .into_iter()
    .chain((0..35).map(|i| {
        (
            if i % 2 == 0 { a } else { b },
            depth_trial(&format!("batch-key-new-{i:06}"), &format!("s{i}")),
        )
    }))
    .collect();
    for (i, (who, t)) in plan.iter().enumerate() {
        queued.push(send(&store, *who, t.clone(), i + 1).await);
    }
    let before = store.batch_stats();
    lock.release().await;
    assert!(first.await.unwrap().unwrap().is_some());
    let mut answers = Vec::new();
    for q in queued {
        answers.push(q.await.unwrap().unwrap());
    }
    let batch = store.batch_stats().since(&before);
    // The first trial's batch, then all 39 queued trials in one.
    assert_eq!((batch.batches, batch.trials, batch.largest), (2, 40, 39), "{batch:?}");
    assert_eq!(batch.failed_batches, 0);
    // In queue order, the first of the repeats stores; the others store nothing …
    let stored = answers[0].expect("the first post of the trial stores");
    assert_eq!(&answers[1..4], &[None, None, None]);
    assert!(answers[4..].iter().all(Option::is_some));
    assert_eq!(store.trials_stored().await.unwrap(), 1 + 1 + 35);
    // … and the slow path answers them as it answers any repeat.
    let retry = store.record_trial(a, &plan[1].1).await.unwrap();
    assert_eq!((retry.id, retry.created), (stored, false));
    let other_key = store.record_trial(a, &plan[2].1).await.unwrap();
    assert_eq!((other_key.id, other_key.created), (stored, false));
    let e = store.record_trial(b, &plan[3].1).await.unwrap_err();
    assert!(matches!(e, StoreError::Conflict(_)), "{e}");
    assert_eq!(
        store.trials_stored().await.unwrap(),
        37,
        "the slow path stored nothing more"
    );
    store.close().await;
}

both_backends!(one_batch_with_repeats);

/// A trigger that refuses one scene: a failure inside a batch that only the database
/// can see (every check before the writer passed).
async fn poison_trigger(url: &str) {
    let mut c = sqlx::AnyConnection::connect(url).await.unwrap();
    if url.starts_with("sqlite:") {
        c.execute(
            "CREATE TRIGGER poison BEFORE INSERT ON trials WHEN NEW.scene_id = 'poison' \
             BEGIN SELECT RAISE(ABORT, 'poisoned trial'); END",
        )
        .await
        .unwrap();
    } else {
        c.execute(
            "CREATE FUNCTION poison() RETURNS trigger LANGUAGE plpgsql AS $$ BEGIN \
             IF NEW.scene_id = 'poison' THEN RAISE EXCEPTION 'poisoned trial'; END IF; RETURN NEW; END $$",
        )
        .await
        .unwrap();
        c.execute("CREATE TRIGGER poison BEFORE INSERT ON trials FOR EACH ROW EXECUTE FUNCTION poison()")
            .await
            .unwrap();
    }
    c.close().await.unwrap();
}

async fn a_failed_batch_fails_only_its_bad_trial(url: &str) {
    let store = open(url, "poisoned").await;
    let a = participant(&store, "poisoned").await;
    poison_trigger(url).await;
    let lock = WriteLock::take(url).await;
    let first = send(&store, a, depth_trial("poison-key-first-00", "s-first"), 0).await;
    let good = send(&store, a, depth_trial("poison-key-good-001", "s-good-1"), 1).await;
    let bad = send(&store, a, depth_trial("poison-key-bad-0001", "poison"), 2).await;
    let also_good = send(&store, a, depth_trial("poison-key-good-002", "s-good-2"), 3).await;
    let before = store.batch_stats();
    lock.release().await;
    assert!(first.await.unwrap().unwrap().is_some());
    assert!(good.await.unwrap().unwrap().is_some(), "a neighbour of the bad trial");
    let e = bad.await.unwrap().unwrap_err();
    assert!(matches!(e, StoreError::Database(_)), "{e:?}");
    assert!(e.to_string().contains("poisoned trial"), "{e}");
    assert!(
        also_good.await.unwrap().unwrap().is_some(),
        "a neighbour of the bad trial"
    );
    let batch = store.batch_stats().since(&before);
    assert_eq!(
        (batch.batches, batch.failed_batches, batch.largest),
        (2, 1, 3),
        "{batch:?}"
    );
    assert_eq!(store.trials_stored().await.unwrap(), 3);
    // The writer goes on after a failed batch.
    assert!(
        store
            .insert_trial_if_registered(a, &depth_trial("poison-key-after-01", "s-after"))
            .await
            .unwrap()
            .is_some()
    );
    store.close().await;
}

both_backends!(a_failed_batch_fails_only_its_bad_trial);

/// Many participants posting at once: every trial is stored once and acknowledged as
/// stored, whatever the batches were.
async fn concurrent_posts_store_each_trial_once(url: &str) {
    let store = open(url, "concurrent").await;
    let mut who = Vec::new();
    for _ in 0..8 {
        who.push(participant(&store, "concurrent").await);
    }
    let mut tasks = Vec::new();
    for (n, &p) in who.iter().enumerate() {
        for i in 0..60 {
            let s = store.clone();
            tasks.push(tokio::spawn(async move {
                // Every post twice, as a client that retries at once would.
                let t = depth_trial(&format!("concurrent-{n}-{i:08}"), &format!("s{i}"));
                let first = s.insert_trial_if_registered(p, &t).await.unwrap();
                let again = s.insert_trial_if_registered(p, &t).await.unwrap();
                (first, again)
            }));
        }
    }
    for t in tasks {
        let (first, again) = t.await.unwrap();
        assert!(first.is_some());
        assert_eq!(again, None);
    }
    assert_eq!(store.trials_stored().await.unwrap(), 8 * 60);
    let stats = store.batch_stats();
    assert_eq!(stats.trials, 2 * 8 * 60);
    assert_eq!(stats.size_histogram.iter().sum::<u64>(), stats.batches);
    store.close().await;
}

both_backends!(concurrent_posts_store_each_trial_once);

/// SQLite's busy handler is no queue: a writer polls while another that commits and
/// begins again at once (the trial writer under load) keeps the lock, and at the busy
/// timeout the poller fails with "database is locked" (the 1M-trial fill of
/// `bench results` did so after 22,500 participants). The store's own writers must
/// queue instead. With a busy timeout of zero, any two writers of the process that
/// meet at SQLite's lock fail at once: 48 participants joining, consenting,
/// registering and posting 40 trials each, all at the same time, must all succeed.
#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn writers_of_one_process_queue_rather_than_meet_sqlites_busy_timeout() {
    let dir = tempfile::tempdir().unwrap();
    let url = format!("sqlite://{}", dir.path().join("test.db").display());
    let options = diaphane_server::store::OpenOptions {
        sqlite_busy_timeout: Duration::ZERO,
        ..Default::default()
    };
    let store = Arc::new(Store::open_with(&url, &options).await.unwrap());
    store.import(&small_package("queued")).await.unwrap();
    store.set_status("queued", StudyStatus::Open).await.unwrap();
    let mut tasks = Vec::new();
    for n in 0..48 {
        let s = store.clone();
        tasks.push(tokio::spawn(async move {
            let id = participant(&s, "queued").await;
            for i in 0..40 {
                let t = depth_trial(&format!("queued-{n}-{i:08}"), &format!("s{i}"));
                assert!(s.insert_trial_if_registered(id, &t).await.unwrap().is_some());
            }
        }));
    }
    for t in tasks {
        t.await.unwrap();
    }
    assert_eq!(store.trials_stored().await.unwrap(), 48 * 40);
    store.close().await;
}
