//! The dashboard in-process (`oneshot`), on SQLite and Postgres: every route of the
//! admin route table refuses the anonymous (303 to the login page, or 401), experimenters
//! without the role (403) and forms without the session's CSRF token (403); logging in;
//! an owner generating, opening and managing a study; exclusion freeing a cell; and the
//! CSV round trip: the dashboard's CSV through the analysis gives exactly the
//! dashboard's numbers.

use axum::body::Body;
use axum::http::{Method, Request, StatusCode, header};
use diaphane_server::http::admin::{Need, route_table};
use diaphane_testkit::*;

use serde_json::{Value, json};

type App = TestApp;

async fn app(url: &str) -> App {
    TestApp::at(url, 16).await
}

fn recipe(slug: &str) -> String {
    json!({"slug": slug, "models": ["models/bunny.obj"], "views": 1, "gauges": 3, "label_pairs": 1, "seed": 3,
           "size": [256, 256], "methods": ["classic", "ghosting"]})
    .to_string()
}

/// A participant through the JSON API: consent, registration, every trial (shape
/// answers tilted by `off` in x), finish. Returns their id.
async fn take_part(app: &App, slug: &str, pid: &str, off: f64) -> i64 {
    let start = app
        .send(
            Request::get(format!("/s/{slug}?pid={pid}"))
                .body(Body::empty())
                .unwrap(),
        )
        .await;
    assert_eq!(start.status, StatusCode::OK, "{}", start.text());
    let post = |path: String, body: Value| {
        Request::post(path)
            .header(header::CONTENT_TYPE, "application/json")
            .body(Body::from(body.to_string()))
            .unwrap()
    };
    // The page creates nobody; agreeing does.
    let joined = app
        .send(post(format!("/api/s/{slug}/join"), json!({ "pid": pid })))
        .await;
    assert_eq!(joined.status, StatusCode::OK, "{}", joined.text());
    let joined: Value = serde_json::from_str(&joined.text()).unwrap();
    let token = joined["token"].as_str().unwrap();
    assert_eq!(
        app.send(post(format!("/api/p/{token}/consent"), json!({})))
            .await
            .status,
        StatusCode::NO_CONTENT
    );
    let r = app
        .send(post(
            format!("/api/p/{token}/register"),
            json!({"age": 30, "gender": "other"}),
        ))
        .await;
    assert_eq!(r.status, StatusCode::NO_CONTENT);
    let progress: Value = serde_json::from_str(
        &app.send(Request::get(format!("/api/p/{token}")).body(Body::empty()).unwrap())
            .await
            .text(),
    )
    .unwrap();
    let package = app.state.store.export(slug).await.unwrap();
    for (n, t) in trials_of(&progress).iter().enumerate() {
        let key = t["key"].as_str().unwrap();
        let mut answer = right_answer(&package, key);
        if let Some(normal) = answer.get("normal").cloned() {
            let v: Vec<f64> = normal.as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect();
            let w = [v[0] + off, v[1], v[2]];
            let len = (w[0] * w[0] + w[1] * w[1] + w[2] * w[2]).sqrt();
            answer = json!({"normal": [w[0] / len, w[1] / len, w[2] / len]});
        }
        let mut body = trial(key, n, answer);
        body["idempotency_key"] = json!(format!("{pid}-{n:04}-0123456789abcdef"));
        body["time_ms"] = json!(1200.0 + 97.0 * n as f64 + 1000.0 * off);
        let r = app.send(post(format!("/api/p/{token}/trials"), body)).await;
        assert_eq!(r.status, StatusCode::OK, "{}", r.text());
    }
    assert_eq!(
        app.send(post(format!("/api/p/{token}/finish"), json!({}))).await.status,
        StatusCode::OK
    );
    app.state.store.participant(token, 0).await.unwrap().id
}

/// The route's path with its parameters filled in.
fn concrete(path: &str, slug: &str, participant: i64, scene: &str) -> String {
    path.replace("{slug}", slug)
        .replace("{id}", &participant.to_string())
        .replace("{scene}", scene)
        .replace("{method}", "0")
        .replace("{part}", "shape")
        .replace("{file}", "time_ms.svg")
}

