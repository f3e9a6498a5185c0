//! Models of one's own through the dashboard, on SQLite and Postgres: hostile files get a
//! clear 4xx and nothing is written; a real file is stored under its hash with what was
//! set aside reported; names are unique per account (409, or replace); only the owner,
//! administrators and members of a study using it see a model; a recipe names it
//! `upload:NAME`, the package records its file and hash, and a model a study uses cannot
//! be deleted.

use axum::body::Body;
use axum::http::{Request, StatusCode, header};
use diaphane_testkit::*;
use serde_json::{Value, json};

const BOUNDARY: &str = "diaphane-model-boundary-3c9a";

/// The upload form's request: `csrf` first, then `name`, `replace` and the file.
fn upload(b: &Browser, name: &str, replace: bool, file: &[u8], json: bool) -> Request<Body> {
    let mut body = Vec::new();
    let mut text = |k: &str, v: &str| {
        body.extend_from_slice(
            format!("--{BOUNDARY}\r\nContent-Disposition: form-data; name=\"{k}\"\r\n\r\n{v}\r\n").as_bytes(),
        )
    };
    text("csrf", &b.csrf);
    text("name", name);
    if replace {
        text("replace", "1");
    }
    body.extend_from_slice(
        format!(
            "--{BOUNDARY}\r\nContent-Disposition: form-data; name=\"model\"; filename=\"upload.obj\"\r\n\
             Content-Type: text/plain\r\n\r\n"
        )
        .as_bytes(),
    );
    body.extend_from_slice(file);
    body.extend_from_slice(format!("\r\n--{BOUNDARY}--\r\n").as_bytes());
    let mut r = Request::post("/admin/models").header(header::COOKIE, &b.cookie).header(
        header::CONTENT_TYPE,
        format!("multipart/form-data; boundary={BOUNDARY}"),
    );
    if json {
        r = r.header(header::ACCEPT, "application/json");
    }
    r.body(Body::from(body)).unwrap()
}

/// Whether a file with these bytes is stored as an upload. (Both backends' tests share
/// the model root, so each checks its own files rather than listing the folder.)
fn stored(bytes: &[u8]) -> bool {
    repo()
        .join(format!("models/uploads/{}.obj", blake3::hash(bytes).to_hex()))
        .exists()
}

