//! A panel id is not a credential, in-process on both backends: without Prolific's
//! session proof (or the study's knowing opt-in), a known panel id from another browser
//! is told it is taking part and never given the participation; the resume code shown
//! at consent continues it elsewhere, is stored only as a hash, and is rate-limited.

use axum::http::{StatusCode, header};
use diaphane_server::store::{RESUME_CODE_LEN, StudySettings, StudyStatus};
use diaphane_testkit::*;
use serde_json::json;

both_backends!(a_panel_id_alone_takes_over_nothing);

const HOME: [u8; 4] = [10, 2, 0, 1];
const ELSEWHERE: [u8; 4] = [10, 2, 0, 2];

async fn a_panel_id_alone_takes_over_nothing(url: &str) {
    let app = TestApp::at(url, 4).await;
    app.state.store.import(&small_package("pid")).await.unwrap();
    app.state.store.set_status("pid", StudyStatus::Open).await.unwrap();
    let browser = "browser-one-0123456789";
    let first = app
        .post_json_from("/api/s/pid/join", &json!({"pid": "P7", "join_key": browser}), HOME)
        .await;
    assert_eq!(first.status, StatusCode::OK, "{}", first.text());
    let token = first.json()["token"].as_str().unwrap().to_string();
    let code = first.json()["resume_code"].as_str().unwrap().to_string();
    assert_eq!(code.len(), RESUME_CODE_LEN + 1, "{code}");

    // Another browser with the same link: a page without the participation, ...
    let page = app.get("/s/pid?pid=P7").await;
    assert_eq!(page.status, StatusCode::OK);
    assert_eq!(try_token_of(&page.text()), None);
    assert!(!page.text().contains(&token));
    assert!(set_cookie(&page.headers, "diaphane_pid").is_none());
    // ... and its consent is told the id is taking part, never given the token.
    for key in [Some("browser-two-0123456789"), None] {
        let mut body = json!({"pid": "P7"});
        if let Some(k) = key {
            body["join_key"] = json!(k);
        }
        let r = app.post_json_from("/api/s/pid/join", &body, ELSEWHERE).await;
        assert_eq!(r.status, StatusCode::CONFLICT, "{}", r.text());
        assert!(r.text().contains("already taking part"), "{}", r.text());
        assert!(r.text().contains("resume code"), "{}", r.text());
        assert!(!r.text().contains(&token));
        assert!(!r.headers.contains_key(header::SET_COOKIE));
    }
    // The browser that joined (its join key) resumes, with a new code that replaces the
    // old one.
    let again = app
        .post_json_from("/api/s/pid/join", &json!({"pid": "P7", "join_key": browser}), HOME)
        .await;
    assert_eq!(again.status, StatusCode::OK, "{}", again.text());
    assert_eq!(again.json()["token"], json!(token));
    let new_code = again.json()["resume_code"].as_str().unwrap().to_string();
    assert_ne!(new_code, code);
    let resume = |code: String, from: [u8; 4]| {
        let app = &app;
        async move {
            app.post_json_from("/api/s/pid/resume", &json!({ "code": code }), from)
                .await
        }
    };
    assert_eq!(
        resume(code.clone(), ELSEWHERE).await.status,
        StatusCode::NOT_FOUND,
        "the old code is gone"
    );
    // The new code resumes on another device, typed as people type it.
    let typed = new_code.replace('-', " ").to_lowercase();
    let r = resume(typed, ELSEWHERE).await;
    assert_eq!(r.status, StatusCode::OK, "{}", r.text());
    assert_eq!(r.json()["token"], json!(token));
    assert!(
        set_cookie(&r.headers, "diaphane_pid").is_some_and(|c| c.starts_with(&format!("diaphane_pid={token};"))),
        "the browser is set up to continue"
    );
    // The store keeps only the code's hash.
    let pool = sqlx::AnyPool::connect(&any_url(url)).await.unwrap();
    let stored: Vec<(Option<String>,)> = sqlx::query_as("SELECT resume_hash FROM participants")
        .fetch_all(&pool)
        .await
        .unwrap();
    let plain = new_code.replace('-', "");
    assert!(
        stored
            .iter()
            .all(|(h,)| h.as_deref().is_some_and(|h| h.len() == 64 && !h.contains(&plain)))
    );

    // Wrong codes, well-formed or not, are answered alike, and an address gets
    // RESUMES_PER_ADDRESS tries in 15 minutes (counting the two above).
    let guesser = [10, 2, 0, 9];
    let mut answers = Vec::new();
    for guess in ["AAAAA-AAAAA", "not a code", "", "ZZZZZZZZZZ"] {
        let r = resume(guess.to_string(), guesser).await;
        answers.push((r.status, r.json()["error"].clone()));
    }
    assert!(answers.iter().all(|a| a == &answers[0]), "{answers:?}");
    assert_eq!(answers[0].0, StatusCode::NOT_FOUND);
    let limit = diaphane_server::http::RESUMES_PER_ADDRESS as usize;
    for _ in answers.len()..limit {
        assert_eq!(
            resume("AAAAA-AAAAB".into(), guesser).await.status,
            StatusCode::NOT_FOUND
        );
    }
    let over = resume(new_code.clone(), guesser).await;
    assert_eq!(
        over.status,
        StatusCode::TOO_MANY_REQUESTS,
        "even the right code: {}",
        over.text()
    );
    assert!(over.headers.contains_key("retry-after"));
    assert!(!over.text().contains(&token));
    // A body that is not {"code"} is a clear 422.
    let r = app.post_json_from("/api/s/pid/resume", &json!(["x"]), HOME).await;
    assert_eq!(r.status, StatusCode::UNPROCESSABLE_ENTITY, "{}", r.text());

    // A study whose ids are its own to hand out may let a panel id alone resume, knowingly.
    app.state
        .store
        .update_settings(
            "pid",
            &StudySettings {
                resume_by_panel_id: Some(true),
                ..Default::default()
            },
        )
        .await
        .unwrap();
    let page = app.get("/s/pid?pid=P7").await;
    assert_eq!(try_token_of(&page.text()).as_deref(), Some(token.as_str()));
    let r = app
        .post_json_from("/api/s/pid/join", &json!({"pid": "P7"}), ELSEWHERE)
        .await;
    assert_eq!((r.status, r.json()["token"].clone()), (StatusCode::OK, json!(token)));

    // A finished participation is not resumed by its code.
    let token_b = app.registered("pid", "pid=P8").await;
    let b_code = app.state.store.participant(&token_b, 0).await.unwrap();
    let code_b = app.state.store.issue_resume_code(&b_code).await.unwrap();
    sqlx::query("UPDATE participants SET state = 'finished' WHERE token = $1")
        .bind(&token_b)
        .execute(&pool)
        .await
        .unwrap();
    assert_eq!(resume(code_b, [10, 2, 0, 3]).await.status, StatusCode::GONE);
}
