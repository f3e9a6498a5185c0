//! What an attack on the server found, each finding as it was reproduced, on SQLite and
//! Postgres: NUL in any text is a 422 (Postgres answered 500 with its own message),
//! a server failure never shows a database's message, packages are validated at
//! upload, uploads are read up to the documented limit, CSV cells cannot run as
//! formulas, a registration is fixed once trials are stored, unmatched API routes
//! answer JSON, and Prolific's ids can be required.

use axum::body::Body;
use axum::http::{Request, StatusCode, header};
use diaphane_generator::StudyPackage;
use diaphane_server::store::{StudySettings, StudyStatus};
use diaphane_testkit::*;
use serde_json::{Value, json};

async fn open_study(app: &TestApp, package: &StudyPackage) {
    app.state.store.import(package).await.unwrap();
    app.state
        .store
        .set_status(&package.slug, StudyStatus::Open)
        .await
        .unwrap();
}

fn first_key(progress: &Value, part: &str) -> String {
    trials_of(progress)
        .iter()
        .find(|t| t["part"] == part)
        .unwrap_or_else(|| panic!("a {part} trial"))["key"]
        .as_str()
        .unwrap()
        .to_string()
}

fn refused_for_nul(r: &Reply, what: &str) {
    assert_eq!(r.status, StatusCode::UNPROCESSABLE_ENTITY, "{what}: {}", r.text());
    assert!(r.text().contains("NUL"), "{what} says why: {}", r.text());
}

