//! The experimenter's side, in-process on SQLite and Postgres: pilot runs (started from
//! the dashboard, taken through the participant's API, kept out of every statistic, cell,
//! cap and default export, deleted with one click and with their draft), the consent
//! screen's generated list and duration, the confirmation pages, the codebook, the
//! generator form that keeps its recipe, and administrators in Members.

use axum::http::{StatusCode, header};
use diaphane_server::store::unix_now;
use diaphane_testkit::*;
use serde_json::{Value, json};

fn recipe(slug: &str) -> String {
    json!({"slug": slug, "models": ["models/bunny.obj"], "views": 1, "gauges": 2, "label_pairs": 1, "seed": 5,
           "size": [256, 256], "methods": ["classic", "ghosting"]})
    .to_string()
}

/// The participant token a pilot's redirect sets as the study's cookie.
fn pilot_token(r: &Reply, slug: &str) -> String {
    assert_eq!(r.status, StatusCode::SEE_OTHER, "{}", r.text());
    assert_eq!(r.headers[header::LOCATION], format!("/s/{slug}").as_str());
    let cookie = r
        .headers
        .get_all(header::SET_COOKIE)
        .iter()
        .filter_map(|v| v.to_str().ok())
        .find(|c| c.starts_with(&format!("diaphane_{}=", slug.replace('-', "_"))))
        .expect("the participant cookie")
        .to_string();
    let value = cookie.split(';').next().unwrap();
    value.split_once('=').unwrap().1.to_string()
}

/// A pilot's session: it arrives unconsented, then goes as a participant's does.
async fn take_as_pilot(app: &TestApp, slug: &str, token: &str) {
    let progress = app.get(&format!("/api/p/{token}")).await.json();
    assert_eq!(progress["pilot"], true, "{progress}");
    assert_eq!(progress["consented"], false, "a pilot goes through the consent screen");
    assert!(progress["study"]["recorded"].as_array().unwrap().len() >= 4);
    take_as_participant(app, slug, token, &progress).await;
}

