//! The participant routes in-process (router from a function, `oneshot`), on SQLite
//! and on Postgres: the whole flow, scoring from ground truth, idempotent trials, bad
//! input refused with a reason, finished participants kept out, stimuli rendered once.

use axum::body::Body;
use axum::http::{Request, StatusCode, header};
use diaphane_server::http::router;
use diaphane_server::store::{Join, unix_now};
use diaphane_testkit::*;
use http_body_util::BodyExt;
use serde_json::{Value, json};
use tower::ServiceExt;

type App = TestApp;

async fn participant_flow(app: &App) {
    let package = small_package("flow");
    app.state.store.import(&package).await.unwrap();
    // A study that is not open is not available.
    let Reply { status: s, .. } = app.get("/s/flow").await;
    assert_eq!(s, StatusCode::NOT_FOUND);
    app.state
        .store
        .set_status("flow", diaphane_server::store::StudyStatus::Open)
        .await
        .unwrap();

    let Reply {
        status: s, bytes: body, ..
    } = app.get("/healthz").await;
    assert_eq!((s, body.as_slice()), (StatusCode::OK, b"ok".as_slice()));

    // A plain GET of the link (a chat app's preview, a crawler, curl) shows the welcome
    // and creates nobody: no participant, no cell held, no cookie.
    let link = "/s/flow?PROLIFIC_PID=60d5f1c0a1b2c3d4e5f60718&STUDY_ID=s1&SESSION_ID=x9";
    let pool = sqlx::AnyPool::connect(&any_url(&app.url)).await.unwrap();
    for _ in 0..3 {
        let Reply {
            status: s,
            headers,
            bytes: page,
        } = app.get(link).await;
        assert_eq!(s, StatusCode::OK);
        assert_eq!(try_token_of(&String::from_utf8_lossy(&page)), None);
        assert!(headers.get(header::SET_COOKIE).is_none());
        assert_eq!(headers["x-robots-tag"], "noindex, nofollow");
    }
    let people: i64 = sqlx::query_scalar("SELECT COUNT(*) FROM participants")
        .fetch_one(&pool)
        .await
        .unwrap();
    assert_eq!(people, 0, "a GET creates no participant");
    let Reply {
        status: s, bytes: body, ..
    } = app.get("/api/s/flow").await;
    assert_eq!(s, StatusCode::OK);
    let welcome: Value = serde_json::from_slice(&body).unwrap();
    assert_eq!(welcome["slug"], "flow");
    assert_eq!(welcome["min_screen"], json!([320, 480]));
    assert!(welcome["consent"].as_str().unwrap().len() > 10, "{welcome}");

    // "I agree": the participant exists from here on, consented, with the cookie.
    let Reply {
        status: s,
        headers,
        bytes: body,
    } = app
        .send(
            Request::post("/api/s/flow/join")
                .header(header::CONTENT_TYPE, "application/json")
                .body(Body::from(
                    json!({"PROLIFIC_PID": "60d5f1c0a1b2c3d4e5f60718", "STUDY_ID": "s1", "SESSION_ID": "x9"})
                        .to_string(),
                ))
                .unwrap(),
        )
        .await;
    assert_eq!(s, StatusCode::OK, "{}", String::from_utf8_lossy(&body));
    let token = serde_json::from_slice::<Value>(&body).unwrap()["token"]
        .as_str()
        .unwrap()
        .to_string();
    let cookie = headers[header::SET_COOKIE].to_str().unwrap();
    assert!(
        cookie.starts_with(&format!("diaphane_flow={token};")) && cookie.contains("HttpOnly"),
        "{cookie}"
    );
    // The same link again resumes them: the page carries their token.
    let Reply {
        status: s, bytes: page, ..
    } = app.get(link).await;
    assert_eq!(s, StatusCode::OK);
    assert_eq!(token_of(&String::from_utf8_lossy(&page)), token);
    // Agreeing twice (a double click, two tabs) is the same participant.
    let (s, again) = app
        .post_json(
            "/api/s/flow/join",
            &json!({"PROLIFIC_PID": "60d5f1c0a1b2c3d4e5f60718", "STUDY_ID": "s1", "SESSION_ID": "x9"}),
        )
        .await
        .status_and_json();
    assert_eq!((s, again["token"].as_str()), (StatusCode::OK, Some(token.as_str())));
    let (s, e) = app
        .post_json("/api/s/flow/join", &json!({"PROLIFIC_PID": "x", "evil": 1}))
        .await
        .status_and_json();
    assert_eq!(s, StatusCode::UNPROCESSABLE_ENTITY, "{e}");
    let (s, _) = app.post_json("/api/s/nope/join", &json!({})).await.status_and_json();
    assert_eq!(s, StatusCode::NOT_FOUND);
    // Someone who joined without agreeing (a participant of an older version) agrees
    // before registering.
    let unconsented = app
        .state
        .store
        .join("flow", &Join::at(unix_now()))
        .await
        .unwrap()
        .participant()
        .token
        .clone();
    let (s, _) = app
        .post_json(
            &format!("/api/p/{unconsented}/register"),
            &json!({"age": 30, "gender": "female"}),
        )
        .await
        .status_and_json();
    assert_eq!(s, StatusCode::CONFLICT, "consent first");
    pool.close().await;

    let Reply {
        status: s, bytes: body, ..
    } = app.get(&format!("/api/p/{token}")).await;
    assert_eq!(s, StatusCode::OK);
    let progress: Value = serde_json::from_slice(&body).unwrap();
    assert_eq!(progress["state"], "started");
    assert_eq!(progress["consented"], true);
    let trials = trials_of(&progress).to_vec();
    // Practice gauges (2) + 3 gauges, practice depth + 1, practice text + 1.
    assert_eq!(trials.len(), 2 + 3 + 1 + 1 + 1 + 1);
    for (i, t) in trials.iter().enumerate() {
        // Only practice trials carry their answer (for the feedback after them).
        assert_eq!(t["feedback"].is_null(), t["practice"] == false, "{t}");
        assert_eq!(t["position"], i + 1);
        assert_eq!(t["gauge_start_deg"].is_array(), t["part"] == "shape", "{t}");
    }
    let practice_shape = trials
        .iter()
        .find(|t| t["practice"] == true && t["part"] == "shape")
        .unwrap();
    let truth = right_answer(&package, practice_shape["key"].as_str().unwrap());
    assert_eq!(practice_shape["feedback"]["normal"], truth["normal"]);

    let p = |path: &str| format!("/api/p/{token}{path}");
    let k0 = trials[0]["key"].as_str().unwrap();
    let (s, e) = app
        .post_json(&p("/trials"), &trial(k0, 800, right_answer(&package, k0)))
        .await
        .status_and_json();
    assert_eq!(
        s,
        StatusCode::CONFLICT,
        "trials come after consent and registration: {e}"
    );
    let Reply { status: s, .. } = app.send(Request::post(p("/finish")).body(Body::empty()).unwrap()).await;
    assert_eq!(s, StatusCode::CONFLICT);
    let Reply { status: s, .. } = app
        .send(Request::post(p("/consent")).body(Body::empty()).unwrap())
        .await;
    assert_eq!(s, StatusCode::NO_CONTENT);
    let (s, e) = app
        .post_json(&p("/register"), &json!({"age": 200, "gender": "female"}))
        .await
        .status_and_json();
    assert_eq!(s, StatusCode::UNPROCESSABLE_ENTITY);
    assert!(e["error"].as_str().unwrap().contains("age"), "{e}");
    let (s, e) = app
        .post_json(&p("/register"), &json!({"age": 30, "gender": "robot"}))
        .await
        .status_and_json();
    assert_eq!(s, StatusCode::UNPROCESSABLE_ENTITY, "{e}");
    let (s, _) = app
        .post_json(&p("/register"), &json!({"age": 30, "gender": "prefer-not-to-say"}))
        .await
        .status_and_json();
    assert_eq!(s, StatusCode::NO_CONTENT);

    // Bad input: a 4xx that says what is wrong, and nothing stored.
    let first = trials[0]["key"].as_str().unwrap();
    for (body, expected) in [
        (trial(first, 900, json!({"normal": [0.0, 0.0, 0.5]})), "length"),
        (trial(first, 901, json!({"normal": [0.0, 0.0, -1.0]})), "away"),
        (
            trial(first, 902, json!({"choice": "left"})),
            "answered with exactly `normal`",
        ),
        (
            trial("shape:nope:0", 903, json!({"normal": [0.0, 0.0, 1.0]})),
            "not one of your trials",
        ),
        (
            json!({"idempotency_key": "k-0123456789abcdef0", "trial_key": first, "time_ms": -1.0, "response": {"normal": [0.0, 0.0, 1.0]}}),
            "time_ms",
        ),
        (
            json!({"idempotency_key": "short", "trial_key": first, "time_ms": 1.0, "response": {"normal": [0.0, 0.0, 1.0]}}),
            "idempotency key",
        ),
        (json!({"trial_key": first}), "idempotency_key"),
        (
            json!({"idempotency_key": "k-0123456789abcdef1", "trial_key": first, "time_ms": 1.0, "response": {"normal": [0.0, 0.0, 1.0]}, "extra": 1}),
            "unknown field",
        ),
    ] {
        let (s, e) = app.post_json(&p("/trials"), &body.clone()).await.status_and_json();
        assert_eq!(s, StatusCode::UNPROCESSABLE_ENTITY, "{body} → {e}");
        assert!(e["error"].as_str().unwrap().contains(expected), "{body}: {e}");
    }
    let Reply { status: s, .. } = app
        .send(
            Request::post(p("/trials"))
                .header(header::CONTENT_TYPE, "application/json")
                .body(Body::from(vec![b' '; 100_000]))
                .unwrap(),
        )
        .await;
    assert_eq!(s, StatusCode::PAYLOAD_TOO_LARGE);

    // Answer all but the last trial correctly; the first shape trial twice (a retry).
    for (n, t) in trials.iter().enumerate().take(trials.len() - 1) {
        let key = t["key"].as_str().unwrap();
        let (s, ack) = app
            .post_json(&p("/trials"), &trial(key, n, right_answer(&package, key)))
            .await
            .status_and_json();
        assert_eq!(s, StatusCode::OK, "{key}: {ack}");
        assert_eq!(ack["stored"], true);
    }
    let key0 = trials[0]["key"].as_str().unwrap();
    let (s, ack) = app
        .post_json(&p("/trials"), &trial(key0, 0, right_answer(&package, key0)))
        .await
        .status_and_json();
    assert_eq!((s, ack["stored"].clone()), (StatusCode::OK, Value::Bool(false)));

    let r = app.send(Request::post(p("/finish")).body(Body::empty()).unwrap()).await;
    assert_eq!(r.status, StatusCode::CONFLICT, "{}", r.text());
    // Reloading mid-way: the progress lists what is answered.
    let Reply { bytes: body, .. } = app.get(&format!("/api/p/{token}")).await;
    let progress: Value = serde_json::from_slice(&body).unwrap();
    assert_eq!(progress["answered"].as_array().unwrap().len(), trials.len() - 1);
    assert_eq!(progress["registered"], true);

    // The last one wrong on purpose (a text trial: a typo).
    let last = trials.last().unwrap()["key"].as_str().unwrap();
    assert!(last.starts_with("text:"));
    let (s, _) = app
        .post_json(&p("/trials"), &trial(last, 99, json!({"text": "xylophone"})))
        .await
        .status_and_json();
    assert_eq!(s, StatusCode::OK);
    let Reply {
        status: s, bytes: body, ..
    } = app.send(Request::post(p("/finish")).body(Body::empty()).unwrap()).await;
    assert_eq!(s, StatusCode::OK);
    let done: Value = serde_json::from_slice(&body).unwrap();
    assert_eq!(done["completion_code"].as_str().unwrap().len(), 8);

    // Finished: neither the panel id nor the cookie starts again; no more trials.
    let Reply {
        status: s, bytes: page, ..
    } = app.get("/s/flow?PROLIFIC_PID=60d5f1c0a1b2c3d4e5f60718").await;
    assert_eq!(s, StatusCode::GONE);
    assert!(String::from_utf8_lossy(&page).contains("already taken part"));
    let Reply { status: s, .. } = app
        .send(
            Request::get("/s/flow")
                .header(header::COOKIE, format!("other=1; diaphane_flow={token}"))
                .body(Body::empty())
                .unwrap(),
        )
        .await;
    assert_eq!(s, StatusCode::GONE);
    let (s, _) = app
        .post_json(&p("/trials"), &trial(last, 98, json!({"text": "x"})))
        .await
        .status_and_json();
    assert_eq!(s, StatusCode::GONE);

    // What was stored, scored by the server.
    let pool = sqlx::AnyPool::connect(&any_url(&app.url)).await.unwrap();
    let rows: Vec<(String, f64, Option<f64>, Option<i64>, Option<i64>, String)> = sqlx::query_as(
        "SELECT t.trial_key, t.time_ms, t.angle_error_deg + COALESCE(t.abs_slant_error_deg, 0), t.depth_error, \
         t.text_error, t.method \
         FROM trials t JOIN participants p ON p.id = t.participant_id WHERE p.token = $1 ORDER BY t.id",
    )
    .bind(&token)
    .fetch_all(&pool)
    .await
    .unwrap();
    assert_eq!(rows.len(), trials.len(), "one row per trial, the retry stored nothing");
    for (key, time, angle, depth, text, method) in &rows {
        assert_eq!(method, "labels-over", "the first cell's method");
        assert!(*time >= 1500.0);
        if key.starts_with("shape:") {
            assert!(angle.unwrap() < 1e-9, "{key}: the true normal scores 0°, got {angle:?}");
        } else if key.starts_with("depth:") {
            assert_eq!(*depth, Some(0), "{key}");
        } else if key == last {
            assert_eq!(*text, Some(1), "the typo");
        } else {
            assert_eq!(*text, Some(0), "{key}: case and spaces forgiven");
        }
    }
    pool.close().await;
}

