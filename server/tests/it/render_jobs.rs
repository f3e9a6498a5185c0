//! The render jobs' rules on a throwaway Postgres (`store/render_jobs.rs`): a participant's
//! job before a prerender's, a lease that runs out gives the job to another worker, the
//! third worker to die fails it for good, a renewal or a verdict from a worker that no
//! longer holds the job changes nothing; and SQLite refuses render jobs with the reason.

use diaphane_server::store::{JobPriority, JobState, MAX_JOB_ATTEMPTS, Store};
use diaphane_testkit::*;

fn hash(c: char) -> String {
    c.to_string().repeat(64)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn jobs_go_by_priority_and_by_lease() {
    let pg = TempPostgres::start();
    let db = Store::open(&pg.url()).await.unwrap();
    db.queue_render(&hash('a'), "{}", JobPriority::Prerender, 0)
        .await
        .unwrap();
    db.queue_render(&hash('b'), "{}", JobPriority::Participant, 0)
        .await
        .unwrap();
    // The same stimulus asked for again is the same job, at the higher priority.
    db.queue_render(&hash('a'), "{}", JobPriority::Participant, 0)
        .await
        .unwrap();
    let (states, _) = db.render_job_counts().await.unwrap();
    assert_eq!(states, [("queued".to_string(), 2)]);
    // Both participant jobs now; the older first.
    let first = db.claim_render("w1", 60_000).await.unwrap().unwrap();
    assert_eq!((first.hash.as_str(), first.attempts), (hash('a').as_str(), 1));
    let second = db.claim_render("w2", 60_000).await.unwrap().unwrap();
    assert_eq!(second.hash, hash('b'));
    assert!(db.claim_render("w3", 60_000).await.unwrap().is_none(), "both are held");
    // Only the holder renews or decides.
    assert!(db.renew_render(&hash('a'), "w1", 60_000).await.unwrap());
    assert!(!db.renew_render(&hash('a'), "w2", 60_000).await.unwrap());
    db.finish_render(&hash('a'), "w2", Ok(())).await.unwrap();
    assert_eq!(db.render_state(&hash('a')).await.unwrap(), Some(JobState::Running));
    db.finish_render(&hash('a'), "w1", Ok(())).await.unwrap();
    assert_eq!(db.render_state(&hash('a')).await.unwrap(), Some(JobState::Done));
    // Done stays done when asked again; asked again because the store lost it, it is
    // queued once more.
    db.queue_render(&hash('a'), "{}", JobPriority::Participant, 0)
        .await
        .unwrap();
    assert_eq!(db.render_state(&hash('a')).await.unwrap(), Some(JobState::Done));
    db.requeue_render(&hash('a'), "{}", JobPriority::Participant)
        .await
        .unwrap();
    assert_eq!(db.render_state(&hash('a')).await.unwrap(), Some(JobState::Queued));
    // Given back (the store failed): queued, and taken again.
    db.release_render(&hash('b'), "w2").await.unwrap();
    assert_eq!(db.render_state(&hash('b')).await.unwrap(), Some(JobState::Queued));
    // A failed render fails the job with its reason; a request a while later queues it
    // again (here: at once, as the failure is older than 0 ms).
    let job = db.claim_render("w1", 60_000).await.unwrap().unwrap();
    db.finish_render(&job.hash, "w1", Err("the model is broken".into()))
        .await
        .unwrap();
    assert_eq!(
        db.render_state(&job.hash).await.unwrap(),
        Some(JobState::Failed("the model is broken".into()))
    );
    db.queue_render(&job.hash, "{}", JobPriority::Participant, 60_000)
        .await
        .unwrap();
    assert!(matches!(
        db.render_state(&job.hash).await.unwrap(),
        Some(JobState::Failed(_))
    ));
    tokio::time::sleep(std::time::Duration::from_millis(5)).await;
    db.queue_render(&job.hash, "{}", JobPriority::Participant, 1)
        .await
        .unwrap();
    assert_eq!(db.render_state(&job.hash).await.unwrap(), Some(JobState::Queued));
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_job_whose_workers_keep_dying_fails_after_the_last_attempt() {
    let pg = TempPostgres::start();
    let db = Store::open(&pg.url()).await.unwrap();
    let h = hash('c');
    db.queue_render(&h, "{}", JobPriority::Participant, 0).await.unwrap();
    for attempt in 1..=MAX_JOB_ATTEMPTS {
        // Each worker takes it with a 1 ms lease and "dies": the lease runs out.
        let job = db.claim_render(&format!("w{attempt}"), 1).await.unwrap().unwrap();
        assert_eq!((job.hash.as_str(), job.attempts), (h.as_str(), attempt));
        tokio::time::sleep(std::time::Duration::from_millis(20)).await;
    }
    assert!(db.claim_render("last", 60_000).await.unwrap().is_none());
    assert_eq!(
        db.render_state(&h).await.unwrap(),
        Some(JobState::Failed(format!(
            "the render worker stopped {MAX_JOB_ATTEMPTS} times while rendering it"
        )))
    );
}

#[tokio::test]
async fn sqlite_has_no_render_jobs() {
    let tmp = tempfile::tempdir().unwrap();
    let db = Store::open(&format!("sqlite://{}", tmp.path().join("db.sqlite").display()))
        .await
        .unwrap();
    let e = db
        .queue_render(&hash('d'), "{}", JobPriority::Participant, 0)
        .await
        .unwrap_err();
    assert!(e.to_string().contains("need Postgres"), "{e}");
    assert!(db.claim_render("w", 1000).await.is_err());
}