async fn pilots(url: &str) {
    let app = TestApp::at(url, 16).await;
    app.account("owner@example.org", false).await;
    app.account("admin@example.org", true).await;
    let owner = app.login("owner@example.org").await;
    let r = owner
        .post(&app, "/admin/studies/generate", &[("recipe", &recipe("pilot-me"))])
        .await;
    assert_eq!(r.status, StatusCode::SEE_OTHER, "{}", r.text());
    let study = app.state.store.study("pilot-me").await.unwrap();

    // A draft's public link stays closed to everyone else.
    assert_eq!(app.get("/api/s/pilot-me").await.status, StatusCode::NOT_FOUND);
    let r = app.post_json("/api/s/pilot-me/join", &json!({})).await;
    assert_eq!(r.status, StatusCode::NOT_FOUND, "{}", r.text());

    // A pilot in a chosen cell (row 1, method 2), and one at random; a cell the study
    // does not have is refused.
    let bad = owner
        .post(&app, "/admin/studies/pilot-me/pilot", &[("cell", "9-9")])
        .await;
    assert_eq!(bad.status, StatusCode::UNPROCESSABLE_ENTITY, "{}", bad.text());
    let r = owner
        .post(&app, "/admin/studies/pilot-me/pilot", &[("cell", "1-2")])
        .await;
    let chosen = pilot_token(&r, "pilot-me");
    let p = app.state.store.participant(&chosen, 0).await.unwrap();
    assert_eq!((p.row, p.method, p.pilot), (0, 1, true));
    take_as_pilot(&app, "pilot-me", &chosen).await;
    let r = owner
        .post(&app, "/admin/studies/pilot-me/pilot", &[("cell", "random")])
        .await;
    let random = pilot_token(&r, "pilot-me");
    take_as_pilot(&app, "pilot-me", &random).await;

    // In no cell, no statistic, no quality list, no default export.
    let cells = app.state.store.cell_counts("pilot-me", unix_now()).await.unwrap();
    assert!(cells.iter().flatten().all(|&n| n == 0), "{cells:?}");
    let analysis = owner.get(&app, "/admin/studies/pilot-me/analysis.json").await.json();
    assert_eq!(analysis["trials"], 0, "{analysis}");
    let quality = app
        .state
        .store
        .study_quality(&study, &Default::default())
        .await
        .unwrap();
    assert!(
        quality.participants.is_empty(),
        "pilots are not in the data-quality list"
    );
    let trials = owner.get(&app, "/admin/studies/pilot-me/trials.csv").await.text();
    let rows = csv_rows(&trials);
    assert_eq!(rows.len(), 1, "only the header: {trials}");
    assert!(!rows[0].iter().any(|c| c == "pilot"), "no pilot column without pilots");
    let people = owner.get(&app, "/admin/studies/pilot-me/participants.csv").await.text();
    assert_eq!(csv_rows(&people).len(), 1);
    // With the filter: both pilots' trials, marked.
    let with = csv_rows(
        &owner
            .get(&app, "/admin/studies/pilot-me/trials.csv?pilots=1")
            .await
            .text(),
    );
    let pilot_col = with[0].iter().position(|c| c == "pilot").expect("a pilot column");
    assert!(with.len() > 2 && with[1..].iter().all(|r| r[pilot_col] == "1"));
    let people = csv_rows(
        &owner
            .get(&app, "/admin/studies/pilot-me/participants.csv?pilots=1")
            .await
            .text(),
    );
    assert_eq!(people.len(), 3);
    // `analyze` on an export that includes pilots leaves them out, as the dashboard
    // does: the same report as on the default export, and no participant for the rules.
    let with_text = owner
        .get(&app, "/admin/studies/pilot-me/trials.csv?pilots=1")
        .await
        .text();
    let report = |csv: &str| {
        let data = diaphane_study::analysis::read_csv(csv.as_bytes(), false).unwrap();
        format!("{:?}", data.report(&diaphane_study::analysis::Options::default()))
    };
    assert_eq!(report(&with_text), report(&trials));
    let signals = diaphane_study::quality::signals_from_csv(with_text.as_bytes(), None).unwrap();
    assert!(
        signals.is_empty(),
        "pilots are no participants for the rules: {signals:?}"
    );
    // The CLI's export agrees with the download, both ways.
    let mut cli = Vec::new();
    app.state.store.export_trials("pilot-me", &mut cli).await.unwrap();
    assert_eq!(String::from_utf8(cli).unwrap(), trials);

    // The monitor lists them as pilots, with a delete button and no exclusion.
    let page = owner.get(&app, "/admin/studies/pilot-me").await.text();
    assert_eq!(page.matches("data-pilot=\"1\"").count(), 2, "{page}");
    assert!(page.contains("pilot: <strong>2</strong>"), "counted apart");
    assert!(page.contains("Delete pilot"));

    // Pilots count against no cap: with a cap of one, a real participant still joins.
    app.state
        .store
        .update_settings(
            "pilot-me",
            &diaphane_server::store::StudySettings {
                max_participants: Some(Some(1)),
                ..Default::default()
            },
        )
        .await
        .unwrap();
    // Deleting the draft first says what goes with it.
    let confirm = owner.get(&app, "/admin/studies/pilot-me/delete").await.text();
    assert!(confirm.contains("Its 2 pilot runs are deleted with it"), "{confirm}");

    // Opening asks first, saying who is taking part.
    let confirm = owner.get(&app, "/admin/studies/pilot-me/status?to=open").await;
    assert_eq!(confirm.status, StatusCode::OK);
    assert!(
        confirm.text().contains("nobody is taking part now"),
        "{}",
        confirm.text()
    );
    assert!(confirm.text().contains("2 pilot runs"));
    let r = owner
        .post(&app, "/admin/studies/pilot-me/status", &[("status", "open")])
        .await;
    assert_eq!(r.status, StatusCode::SEE_OTHER);
    let joined = app.post_json("/api/s/pilot-me/join", &json!({})).await;
    assert_eq!(
        joined.status,
        StatusCode::OK,
        "the cap of 1 is not taken by pilots: {}",
        joined.text()
    );
    let real = joined.json()["token"].as_str().unwrap().to_string();
    let real_id = app.state.store.participant(&real, 0).await.unwrap().id;
    assert_eq!(
        app.state.store.cell_counts("pilot-me", unix_now()).await.unwrap()[0],
        vec![1, 0],
        "the real participant takes the first cell, whatever the pilots took"
    );
    let confirm = owner.get(&app, "/admin/studies/pilot-me/status?to=closed").await.text();
    assert!(confirm.contains("1 participant is taking part right now"), "{confirm}");

    // A pilot is deleted with one click, with every row it recorded; a participant is not.
    let pilot_id = app.state.store.participant(&chosen, 0).await.unwrap().id;
    let delete = |id: i64| {
        let (app, owner) = (&app, &owner);
        async move {
            owner
                .post(
                    app,
                    &format!("/admin/studies/pilot-me/participants/{id}/delete-pilot"),
                    &[],
                )
                .await
        }
    };
    let r = delete(real_id).await;
    assert_eq!(r.status, StatusCode::CONFLICT, "{}", r.text());
    let r = delete(pilot_id).await;
    assert_eq!(r.status, StatusCode::SEE_OTHER, "{}", r.text());
    assert_eq!(app.get(&format!("/api/p/{chosen}")).await.status, StatusCode::NOT_FOUND);
    let with = csv_rows(
        &owner
            .get(&app, "/admin/studies/pilot-me/participants.csv?pilots=1")
            .await
            .text(),
    );
    assert_eq!(with.len(), 3, "the other pilot and the real participant remain");
    let trials = csv_rows(
        &owner
            .get(&app, "/admin/studies/pilot-me/trials.csv?pilots=1")
            .await
            .text(),
    );
    let who = trials[0].iter().position(|c| c == "participant").unwrap();
    assert!(
        trials[1..].iter().all(|r| r[who] != pilot_id.to_string()),
        "none of the deleted pilot's trials remain"
    );
    let other = app.state.store.participant(&random, 0).await.unwrap().id.to_string();
    assert!(
        trials[1..].iter().any(|r| r[who] == other),
        "the other pilot's trials stay"
    );

    // Administrators are shown in Members as administrators.
    let page = owner.get(&app, "/admin/studies/pilot-me").await.text();
    assert!(
        page.contains("admin@example.org") && page.contains("administrator (every study)"),
        "members"
    );
}