async fn stimuli_render_once(app: &App) {
    let package = small_package("stimuli");
    app.state.store.import(&package).await.unwrap();
    app.state
        .store
        .set_status("stimuli", diaphane_server::store::StudyStatus::Open)
        .await
        .unwrap();
    let token = app.joined("stimuli", "").await;
    let Reply { bytes: body, .. } = app.get(&format!("/api/p/{token}")).await;
    let progress: Value = serde_json::from_slice(&body).unwrap();
    let url = progress["trials"][0]["stimulus"].as_str().unwrap().to_string();
    let before = app.state.worker.renders();
    // Four identical requests at once: one render.
    let mut tasks = Vec::new();
    for _ in 0..4 {
        let r = router(app.state.clone());
        let u = url.clone();
        tasks.push(tokio::spawn(async move {
            r.oneshot(Request::get(u).body(Body::empty()).unwrap()).await.unwrap()
        }));
    }
    for t in tasks {
        let r = t.await.unwrap();
        assert_eq!(r.status(), StatusCode::OK);
        assert_eq!(r.headers()[header::CONTENT_TYPE], "image/png");
        let bytes = r.into_body().collect().await.unwrap().to_bytes();
        assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
    }
    assert_eq!(app.state.worker.renders() - before, 1);
    // Cached: no render on a second request.
    let Reply {
        status: s, headers: h, ..
    } = app.get(&url).await;
    assert_eq!(s, StatusCode::OK);
    assert!(h[header::CACHE_CONTROL].to_str().unwrap().contains("immutable"));
    assert_eq!(app.state.worker.renders() - before, 1);
    for bad in [
        "/stimuli/0000.png",
        "/stimuli/../../etc/passwd",
        &format!("/stimuli/{}.png", "a".repeat(64)),
        "/stimuli/x.jpg",
    ] {
        let Reply { status: s, .. } = app.get(bad).await;
        assert_eq!(s, StatusCode::NOT_FOUND, "{bad}");
    }
    let Reply { status: s, .. } = app.get("/api/p/0123456789abcdef0123456789abcdef").await;
    assert_eq!(s, StatusCode::NOT_FOUND);
    // Every module the page imports is served, from the table.
    let Reply {
        status: s, bytes: js, ..
    } = app.get("/static/main.js").await;
    assert_eq!(s, StatusCode::OK);
    let main = String::from_utf8_lossy(&js).to_string();
    assert!(main.contains("idempotency_key"));
    for module in [
        "net.js",
        "outbox.js",
        "device.js",
        "gauge.js",
        "text.js",
        "problems.js",
        "screens.js",
        "trials.js",
    ] {
        assert!(main.contains(&format!("\"./{module}\"")), "{module}");
        let Reply {
            status: s, bytes: body, ..
        } = app.get(&format!("/static/{module}")).await;
        assert_eq!(s, StatusCode::OK, "{module}");
        assert!(!body.is_empty());
    }
    let Reply { status: s, .. } = app.get("/static/study.js").await;
    assert_eq!(s, StatusCode::NOT_FOUND, "the old single script is gone");
}

