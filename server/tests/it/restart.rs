//! A restart under load, in-process on both backends: a cold server met by a herd of
//! progress GETs and trial POSTs computes each cell's plan once and answers every
//! request; a warming server says so on /healthz until every open study's plans are
//! computed, and computes none of them twice. (The timing of a real restart is
//! `scripts/bench-restart.sh`'s, in docs/benchmarks.md, not a timed assertion here.)

use std::collections::BTreeSet;
use std::sync::Arc;

use axum::http::StatusCode;
use diaphane_server::store::StudyStatus;
use diaphane_testkit::*;
use serde_json::json;

async fn open(app: &TestApp, slug: &str) -> diaphane_generator::StudyPackage {
    let package = small_package(slug);
    app.state.store.import(&package).await.unwrap();
    app.state.store.set_status(slug, StudyStatus::Open).await.unwrap();
    package
}

both_backends!(
    a_restart_herd_computes_each_plan_once_sqlite,
    a_restart_herd_computes_each_plan_once_postgres,
    herd
);

async fn herd(url: &str) {
    let app = Arc::new(TestApp::at(url, 8).await);
    let package = open(&app, "herd").await;
    // Participants in every cell, as a running study has them.
    let mut tokens = Vec::new();
    for n in 0..12 {
        tokens.push(app.registered("herd", &format!("pid=h{n}")).await);
    }
    let pool = sqlx::AnyPool::connect(&any_url(url)).await.unwrap();
    let cells: Vec<(String, i64, i64)> =
        sqlx::query_as("SELECT token, row_index, method_index FROM participants ORDER BY id")
            .fetch_all(&pool)
            .await
            .unwrap();
    pool.close().await;
    let distinct: BTreeSet<(i64, i64)> = cells.iter().map(|c| (c.1, c.2)).collect();
    assert!(distinct.len() > 1, "several cells: {distinct:?}");
    assert_eq!(
        app.state.plans.computed(),
        0,
        "nothing planned before the herd (a cold start)"
    );
    // 120 requests at once: a progress GET and a trial POST per participant, ten times over.
    let mut tasks = Vec::new();
    for i in 0..120 {
        let (token, row, method) = cells[i % cells.len()].clone();
        let app = app.clone();
        let key = diaphane_study::plan::plan(&package, row as usize, method as usize).unwrap()[0]
            .key
            .clone();
        tasks.push(tokio::spawn(async move {
            if i % 2 == 0 {
                app.get(&format!("/api/p/{token}")).await.status
            } else {
                app.post_json(
                    &format!("/api/p/{token}/trials"),
                    &json!({"idempotency_key": format!("herd-{i:04}-0123456789abcdef"), "trial_key": key,
                            "time_ms": 2000.0, "response": {"normal": [0.0, 0.0, 1.0]}}),
                )
                .await
                .status
            }
        }));
    }
    for t in tasks {
        assert_eq!(t.await.unwrap(), StatusCode::OK);
    }
    assert_eq!(
        app.state.plans.computed(),
        distinct.len() as u64,
        "each cell's plan computed once, however many asked at once"
    );
    let _ = tokens;
}

both_backends!(
    a_warming_server_says_so_until_its_plans_are_computed_sqlite,
    a_warming_server_says_so_until_its_plans_are_computed_postgres,
    warming
);

async fn warming(url: &str) {
    let app = TestApp::at(url, 8).await;
    let package = open(&app, "warm").await;
    // A draft is not warmed: nobody can take it.
    app.state.store.import(&small_package("draft")).await.unwrap();
    let cells = diaphane_study::plan::latin_rows(&package).unwrap().len() * package.methods.len();
    let warming = diaphane_server::http::plans::spawn_warming(&app.state);
    let first = app.get("/healthz").await;
    assert_eq!(
        (first.status, first.text().as_str()),
        (StatusCode::SERVICE_UNAVAILABLE, "warming")
    );
    assert_eq!(first.headers["retry-after"], "1");
    // A participant who comes meanwhile is answered (their own cell's plan, once).
    let token = app.registered("warm", "pid=w1").await;
    assert_eq!(app.get(&format!("/api/p/{token}")).await.status, StatusCode::OK);
    warming.await.unwrap();
    let ready = app.get("/healthz").await;
    assert_eq!((ready.status, ready.text().as_str()), (StatusCode::OK, "ok"));
    assert_eq!(
        app.state.plans.computed(),
        cells as u64,
        "every open cell once, the draft's none"
    );
    assert_eq!(app.get(&format!("/api/p/{token}")).await.status, StatusCode::OK);
    assert_eq!(app.state.plans.computed(), cells as u64, "warm: nothing computed again");
}

/// A server stopped as a crash would (its accept loop aborted, as `LiveServer::stop`
/// does) leaves none of its tasks running: the daily retention loop it started ends
/// with it. Before, each stop left one behind, holding a connection pool.
#[tokio::test(flavor = "current_thread")]
async fn a_crashed_server_leaves_no_task_running() {
    let dir = tempfile::tempdir().unwrap();
    let app = TestApp::at(&format!("sqlite://{}", dir.path().join("t.db").display()), 8).await;
    let alive = || tokio::runtime::Handle::current().metrics().num_alive_tasks();
    let settle = || async {
        for _ in 0..20 {
            tokio::task::yield_now().await;
        }
        tokio::time::sleep(std::time::Duration::from_millis(50)).await;
    };
    settle().await;
    let before = alive();
    let mut server = LiveServer::start(app.state.clone()).await;
    settle().await;
    assert!(alive() > before, "the server runs tasks of its own");
    for _ in 0..3 {
        server.stop().await;
        server.restart().await;
        settle().await;
    }
    server.stop().await;
    settle().await;
    assert_eq!(alive(), before, "tasks left running after the server stopped");
}