both_backends!(
    pilots_stay_out_of_the_data_on_sqlite,
    pilots_stay_out_of_the_data_on_postgres,
    pilots
);

/// A draft with pilot runs is deleted with them (regenerating a draft is deleting it and
/// generating its recipe again); the slug is then free.
async fn a_draft_goes_with_its_pilots(url: &str) {
    let app = TestApp::at(url, 16).await;
    app.account("owner@example.org", false).await;
    let owner = app.login("owner@example.org").await;
    assert_eq!(
        owner
            .post(&app, "/admin/studies/generate", &[("recipe", &recipe("again"))])
            .await
            .status,
        StatusCode::SEE_OTHER
    );
    let token = pilot_token(&owner.post(&app, "/admin/studies/again/pilot", &[]).await, "again");
    // Generating the same slug again: the form comes back with the recipe as written,
    // the problem at the slug, and the way to delete the draft.
    let r = owner
        .post(&app, "/admin/studies/generate", &[("recipe", &recipe("again"))])
        .await;
    assert_eq!(r.status, StatusCode::UNPROCESSABLE_ENTITY);
    let body = r.text();
    assert!(
        body.contains("data-field=\"slug\"") && body.contains("/admin/studies/again/delete"),
        "{body}"
    );
    assert!(
        body.contains("&#34;again&#34;") || body.contains("&quot;again&quot;"),
        "the recipe is kept: {body}"
    );
    let r = owner.post(&app, "/admin/studies/again/delete", &[]).await;
    assert_eq!(r.status, StatusCode::SEE_OTHER, "{}", r.text());
    assert_eq!(app.get(&format!("/api/p/{token}")).await.status, StatusCode::NOT_FOUND);
    assert_eq!(
        owner
            .post(&app, "/admin/studies/generate", &[("recipe", &recipe("again"))])
            .await
            .status,
        StatusCode::SEE_OTHER,
        "the slug is free again"
    );

    // A recipe naming a model that does not exist keeps its text, says so at the model
    // list, and offers the models that exist.
    let typo = recipe("typo").replace("models/bunny.obj", "models/adr2.obj");
    let r = owner.post(&app, "/admin/studies/generate", &[("recipe", &typo)]).await;
    assert_eq!(r.status, StatusCode::UNPROCESSABLE_ENTITY);
    let body = r.text();
    assert!(body.contains("data-field=\"models\""), "{body}");
    assert!(body.contains("adr2.obj") && body.contains("id=\"offered-models\""));
    assert!(
        body.contains("<code>models/bunny.obj</code>"),
        "the models that exist are offered"
    );
    assert!(
        body.contains("&#34;seed&#34;: 5") || body.contains("&#34;seed&#34;:5"),
        "the recipe is kept"
    );
}

both_backends!(a_draft_goes_with_its_pilots);