async fn every_admin_route_is_guarded(url: &str) {
    let app = app(url).await;
    for (email, admin) in [
        ("root@example.org", true),
        ("owner@example.org", false),
        ("member@example.org", false),
        ("stranger@example.org", false),
    ] {
        app.account(email, admin).await;
    }
    let owner = app.login("owner@example.org").await;
    let stranger = app.login("stranger@example.org").await;
    let member = app.login("member@example.org").await;
    let root = app.login("root@example.org").await;

    // The owner generates a draft, opens it and adds a member; a participant takes part.
    let r = owner
        .post(&app, "/admin/studies/generate", &[("recipe", &recipe("alpha"))])
        .await;
    assert_eq!(r.status, StatusCode::SEE_OTHER, "{}", r.text());
    assert_eq!(r.headers[header::LOCATION], "/admin/studies/alpha");
    let r = owner
        .post(
            &app,
            "/admin/studies/alpha/members",
            &[("email", "member@example.org"), ("role", "member")],
        )
        .await;
    assert_eq!(r.status, StatusCode::SEE_OTHER, "{}", r.text());
    assert_eq!(
        owner
            .post(&app, "/admin/studies/alpha/status", &[("status", "open")])
            .await
            .status,
        StatusCode::SEE_OTHER
    );
    let participant = take_part(&app, "alpha", "p1", 0.0).await;
    let scene = app.state.store.export("alpha").await.unwrap().scenes[0].id.clone();
    // The stranger owns a study of their own.
    let r = stranger
        .post(&app, "/admin/studies/generate", &[("recipe", &recipe("beta"))])
        .await;
    assert_eq!(r.status, StatusCode::SEE_OTHER, "{}", r.text());

    let table = route_table();
    assert!(table.len() >= 20, "the whole table");
    let anonymous = Browser::default();
    for route in &table {
        let uri = concrete(route.path, "alpha", participant, &scene);
        let is_get = route.method == Method::GET;
        let call = |b: Browser, with_csrf: bool| {
            let uri = uri.clone();
            let app = &app;
            async move {
                if is_get {
                    b.get(app, &uri).await
                } else if with_csrf {
                    b.post(app, &uri, &[]).await
                } else {
                    b.post_raw(app, &uri, &[]).await
                }
            }
        };
        if route.need == Need::Anyone {
            continue;
        }
        // Anonymous: GET → the login page (coming back here), anything else → 401.
        let r = call(anonymous.clone(), false).await;
        if is_get {
            assert_eq!(r.status, StatusCode::SEE_OTHER, "{} {uri}", route.method);
            let to = r.headers[header::LOCATION].to_str().unwrap();
            assert!(
                to.starts_with("/admin/login?next=%2Fadmin") || to.starts_with("/admin/login?next=/admin"),
                "{to}"
            );
        } else {
            assert_eq!(r.status, StatusCode::UNAUTHORIZED, "{} {uri}", route.method);
        }
        // Someone else's study, or not an administrator: 403, whatever the form holds.
        if matches!(route.need, Need::Member | Need::Owner | Need::Admin) {
            let r = call(stranger.clone(), true).await;
            assert_eq!(
                r.status,
                StatusCode::FORBIDDEN,
                "stranger: {} {uri}: {}",
                route.method,
                r.text()
            );
        }
        if route.need == Need::Owner {
            let r = call(member.clone(), true).await;
            assert_eq!(r.status, StatusCode::FORBIDDEN, "member: {} {uri}", route.method);
        }
        if route.need == Need::Member && is_get {
            let r = call(member.clone(), false).await;
            assert_eq!(r.status, StatusCode::OK, "member: GET {uri}: {}", r.text());
        }
        // A state-changing form without the session's token, or with another's: 403.
        if !is_get {
            let r = call(root.clone(), false).await;
            assert_eq!(r.status, StatusCode::FORBIDDEN, "no CSRF token: POST {uri}");
            assert!(r.text().contains("security token"), "{}", r.text());
            let r = Browser {
                csrf: stranger.csrf.clone(),
                ..root.clone()
            }
            .post(&app, &uri, &[])
            .await;
            assert_eq!(
                r.status,
                StatusCode::FORBIDDEN,
                "another session's CSRF token: POST {uri}"
            );
        }
    }
    // A saved method is its owner's: another account gets 404, as for one that does not
    // exist; and a studio frame needs its session's token in the JSON body.
    let spec = serde_json::json!({"model": "models/bunny.obj", "size": [32, 32], "opacity": "fog(dP=3)"});
    let r = owner
        .post_json(
            &app,
            "/admin/studio/methods",
            &serde_json::json!({"name": "my-fog", "spec": spec}),
        )
        .await;
    assert_eq!(r.status, StatusCode::CREATED, "{}", r.text());
    let id = serde_json::from_str::<serde_json::Value>(&r.text()).unwrap()["id"]
        .as_i64()
        .unwrap();
    let mine = owner.get(&app, &format!("/admin/studio/methods/{id}")).await;
    assert_eq!(mine.status, StatusCode::OK, "{}", mine.text());
    assert!(mine.text().contains("fog(dP=3)"), "{}", mine.text());
    for other in [&stranger, &member] {
        let r = other.get(&app, &format!("/admin/studio/methods/{id}")).await;
        assert_eq!(r.status, StatusCode::NOT_FOUND, "{}", r.text());
        assert!(!r.text().contains("fog(dP=3)"));
    }
    // Shared with a study, the method opens for that study's members, and only theirs;
    // only its owner shares it, and only with a study they are on.
    let share = |who: &Browser, what: &str, study: &str| {
        let (who, uri, study) = (
            who.clone(),
            format!("/admin/studio/methods/{id}/{what}"),
            study.to_string(),
        );
        let app = &app;
        async move { who.post_json(app, &uri, &serde_json::json!({"study": study})).await }
    };
    let r = share(&owner, "share", "alpha").await;
    assert_eq!(r.status, StatusCode::OK, "{}", r.text());
    assert!(r.text().contains("\"study_slug\":\"alpha\""), "{}", r.text());
    let theirs = member.get(&app, &format!("/admin/studio/methods/{id}")).await;
    assert_eq!(theirs.status, StatusCode::OK, "{}", theirs.text());
    let page = member.get(&app, "/admin/studio").await;
    assert!(
        page.text().contains("my-fog") && page.text().contains("owner@example.org"),
        "shared with you: {}",
        page.text()
    );
    let r = stranger.get(&app, &format!("/admin/studio/methods/{id}")).await;
    assert_eq!(r.status, StatusCode::NOT_FOUND, "{}", r.text());
    for (who, study) in [
        (&stranger, "beta"),
        (&member, "alpha"),
        (&owner, "beta"),
        (&owner, "nonesuch"),
    ] {
        let r = share(who, "share", study).await;
        assert_eq!(r.status, StatusCode::NOT_FOUND, "{study}: {}", r.text());
    }
    let r = share(&owner, "unshare", "alpha").await;
    assert_eq!(r.status, StatusCode::OK, "{}", r.text());
    let r = member.get(&app, &format!("/admin/studio/methods/{id}")).await;
    assert_eq!(r.status, StatusCode::NOT_FOUND, "unshared: {}", r.text());
    // A state too long for a link's fragment is kept under its hash, for any logged-in
    // experimenter with the link; the same spec, the same id.
    let kept = owner
        .post_json(&app, "/admin/studio/states", &serde_json::json!({"spec": spec}))
        .await;
    assert_eq!(kept.status, StatusCode::CREATED, "{}", kept.text());
    let state_id = serde_json::from_str::<Value>(&kept.text()).unwrap()["id"]
        .as_str()
        .unwrap()
        .to_string();
    assert_eq!(state_id.len(), 32);
    let twice = stranger
        .post_json(&app, "/admin/studio/states", &serde_json::json!({"spec": spec}))
        .await;
    assert!(twice.text().contains(&state_id), "{}", twice.text());
    let opened = stranger.get(&app, &format!("/admin/studio/states/{state_id}")).await;
    assert_eq!(opened.status, StatusCode::OK, "{}", opened.text());
    assert_eq!(serde_json::from_str::<Value>(&opened.text()).unwrap()["spec"], spec);
    for bad in ["0123456789abcdef0123456789abcdef", "nothex", "../../etc"] {
        let r = owner.get(&app, &format!("/admin/studio/states/{bad}")).await;
        assert_eq!(r.status, StatusCode::NOT_FOUND, "{bad}: {}", r.text());
    }
    let invalid = owner
        .post_json(
            &app,
            "/admin/studio/states",
            &serde_json::json!({"spec": {"model": "models/bunny.obj", "opacity": "fgo"}}),
        )
        .await;
    assert_eq!(invalid.status, StatusCode::UNPROCESSABLE_ENTITY, "{}", invalid.text());
    let again = owner
        .post_json(
            &app,
            "/admin/studio/methods",
            &serde_json::json!({"name": "my-fog", "spec": spec}),
        )
        .await;
    assert_eq!(again.status, StatusCode::CONFLICT, "{}", again.text());
    let preset = owner
        .post_json(
            &app,
            "/admin/studio/methods",
            &serde_json::json!({"name": "ghosting", "spec": spec}),
        )
        .await;
    assert_eq!(preset.status, StatusCode::UNPROCESSABLE_ENTITY, "{}", preset.text());
    let forged = Browser {
        csrf: stranger.csrf.clone(),
        ..owner.clone()
    }
    .post_json(&app, "/admin/studio/frame", &serde_json::json!({"spec": spec}))
    .await;
    assert_eq!(
        forged.status,
        StatusCode::FORBIDDEN,
        "another session's token in the JSON"
    );
    let framed = owner
        .post_json(
            &app,
            "/admin/studio/frame",
            &serde_json::json!({"spec": spec, "still": true}),
        )
        .await;
    assert_eq!(framed.status, StatusCode::OK, "{}", framed.text());
    assert_eq!(framed.headers[header::CONTENT_TYPE], "image/png");
    let bad = owner
        .post_json(
            &app,
            "/admin/studio/frame",
            &serde_json::json!({"spec": {"model": "models/bunny.obj", "opacity": "fog(dP=-1)"}}),
        )
        .await;
    assert_eq!(bad.status, StatusCode::UNPROCESSABLE_ENTITY, "{}", bad.text());
    assert!(bad.text().contains("\"path\":\"opacity\""), "{}", bad.text());
    let elsewhere = owner
        .post_json(
            &app,
            "/admin/studio/frame",
            &serde_json::json!({"spec": {"model": "README.md"}}),
        )
        .await;
    assert!(elsewhere.text().contains("unknown model"), "{}", elsewhere.text());
    let huge = owner
        .post_json(
            &app,
            "/admin/studio/frame",
            &serde_json::json!({"spec": {"model": "models/bunny.obj", "size": [2048, 1024]}}),
        )
        .await;
    assert_eq!(huge.status, StatusCode::TOO_MANY_REQUESTS, "{}", huge.text());
    assert!(huge.headers.contains_key(header::RETRY_AFTER));
    // An interactive frame is a lossy preview of the same render. (Each studio request
    // waits out the session's rate, 30 a second, first.)
    tokio::time::sleep(diaphane_server::http::admin::studio::MIN_FRAME_INTERVAL).await;
    let preview = owner
        .post_json(&app, "/admin/studio/frame", &serde_json::json!({"spec": spec}))
        .await;
    assert_eq!(preview.status, StatusCode::OK, "{}", preview.text());
    assert_eq!(preview.headers[header::CONTENT_TYPE], "image/jpeg");
    // A click on the model: the surface under it, in the model's coordinates; off the
    // model 404; outside the view 422 at "x".
    tokio::time::sleep(diaphane_server::http::admin::studio::MIN_FRAME_INTERVAL).await;
    let picked = owner
        .post_json(
            &app,
            "/admin/studio/pick",
            &serde_json::json!({"spec": spec, "x": 16.5, "y": 16.5}),
        )
        .await;
    assert_eq!(picked.status, StatusCode::OK, "{}", picked.text());
    let p: Value = serde_json::from_str(&picked.text()).unwrap();
    assert_eq!(p["position"].as_array().unwrap().len(), 3, "{p}");
    assert!(p["model_units_per_pixel"].as_f64().unwrap() > 0.0, "{p}");
    tokio::time::sleep(diaphane_server::http::admin::studio::MIN_FRAME_INTERVAL).await;
    let missed = owner
        .post_json(
            &app,
            "/admin/studio/pick",
            &serde_json::json!({"spec": spec, "x": 0.5, "y": 0.5}),
        )
        .await;
    assert_eq!(missed.status, StatusCode::NOT_FOUND, "{}", missed.text());
    let outside = owner
        .post_json(
            &app,
            "/admin/studio/pick",
            &serde_json::json!({"spec": spec, "x": 99, "y": 3}),
        )
        .await;
    assert_eq!(outside.status, StatusCode::UNPROCESSABLE_ENTITY, "{}", outside.text());
    assert!(outside.text().contains("\"path\":\"x\""), "{}", outside.text());
    // The 2.5D export: a zip of what `diaphane render` writes, the composite the still.
    let zipped = owner
        .post_json(&app, "/admin/studio/export", &serde_json::json!({"spec": spec}))
        .await;
    assert_eq!(zipped.status, StatusCode::OK, "{}", zipped.text());
    assert_eq!(zipped.headers[header::CONTENT_TYPE], "application/zip");
    let too_big = owner
        .post_json(
            &app,
            "/admin/studio/export",
            &serde_json::json!({"spec": {"model": "models/bunny.obj", "size": [2048, 1024]}}),
        )
        .await;
    assert_eq!(too_big.status, StatusCode::TOO_MANY_REQUESTS, "{}", too_big.text());
    assert!(too_big.text().contains("diaphane render"), "{}", too_big.text());
    let mut archive = zip::ZipArchive::new(std::io::Cursor::new(zipped.bytes)).unwrap();
    let names: Vec<String> = archive.file_names().map(|n| n.unwrap().into_owned()).collect();
    for want in [
        "scene.json",
        "composite.png",
        "manifest.json",
        "layers/layer-00.png",
        "normals.png",
    ] {
        assert!(names.iter().any(|n| n == want), "{want} in {names:?}");
    }
    let mut composite = Vec::new();
    std::io::Read::read_to_end(&mut archive.by_name("composite.png").unwrap(), &mut composite).unwrap();
    tokio::time::sleep(diaphane_server::http::admin::studio::MIN_FRAME_INTERVAL).await;
    let still = owner
        .post_json(
            &app,
            "/admin/studio/frame",
            &serde_json::json!({"spec": spec, "still": true}),
        )
        .await;
    assert_eq!(
        composite, still.bytes,
        "the export's composite is the still, byte for byte"
    );
    // A model's meshes, for the per-mesh controls: only a listed model.
    let listed = owner.get(&app, "/admin/studio/meshes?model=models/adk.obj").await;
    assert_eq!(listed.status, StatusCode::OK, "{}", listed.text());
    let meshes: serde_json::Value = serde_json::from_str(&listed.text()).unwrap();
    assert!(meshes["meshes"].as_array().unwrap().len() >= 2, "{meshes}");
    let unknown: Vec<(StatusCode, String)> = {
        let mut out = Vec::new();
        for m in ["README.md", "models/none.obj", "../etc/passwd"] {
            let r = owner.get(&app, &format!("/admin/studio/meshes?model={m}")).await;
            out.push((r.status, r.text().replace(m, "…")));
        }
        out
    };
    assert!(
        unknown.iter().all(|u| u == &unknown[0] && u.0 == StatusCode::NOT_FOUND),
        "{unknown:?}"
    );
    // The accuracy measurement: its own, smaller bound, and one at a time.
    let measured = owner
        .post_json(&app, "/admin/studio/accuracy", &serde_json::json!({"spec": spec}))
        .await;
    assert_eq!(measured.status, StatusCode::OK, "{}", measured.text());
    let m: serde_json::Value = serde_json::from_str(&measured.text()).unwrap();
    assert!(m["cases"].as_array().unwrap().len() >= 2, "{m}");
    assert!(m["chart"].as_str().unwrap().starts_with("<svg"), "{m}");
    let big = owner
        .post_json(
            &app,
            "/admin/studio/accuracy",
            &serde_json::json!({"spec": {"model": "models/bunny.obj", "size": [600, 600]}}),
        )
        .await;
    assert_eq!(big.status, StatusCode::TOO_MANY_REQUESTS, "{}", big.text());
    let held = app.state.studio_measuring.try_acquire().unwrap();
    let busy = owner
        .post_json(&app, "/admin/studio/accuracy", &serde_json::json!({"spec": spec}))
        .await;
    assert_eq!(busy.status, StatusCode::TOO_MANY_REQUESTS, "{}", busy.text());
    assert!(busy.text().contains("another accuracy measurement"), "{}", busy.text());
    drop(held);

    // A participant of another study cannot be reached through this one, not even by its
    // owner: the stranger's study gets a participant, alpha's owner tries to exclude them.
    assert_eq!(
        stranger
            .post(&app, "/admin/studies/beta/status", &[("status", "open")])
            .await
            .status,
        StatusCode::SEE_OTHER
    );
    let theirs = take_part(&app, "beta", "b1", 0.0).await;
    let r = owner
        .post(
            &app,
            &format!("/admin/studies/alpha/participants/{theirs}/exclusion"),
            &[("excluded", "1")],
        )
        .await;
    assert_eq!(r.status, StatusCode::NOT_FOUND, "{}", r.text());
    let beta = app.state.store.study("beta").await.unwrap();
    let row = app.state.store.participants_overview(beta.id, 0).await.unwrap();
    assert_eq!(row[0].activity, "finished", "untouched");

    // An administrator sees every study; the stranger only their own.
    assert!(root.get(&app, "/admin").await.text().contains("/admin/studies/beta"));
    let theirs = stranger.get(&app, "/admin").await.text();
    assert!(theirs.contains("/admin/studies/beta") && !theirs.contains("/admin/studies/alpha"));
    // A study that does not exist is 404, also for an administrator.
    assert_eq!(
        root.get(&app, "/admin/studies/nope").await.status,
        StatusCode::NOT_FOUND
    );
    // Logging out ends the session on the server, not only in the browser.
    assert_eq!(
        owner.post(&app, "/admin/logout", &[]).await.status,
        StatusCode::SEE_OTHER
    );
    assert_eq!(owner.get(&app, "/admin").await.status, StatusCode::SEE_OTHER);
}