async fn nul_is_refused_in_every_text(url: &str) {
    let app = TestApp::at(url, 16).await;
    let package = small_package("nul");
    open_study(&app, &package).await;
    let token = app.registered("nul", "pid=p1").await;
    let progress = app.get(&format!("/api/p/{token}")).await.json();
    let (shape, text) = (first_key(&progress, "shape"), first_key(&progress, "text"));
    let trials = format!("/api/p/{token}/trials");
    let post = |body: Value| {
        let app = &app;
        let trials = trials.clone();
        async move { app.post_json(&trials, &body).await }
    };
    let right = right_answer(&package, &shape);
    refused_for_nul(
        &post(json!({"idempotency_key": "k\u{0}-0123456789abcdef", "trial_key": shape, "time_ms": 900.0, "response": right})).await,
        "an idempotency key",
    );
    refused_for_nul(
        &post(json!({"idempotency_key": "k1-0123456789abcdef", "trial_key": "shape\u{0}", "time_ms": 900.0, "response": right})).await,
        "a trial key",
    );
    refused_for_nul(
        &post(json!({"idempotency_key": "k2-0123456789abcdef", "trial_key": text, "time_ms": 900.0, "response": {"text": "ab\u{0}c"}})).await,
        "a typed answer",
    );
    let r = app
        .post_json(
            &format!("/api/p/{token}/register"),
            &json!({"age": 30, "gender": "fe\u{0}male"}),
        )
        .await;
    refused_for_nul(&r, "a registration");
    for address in [
        "/s/nul?pid=a%00b",
        "/s/nul?PROLIFIC_PID=p&STUDY_ID=s%00&SESSION_ID=x",
        "/s/nu%00l",
        "/api/p/%00/trials",
        "/admin/studies/nul%00",
    ] {
        refused_for_nul(&app.get(address).await, address);
    }
    assert_eq!(app.state.store.trials_stored().await.unwrap(), 0, "nothing stored");

    // The dashboard: a setting, the login form, an upload, a recipe and a member.
    app.account("owner@example.org", true).await;
    let owner = app.login("owner@example.org").await;
    let r = owner
        .post(
            &app,
            "/admin/studies/nul/settings",
            &[
                ("title", "A\u{0}B"),
                ("consent_text", "ok"),
                ("completion_code", "DONE"),
                ("redirect_url", ""),
                ("active_timeout_s", "900"),
            ],
        )
        .await;
    refused_for_nul(&r, "a title");
    assert!(r.text().contains("title"), "the field is named: {}", r.text());
    assert_eq!(app.state.store.study("nul").await.unwrap().title, package.title);
    let r = owner
        .post(
            &app,
            "/admin/studies/nul/members",
            &[("email", "a\u{0}@example.org"), ("role", "member")],
        )
        .await;
    refused_for_nul(&r, "a member's address");
    let mut tampered = small_package("nul-upload");
    tampered.title = "x\u{0}y".into();
    let r = owner
        .upload(
            &app,
            "/admin/studies",
            "package",
            "study.json",
            &tampered.to_json_bytes(),
        )
        .await;
    refused_for_nul(&r, "an uploaded package");
    assert!(app.state.store.study("nul-upload").await.is_err());
    let r = owner
        .post(
            &app,
            "/admin/studies/generate",
            &[("recipe", r#"{"slug": "x", "models": ["models/bunny\u0000.obj"]}"#)],
        )
        .await;
    refused_for_nul(&r, "a recipe");
    let page = app.get("/admin/login").await;
    let login = Browser {
        cookie: set_cookie(&page.headers, "diaphane_login")
            .unwrap()
            .split(';')
            .next()
            .unwrap()
            .to_string(),
        csrf: String::new(),
    };
    let r = login
        .post_raw(
            &app,
            "/admin/login",
            &[
                ("csrf", &hidden(&page.text(), "csrf")),
                ("email", "owner@example.org\u{0}"),
                ("password", "x"),
            ],
        )
        .await;
    refused_for_nul(&r, "a login");
    // The store refuses it too, whoever calls it (the CLI's `study set`).
    let e = app
        .state
        .store
        .update_settings(
            "nul",
            &StudySettings {
                consent_text: Some("a\u{0}b".into()),
                ..StudySettings::default()
            },
        )
        .await
        .unwrap_err();
    assert!(e.to_string().contains("NUL"), "{e}");
}

both_backends!(nul_is_refused_in_every_text);

async fn server_failures_never_show_the_database(url: &str) {
    let app = TestApp::at(url, 16).await;
    open_study(&app, &small_package("down")).await;
    let token = app.registered("down", "pid=p1").await;
    app.account("owner@example.org", true).await;
    let owner = app.login("owner@example.org").await;
    // The database goes away under the server.
    app.state.store.close().await;
    for r in [
        app.get(&format!("/api/p/{token}")).await,
        app.get("/healthz").await,
        owner.get(&app, "/admin").await,
    ] {
        assert_eq!(r.status, StatusCode::INTERNAL_SERVER_ERROR, "{}", r.text());
        let text = r.text().to_lowercase();
        assert!(text.contains("internal error (reference "), "{text}");
        for leak in ["database", "pool", "sqlx", "sqlite", "postgres", "closed"] {
            assert!(!text.contains(leak), "{leak:?} in {text}");
        }
    }
}

both_backends!(server_failures_never_show_the_database);

/// A study upload's body: `study.json` padded with spaces (still the same JSON) so that
/// the whole multipart body is exactly `total` bytes.
fn padded_upload(owner: &Browser, package: &StudyPackage, total: usize) -> Request<Body> {
    let json = package.to_json_bytes();
    let overhead = owner.upload_overhead("package", "study.json");
    assert!(total >= overhead + json.len());
    let mut file = json;
    file.resize(total - overhead, b' ');
    let r = owner.upload_request("/admin/studies", "package", "study.json", &file);
    assert_eq!(http_body::Body::size_hint(r.body()).exact(), Some(total as u64));
    r
}

async fn uploads_are_read_up_to_the_documented_limit(url: &str) {
    let app = TestApp::at(url, 16).await;
    app.account("owner@example.org", false).await;
    let owner = app.login("owner@example.org").await;
    let mut package = small_package("big");
    let limit = diaphane_server::http::admin::UPLOAD_LIMIT;
    for (slug, total, expected) in [
        // Over axum's default 2 MiB, which the CSRF check used to apply: a 403.
        ("big", 2_200_000, StatusCode::SEE_OTHER),
        ("at-the-limit", limit, StatusCode::SEE_OTHER),
        ("over-the-limit", limit + 1, StatusCode::PAYLOAD_TOO_LARGE),
    ] {
        package.slug = slug.into();
        let r = app.send(padded_upload(&owner, &package, total)).await;
        assert_eq!(r.status, expected, "{slug} ({total} bytes): {}", r.text());
        assert_eq!(
            app.state.store.study(slug).await.is_ok(),
            expected == StatusCode::SEE_OTHER,
            "{slug}"
        );
    }
}

both_backends!(uploads_are_read_up_to_the_documented_limit);

async fn packages_are_validated_at_upload(url: &str) {
    let app = TestApp::at(url, 16).await;
    app.account("owner@example.org", false).await;
    let owner = app.login("owner@example.org").await;
    let good = small_package("valid");
    type Edit = fn(&mut StudyPackage);
    let cases: [(&str, Edit, &str); 7] = [
        (
            "empty",
            |p| {
                p.models.clear();
                p.scenes.clear();
                p.text_trials.clear();
            },
            "models: give 1",
        ),
        (
            "practice only",
            |p| {
                p.scenes.retain(|s| s.practice);
                p.text_trials.retain(|t| t.practice);
            },
            "no trial outside practice",
        ),
        (
            "a method twice",
            |p| p.methods.push(p.methods[0].clone()),
            "is listed twice",
        ),
        (
            "a thousand methods",
            |p| p.methods = (0..1000).map(|i| p.methods[i % 2].clone()).collect(),
            // Counted by the pre-scan, before the package is parsed.
            "methods: at most 16",
        ),
        ("a title of 1 MiB", |p| p.title = "T".repeat(1 << 20), "title"),
        ("an empty title", |p| p.title = " ".into(), "title"),
        ("a model twice", |p| p.models.push(p.models[0].clone()), "models[1]"),
    ];
    for (i, (what, edit, field)) in cases.into_iter().enumerate() {
        let mut p = good.clone();
        p.slug = format!("invalid-{i}");
        edit(&mut p);
        let r = owner
            .upload(&app, "/admin/studies", "package", "study.json", &p.to_json_bytes())
            .await;
        assert_eq!(r.status, StatusCode::UNPROCESSABLE_ENTITY, "{what}: {}", r.text());
        assert!(r.text().contains(field), "{what} names {field:?}: {}", r.text());
        assert!(
            app.state.store.study(&p.slug).await.is_err(),
            "{what}: nothing imported"
        );
        // The command line's import reads packages through the same check.
        assert!(StudyPackage::from_json(&String::from_utf8(p.to_json_bytes()).unwrap()).is_err());
    }
    let r = owner
        .upload(&app, "/admin/studies", "package", "study.json", &good.to_json_bytes())
        .await;
    assert_eq!(r.status, StatusCode::SEE_OTHER, "{}", r.text());
}

both_backends!(packages_are_validated_at_upload);

const FORMULA: &str = "=HYPERLINK(\"http://attacker.example/\",\"click\")";

async fn csv_cells_cannot_run_as_formulas(url: &str) {
    let app = TestApp::at(url, 16).await;
    let package = small_package("formula");
    open_study(&app, &package).await;
    let pid = diaphane_server::http::admin::percent_encode(FORMULA);
    let token = app.registered("formula", &format!("pid={pid}")).await;
    let progress = app.get(&format!("/api/p/{token}")).await.json();
    for (n, t) in trials_of(&progress).iter().enumerate() {
        let key = t["key"].as_str().unwrap();
        // Tilted answers, so that signed errors (negative numbers) are in the file.
        let response = match t["part"].as_str().unwrap() {
            "shape" => json!({"normal": [-0.3, 0.2, 0.87f64.sqrt()]}),
            _ => right_answer(&package, key),
        };
        let r = app
            .post_json(&format!("/api/p/{token}/trials"), &trial(key, n, response))
            .await;
        assert_eq!(r.status, StatusCode::OK, "{}", r.text());
    }
    let mut participants = Vec::new();
    app.state
        .store
        .export_participants("formula", &mut participants)
        .await
        .unwrap();
    let mut trials = Vec::new();
    app.state.store.export_trials("formula", &mut trials).await.unwrap();
    for (name, csv) in [("participants.csv", &participants), ("trials.csv", &trials)] {
        let text = String::from_utf8(csv.clone()).unwrap();
        let mut reader = csv::Reader::from_reader(csv.as_slice());
        let headers = reader.headers().unwrap().clone();
        let external = headers.iter().position(|h| h == "external_id").unwrap();
        let mut negative_numbers = 0;
        for record in reader.records() {
            let record = record.unwrap();
            assert_eq!(&record[external], format!("'{FORMULA}"), "{name}");
            for (h, cell) in headers.iter().zip(record.iter()) {
                if diaphane_server::export::is_numeric_column(h) {
                    assert!(!cell.starts_with('\''), "{name}: numbers stay numbers ({h} = {cell:?})");
                    negative_numbers += cell.starts_with('-') as usize;
                } else {
                    assert!(
                        !cell.starts_with(diaphane_study::analysis::FORMULA_STARTS),
                        "{name}: {h} = {cell:?} would run as a formula"
                    );
                }
            }
        }
        // The raw bytes too: the cell is quoted (it holds quotes) and must open with the
        // ' inside its quotes, not with the formula.
        let quoted = format!("\"{}", FORMULA.replace('"', "\"\""));
        assert!(!text.contains(&quoted), "{name}: {text}");
        assert!(
            text.contains(&format!("\"'{}", FORMULA.replace('"', "\"\""))),
            "{name}: {text}"
        );
        if name == "trials.csv" {
            assert!(negative_numbers > 0, "signed errors are written as numbers");
        }
    }
    // `analyze` reads the file and gives the dashboard's numbers.
    let study = app.state.store.study("formula").await.unwrap();
    let from_store = app
        .state
        .store
        .analysis_dataset(&study, false)
        .await
        .unwrap()
        .report(&Default::default())
        .unwrap();
    let from_csv = diaphane_study::analysis::read_csv(trials.as_slice(), false)
        .unwrap()
        .report(&Default::default())
        .unwrap();
    assert_eq!(
        serde_json::to_value(from_csv).unwrap(),
        serde_json::to_value(from_store).unwrap()
    );
}

both_backends!(csv_cells_cannot_run_as_formulas);

async fn small_findings(url: &str) {
    let app = TestApp::at(url, 16).await;
    let package = small_package("small");
    open_study(&app, &package).await;
    // Unmatched API routes and methods answer JSON.
    let r = app.get("/api/nope").await;
    assert_eq!(r.status, StatusCode::NOT_FOUND);
    assert!(r.json()["error"].is_string(), "{}", r.text());
    let r = app.get("/api/p/0123456789abcdef0123456789abcdef/trials").await;
    assert_eq!(r.status, StatusCode::METHOD_NOT_ALLOWED);
    assert!(r.json()["error"].is_string(), "{}", r.text());
    let r = app.get("/nothing-here").await;
    assert_eq!(r.status, StatusCode::NOT_FOUND);
    assert!(r.text().contains("<html"), "a page elsewhere");

    // A registration is fixed once a trial is stored under it; the same values again
    // (a retried post) are fine.
    let token = app.registered("small", "pid=p1").await;
    let progress = app.get(&format!("/api/p/{token}")).await.json();
    let key = first_key(&progress, "shape");
    let register = format!("/api/p/{token}/register");
    let r = app.post_json(&register, &json!({"age": 44, "gender": "male"})).await;
    assert_eq!(r.status, StatusCode::NO_CONTENT, "before any trial it may change");
    let r = app
        .post_json(
            &format!("/api/p/{token}/trials"),
            &trial(&key, 0, right_answer(&package, &key)),
        )
        .await;
    assert_eq!(r.status, StatusCode::OK);
    let r = app.post_json(&register, &json!({"age": 45, "gender": "male"})).await;
    assert_eq!(r.status, StatusCode::CONFLICT, "{}", r.text());
    let r = app.post_json(&register, &json!({"age": 44, "gender": "male"})).await;
    assert_eq!(r.status, StatusCode::NO_CONTENT, "{}", r.text());
    // A participation that has ended takes no registration: 410, not "cannot change".
    let ended = app.registered("small", "pid=p2").await;
    let who = app
        .state
        .store
        .participant(&ended, diaphane_server::store::unix_now())
        .await
        .unwrap();
    app.state
        .store
        .set_excluded(who.id, Some("test: excluded"))
        .await
        .unwrap();
    let r = app
        .post_json(
            &format!("/api/p/{ended}/register"),
            &json!({"age": 50, "gender": "other"}),
        )
        .await;
    assert_eq!(r.status, StatusCode::GONE, "{}", r.text());

    // An idempotency key is counted in characters: 64 two-byte characters pass, 65 do not.
    for (key, expected) in [
        ("é".repeat(64), StatusCode::OK),
        ("é".repeat(65), StatusCode::UNPROCESSABLE_ENTITY),
    ] {
        let r = app
            .post_json(
                &format!("/api/p/{token}/trials"),
                &json!({"idempotency_key": key, "trial_key": key_of(&progress, 1), "time_ms": 900.0, "response": {"normal": [0.0, 0.0, 1.0]}}),
            )
            .await;
        assert_eq!(r.status, expected, "{} characters: {}", key.chars().count(), r.text());
    }
}

fn key_of(progress: &Value, i: usize) -> String {
    progress["trials"][i]["key"].as_str().unwrap().to_string()
}

both_backends!(small_findings);

async fn prolific_ids_can_be_required(url: &str) {
    let app = TestApp::at(url, 16).await;
    open_study(&app, &small_package("panel")).await;
    // Off: a panel id alone joins, but resumes nobody from another browser (without
    // Prolific's session id it is no proof: server/tests/it/panel_ids.rs).
    let page = app.joined("panel", "PROLIFIC_PID=aaa").await;
    let again = app.get("/s/panel?PROLIFIC_PID=aaa").await;
    assert_eq!(try_token_of(&again.text()), None, "a panel id alone is no credential");
    assert!(!again.text().contains(&page));
    app.state
        .store
        .update_settings(
            "panel",
            &StudySettings {
                prolific_study_id: Some(Some("abc123".into())),
                ..StudySettings::default()
            },
        )
        .await
        .unwrap();
    for (link, expected) in [
        ("/s/panel", StatusCode::UNPROCESSABLE_ENTITY),
        (
            "/s/panel?PROLIFIC_PID=bbb&SESSION_ID=s1",
            StatusCode::UNPROCESSABLE_ENTITY,
        ),
        (
            "/s/panel?PROLIFIC_PID=bbb&STUDY_ID=other&SESSION_ID=s1",
            StatusCode::UNPROCESSABLE_ENTITY,
        ),
        // A plain `pid` does not stand in for PROLIFIC_PID.
        (
            "/s/panel?pid=bbb&STUDY_ID=abc123&SESSION_ID=s1",
            StatusCode::UNPROCESSABLE_ENTITY,
        ),
        (
            "/s/panel?PROLIFIC_PID=bbb&STUDY_ID=abc123&SESSION_ID=s1",
            StatusCode::OK,
        ),
    ] {
        let r = app.get(link).await;
        assert_eq!(r.status, expected, "{link}: {}", r.text());
    }
    let first = app
        .joined("panel", "PROLIFIC_PID=bbb&STUDY_ID=abc123&SESSION_ID=s1")
        .await;
    // The same panel id in another session does not take over the participant, by its
    // link or by agreeing.
    let other = app.get("/s/panel?PROLIFIC_PID=bbb&STUDY_ID=abc123&SESSION_ID=s2").await;
    assert_eq!(other.status, StatusCode::CONFLICT, "{}", other.text());
    assert!(!other.text().contains(&first));
    let other = app
        .post_json(
            "/api/s/panel/join",
            &json!({"PROLIFIC_PID": "bbb", "STUDY_ID": "abc123", "SESSION_ID": "s2"}),
        )
        .await;
    assert_eq!(other.status, StatusCode::CONFLICT, "{}", other.text());
    assert!(!other.text().contains(&first));
    // Nor does a join without Prolific's ids.
    let r = app.post_json("/api/s/panel/join", &json!({"pid": "zzz"})).await;
    assert_eq!(r.status, StatusCode::UNPROCESSABLE_ENTITY, "{}", r.text());
    let study = app.state.store.study("panel").await.unwrap();
    let before = app
        .state
        .store
        .participants_overview(study.id, diaphane_server::store::unix_now())
        .await
        .unwrap()
        .len();
    assert_eq!(before, 2, "aaa and bbb; the refused links created nobody");
    // Off again.
    app.state
        .store
        .update_settings(
            "panel",
            &StudySettings {
                prolific_study_id: Some(None),
                ..StudySettings::default()
            },
        )
        .await
        .unwrap();
    assert_eq!(app.get("/s/panel?pid=ccc").await.status, StatusCode::OK);
    assert_eq!(
        app.send(
            Request::get("/s/panel?pid=ccc")
                .header(header::COOKIE, "x=y")
                .body(Body::empty())
                .unwrap()
        )
        .await
        .status,
        StatusCode::OK
    );
}

both_backends!(prolific_ids_can_be_required);