/// The codebook covers every exported column, in the files' order, with a type and a
/// meaning; the download and the page say the same.
#[tokio::test]
async fn the_codebook_describes_every_exported_column() {
    let dir = tempfile::tempdir().unwrap();
    let app = TestApp::at(&format!("sqlite://{}", dir.path().join("t.db").display()), 4).await;
    app.account("owner@example.org", false).await;
    let owner = app.login("owner@example.org").await;
    let owner_id = app
        .state
        .store
        .experimenter_by_email("owner@example.org")
        .await
        .unwrap()
        .unwrap()
        .id;
    app.state
        .store
        .import_owned(&small_package("books"), Some(owner_id))
        .await
        .unwrap();
    let book = owner.get(&app, "/admin/studies/books/codebook.csv").await;
    assert_eq!(book.status, StatusCode::OK);
    let rows = csv_rows(&book.text());
    assert_eq!(
        rows[0].join(","),
        "file,column,type,unit,meaning,identifying,for_sharing"
    );
    for (file, path) in [
        ("trials.csv", "trials.csv?pilots=1"),
        ("participants.csv", "participants.csv?pilots=1"),
    ] {
        let header = &csv_rows(&owner.get(&app, &format!("/admin/studies/books/{path}")).await.text())[0];
        let described: Vec<&String> = rows.iter().filter(|r| r[0] == file).map(|r| &r[1]).collect();
        assert_eq!(
            header.iter().collect::<Vec<_>>(),
            described,
            "{file}: every column, in order"
        );
        for r in rows.iter().filter(|r| r[0] == file) {
            assert!(!r[2].is_empty() && r[4].len() > 10, "{r:?} has a type and a meaning");
            assert!(
                !r[5].is_empty() && !r[6].is_empty(),
                "{r:?} says whether it identifies, and what sharing does"
            );
        }
    }
    let page = owner.get(&app, "/admin/studies/books/codebook").await.text();
    for r in &rows[1..] {
        assert!(page.contains(&format!("<code>{}</code>", r[1])), "{} on the page", r[1]);
    }
}

/// The consent's list follows the study's settings, and the duration follows the plan.
#[tokio::test]
async fn the_consent_says_what_this_study_records() {
    let dir = tempfile::tempdir().unwrap();
    let app = TestApp::at(&format!("sqlite://{}", dir.path().join("t.db").display()), 4).await;
    app.state.store.import(&small_package("told")).await.unwrap();
    app.state
        .store
        .set_status("told", diaphane_server::store::StudyStatus::Open)
        .await
        .unwrap();
    let w = app.get("/api/s/told").await.json();
    let recorded: Vec<String> = w["recorded"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_str().unwrap().to_string())
        .collect();
    let all = recorded.join("\n");
    assert!(
        all.contains("user-agent") && all.contains("hidden or lost focus"),
        "{all}"
    );
    assert!(!all.contains("fullscreen"), "fullscreen is off: {all}");
    assert!(!w["consent"].as_str().unwrap().contains("nothing else"));
    assert!(!w["consent"].as_str().unwrap().contains("20 minutes"));
    assert!(
        w["duration"].as_str().unwrap().starts_with("It takes about "),
        "{}",
        w["duration"]
    );
    app.state
        .store
        .update_settings(
            "told",
            &diaphane_server::store::StudySettings {
                fullscreen: Some(true),
                ..Default::default()
            },
        )
        .await
        .unwrap();
    let w: Value = app.get("/api/s/told").await.json();
    assert!(w["recorded"].to_string().contains("fullscreen was left"), "{w}");
}