both_backends!(every_admin_route_is_guarded);

/// The login form posted by `b` with the page's `csrf` (and `next` where given).
async fn log_in(app: &App, b: &Browser, csrf: &str, email: &str, password: &str, next: Option<&str>) -> Reply {
    let mut form = vec![("csrf", csrf), ("email", email), ("password", password)];
    form.extend(next.map(|n| ("next", n)));
    b.post_raw(app, "/admin/login", &form).await
}

async fn login_failures(app: &App) {
    app.account("ada@example.org", false).await;
    let page = app
        .send(
            Request::get("/admin/login?next=/admin/studies/x")
                .body(Body::empty())
                .unwrap(),
        )
        .await;
    let cookie = set_cookie(&page.headers, "diaphane_login").unwrap();
    let b = Browser {
        cookie: cookie.split(';').next().unwrap().to_string(),
        csrf: String::new(),
    };
    let csrf = hidden(&page.text(), "csrf");
    assert_eq!(hidden(&page.text(), "next"), "/admin/studies/x");
    let wrong = log_in(app, &b, &csrf, "ada@example.org", "not the password", None).await;
    let unknown = log_in(app, &b, &csrf, "bob@example.org", "not the password", None).await;
    // The same status and words: no telling which addresses have accounts.
    assert_eq!(
        (wrong.status, unknown.status),
        (StatusCode::UNAUTHORIZED, StatusCode::UNAUTHORIZED)
    );
    for r in [&wrong, &unknown] {
        assert!(r.text().contains("The e-mail address or the password is wrong."));
        assert!(set_cookie(&r.headers, "diaphane_admin").is_none());
    }
    // Without the login page's cookie (a cross-site form), nobody is logged in.
    let forged = log_in(
        app,
        &Browser::default(),
        &csrf,
        "ada@example.org",
        "ada@example.org password",
        None,
    )
    .await;
    assert_eq!(forged.status, StatusCode::FORBIDDEN);
    // An open redirect is not: `next` stays on the dashboard. Nor can a `next` with a
    // line break break the redirect (it was a 500).
    for next in ["//evil.example/admin", "/admin/\nx"] {
        let r = log_in(
            app,
            &b,
            &csrf,
            "ada@example.org",
            "ada@example.org password",
            Some(next),
        )
        .await;
        assert_eq!(r.status, StatusCode::SEE_OTHER, "{next:?}");
        assert_eq!(r.headers[header::LOCATION], "/admin", "{next:?}");
    }
    // Behind an HTTPS proxy the cookies are Secure.
    let page = app
        .send(
            Request::get("/admin/login")
                .header("x-forwarded-proto", "https")
                .body(Body::empty())
                .unwrap(),
        )
        .await;
    assert!(
        set_cookie(&page.headers, "diaphane_login")
            .unwrap()
            .contains("; Secure")
    );
    // A forged or expired session cookie is nobody.
    let fake = Browser {
        cookie: format!("diaphane_admin={}", "ab".repeat(16)),
        csrf: String::new(),
    };
    assert_eq!(fake.get(app, "/admin").await.status, StatusCode::SEE_OTHER);

    // Guessing is slowed down: after five failures an address is refused for a while,
    // the right password included, whether or not it has an account (429 both ways).
    for email in ["ada@example.org", "carol@example.org"] {
        for _ in 0..5 {
            let r = log_in(app, &b, &csrf, email, "a wrong guess", None).await;
            assert_eq!(r.status, StatusCode::UNAUTHORIZED);
        }
        let r = log_in(app, &b, &csrf, email, &format!("{email} password"), None).await;
        assert_eq!(r.status, StatusCode::TOO_MANY_REQUESTS, "{email}");
        let wait: u32 = r.headers[header::RETRY_AFTER].to_str().unwrap().parse().unwrap();
        assert!(wait > 0 && wait <= 900, "{wait}");
        assert!(set_cookie(&r.headers, "diaphane_admin").is_none());
    }
}

