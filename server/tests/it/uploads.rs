//! New studies are verified two at a time: those beyond wait in a queue whose page shows
//! their place, and become studies in turn. (A package too large to parse is refused
//! before it is: `upload_memory.rs`.)

use std::time::{Duration, Instant};

use axum::http::StatusCode;
use diaphane_testkit::*;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn studies_beyond_two_being_verified_wait_with_their_place_shown() {
    let tmp = tempfile::tempdir().unwrap();
    let app = TestApp::at(&format!("sqlite://{}/q.db", tmp.path().display()), 4).await;
    app.account("owner@example.org", false).await;
    app.account("other@example.org", false).await;
    let owner = app.login("owner@example.org").await;
    let other = app.login("other@example.org").await;
    // Two verifications already running (their permits held here).
    let running = app.state.verifications.running();
    let held = running.clone().acquire_many_owned(2).await.unwrap();
    let upload = |slug: &'static str| {
        let owner = &owner;
        let app = &app;
        async move {
            owner
                .upload(
                    app,
                    "/admin/studies",
                    "package",
                    "study.json",
                    &small_package(slug).to_json_bytes(),
                )
                .await
        }
    };
    let (first, second) = tokio::join!(upload("queued-a"), async {
        // A moment later, so that the order is known.
        tokio::time::sleep(Duration::from_millis(300)).await;
        upload("queued-b").await
    });
    let job_of = |r: &Reply| {
        assert_eq!(r.status, StatusCode::SEE_OTHER, "{}", r.text());
        let to = r.headers["location"].to_str().unwrap().to_string();
        assert!(to.starts_with("/admin/uploads/"), "{to}");
        to
    };
    let (a, b) = (job_of(&first), job_of(&second));
    assert_eq!(app.state.verifications.load(), (2, 0));
    let page = owner.get(&app, &a).await;
    assert_eq!(page.status, StatusCode::OK);
    assert!(page.text().contains("data-state=\"queued\""), "{}", page.text());
    assert!(page.text().contains("it is next"), "{}", page.text());
    assert!(page.text().contains("http-equiv=\"refresh\""));
    let page = owner.get(&app, &b).await;
    assert!(page.text().contains("1 study is ahead of it"), "{}", page.text());
    // Another experimenter's job is not theirs to see.
    assert_eq!(other.get(&app, &a).await.status, StatusCode::NOT_FOUND);
    assert_eq!(
        owner.get(&app, "/admin/uploads/999").await.status,
        StatusCode::NOT_FOUND
    );
    assert_eq!(owner.get(&app, "/admin/uploads/x").await.status, StatusCode::NOT_FOUND);
    // Nothing is created while they wait; freed, both become studies, and their pages
    // then open them.
    assert!(app.state.store.study("queued-a").await.is_err());
    drop(held);
    for (job, slug) in [(&a, "queued-a"), (&b, "queued-b")] {
        let deadline = Instant::now() + Duration::from_secs(120);
        loop {
            let r = owner.get(&app, job).await;
            if r.status == StatusCode::SEE_OTHER {
                assert_eq!(r.headers["location"], format!("/admin/studies/{slug}").as_str());
                break;
            }
            assert_eq!(r.status, StatusCode::OK, "{}", r.text());
            assert!(Instant::now() < deadline, "{slug} was never verified");
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
        assert!(app.state.store.study(slug).await.is_ok());
    }
    let fast = upload("fast").await;
    assert_eq!(fast.status, StatusCode::SEE_OTHER);
    assert_eq!(
        fast.headers["location"], "/admin/studies/fast",
        "answered at once when there is room"
    );
}