/// A full queue answers 503 with Retry-After instead of piling up work.
async fn a_full_queue_says_busy(url: &str) {
    let app = TestApp::at(url, 1).await;
    let package = small_package("busy");
    app.state.store.import(&package).await.unwrap();
    // Eight distinct stimuli: the bunny at eight sizes.
    let mut urls = Vec::new();
    for k in 0..8u32 {
        let mut spec = package.scenes[0].spec.clone();
        spec.size = [200 + k, 200 + k];
        let scene =
            diaphane_renderer::Scene::resolve(spec.clone(), &diaphane_renderer::ModelRoot::new(repo())).unwrap();
        app.state
            .store
            .remember_stimulus(&scene.content_hash, &spec)
            .await
            .unwrap();
        urls.push(format!("/stimuli/{}.png", scene.content_hash));
    }
    let mut tasks = Vec::new();
    for u in urls {
        let r = router(app.state.clone());
        tasks.push(tokio::spawn(async move {
            r.oneshot(Request::get(u).body(Body::empty()).unwrap()).await.unwrap()
        }));
    }
    let mut busy = 0;
    for t in tasks {
        let r = t.await.unwrap();
        match r.status() {
            StatusCode::OK => {}
            StatusCode::SERVICE_UNAVAILABLE => {
                assert!(r.headers().contains_key(header::RETRY_AFTER));
                busy += 1;
            }
            other => panic!("unexpected {other}"),
        }
    }
    assert!(busy >= 1, "a queue of one cannot take eight renders at once");
}