async fn models_of_ones_own(url: &str) {
    let app = TestApp::at(url, 16).await;
    app.account("owner@example.org", false).await;
    app.account("other@example.org", false).await;
    let owner = app.login("owner@example.org").await;
    let other = app.login("other@example.org").await;
    let tri = "v 0 0 0\nv 1 0 0\nv 0 1 0\n";
    let mut thousands = String::from(tri);
    thousands.push('f');
    for k in 0..5000 {
        thousands.push_str(&format!(" {}", 1 + k % 3));
    }
    thousands.push_str(" 4\n");
    let hostile: Vec<(&str, Vec<u8>, &str)> = vec![
        ("an index out of range", format!("{tri}f 1 2 4\n").into_bytes(), ":4"),
        (
            "a negative index out of range",
            format!("{tri}f 1 2 -4\n").into_bytes(),
            ":4",
        ),
        ("NaN", b"v 0 0 NaN\nv 1 0 0\nv 0 1 0\nf 1 2 3\n".to_vec(), ":1"),
        ("1e300", b"v 0 0 1e300\nv 1 0 0\nv 0 1 0\nf 1 2 3\n".to_vec(), ":1"),
        (
            "a face of 5001 vertices, the last dangling",
            thousands.into_bytes(),
            ":4",
        ),
        (
            "binary junk",
            (0..4096u32).map(|i| (i * 7919 % 251) as u8).collect(),
            "binary",
        ),
        ("a zip", b"PK\x03\x04\x14\x00\x00\x00model.obj".to_vec(), "archive"),
        ("an empty file", Vec::new(), "empty"),
        (
            "CRLF, an index out of range",
            format!("{tri}f 1 2 9\n").replace('\n', "\r\n").into_bytes(),
            ":4",
        ),
        ("no triangles", b"v 0 0 0\nv 1 0 0\nf 1 2\n".to_vec(), "no triangles"),
    ];
    for (what, bytes, says) in &hostile {
        let r = app.send(upload(&owner, "hostile", false, bytes, true)).await;
        assert_eq!(r.status, StatusCode::UNPROCESSABLE_ENTITY, "{what}: {}", r.text());
        assert!(r.text().contains(says), "{what}: {}", r.text());
    }
    // Past the limit while it is being read: refused before the whole body arrives.
    let mut huge = Vec::with_capacity(65 << 20);
    huge.extend_from_slice(tri.as_bytes());
    while huge.len() <= 64 << 20 {
        huge.extend_from_slice(b"f 1 2 3\n");
    }
    let r = app.send(upload(&owner, "huge", false, &huge, true)).await;
    assert_eq!(r.status, StatusCode::PAYLOAD_TOO_LARGE, "{}", r.text());
    // A form without its token reads nothing.
    let mut stale = owner.clone();
    stale.csrf = "x".repeat(43);
    let r = app.send(upload(&stale, "x", false, tri.as_bytes(), true)).await;
    assert_eq!(r.status, StatusCode::FORBIDDEN);
    let me = app
        .state
        .store
        .experimenter_by_email("owner@example.org")
        .await
        .unwrap()
        .unwrap();
    assert!(
        app.state.store.visible_models(&me).await.unwrap().is_empty(),
        "nothing recorded"
    );
    for (what, bytes, _) in &hostile {
        assert!(!stored(bytes), "{what}: nothing written");
    }
    assert!(!stored(&huge) && !stored(tri.as_bytes()), "nothing written");

    // A real model, with texture references it never defines (set aside, reported).
    let mut bunny = std::fs::read(repo().join("models/bunny.obj")).unwrap();
    bunny.extend_from_slice(b"f 1/7 2/8 3/9\n");
    let r = app.send(upload(&owner, "my-bunny", false, &bunny, true)).await;
    assert_eq!(r.status, StatusCode::CREATED, "{}", r.text());
    let added: Value = serde_json::from_str(&r.text()).unwrap();
    assert_eq!(added["reference"], "upload:my-bunny");
    assert!(added["triangles"].as_u64().unwrap() > 1000);
    let ignored = added["ignored"][0].as_str().unwrap();
    assert!(ignored.starts_with("ignored 3 texture references"), "{ignored}");
    let file = added["file"].as_str().unwrap().to_string();
    assert!(repo().join(&file).exists());
    assert_eq!(file, format!("models/uploads/{}.obj", blake3::hash(&bunny).to_hex()));
    // The list shows it; the browser's form answers 303 to it.
    let page = owner.get(&app, "/admin/models").await;
    assert!(page.text().contains("upload:my-bunny") && page.text().contains("ignored 3 texture"));
    let r = app.send(upload(&owner, "my-bunny", false, &bunny, false)).await;
    assert_eq!(
        r.status,
        StatusCode::CONFLICT,
        "a second upload under the name asks: {}",
        r.text()
    );
    assert!(r.text().contains("replace it, or upload under another name"));
    let r = app.send(upload(&owner, "my-bunny", true, &bunny, false)).await;
    assert_eq!(r.status, StatusCode::SEE_OTHER);
    let id = added["id"].as_i64().unwrap();
    let thumb = owner.get(&app, &format!("/admin/models/{id}/thumbnail.png")).await;
    assert_eq!(thumb.status, StatusCode::OK);
    assert!(thumb.bytes.starts_with(b"\x89PNG"));
    let img = image::load_from_memory(&thumb.bytes).unwrap().to_rgba8();
    assert!(
        img.pixels().any(|p| p.0[..3] != [255, 255, 255]),
        "the thumbnail shows the model"
    );

    // Someone else sees nothing of it, and cannot name it in a recipe.
    let r = other.get(&app, &format!("/admin/models/{id}/thumbnail.png")).await;
    assert_eq!(r.status, StatusCode::NOT_FOUND);
    let recipe = |slug: &str| {
        json!({"slug": slug, "models": ["upload:my-bunny"], "views": 1, "gauges": 3, "label_pairs": 1, "seed": 3,
               "size": [256, 256]})
        .to_string()
    };
    let r = other
        .post(
            &app,
            "/admin/studies/generate",
            &[("recipe", &recipe("theirs")), ("method", "preset:classic")],
        )
        .await;
    // The same answer as for a model that does not exist: the form again, at the model
    // list, offering only the models they may use.
    assert_eq!(r.status, StatusCode::UNPROCESSABLE_ENTITY, "{}", r.text());
    assert!(r.text().contains("data-field=\"models\"") && r.text().contains("unknown model"));
    assert!(
        !r.text().contains("<code>upload:my-bunny</code>"),
        "not offered to someone else"
    );

    // The owner's recipe names it; the package records its file and hash.
    let r = owner
        .post(
            &app,
            "/admin/studies/generate",
            &[
                ("recipe", &recipe("uploaded")),
                ("method", "preset:classic"),
                ("method", "preset:ghosting"),
            ],
        )
        .await;
    assert_eq!(r.status, StatusCode::SEE_OTHER, "{}", r.text());
    let study = app.state.store.study("uploaded").await.unwrap();
    let info = &study.package.models[0];
    assert_eq!((info.name.as_str(), info.file.as_str()), ("my-bunny", file.as_str()));
    assert_eq!(info.blake3, blake3::hash(&bunny).to_hex().to_string());
    let names: Vec<&str> = study.package.methods.iter().map(|m| m.name()).collect();
    assert_eq!(names, ["classic", "ghosting"]);
    // In use: it can be neither deleted nor replaced.
    let r = owner.post(&app, &format!("/admin/models/{id}/delete"), &[]).await;
    assert_eq!(r.status, StatusCode::CONFLICT, "{}", r.text());
    assert!(r.text().contains("uploaded"));
    let r = app.send(upload(&owner, "my-bunny", true, &bunny, false)).await;
    assert_eq!(r.status, StatusCode::CONFLICT);
    // A member of the study may use it.
    let r = owner
        .post(
            &app,
            "/admin/studies/uploaded/members",
            &[("email", "other@example.org"), ("role", "member")],
        )
        .await;
    assert_eq!(r.status, StatusCode::SEE_OTHER, "{}", r.text());
    let r = other.get(&app, &format!("/admin/models/{id}/thumbnail.png")).await;
    assert_eq!(r.status, StatusCode::OK);
    // An unused one can be deleted, and its file goes with it.
    let r = app
        .send(upload(
            &owner,
            "spare",
            false,
            format!("{tri}f 1 2 3\nv 5 5 5\n").as_bytes(),
            true,
        ))
        .await;
    assert_eq!(r.status, StatusCode::CREATED, "{}", r.text());
    let spare: Value = serde_json::from_str(&r.text()).unwrap();
    let r = owner
        .post(&app, &format!("/admin/models/{}/delete", spare["id"]), &[])
        .await;
    assert_eq!(r.status, StatusCode::SEE_OTHER, "{}", r.text());
    assert!(!repo().join(spare["file"].as_str().unwrap()).exists());
}

both_backends!(models_on_sqlite, models_on_postgres, models_of_ones_own);