#[tokio::test]
async fn every_response_carries_the_security_headers() {
    let tmp = tempfile::tempdir().unwrap();
    let app = app(&format!("sqlite://{}/headers.db", tmp.path().display())).await;
    for uri in [
        "/healthz",
        "/admin/login",
        "/admin",
        "/s/none",
        "/static/main.js",
        "/nope",
    ] {
        let r = app.send(Request::get(uri).body(Body::empty()).unwrap()).await;
        let h = |name: &str| {
            r.headers
                .get(name)
                .map(|v| v.to_str().unwrap().to_string())
                .unwrap_or_default()
        };
        let csp = h("content-security-policy");
        assert!(
            csp.contains("script-src 'self'") && csp.contains("frame-ancestors 'none'"),
            "{uri}: {csp}"
        );
        assert!(!csp.contains("unsafe-inline"), "{uri}");
        assert_eq!(h("x-content-type-options"), "nosniff", "{uri}");
        assert_eq!(h("x-frame-options"), "DENY", "{uri}");
        assert_eq!(h("referrer-policy"), "same-origin", "{uri}");
    }
}

#[tokio::test]
async fn login_failures_say_the_same_and_log_nobody_in() {
    let tmp = tempfile::tempdir().unwrap();
    let app = app(&format!("sqlite://{}/login.db", tmp.path().display())).await;
    login_failures(&app).await;
}

