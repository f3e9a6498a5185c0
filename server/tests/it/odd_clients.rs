//! Odd clients, in-process on both backends: a malformed device record never blocks the
//! join or the trial it came with (logged, counted, left out); a join body is an object;
//! HEAD answers as GET does.

use axum::body::Body;
use axum::http::{Request, StatusCode, header};
use diaphane_server::store::StudyStatus;
use diaphane_testkit::*;
use serde_json::json;

both_backends!(
    a_malformed_device_record_never_blocks_sqlite,
    a_malformed_device_record_never_blocks_postgres,
    malformed_devices
);

async fn malformed_devices(url: &str) {
    let app = TestApp::at(url, 4).await;
    app.state.store.import(&small_package("dev")).await.unwrap();
    app.state.store.set_status("dev", StudyStatus::Open).await.unwrap();
    let good = json!({"screen_width": 390, "screen_height": 844, "viewport_width": 390, "viewport_height": 700,
                      "device_pixel_ratio": 3.0, "user_agent": "x", "pointer": "touch"});
    let mut missing = good.clone();
    missing.as_object_mut().unwrap().remove("pointer");
    let mut extra = good.clone();
    extra["battery"] = json!(0.5);
    let mut fraction = good.clone();
    fraction["screen_width"] = json!(1.5);
    let mut huge = good.clone();
    huge["pointer"] = json!("p".repeat(60_000));
    let bad = [missing, extra, fraction, huge, json!("a phone"), json!([1, 2])];
    // Each join with a malformed device joins.
    for (i, d) in bad.iter().enumerate() {
        let r = app
            .post_json("/api/s/dev/join", &json!({"pid": format!("d{i}"), "device": d}))
            .await;
        assert_eq!(r.status, StatusCode::OK, "{d}: {}", r.text());
    }
    let token = app.registered("dev", "pid=dt").await;
    let progress = app.get(&format!("/api/p/{token}")).await.json();
    let trials: Vec<_> = trials_of(&progress).to_vec();
    assert!(trials.len() >= bad.len());
    // Each trial with a malformed device is stored.
    for (i, (t, d)) in trials.iter().zip(&bad).enumerate() {
        let response = some_answer(t["part"].as_str().unwrap_or_default());
        let r = app
            .post_json(
                &format!("/api/p/{token}/trials"),
                &json!({"idempotency_key": format!("0123456789abcdef-d{i}"), "trial_key": t["key"],
                        "time_ms": 1500.0, "response": response, "device": d}),
            )
            .await;
        assert_eq!(r.status, StatusCode::OK, "{d}: {}", r.text());
    }
    let pool = sqlx::AnyPool::connect(&any_url(url)).await.unwrap();
    let stored: i64 = sqlx::query_scalar("SELECT COUNT(*) FROM trials")
        .fetch_one(&pool)
        .await
        .unwrap();
    assert_eq!(stored, bad.len() as i64, "every trial stored");
    let records: i64 = sqlx::query_scalar("SELECT COUNT(*) FROM device_records")
        .fetch_one(&pool)
        .await
        .unwrap();
    assert_eq!(records, 0, "no malformed record stored");
    pool.close().await;
    assert_eq!(
        app.state.malformed_devices.load(std::sync::atomic::Ordering::Relaxed),
        2 * bad.len() as u64,
        "each counted"
    );
    // A good one still is recorded.
    let r = app
        .post_json("/api/s/dev/join", &json!({"pid": "dgood", "device": good}))
        .await;
    assert_eq!(r.status, StatusCode::OK);
}

both_backends!(a_join_is_an_object_and_head_is_get);

async fn a_join_is_an_object_and_head_is_get(url: &str) {
    let app = TestApp::at(url, 4).await;
    app.state.store.import(&small_package("obj")).await.unwrap();
    app.state.store.set_status("obj", StudyStatus::Open).await.unwrap();
    for body in [json!(["pid", "x"]), json!("pid"), json!(7), json!(null)] {
        let r = app.post_json("/api/s/obj/join", &body).await;
        assert_eq!(r.status, StatusCode::UNPROCESSABLE_ENTITY, "{body}: {}", r.text());
    }
    let pool = sqlx::AnyPool::connect(&any_url(url)).await.unwrap();
    let n: i64 = sqlx::query_scalar("SELECT COUNT(*) FROM participants")
        .fetch_one(&pool)
        .await
        .unwrap();
    assert_eq!(n, 0, "no participant from a body that is not an object");
    pool.close().await;
    let get = app.send(Request::get("/admin").body(Body::empty()).unwrap()).await;
    let head = app.send(Request::head("/admin").body(Body::empty()).unwrap()).await;
    assert_eq!(get.status, StatusCode::SEE_OTHER);
    assert_eq!(head.status, get.status, "HEAD answers as GET does");
    assert_eq!(head.headers[header::LOCATION], get.headers[header::LOCATION]);
}