/// A consent posted twice with the page's join key (a retry whose answer was lost, a
/// second tab) is one participant; the key does not carry over to another panel id.
async fn joins_by_key(app: &App) {
    let package = small_package("keys");
    app.state.store.import(&package).await.unwrap();
    app.state
        .store
        .set_status("keys", diaphane_server::store::StudyStatus::Open)
        .await
        .unwrap();
    let key = "0b7c2f9e-8a41-4a55-9d3e-5c1f0a7b6e21";
    let token = |v: &Value| v["token"].as_str().unwrap().to_string();
    let (s, first) = app
        .post_json("/api/s/keys/join", &json!({ "join_key": key }))
        .await
        .status_and_json();
    assert_eq!(s, StatusCode::OK, "{first}");
    let (s, again) = app
        .post_json("/api/s/keys/join", &json!({ "join_key": key }))
        .await
        .status_and_json();
    assert_eq!(
        (s, token(&again)),
        (StatusCode::OK, token(&first)),
        "the same participant"
    );
    // Another link in the same browser (a panel id) is another participant, and so is
    // that panel id with the key (which it may not take over).
    let (_, with_pid) = app
        .post_json("/api/s/keys/join", &json!({ "join_key": key, "pid": "p-1" }))
        .await
        .status_and_json();
    assert_ne!(token(&with_pid), token(&first));
    // That key is another participant's, so this panel id joined without one: the
    // panel id alone resumes nothing (server/tests/it/panel_ids.rs).
    let (s, with_pid_again) = app
        .post_json("/api/s/keys/join", &json!({ "join_key": key, "pid": "p-1" }))
        .await
        .status_and_json();
    assert_eq!(s, StatusCode::CONFLICT, "{with_pid_again}");
    assert!(!with_pid_again.to_string().contains(&token(&with_pid)));
    let (_, fresh) = app
        .post_json("/api/s/keys/join", &json!({ "join_key": "another-key-0123456789" }))
        .await
        .status_and_json();
    assert_ne!(token(&fresh), token(&first));
    for bad in ["short", "has spaces in it, 1234567890", &"x".repeat(65)] {
        let (s, e) = app
            .post_json("/api/s/keys/join", &json!({ "join_key": bad }))
            .await
            .status_and_json();
        assert_eq!(s, StatusCode::UNPROCESSABLE_ENTITY, "{bad:?}: {e}");
        assert!(e["error"].as_str().unwrap().contains("join key"), "{e}");
    }
    let study = app.state.store.study("keys").await.unwrap();
    let people = app
        .state
        .store
        .participants_overview(study.id, unix_now())
        .await
        .unwrap();
    assert_eq!(people.len(), 3, "first, p-1 and fresh");
}