fn number(v: &Value) -> Option<f64> {
    v.as_f64()
}

async fn an_owner_runs_a_study(url: &str) {
    let app = app(url).await;
    app.account("owner@example.org", false).await;
    app.account("member@example.org", false).await;
    let owner = app.login("owner@example.org").await;
    generating_and_uploading(&app, &owner).await;
    settings_and_members(&app, &owner).await;
    let ids = opening_and_taking_part(&app, &owner).await;
    let dashboard = the_csv_round_trip(&app, &owner).await;
    the_results_page(&app, &owner, &dashboard).await;
    excluding_and_closing(&app, &owner, &ids, &dashboard).await;
}

/// Generating from a recipe (a bad one, a good one, the same slug twice) and uploading
/// a package (without CSRF, escaped, tampered), then deleting that draft.
async fn generating_and_uploading(app: &App, owner: &Browser) {
    // A recipe that is not one: 422 with the reason, nothing created.
    let r = owner
        .post(app, "/admin/studies/generate", &[("recipe", "{\"slug\": \"x\"}")])
        .await;
    assert_eq!(r.status, StatusCode::UNPROCESSABLE_ENTITY);
    assert!(r.text().contains("models"), "{}", r.text());
    let r = owner
        .post(app, "/admin/studies/generate", &[("recipe", &recipe("study-a"))])
        .await;
    assert_eq!(r.status, StatusCode::SEE_OTHER, "{}", r.text());
    let page = owner.get(app, "/admin/studies/study-a").await;
    assert!(
        page.text().contains("draft") && page.text().contains("Open for participants"),
        "{}",
        page.text()
    );
    assert!(page.text().contains("Delete this draft"));
    // The same slug again: the form comes back with the problem at the slug.
    let r = owner
        .post(app, "/admin/studies/generate", &[("recipe", &recipe("study-a"))])
        .await;
    assert_eq!(r.status, StatusCode::UNPROCESSABLE_ENTITY, "{}", r.text());
    assert!(r.text().contains("data-field=\"slug\""), "{}", r.text());

    // Upload a package (multipart), then delete that draft.
    let mut package = small_package("uploaded");
    package.title = "An <uploaded> package".into();
    let boundary = "diaphane-test-boundary";
    let body = format!(
        "--{boundary}\r\nContent-Disposition: form-data; name=\"csrf\"\r\n\r\n{}\r\n--{boundary}\r\nContent-Disposition: form-data; name=\"package\"; filename=\"study.json\"\r\nContent-Type: application/json\r\n\r\n{}\r\n--{boundary}--\r\n",
        owner.csrf,
        String::from_utf8(package.to_json_bytes()).unwrap()
    );
    let upload = |body: String| {
        Request::post("/admin/studies")
            .header(header::COOKIE, &owner.cookie)
            .header(
                header::CONTENT_TYPE,
                format!("multipart/form-data; boundary={boundary}"),
            )
            .body(Body::from(body))
            .unwrap()
    };
    // Without the CSRF field the upload is refused, whatever else the form holds.
    let without = body.replacen(
        &format!("name=\"csrf\"\r\n\r\n{}", owner.csrf),
        "name=\"note\"\r\n\r\nx",
        1,
    );
    assert_ne!(without, body);
    assert_eq!(app.send(upload(without)).await.status, StatusCode::FORBIDDEN);
    assert!(app.state.store.study("uploaded").await.is_err(), "nothing imported");
    let r = app.send(upload(body.clone())).await;
    assert_eq!(r.status, StatusCode::SEE_OTHER, "{}", r.text());
    let page = owner.get(app, "/admin/studies/uploaded").await;
    assert!(
        page.text().contains("An &#60;uploaded&#62; package") && !page.text().contains("<uploaded>"),
        "{}",
        &page.text()[..page.text().len().min(1500)]
    );
    // A tampered package (an answer that is not true) is refused with the reason.
    let mut tampered = small_package("tampered");
    tampered
        .scenes
        .iter_mut()
        .find(|s| !s.truth.gauges.is_empty())
        .unwrap()
        .truth
        .gauges[0]
        .normal = [0.0, 0.0, 1.0];
    let r = app
        .send(upload(body.replace(
            &String::from_utf8(package.to_json_bytes()).unwrap(),
            &String::from_utf8(tampered.to_json_bytes()).unwrap(),
        )))
        .await;
    assert_eq!(r.status, StatusCode::UNPROCESSABLE_ENTITY, "{}", r.text());
    assert_eq!(
        owner.post(app, "/admin/studies/uploaded/delete", &[]).await.status,
        StatusCode::SEE_OTHER
    );
    assert_eq!(
        owner.get(app, "/admin/studies/uploaded").await.status,
        StatusCode::NOT_FOUND
    );
}

