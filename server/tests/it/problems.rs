//! The participant page's way out, in-process on both backends: problem reports
//! (bounded in size and rate, kept for the monitor), the withdrawal from the problem
//! screen (recorded as such, with the study's way out), and the trials whose time does
//! not measure thinking (outage, resize), marked with their reason and left out.

use std::net::SocketAddr;

use axum::body::Body;
use axum::extract::ConnectInfo;
use axum::http::{Request, StatusCode, header};
use diaphane_server::store::{StudySettings, StudyStatus};
use diaphane_testkit::*;
use serde_json::{Value, json};

async fn open(app: &TestApp, slug: &str) {
    app.state.store.import(&small_package(slug)).await.unwrap();
    app.state.store.set_status(slug, StudyStatus::Open).await.unwrap();
}

/// A report from the client address `from`.
async fn report(app: &TestApp, slug: &str, body: &Value, from: [u8; 4]) -> StatusCode {
    let mut req = Request::post(format!("/api/s/{slug}/problems"))
        .header(header::CONTENT_TYPE, "application/json")
        .body(Body::from(body.to_string()))
        .unwrap();
    req.extensions_mut()
        .insert(ConnectInfo(SocketAddr::from((from, 40_000))));
    app.send(req).await.status
}

both_backends!(problem_reports_are_kept_bounded_and_shown);

async fn problem_reports_are_kept_bounded_and_shown(url: &str) {
    let app = TestApp::at(url, 4).await;
    open(&app, "probs").await;
    let token = app.registered("probs", "pid=p1").await;
    let ok = json!({"reference": "K7Q2-M9XA", "kind": "stimulus", "detail": "x".repeat(2000),
                    "trial_key": "depth:probs-depth-1", "token": token});
    assert_eq!(report(&app, "probs", &ok, [10, 0, 0, 1]).await, StatusCode::NO_CONTENT);
    // Before anyone has joined (no token) a report is anonymous; a foreign token is too.
    let anonymous = json!({"reference": "ABCD-EFGH", "kind": "error", "detail": "TypeError: x is undefined"});
    assert_eq!(
        report(&app, "probs", &anonymous, [10, 0, 0, 1]).await,
        StatusCode::NO_CONTENT
    );
    let problems = app
        .state
        .store
        .recent_problems(app.state.store.study("probs").await.unwrap().id, 10)
        .await
        .unwrap();
    assert_eq!(problems.len(), 2);
    assert_eq!(problems[0].reference, "ABCD-EFGH");
    assert_eq!(problems[0].participant_id, None);
    assert!(problems[1].participant_id.is_some(), "the token names the participant");
    assert!(problems[1].detail.chars().count() < 600, "the detail is cut");
    assert!(
        problems[1].detail.ends_with("(1500 more characters)"),
        "{}",
        problems[1].detail
    );

    // What a report may not be: each answered with a reason, nothing stored.
    for (bad, status) in [
        (
            json!({"reference": "K7Q2-M9XA", "kind": "panic"}),
            StatusCode::UNPROCESSABLE_ENTITY,
        ),
        (
            json!({"reference": "<b>", "kind": "error"}),
            StatusCode::UNPROCESSABLE_ENTITY,
        ),
        (
            json!({"reference": "K7Q2-M9XA", "kind": "error", "extra": 1}),
            StatusCode::UNPROCESSABLE_ENTITY,
        ),
        (json!(["K7Q2-M9XA"]), StatusCode::UNPROCESSABLE_ENTITY),
        (
            json!({"reference": "K7Q2-M9XA", "kind": "error", "detail": "y".repeat(5000)}),
            StatusCode::PAYLOAD_TOO_LARGE,
        ),
    ] {
        assert_eq!(report(&app, "probs", &bad, [10, 0, 0, 2]).await, status, "{bad}");
    }
    assert_eq!(
        report(&app, "nope", &anonymous, [10, 0, 0, 2]).await,
        StatusCode::NOT_FOUND
    );

    // The rate: one address gets PROBLEMS_PER_CLIENT per window, then 429 with Retry-After;
    // another address is not held back by it.
    let limit = diaphane_server::http::problems::PROBLEMS_PER_CLIENT;
    let mut statuses = Vec::new();
    for _ in 0..limit + 3 {
        statuses.push(report(&app, "probs", &anonymous, [10, 0, 0, 3]).await);
    }
    assert!(
        statuses[..limit as usize].iter().all(|s| *s == StatusCode::NO_CONTENT),
        "{statuses:?}"
    );
    assert!(
        statuses[limit as usize..]
            .iter()
            .all(|s| *s == StatusCode::TOO_MANY_REQUESTS),
        "{statuses:?}"
    );
    assert_eq!(
        report(&app, "probs", &anonymous, [10, 0, 0, 4]).await,
        StatusCode::NO_CONTENT
    );

    // The monitor lists them, markup shown as text.
    app.account("admin@example.org", true).await;
    let admin = app.login("admin@example.org").await;
    let page = admin.get(&app, "/admin/studies/probs").await;
    assert_eq!(page.status, StatusCode::OK, "{}", page.text());
    let html = page.text();
    assert!(
        html.contains("id=\"problem-list\"") && html.contains("K7Q2-M9XA"),
        "the monitor shows the reports"
    );
}