both_backends!(a_recipe_names_only_listed_models);

/// A recipe's models must be ones the server lists: a file that exists but is no model
/// (the database, the README) and one that does not exist get the same answer.
async fn a_recipe_names_only_listed_models(url: &str) {
    let app = TestApp::at(url, 4).await;
    app.account("admin@example.org", true).await;
    let admin = app.login("admin@example.org").await;
    let mut answers = Vec::new();
    for model in ["README.md", "Cargo.toml", "models/none.obj", "../etc/passwd"] {
        let recipe = json!({"slug": "oracle", "models": [model]}).to_string();
        let r = admin
            .post(&app, "/admin/studies/generate", &[("recipe", &recipe)])
            .await;
        let page = r.text().replace(&format!("{model:?}"), "MODEL").replace(model, "MODEL");
        assert!(page.contains("unknown model"), "{model}: {page}");
        answers.push((r.status, page));
    }
    for a in &answers[1..] {
        assert_eq!(a, &answers[0], "the same answer whatever the file");
    }
    assert_eq!(answers[0].0, StatusCode::UNPROCESSABLE_ENTITY);
}

/// A join from the client address `from`.
async fn join_from(app: &TestApp, slug: &str, body: serde_json::Value, from: [u8; 4]) -> diaphane_testkit::Reply {
    app.post_json_from(&format!("/api/s/{slug}/join"), &body, from).await
}

both_backends!(a_join_flood_is_limited_per_address_and_a_study_can_be_full);

async fn a_join_flood_is_limited_per_address_and_a_study_can_be_full(url: &str) {
    use diaphane_server::store::{DEFAULT_JOINS_PER_ADDRESS, StudySettings};
    let app = TestApp::at(url, 4).await;
    app.state.store.import(&small_package("flood")).await.unwrap();
    app.state.store.set_status("flood", StudyStatus::Open).await.unwrap();
    let limit = DEFAULT_JOINS_PER_ADDRESS as usize;
    let mut statuses = Vec::new();
    for i in 0..limit + 5 {
        statuses.push(join_from(&app, "flood", json!({"pid": format!("f{i}")}), [10, 1, 0, 1]).await);
    }
    assert!(statuses[..limit].iter().all(|r| r.status == StatusCode::OK));
    for r in &statuses[limit..] {
        assert_eq!(r.status, StatusCode::TOO_MANY_REQUESTS, "{}", r.text());
        assert!(r.headers.contains_key("retry-after"));
    }
    let pool = sqlx::AnyPool::connect(&any_url(url)).await.unwrap();
    let count = || async {
        sqlx::query_scalar::<_, i64>("SELECT COUNT(*) FROM participants")
            .fetch_one(&pool)
            .await
            .unwrap()
    };
    assert_eq!(count().await, limit as i64, "nobody created beyond the limit");
    // Another address is not held back; a lab behind one NAT address raises the limit.
    assert_eq!(
        join_from(&app, "flood", json!({"pid": "other"}), [10, 1, 0, 2])
            .await
            .status,
        StatusCode::OK
    );
    app.state
        .store
        .update_settings(
            "flood",
            &StudySettings {
                joins_per_address: Some(1000),
                max_participants: Some(Some(limit as i64 + 3)),
                ..Default::default()
            },
        )
        .await
        .unwrap();
    assert_eq!(
        join_from(
            &app,
            "flood",
            json!({"pid": "lab-1", "join_key": "lab-browser-0123456789"}),
            [10, 1, 0, 1]
        )
        .await
        .status,
        StatusCode::OK
    );
    assert_eq!(
        join_from(&app, "flood", json!({"pid": "lab-2"}), [10, 1, 0, 1])
            .await
            .status,
        StatusCode::OK
    );
    // The cap: the study is full for anyone new, and a participant who joined resumes.
    let full = join_from(&app, "flood", json!({"pid": "late"}), [10, 1, 0, 3]).await;
    assert_eq!(full.status, StatusCode::CONFLICT, "{}", full.text());
    assert!(full.text().contains("full"), "{}", full.text());
    assert_eq!(count().await, limit as i64 + 3);
    let again = join_from(
        &app,
        "flood",
        json!({"pid": "lab-1", "join_key": "lab-browser-0123456789"}),
        [10, 1, 0, 4],
    )
    .await;
    assert_eq!(again.status, StatusCode::OK, "a participant who joined resumes");
    pool.close().await;
}