async fn settings_and_members(app: &App, owner: &Browser) {
    // Settings: a bad one is refused with the reason; a good one sticks.
    let settings = |code: &'static str| {
        vec![
            ("title", "Study A"),
            ("consent_text", "We record your answers. <b>bold?</b>"),
            ("completion_code", code),
            ("redirect_url", ""),
            ("active_timeout_s", "900"),
        ]
    };
    let r = owner
        .post(app, "/admin/studies/study-a/settings", &settings("no spaces allowed"))
        .await;
    assert_eq!(r.status, StatusCode::UNPROCESSABLE_ENTITY);
    assert!(r.text().contains("completion code"), "{}", r.text());
    // The page comes back with what was written, the problem at its field.
    assert!(r.text().contains("data-field=\"completion_code\""), "{}", r.text());
    assert!(r.text().contains("value=\"no spaces allowed\""), "the edit is kept");
    assert!(
        r.text().contains("&#60;b&#62;bold?&#60;/b&#62;") || r.text().contains("&lt;b&gt;bold?"),
        "the consent text is kept"
    );
    assert_eq!(
        owner
            .post(app, "/admin/studies/study-a/settings", &settings("DONE-42"))
            .await
            .status,
        StatusCode::SEE_OTHER
    );
    let study = app.state.store.study("study-a").await.unwrap();
    assert_eq!(
        (study.completion_code.as_str(), study.active_timeout_s),
        ("DONE-42", 900)
    );

    // Members: the last owner stays; an unknown address is 404.
    for (email, status) in [
        ("owner@example.org", StatusCode::CONFLICT),
        ("nobody@example.org", StatusCode::NOT_FOUND),
        ("member@example.org", StatusCode::SEE_OTHER),
    ] {
        let form = [("email", email), ("role", "member")];
        let r = owner.post(app, "/admin/studies/study-a/members", &form).await;
        assert_eq!(r.status, status, "making {email} a member");
    }
}