both_backends!(
    a_participant_withdraws_from_the_problem_screen_sqlite,
    a_participant_withdraws_from_the_problem_screen_postgres,
    withdrawal
);

async fn withdrawal(url: &str) {
    let app = TestApp::at(url, 4).await;
    open(&app, "wd").await;
    let token = app.registered("wd", "pid=w1").await;
    let r = app
        .post_json(
            &format!("/api/p/{token}/withdraw"),
            &json!({"reference": "K7Q2-M9XA", "keep": true}),
        )
        .await;
    assert_eq!(r.status, StatusCode::OK, "{}", r.text());
    // Not through Prolific: the study's completion code is how they show they took part.
    let study = app.state.store.study("wd").await.unwrap();
    assert_eq!(r.json()["how"], "code");
    assert_eq!(r.json()["completion_code"], study.completion_code.as_str());
    let pool = sqlx::AnyPool::connect(&any_url(url)).await.unwrap();
    let (state, reason, at): (String, Option<String>, Option<String>) =
        sqlx::query_as("SELECT state, exclusion_reason, withdrawn_at FROM participants WHERE external_id = 'w1'")
            .fetch_one(&pool)
            .await
            .unwrap();
    assert_eq!(state, "excluded", "their cell is free again");
    assert!(reason.unwrap().contains("withdrew from the page") && at.is_some());
    // Withdrawn, they post nothing more.
    let t = app
        .post_json(
            &format!("/api/p/{token}/trials"),
            &json!({"idempotency_key": "0123456789abcdef-w", "trial_key": "text:x", "time_ms": 1000.0,
                    "response": {"text": "a"}}),
        )
        .await;
    assert!(t.status.is_client_error(), "{}", t.status);
    // After a withdrawal the token is dead, for a second withdrawal too (a retried
    // request whose answer was lost): 410 with its code, which the page shows as the
    // withdrawal it was.
    let again = app
        .post_json(&format!("/api/p/{token}/withdraw"), &json!({"keep": true}))
        .await;
    assert_eq!(
        (again.status, again.json()["code"].clone()),
        (StatusCode::GONE, json!("withdrawn"))
    );

    // A page that came through Prolific's link says so (a study without Prolific's id).
    let linked = app.registered("wd", "pid=w2").await;
    let r = app
        .post_json(
            &format!("/api/p/{linked}/withdraw"),
            &json!({"from_panel": true, "keep": true}),
        )
        .await;
    assert_eq!((r.status, r.json()["how"].as_str()), (StatusCode::OK, Some("panel")));
    // Through Prolific: they return the study there; no code is handed out.
    app.state
        .store
        .update_settings(
            "wd",
            &StudySettings {
                prolific_study_id: Some(Some("s1".into())),
                ..Default::default()
            },
        )
        .await
        .unwrap();
    let panel = app.registered("wd", "PROLIFIC_PID=pp1&STUDY_ID=s1&SESSION_ID=x1").await;
    let r = app
        .post_json(&format!("/api/p/{panel}/withdraw"), &json!({"keep": false}))
        .await;
    assert_eq!((r.status, r.json()["how"].as_str()), (StatusCode::OK, Some("panel")));
    assert_eq!(r.json()["erased"], true);

    assert_eq!(r.json()["completion_code"], Value::Null);
    // Unknown tokens and bodies: 404, 422.
    let r = app
        .post_json(
            "/api/p/0123456789abcdef0123456789abcdef/withdraw",
            &json!({"keep": true}),
        )
        .await;
    assert_eq!(r.status, StatusCode::NOT_FOUND);
    let r = app
        .post_json(&format!("/api/p/{panel}/withdraw"), &json!({"why": 1}))
        .await;
    assert_eq!(r.status, StatusCode::UNPROCESSABLE_ENTITY);
    pool.close().await;
}

both_backends!(times_outside_the_plausible_range_are_stored_and_marked);