/// The device at consent and with a changed trial, and a trial's signals: stored once.
/// Out-of-range signals are refused with a reason before anything is stored; an
/// out-of-range device record is left out and the join or answer goes through.
async fn device_and_signals(app: &App) {
    let package = small_package("dq");
    app.state.store.import(&package).await.unwrap();
    app.state
        .store
        .set_status("dq", diaphane_server::store::StudyStatus::Open)
        .await
        .unwrap();
    let device = json!({"screen_width": 390, "screen_height": 844, "viewport_width": 390, "viewport_height": 664,
                        "device_pixel_ratio": 3.0, "user_agent": "Test/1.0", "pointer": "touch"});
    let study = app.state.store.study("dq").await.unwrap();
    let count = || async {
        app.state
            .store
            .participants_overview(study.id, unix_now())
            .await
            .unwrap()
            .len()
    };
    // A device record out of range is not a reason to turn a participant away: they
    // join, and nothing of the record is stored.
    for (field, bad) in [
        ("pointer", json!("stylus")),
        ("device_pixel_ratio", json!(0)),
        ("screen_width", json!(0)),
    ] {
        let mut d = device.clone();
        d[field] = bad;
        let (s, e) = app
            .post_json("/api/s/dq/join", &json!({ "device": d }))
            .await
            .status_and_json();
        assert_eq!(s, StatusCode::OK, "{field}: {e}");
        let odd = app
            .state
            .store
            .participant(e["token"].as_str().unwrap(), unix_now())
            .await
            .unwrap();
        assert!(
            app.state.store.device_records(odd.id).await.unwrap().is_empty(),
            "{field}: a bad record is left out"
        );
    }
    assert_eq!(count().await, 3, "each joined despite its odd device record");
    let (s, joined) = app
        .post_json("/api/s/dq/join", &json!({ "device": device }))
        .await
        .status_and_json();
    assert_eq!(s, StatusCode::OK, "{joined}");
    let token = joined["token"].as_str().unwrap().to_string();
    let (s, _) = app
        .post_json(
            &format!("/api/p/{token}/register"),
            &json!({"age": 30, "gender": "other"}),
        )
        .await
        .status_and_json();
    assert_eq!(s, StatusCode::NO_CONTENT);
    let Reply { bytes: body, .. } = app.get(&format!("/api/p/{token}")).await;
    let progress: Value = serde_json::from_slice(&body).unwrap();
    // A counted trial (the stimulus sizes the methods paragraph reports are theirs).
    let key = trials_of(&progress).iter().find(|t| t["practice"] == false).unwrap()["key"]
        .as_str()
        .unwrap()
        .to_string();
    let mut body = trial(&key, 0, right_answer(&package, &key));
    body["idempotency_key"] = json!("dq-0000-0123456789abcdef");
    for bad in [
        json!({"hidden_ms": -1.0, "focus_losses": 1}),
        json!({"hidden_ms": 300.0, "focus_losses": 0}),
        json!({"stimulus_css_px": 0.0}),
        json!({"focus_losses": 100001}),
    ] {
        body["signals"] = bad.clone();
        let (s, e) = app
            .post_json(&format!("/api/p/{token}/trials"), &body.clone())
            .await
            .status_and_json();
        assert_eq!(s, StatusCode::UNPROCESSABLE_ENTITY, "{bad}: {e}");
    }
    body["signals"] = json!({"stimulus_css_px": 358.0, "stimulus_device_px": 1074.0, "hidden_ms": 400.0,
                             "focus_losses": 1, "fullscreen_exits": 0});
    let mut rotated = device.clone();
    rotated["viewport_width"] = json!(844);
    rotated["viewport_height"] = json!(390);
    rotated["stimulus_css_px"] = json!(358.0);
    body["device"] = rotated;
    for _ in 0..2 {
        let (s, e) = app
            .post_json(&format!("/api/p/{token}/trials"), &body.clone())
            .await
            .status_and_json();
        assert_eq!(s, StatusCode::OK, "{e}");
    }
    // A second trial whose device record is out of range: the answer is stored, the
    // record is not.
    let key2 = trials_of(&progress)
        .iter()
        .filter(|t| t["practice"] == false)
        .nth(1)
        .unwrap()["key"]
        .as_str()
        .unwrap()
        .to_string();
    let mut odd = trial(&key2, 1, right_answer(&package, &key2));
    let mut bad_device = device.clone();
    bad_device["device_pixel_ratio"] = json!(-1.0);
    odd["device"] = bad_device;
    odd["idempotency_key"] = json!("dq-0001-0123456789abcdef");
    let (s, e) = app
        .post_json(&format!("/api/p/{token}/trials"), &odd)
        .await
        .status_and_json();
    assert_eq!((s, e["stored"].clone()), (StatusCode::OK, json!(true)), "{e}");
    let me = app.state.store.participant(&token, unix_now()).await.unwrap();
    let records = app.state.store.device_records(me.id).await.unwrap();
    let keys: Vec<&str> = records.iter().map(|(k, _)| k.as_str()).collect();
    assert_eq!(keys, ["", key.as_str()], "the consent's record, and the trial's once");
    assert_eq!(records[1].1.viewport_width, 844);
    let q = app
        .state
        .store
        .study_quality(&study, &Default::default())
        .await
        .unwrap();
    let p = q.participants.iter().find(|p| p.id == me.id).unwrap();
    assert_eq!(p.device.as_ref().unwrap().screen_width, 390);
    assert!(
        q.participants
            .iter()
            .filter(|p| p.id != me.id)
            .all(|p| p.device.is_none())
    );
    assert_eq!(
        (p.device_changes, p.signals.timing_invalid, p.signals.focus_losses),
        (1, 1, 1)
    );
    assert_eq!(q.stimulus_css_px, [358.0]);
}

async fn participant_routes(url: &str) {
    let app = TestApp::at(url, 16).await;
    participant_flow(&app).await;
    stimuli_render_once(&app).await;
    joins_by_key(&app).await;
    device_and_signals(&app).await;
}

both_backends!(participant_routes);

/// A render queue of one, on SQLite (the queue is the worker's, not the database's).
#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn a_full_render_queue_says_busy() {
    let tmp = tempfile::tempdir().unwrap();
    a_full_queue_says_busy(&format!("sqlite://{}/busy.db", tmp.path().display())).await;
}