/// Opens study-a and sends four participants through it; returns their ids.
async fn opening_and_taking_part(app: &App, owner: &Browser) -> Vec<i64> {
    // Open; nobody has taken part: no results, and the statistics say so.
    assert_eq!(
        owner
            .post(app, "/admin/studies/study-a/status", &[("status", "open")])
            .await
            .status,
        StatusCode::SEE_OTHER
    );
    assert!(
        owner
            .get(app, "/admin/studies/study-a/results")
            .await
            .text()
            .contains("No results yet")
    );
    let empty: Value =
        serde_json::from_str(&owner.get(app, "/admin/studies/study-a/analysis.json").await.text()).unwrap();
    assert_eq!(empty["trials"], 0);
    // Two participants per method, answering differently.
    let mut ids = Vec::new();
    for (i, off) in [0.05, 0.3, 0.1, 0.5].iter().enumerate() {
        ids.push(take_part(app, "study-a", &format!("p{i}"), *off).await);
    }
    let page = owner.get(app, "/admin/studies/study-a").await.text();
    assert_eq!(page.matches("<td class=\"state\">finished</td>").count(), 4, "{page}");

    ids
}

/// Returns the dashboard's default analysis, which later phases compare against.
async fn the_csv_round_trip(app: &App, owner: &Browser) -> Value {
    // The CSV round trip: the dashboard's download, through `analyze`, gives exactly the
    // dashboard's numbers, at every level and interval the dashboard offers.
    let csv = owner.get(app, "/admin/studies/study-a/trials.csv").await;
    assert_eq!(csv.status, StatusCode::OK);
    assert!(
        csv.headers[header::CONTENT_TYPE]
            .to_str()
            .unwrap()
            .starts_with("text/csv")
    );
    let mut cli = Vec::new();
    app.state.store.export_trials("study-a", &mut cli).await.unwrap();
    assert_eq!(
        csv.text().as_bytes(),
        cli.as_slice(),
        "the download is the CLI's export"
    );
    for (confidence, rate, by_model, unit) in [
        (
            0.95,
            "adjusted-wald",
            false,
            diaphane_study::analysis::Unit::Participant,
        ),
        (0.90, "wilson", true, diaphane_study::analysis::Unit::Trial),
        (0.99, "clopper-pearson", false, diaphane_study::analysis::Unit::Trial),
        (0.95, "wilson", true, diaphane_study::analysis::Unit::Participant),
    ] {
        let dashboard: Value = serde_json::from_str(
            &owner
                .get(
                    app,
                    &format!(
                        "/admin/studies/study-a/analysis.json?confidence={confidence:.2}&rate={rate}&unit={}{}",
                        unit.name(),
                        if by_model { "&by_model=1" } else { "" }
                    ),
                )
                .await
                .text(),
        )
        .unwrap();
        let data = diaphane_study::analysis::read_csv(csv.text().as_bytes(), by_model).unwrap();
        let options = diaphane_study::analysis::Options {
            confidence,
            rate_interval: match rate {
                "wilson" => diaphane_study::stats::RateInterval::Wilson,
                "clopper-pearson" => diaphane_study::stats::RateInterval::ClopperPearson,
                _ => diaphane_study::stats::RateInterval::AdjustedWald,
            },
            by_model,
            unit,
        };
        assert_eq!(dashboard["unit"], unit.name());
        let offline = serde_json::to_value(data.report(&options).unwrap()).unwrap();
        assert_eq!(
            offline, dashboard,
            "analyze of the CSV = the dashboard at {confidence} {rate}"
        );
        let summaries = dashboard["summaries"].as_array().unwrap();
        let angle: Vec<&Value> = summaries
            .iter()
            .filter(|s| s["variable"] == "angle_error_deg" && s["model"].is_null())
            .collect();
        assert_eq!(angle.len(), 2, "one per method");
        for s in &angle {
            assert_eq!(s["participants"], 2);
            assert!(number(&s["ci_low"]).unwrap() < number(&s["estimate"]).unwrap());
        }
        assert!(
            dashboard["comparisons"]
                .as_array()
                .unwrap()
                .iter()
                .any(|c| c["test"] == "welch-log")
        );
    }
    // The analysis of the downloaded file is the dashboard's JSON (and `diaphane analyze`
    // prints that analysis: cli/tests/cli/analyze.rs).
    let dashboard: Value =
        serde_json::from_str(&owner.get(app, "/admin/studies/study-a/analysis.json").await.text()).unwrap();
    let of_the_file = diaphane_study::analysis::read_csv_bytes(csv.text().as_bytes(), false)
        .unwrap()
        .report(&Default::default())
        .unwrap();
    assert_eq!(
        serde_json::to_value(&of_the_file).unwrap(),
        dashboard,
        "the downloaded CSV's analysis = the dashboard"
    );

    dashboard
}