/// The text task's two modes, generated, imported and taken end to end: `thesis` asks
/// for the shape scene's label and both depth labels (by side), `fresh` for a word of
/// its own; both are scored, exported and read by `analyze`.
async fn both_text_tasks_are_taken_end_to_end(url: &str) {
    let app = TestApp::at(url, 16).await;
    let models = diaphane_renderer::ModelRoot::new(repo());
    for (mode, text_trials) in [("thesis", 1 + 2), ("fresh", 1)] {
        let slug = format!("text-{mode}");
        let r = diaphane_generator::Recipe::from_json(
            &json!({"slug": slug, "models": ["models/bunny.obj"], "views": 1, "gauges": 2, "label_pairs": 1,
                    "seed": 9, "size": [256, 256], "methods": ["classic"], "text_task": mode})
            .to_string(),
        )
        .unwrap();
        let package = diaphane_generator::generate(&r, &models).unwrap();
        app.state.store.import(&package).await.unwrap();
        app.state
            .store
            .set_status(&slug, diaphane_server::store::StudyStatus::Open)
            .await
            .unwrap();
        let joined = app.post_json(&format!("/api/s/{slug}/join"), &json!({})).await;
        assert_eq!(joined.status, StatusCode::OK, "{}", joined.text());
        let token = joined.json()["token"].as_str().unwrap().to_string();
        let progress = app.get(&format!("/api/p/{token}")).await.json();
        let texts: Vec<&Value> = trials_of(&progress)
            .iter()
            .filter(|t| t["part"] == "text" && t["practice"] == false)
            .collect();
        assert_eq!(texts.len(), text_trials, "{mode}: {texts:?}");
        let sides: Vec<&Value> = texts.iter().filter_map(|t| t.get("text_side")).collect();
        assert_eq!(sides.len(), if mode == "thesis" { 2 } else { 0 }, "{mode}");
        // The stimulus: the shape trial's own in `thesis`, one of its own in `fresh`.
        let shape_stimuli: Vec<&str> = trials_of(&progress)
            .iter()
            .filter(|t| t["part"] != "text")
            .map(|t| t["stimulus"].as_str().unwrap())
            .collect();
        let reused = texts
            .iter()
            .filter(|t| shape_stimuli.contains(&t["stimulus"].as_str().unwrap()))
            .count();
        assert_eq!(reused, if mode == "thesis" { text_trials } else { 0 }, "{mode}");
        take_as_participant(&app, &slug, &token, &progress).await;
        let mut csv = Vec::new();
        app.state.store.export_trials(&slug, &mut csv).await.unwrap();
        let rows = csv_rows(&String::from_utf8(csv.clone()).unwrap());
        let (part, err) = (
            rows[0].iter().position(|c| c == "part").unwrap(),
            rows[0].iter().position(|c| c == "text_error").unwrap(),
        );
        let scored: Vec<&String> = rows[1..]
            .iter()
            .filter(|r| r[part] == "text")
            .map(|r| &r[err])
            .collect();
        assert_eq!(scored.len(), text_trials + 1, "{mode}: with the practice");
        assert!(
            scored.iter().all(|e| *e == "0"),
            "{mode}: every right answer scored right"
        );
        let data = diaphane_study::analysis::read_csv(csv.as_slice(), false).unwrap();
        let report = data.report(&diaphane_study::analysis::Options::default()).unwrap();
        let text = serde_json::to_value(&report).unwrap().to_string();
        assert!(text.contains("text_error"), "{mode}: analyze reports the text part");
    }
}

/// Consent, registration, every trial answered right, finish (a participant's).
async fn take_as_participant(app: &TestApp, slug: &str, token: &str, progress: &Value) {
    assert_eq!(
        app.post_json(&format!("/api/p/{token}/consent"), &json!({}))
            .await
            .status,
        StatusCode::NO_CONTENT
    );
    let r = app
        .post_json(
            &format!("/api/p/{token}/register"),
            &json!({"age": 22, "gender": "female"}),
        )
        .await;
    assert_eq!(r.status, StatusCode::NO_CONTENT);
    let package = app.state.store.export(slug).await.unwrap();
    for (n, t) in trials_of(progress).iter().enumerate() {
        let key = t["key"].as_str().unwrap();
        let mut body = trial(key, n, right_answer(&package, key));
        body["idempotency_key"] = json!(format!("{token}-{n:04}"));
        let r = app.post_json(&format!("/api/p/{token}/trials"), &body).await;
        assert_eq!(r.status, StatusCode::OK, "{}", r.text());
    }
    assert_eq!(
        app.post_json(&format!("/api/p/{token}/finish"), &json!({}))
            .await
            .status,
        StatusCode::OK
    );
}

both_backends!(both_text_tasks_are_taken_end_to_end);

/// Every dashboard form that can fail comes back as written: the new-account form keeps
/// the address and the administrator box (never the password), with the reason.
#[tokio::test]
async fn a_refused_account_keeps_what_was_written() {
    let dir = tempfile::tempdir().unwrap();
    let app = TestApp::at(&format!("sqlite://{}", dir.path().join("t.db").display()), 4).await;
    app.account("root@example.org", true).await;
    let admin = app.login("root@example.org").await;
    let short = "short-secret";
    let r = admin
        .post(
            &app,
            "/admin/accounts",
            &[("email", "new@example.org"), ("password", &short[..5]), ("admin", "1")],
        )
        .await;
    assert_eq!(r.status, StatusCode::UNPROCESSABLE_ENTITY, "{}", r.text());
    let body = r.text();
    assert!(
        body.contains("id=\"account-problem\"") && body.contains("value=\"new@example.org\""),
        "{body}"
    );
    assert!(
        body.contains("value=\"1\" checked"),
        "the administrator box stays ticked"
    );
    assert!(!body.contains(&short[..5]), "the password is never echoed");
    let r = admin
        .post(
            &app,
            "/admin/accounts",
            &[("email", "root@example.org"), ("password", "a long enough passphrase")],
        )
        .await;
    assert_eq!(r.status, StatusCode::CONFLICT, "{}", r.text());
    assert!(r.text().contains("value=\"root@example.org\""));
}