/// 1e-300, 5e-324 and 49 ms, and above 30 minutes: stored (the answer counts) and marked
/// `implausible`; 50 ms and 30 minutes count; 0, negative and infinite are refused.
async fn times_outside_the_plausible_range_are_stored_and_marked(url: &str) {
    let app = TestApp::at(url, 4).await;
    open(&app, "times").await;
    let token = app.registered("times", "pid=t1").await;
    let progress = app.get(&format!("/api/p/{token}")).await.json();
    let trials = trials_of(&progress).to_vec();
    let post = |i: usize, time: Value| {
        let t = &trials[i];
        let response = some_answer(t["part"].as_str().unwrap_or_default());
        json!({"idempotency_key": format!("0123456789abcdef-t{i}"), "trial_key": t["key"], "time_ms": time,
               "response": response})
    };
    for (time, status) in [
        (json!(0.0), StatusCode::UNPROCESSABLE_ENTITY),
        (json!(-5.0), StatusCode::UNPROCESSABLE_ENTITY),
        (json!("Infinity"), StatusCode::UNPROCESSABLE_ENTITY),
    ] {
        let r = app
            .post_json(&format!("/api/p/{token}/trials"), &post(0, time.clone()))
            .await;
        assert_eq!(r.status, status, "{time}: {}", r.text());
    }
    let cases = [
        (1e-300, "implausible"),
        (5e-324, "implausible"),
        (49.0, "implausible"),
        (50.0, ""),
        (1_800_000.0, ""),
        (1_800_000.5, "implausible"),
    ];
    assert!(trials.len() >= cases.len());
    for (i, (time, _)) in cases.iter().enumerate() {
        let r = app
            .post_json(&format!("/api/p/{token}/trials"), &post(i, json!(time)))
            .await;
        assert_eq!(r.status, StatusCode::OK, "{time}: {}", r.text());
    }
    let mut csv = Vec::new();
    app.state.store.export_trials("times", &mut csv).await.unwrap();
    let mut reader = csv::Reader::from_reader(csv.as_slice());
    let h = reader.headers().unwrap().clone();
    let col = |name: &str| h.iter().position(|c| c == name).unwrap();
    let rows: Vec<csv::StringRecord> = reader.records().map(Result::unwrap).collect();
    assert_eq!(rows.len(), cases.len(), "every answer stored");
    for (row, (time, reason)) in rows.iter().zip(cases) {
        assert_eq!(row[col("time_ms")].parse::<f64>().unwrap(), time);
        assert_eq!(&row[col("timing_invalid_reason")], reason, "{time}");
        assert_eq!(
            &row[col("timing_invalid")],
            if reason.is_empty() { "0" } else { "1" },
            "{time}"
        );
    }
    // The dashboard's statistics leave the implausible times out (the answers count).
    let study = app.state.store.study("times").await.unwrap();
    let report = app
        .state
        .store
        .analysis_dataset(&study, false)
        .await
        .unwrap()
        .report(&diaphane_study::analysis::Options::default())
        .unwrap();
    for s in report
        .summaries
        .iter()
        .filter(|s| s.variable == diaphane_study::Var::Time)
    {
        let mean = s.estimate.unwrap();
        assert!((50.0..=1_800_000.0).contains(&mean), "{}: {mean}", s.part);
    }
}

both_backends!(an_outage_or_a_resize_spoils_the_time_and_says_why);

async fn an_outage_or_a_resize_spoils_the_time_and_says_why(url: &str) {
    let app = TestApp::at(url, 4).await;
    open(&app, "why").await;
    let token = app.registered("why", "pid=r1").await;
    let progress = app.get(&format!("/api/p/{token}")).await.json();
    let trials: Vec<(String, Value)> = trials_of(&progress)
        .iter()
        .take(3)
        .map(|t| {
            let response = some_answer(t["part"].as_str().unwrap_or_default());
            (t["key"].as_str().unwrap().to_string(), response)
        })
        .collect();
    assert_eq!(trials.len(), 3);
    let signals = [
        json!({"hidden_ms": 0.0, "focus_losses": 0, "outage_ms": 6000.0, "resizes": 0}),
        json!({"hidden_ms": 0.0, "focus_losses": 0, "outage_ms": 0.0, "resizes": 2}),
        json!({"hidden_ms": 0.0, "focus_losses": 0, "outage_ms": 0.0, "resizes": 0}),
    ];
    for (i, ((key, response), s)) in trials.iter().zip(&signals).enumerate() {
        let r = app
            .post_json(
                &format!("/api/p/{token}/trials"),
                &json!({"idempotency_key": format!("0123456789abcdef-{i}"), "trial_key": key, "time_ms": 1500.0,
                        "response": response, "signals": s}),
            )
            .await;
        assert_eq!(r.status, StatusCode::OK, "{}", r.text());
    }
    let bad = app
        .post_json(
            &format!("/api/p/{token}/trials"),
            &json!({"idempotency_key": "0123456789abcdef-x", "trial_key": trials[0].0, "time_ms": 1500.0,
                    "response": trials[0].1, "signals": {"outage_ms": -1.0}}),
        )
        .await;
    assert_eq!(bad.status, StatusCode::UNPROCESSABLE_ENTITY);
    let mut csv = Vec::new();
    app.state.store.export_trials("why", &mut csv).await.unwrap();
    let mut reader = csv::Reader::from_reader(csv.as_slice());
    let h = reader.headers().unwrap().clone();
    let col = |name: &str| h.iter().position(|c| c == name).unwrap();
    let rows: Vec<csv::StringRecord> = reader.records().map(Result::unwrap).collect();
    let got: Vec<(&str, &str)> = rows
        .iter()
        .map(|r| (&r[col("timing_invalid")], &r[col("timing_invalid_reason")]))
        .collect();
    assert_eq!(got, [("1", "outage"), ("1", "resize"), ("0", "")]);
}