async fn the_results_page(app: &App, owner: &Browser, dashboard: &Value) {
    // The page shows those numbers, each in its own row (each cell carries its exact value).
    let results = owner.get(app, "/admin/studies/study-a/results").await.text();
    for s in dashboard["summaries"].as_array().unwrap() {
        let table = format!(
            "data-part=\"{}\" data-variable=\"{}\"",
            s["part"].as_str().unwrap(),
            s["variable"].as_str().unwrap()
        );
        let at = results
            .find(&format!("<table class=\"summaries\" {table}"))
            .unwrap_or_else(|| panic!("{table}"));
        let rest = &results[at..];
        let rest = &rest[..rest.find("</table>").unwrap()];
        let row_at = rest
            .find(&format!(
                "<tr data-method=\"{}\" data-model=\"all\">",
                s["method"].as_str().unwrap()
            ))
            .unwrap_or_else(|| panic!("{table} {}", s["method"]));
        let row = &rest[row_at..];
        let row = &row[..row.find("</tr>").unwrap()];
        let values: Vec<&str> = row
            .split("data-value=\"")
            .skip(1)
            .map(|v| v.split('"').next().unwrap())
            .collect();
        let shown = |v: &Value| v.as_f64().map(|x| x.to_string()).unwrap_or_default();
        assert_eq!(
            values,
            vec![
                shown(&s["estimate"]),
                shown(&s["sd"]),
                shown(&s["ci_low"]),
                shown(&s["ci_high"])
            ],
            "{table} {}",
            s["method"]
        );
        assert!(
            row.contains(&format!("<td class=\"num\">{}</td>", s["n"])),
            "n of {table}"
        );
    }
    assert!(results.contains("Accuracy and time, side by side") && results.matches("<svg").count() >= 4);
    let svg = owner
        .get(app, "/admin/studies/study-a/plots/shape/angle_error_deg.svg")
        .await;
    assert_eq!(svg.headers[header::CONTENT_TYPE], "image/svg+xml; charset=utf-8");
    roxmltree::Document::parse(&svg.text()).expect("an SVG document");
    assert_eq!(
        owner
            .get(app, "/admin/studies/study-a/plots/shape/nope.svg")
            .await
            .status,
        StatusCode::NOT_FOUND
    );
    assert_eq!(
        owner
            .get(app, "/admin/studies/study-a/results?confidence=0.5")
            .await
            .status,
        StatusCode::UNPROCESSABLE_ENTITY
    );
    // Every table and chart says what it counts; participants unless asked otherwise.
    let tables =
        results.matches("<table class=\"summaries\"").count() + results.matches("<table class=\"comparisons\"").count();
    assert!(tables > 4);
    assert!(
        results
            .matches("<caption>participant-level (n = participants)</caption>")
            .count()
            >= tables,
        "a caption on every table"
    );
    assert!(
        results.contains("(95 % CI, participant-level (n = participants))"),
        "the charts' titles"
    );
    assert!(results.contains("<table class=\"mixed\""), "the mixed models");
    assert!(
        results.contains("unit=participant"),
        "the JSON and SVG links keep the unit"
    );
    let trial = owner.get(app, "/admin/studies/study-a/results?unit=trial").await.text();
    assert!(trial.contains("<caption>trial-level (n = trials, each counted as independent)</caption>"));
    assert!(
        trial.contains("not in a paper"),
        "trial-level numbers come with a warning"
    );
    assert_eq!(
        owner
            .get(app, "/admin/studies/study-a/results?unit=everyone")
            .await
            .status,
        StatusCode::UNPROCESSABLE_ENTITY
    );
}

async fn excluding_and_closing(app: &App, owner: &Browser, ids: &[i64], dashboard: &Value) {
    // Excluding a participant leaves their trials out and frees their cell; restoring
    // takes both back.
    let before = app
        .state
        .store
        .cell_counts("study-a", diaphane_server::store::unix_now())
        .await
        .unwrap();
    let total: i64 = before.iter().flatten().sum();
    // An exclusion needs a reason.
    for reason in [None, Some(""), Some("   ")] {
        let mut form = vec![("excluded", "1")];
        form.extend(reason.map(|r| ("reason", r)));
        let r = owner
            .post(
                app,
                &format!("/admin/studies/study-a/participants/{}/exclusion", ids[0]),
                &form,
            )
            .await;
        assert_eq!(r.status, StatusCode::UNPROCESSABLE_ENTITY, "{reason:?}");
    }
    let r = owner
        .post(
            app,
            &format!("/admin/studies/study-a/participants/{}/exclusion", ids[0]),
            &[("excluded", "1"), ("reason", "answered every gauge in under 300 ms")],
        )
        .await;
    assert_eq!(r.status, StatusCode::SEE_OTHER);
    let mut csv = Vec::new();
    app.state.store.export_participants("study-a", &mut csv).await.unwrap();
    assert!(
        String::from_utf8_lossy(&csv).contains("answered every gauge in under 300 ms"),
        "the reason is exported"
    );
    let after = app
        .state
        .store
        .cell_counts("study-a", diaphane_server::store::unix_now())
        .await
        .unwrap();
    assert_eq!(after.iter().flatten().sum::<i64>(), total - 1);
    let fewer: Value =
        serde_json::from_str(&owner.get(app, "/admin/studies/study-a/analysis.json").await.text()).unwrap();
    assert!(fewer["trials"].as_u64().unwrap() < dashboard["trials"].as_u64().unwrap());
    let csv = owner.get(app, "/admin/studies/study-a/trials.csv").await.text();
    let offline = diaphane_study::analysis::read_csv(csv.as_bytes(), false)
        .unwrap()
        .report(&Default::default())
        .unwrap();
    assert_eq!(
        serde_json::to_value(offline).unwrap(),
        fewer,
        "the CSV marks the excluded; analyze leaves them out"
    );
    assert!(
        owner
            .get(app, "/admin/studies/study-a")
            .await
            .text()
            .contains("<td class=\"state\">excluded</td>")
    );
    let r = owner
        .post(
            app,
            &format!("/admin/studies/study-a/participants/{}/exclusion", ids[0]),
            &[("excluded", "0")],
        )
        .await;
    assert_eq!(r.status, StatusCode::SEE_OTHER);
    let restored: Value =
        serde_json::from_str(&owner.get(app, "/admin/studies/study-a/analysis.json").await.text()).unwrap();
    assert_eq!(&restored, dashboard);
    // A participant that does not exist: 404.
    let r = owner
        .post(
            app,
            "/admin/studies/study-a/participants/999999/exclusion",
            &[("excluded", "1")],
        )
        .await;
    assert_eq!(r.status, StatusCode::NOT_FOUND);
    // A study with participants is not deleted.
    assert_eq!(
        owner.post(app, "/admin/studies/study-a/delete", &[]).await.status,
        StatusCode::CONFLICT
    );
    // participants.csv downloads too.
    let p = owner.get(app, "/admin/studies/study-a/participants.csv").await;
    assert_eq!(p.text().lines().count(), 5);
    // Close.
    assert_eq!(
        owner
            .post(app, "/admin/studies/study-a/status", &[("status", "closed")])
            .await
            .status,
        StatusCode::SEE_OTHER
    );
    assert_eq!(
        app.state.store.study("study-a").await.unwrap().status,
        diaphane_server::store::StudyStatus::Closed
    );
}

both_backends!(an_owner_runs_a_study);
