//! Participants' rights, in-process on SQLite and Postgres: withdrawal (keeping the
//! answers, or deleting them), erasure by withdrawal code from the dashboard and by
//! number from the CLI, each checked by scanning every text column of every table for
//! what was erased; the access copy; exports fit to share, on which `analyze` gives the
//! same numbers; consent versions; and retention on an injected clock.

use axum::http::StatusCode;
use diaphane_server::store::unix_now;
use diaphane_testkit::*;
use serde_json::json;
use sqlx::Row;

fn recipe(slug: &str) -> String {
    json!({"slug": slug, "models": ["models/bunny.obj"], "views": 1, "gauges": 2, "label_pairs": 1, "seed": 5,
           "size": [256, 256], "methods": ["classic", "ghosting"]})
    .to_string()
}

/// Canaries one participant leaves: their panel id, their browser's user agent, and
/// the words they type.
struct Canaries {
    pid: String,
    agent: String,
    typed: String,
}

impl Canaries {
    fn new(n: u32) -> Canaries {
        Canaries {
            pid: format!("CANARYPID{n}X7"),
            agent: format!(
                "Mozilla/5.0 (X11; Linux x86_64; canary-ua-{n}-5521) AppleWebKit/537.36 (KHTML, like Gecko) \
                 Chrome/120.0.0.0 Safari/537.36"
            ),
            typed: format!("canarytext{n}z"),
        }
    }
}

/// Joins with the canaries, registers and answers every trial (text trials typed with
/// the canary), and finishes when `finish` (otherwise they are mid-study); returns the
/// token and the withdrawal code.
async fn join_with(app: &TestApp, slug: &str, c: &Canaries, finish: bool) -> (String, String) {
    let device = json!({"screen_width": 1280, "screen_height": 800, "viewport_width": 1280, "viewport_height": 700,
                        "device_pixel_ratio": 1.0, "user_agent": c.agent, "pointer": "mouse"});
    let version = app.get(&format!("/api/s/{slug}")).await.json()["consent_version"].clone();
    let r = app
        .post_json(
            &format!("/api/s/{slug}/join"),
            &json!({"pid": c.pid, "device": device, "join_key": format!("join-{}", c.pid), "consent_version": version}),
        )
        .await;
    assert_eq!(r.status, StatusCode::OK, "{}", r.text());
    let ack = r.json();
    let token = ack["token"].as_str().unwrap().to_string();
    let code = ack["withdrawal_code"].as_str().expect("a withdrawal code").to_string();
    assert!(code.starts_with("W-") && code.len() == 11, "{code}");
    let r = app
        .post_json(
            &format!("/api/p/{token}/register"),
            &json!({"age": 33, "gender": "other"}),
        )
        .await;
    assert_eq!(r.status, StatusCode::NO_CONTENT, "{}", r.text());
    let progress = app.get(&format!("/api/p/{token}")).await.json();
    let package = app.state.store.export(slug).await.unwrap();
    for (n, t) in trials_of(&progress).iter().enumerate() {
        let key = t["key"].as_str().unwrap();
        let answer = if key.starts_with("text:") {
            json!({"text": c.typed})
        } else {
            right_answer(&package, key)
        };
        let mut body = trial(key, n, answer);
        body["idempotency_key"] = json!(format!("{token}-{n:04}"));
        let r = app.post_json(&format!("/api/p/{token}/trials"), &body).await;
        assert_eq!(r.status, StatusCode::OK, "{}", r.text());
    }
    if finish {
        let r = app.post_json(&format!("/api/p/{token}/finish"), &json!({})).await;
        assert_eq!(r.status, StatusCode::OK, "{}", r.text());
    }
    (token, code)
}

/// Every text (and blob) value of every table of the database, for scanning.
async fn everything_stored(url: &str) -> String {
    let pool = sqlx::AnyPool::connect(&any_url(url)).await.unwrap();
    let tables: Vec<String> = if url.starts_with("sqlite:") {
        sqlx::query_scalar("SELECT name FROM sqlite_master WHERE type = 'table' AND name NOT LIKE 'sqlite_%'")
            .fetch_all(&pool)
            .await
            .unwrap()
    } else {
        sqlx::query_scalar("SELECT table_name::text FROM information_schema.tables WHERE table_schema = 'public'")
            .fetch_all(&pool)
            .await
            .unwrap()
    };
    assert!(tables.len() > 10, "{tables:?}");
    let mut all = String::new();
    for t in tables {
        let columns: Vec<(String, String)> = if url.starts_with("sqlite:") {
            sqlx::query(sqlx::AssertSqlSafe(format!(
                "SELECT name, type FROM pragma_table_info('{t}')"
            )))
            .fetch_all(&pool)
            .await
            .unwrap()
        } else {
            sqlx::query(
                "SELECT column_name::text, data_type::text FROM information_schema.columns \
                 WHERE table_schema = 'public' AND table_name = $1",
            )
            .bind(&t)
            .fetch_all(&pool)
            .await
            .unwrap()
        }
        .iter()
        .map(|r| (r.get::<String, _>(0), r.get::<String, _>(1)))
        .collect();
        for (c, kind) in columns {
            // Every value as bytes, text and blobs alike (SQLite: hex; Postgres: bytea
            // escaped, anything else as text).
            let expr = if url.starts_with("sqlite:") {
                format!("hex(\"{c}\")")
            } else if kind == "bytea" {
                format!("encode(\"{c}\", 'hex')")
            } else {
                format!("encode(convert_to(CAST(\"{c}\" AS TEXT), 'UTF8'), 'hex')")
            };
            let values: Vec<Option<String>> =
                sqlx::query_scalar(sqlx::AssertSqlSafe(format!("SELECT {expr} FROM \"{t}\"")))
                    .fetch_all(&pool)
                    .await
                    .unwrap();
            for v in values.into_iter().flatten() {
                let bytes: Vec<u8> = (0..v.len() / 2)
                    .map(|i| u8::from_str_radix(&v[2 * i..2 * i + 2], 16).unwrap())
                    .collect();
                all.push_str(&String::from_utf8_lossy(&bytes));
                all.push('\n');
            }
        }
    }
    pool.close().await;
    all
}

async fn withdrawal_hash_of(url: &str, pid: &str) -> String {
    let pool = sqlx::AnyPool::connect(&any_url(url)).await.unwrap();
    let h: String = sqlx::query_scalar("SELECT withdrawal_hash FROM participants WHERE external_id = $1")
        .bind(pid)
        .fetch_one(&pool)
        .await
        .unwrap();
    pool.close().await;
    h
}

fn assert_gone(stored: &str, c: &Canaries, hash: &str, how: &str) {
    for (what, v) in [
        ("panel id", c.pid.as_str()),
        ("user agent", c.agent.as_str()),
        ("typed text", c.typed.as_str()),
        ("withdrawal hash", hash),
    ] {
        assert!(!stored.contains(v), "{how}: the {what} {v:?} is still stored");
    }
}

fn column<'a>(rows: &'a [Vec<String>], name: &str) -> Vec<&'a str> {
    let i = rows[0]
        .iter()
        .position(|c| c == name)
        .unwrap_or_else(|| panic!("no column {name}: {:?}", rows[0]));
    rows[1..].iter().map(|r| r[i].as_str()).collect()
}

async fn rights(url: &str) {
    let app = TestApp::at(url, 16).await;
    app.account("owner@example.org", false).await;
    let owner = app.login("owner@example.org").await;
    let r = owner
        .post(&app, "/admin/studies/generate", &[("recipe", &recipe("rights"))])
        .await;
    assert_eq!(r.status, StatusCode::SEE_OTHER, "{}", r.text());
    app.state
        .store
        .set_status("rights", diaphane_server::store::StudyStatus::Open)
        .await
        .unwrap();
    let study = app.state.store.study("rights").await.unwrap();

    // A participant who stays, and the results before anyone else joined.
    join_with(&app, "rights", &Canaries::new(1), true).await;
    let before = owner.get(&app, "/admin/studies/rights/analysis.json").await.json();
    let trials_before = owner.get(&app, "/admin/studies/rights/trials.csv").await.text();

    // Withdrawal with deletion, mid-study: nothing of them is left.
    let deleted = Canaries::new(2);
    let (token, _) = join_with(&app, "rights", &deleted, false).await;
    let hash = withdrawal_hash_of(url, &deleted.pid).await;
    let stored = everything_stored(url).await;
    for v in [&deleted.pid, &deleted.agent, &deleted.typed, &hash] {
        assert!(stored.contains(v.as_str()), "the scan sees what is stored: {v}");
    }
    let r = app
        .post_json(
            &format!("/api/p/{token}/withdraw"),
            &json!({"reference": null, "keep": false}),
        )
        .await;
    assert_eq!(r.status, StatusCode::OK, "{}", r.text());
    assert_eq!(r.json()["erased"], true);
    assert_gone(
        &everything_stored(url).await,
        &deleted,
        &hash,
        "a withdrawal with deletion",
    );
    let r = app
        .post_json(&format!("/api/p/{token}/trials"), &trial("shape:x:0", 99, json!({})))
        .await;
    assert_eq!(
        r.status,
        StatusCode::NOT_FOUND,
        "an erased token is unknown: {}",
        r.text()
    );
    assert_eq!(
        owner.get(&app, "/admin/studies/rights/analysis.json").await.json(),
        before
    );
    assert_eq!(
        owner.get(&app, "/admin/studies/rights/trials.csv").await.text(),
        trials_before
    );
    let tombstones = app.state.store.tombstones(study.id).await.unwrap();
    assert_eq!(tombstones.len(), 1);
    assert_eq!(
        (tombstones[0].reason.as_str(), tombstones[0].erased_by.as_str()),
        ("withdrawn", "participant")
    );

    // A withdrawal that keeps the answers: excluded by the fixed rule, flagged, dead token.
    let kept = Canaries::new(3);
    let (token, _) = join_with(&app, "rights", &kept, false).await;
    let first = app.get(&format!("/api/p/{token}")).await.json()["trials"][0].clone();
    let r = app
        .post_json(&format!("/api/p/{token}/withdraw"), &json!({"keep": true}))
        .await;
    assert_eq!(
        (r.status, r.json()["erased"].clone()),
        (StatusCode::OK, json!(false)),
        "{}",
        r.text()
    );
    let mut again = trial(first["key"].as_str().unwrap(), 98, json!({"normal": [0.0, 0.0, 1.0]}));
    again["idempotency_key"] = json!(format!("{token}-again"));
    let r = app.post_json(&format!("/api/p/{token}/trials"), &again).await;
    assert_eq!(r.status, StatusCode::GONE, "{}", r.text());
    let r = app
        .post_json(&format!("/api/p/{token}/withdraw"), &json!({"keep": false}))
        .await;
    assert_eq!(
        r.status,
        StatusCode::GONE,
        "a second withdrawal changes nothing: {}",
        r.text()
    );
    assert_eq!(
        owner.get(&app, "/admin/studies/rights/analysis.json").await.json(),
        before
    );
    let rows = csv_rows(&owner.get(&app, "/admin/studies/rights/trials.csv").await.text());
    let flagged: Vec<(&str, &str)> = column(&rows, "withdrawn")
        .into_iter()
        .zip(column(&rows, "external_id"))
        .collect();
    assert!(flagged.iter().any(|(w, id)| *w == "1" && *id == kept.pid));
    assert!(
        flagged.iter().all(|(w, id)| (*w == "1") == (*id == kept.pid)),
        "{flagged:?}"
    );
    let quality = owner.get(&app, "/admin/studies/rights/quality").await.text();
    assert!(
        quality.contains("id=\"withdrawn-kept\">1<") && quality.contains("id=\"erased-count\">1<"),
        "{quality}"
    );
    // Their withdrawal is theirs: an experimenter cannot restore them.
    let kept_id = app.state.store.participant(&token, 0).await.unwrap().id;
    owner
        .post(
            &app,
            &format!("/admin/studies/rights/participants/{kept_id}/exclusion"),
            &[("excluded", "0")],
        )
        .await;
    assert!(app.state.store.participant(&token, 0).await.unwrap().withdrawn);
    assert_eq!(
        owner.get(&app, "/admin/studies/rights/analysis.json").await.json(),
        before
    );

    // Erasure at a participant's request, by their withdrawal code, from the dashboard:
    // the list of what would go first, then the erasure.
    let asked = Canaries::new(4);
    let (_, code) = join_with(&app, "rights", &asked, true).await;
    let hash = withdrawal_hash_of(url, &asked.pid).await;
    let page = owner
        .get(
            &app,
            &format!("/admin/studies/rights/erase?code={}", code.to_lowercase()),
        )
        .await;
    assert_eq!(page.status, StatusCode::OK, "{}", page.text());
    let number = hidden(&page.text(), "participant");
    assert!(
        page.text().contains("trials (every answer") && page.text().contains("external_id"),
        "{}",
        page.text()
    );
    let r = owner
        .post(
            &app,
            "/admin/studies/rights/erase",
            &[("participant", &number), ("reason", "because")],
        )
        .await;
    assert_eq!(
        r.status,
        StatusCode::UNPROCESSABLE_ENTITY,
        "a reason outside the four: {}",
        r.text()
    );
    let r = owner
        .post(
            &app,
            "/admin/studies/rights/erase",
            &[("participant", &number), ("reason", "participant-request")],
        )
        .await;
    assert_eq!(r.status, StatusCode::SEE_OTHER, "{}", r.text());
    assert_gone(&everything_stored(url).await, &asked, &hash, "an erasure by code");
    assert_eq!(
        owner.get(&app, "/admin/studies/rights/analysis.json").await.json(),
        before
    );
    let again = owner
        .get(&app, &format!("/admin/studies/rights/erase?participant={number}"))
        .await;
    assert_eq!(again.status, StatusCode::NOT_FOUND);
    assert!(again.text().contains("was erased at"), "{}", again.text());

    // The same from the command line, by number: without --yes it lists and fails.
    let cli = Canaries::new(5);
    let (token, code) = join_with(&app, "rights", &cli, true).await;
    let hash = withdrawal_hash_of(url, &cli.pid).await;
    let id = app.state.store.participant(&token, 0).await.unwrap().id.to_string();
    // `diaphane GROUP --database URL ARGS…`.
    let diaphane = |args: &[&str]| {
        std::process::Command::new(env!("CARGO_BIN_EXE_diaphane"))
            .args(&args[..1])
            .args(["--database", url])
            .args(&args[1..])
            .output()
            .unwrap()
    };
    // Access first: their rows, as CSV.
    let copy = tempfile::tempdir().unwrap();
    let out = diaphane(&[
        "study",
        "copy-of",
        "rights",
        "--code",
        &code,
        "--out",
        copy.path().to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let mine = std::fs::read_to_string(copy.path().join("trials.csv")).unwrap();
    let mine = csv_rows(&mine);
    assert!(mine.len() > 5 && column(&mine, "participant").iter().all(|p| *p == id));
    let me = std::fs::read_to_string(copy.path().join("participant.csv")).unwrap();
    assert_eq!(csv_rows(&me).len(), 2);
    assert!(
        std::fs::read_to_string(copy.path().join("device-records.csv"))
            .unwrap()
            .contains(&cli.agent)
    );
    // By the withdrawal code, as a participant's request brings it (typed as people do).
    let typed = code.to_lowercase().replace('-', " ");
    let out = diaphane(&["study", "erase", "rights", "--code", &typed, "--reason", "ethics"]);
    assert!(!out.status.success());
    let listed = String::from_utf8_lossy(&out.stdout);
    assert!(
        listed.contains(&format!("participant {id}")) && listed.contains("device records"),
        "{listed}"
    );
    assert!(
        everything_stored(url).await.contains(&cli.typed),
        "nothing was erased without --yes"
    );
    let out = diaphane(&[
        "study", "erase", "rights", "--code", &typed, "--reason", "ethics", "--yes",
    ]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert_gone(&everything_stored(url).await, &cli, &hash, "an erasure from the CLI");
    assert_eq!(
        owner.get(&app, "/admin/studies/rights/analysis.json").await.json(),
        before
    );
    let reasons: Vec<String> = app
        .state
        .store
        .tombstones(study.id)
        .await
        .unwrap()
        .into_iter()
        .map(|t| format!("{}/{}", t.reason, t.erased_by))
        .collect();
    assert_eq!(
        reasons,
        [
            "ethics/command line",
            "participant-request/owner@example.org",
            "withdrawn/participant"
        ]
    );
    // A participant number is never given again.
    let (token, _) = join_with(&app, "rights", &Canaries::new(6), true).await;
    assert!(app.state.store.participant(&token, 0).await.unwrap().id > id.parse::<i64>().unwrap());

    // Exports fit to share: no identifying value, and the same analysis.
    let full = owner.get(&app, "/admin/studies/rights/trials.csv").await.text();
    let shared = owner
        .get(&app, "/admin/studies/rights/trials.csv?sharing=1")
        .await
        .text();
    let people = owner
        .get(&app, "/admin/studies/rights/participants.csv?sharing=1")
        .await
        .text();
    for stored in [&shared, &people] {
        for n in [1, 3, 6] {
            let c = Canaries::new(n);
            assert!(!stored.contains(&c.pid) && !stored.contains(&c.agent), "{stored}");
        }
        assert!(
            !stored.contains("external_id") && !stored.contains("T1") && !stored.contains("Z,"),
            "no clock time: {stored}"
        );
    }
    let people = csv_rows(&people);
    assert!(column(&people, "created_at").iter().all(|v| *v == "0"), "{people:?}");
    assert!(
        column(&people, "user_agent").iter().all(|v| *v == "Chrome 120 (Linux)"),
        "{people:?}"
    );
    let report = |csv: &str| {
        let data = diaphane_study::analysis::read_csv(csv.as_bytes(), false).unwrap();
        format!("{:?}", data.report(&diaphane_study::analysis::Options::default()))
    };
    assert_eq!(report(&shared), report(&full));
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("shared.csv");
    let out = diaphane(&[
        "export",
        "trials",
        "--study",
        "rights",
        "--out",
        file.to_str().unwrap(),
        "--deidentify",
    ]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert_eq!(
        std::fs::read_to_string(&file).unwrap(),
        shared,
        "the CLI writes what the dashboard serves"
    );
    let codebook = String::from_utf8(diaphane_server::export::codebook_csv()).unwrap();
    assert!(codebook.lines().next().unwrap().ends_with("identifying,for_sharing"));
    assert!(
        codebook
            .lines()
            .any(|l| l.starts_with("trials.csv,external_id,") && l.ends_with(",yes,dropped"))
    );

    // Consent versions: an edit mid-study makes a new one, and a page that shows the old
    // one is refused and told to show the current one.
    let old = app.get("/api/s/rights").await.json()["consent_version"]
        .as_str()
        .unwrap()
        .to_string();
    let settings = diaphane_server::store::StudySettings {
        consent_text: Some("A new consent text, edited while the study runs.".into()),
        ..Default::default()
    };
    app.state.store.update_settings("rights", &settings).await.unwrap();
    let new = app.get("/api/s/rights").await.json()["consent_version"]
        .as_str()
        .unwrap()
        .to_string();
    assert_ne!(old, new);
    let r = app
        .post_json("/api/s/rights/join", &json!({"pid": "late", "consent_version": old}))
        .await;
    assert_eq!(
        (r.status, r.json()["code"].clone()),
        (StatusCode::CONFLICT, json!("stale-consent")),
        "{}",
        r.text()
    );
    let r = app
        .post_json("/api/s/rights/join", &json!({"pid": "late", "consent_version": new}))
        .await;
    assert_eq!(r.status, StatusCode::OK, "{}", r.text());
    let people = csv_rows(&owner.get(&app, "/admin/studies/rights/participants.csv").await.text());
    let versions: Vec<(&str, &str)> = column(&people, "external_id")
        .into_iter()
        .zip(column(&people, "consent_version"))
        .collect();
    assert!(
        versions.contains(&("late", new.as_str())) && versions.contains(&(Canaries::new(1).pid.as_str(), old.as_str())),
        "{versions:?}"
    );
    assert!(column(&people, "language").iter().all(|l| *l == "en"));
    let kept_texts = app.state.store.consent_versions(study.id).await.unwrap();
    assert_eq!(kept_texts.len(), 2, "one copy per version");
    assert!(
        kept_texts
            .iter()
            .any(|v| v.0 == new && v.2.starts_with("A new consent text"))
    );
    let page = owner.get(&app, "/admin/studies/rights/consents").await.text();
    assert!(page.contains(&new) && page.contains(&old), "{page}");

    // Retention: 3 days after closing, on an injected clock; a second run changes nothing.
    let settings = diaphane_server::store::StudySettings {
        retention_days: Some(Some(3)),
        ..Default::default()
    };
    app.state.store.update_settings("rights", &settings).await.unwrap();
    let welcome = app.get("/api/s/rights").await.json();
    assert!(
        welcome["recorded"]
            .as_array()
            .unwrap()
            .iter()
            .any(|l| l.as_str().unwrap().contains("3 days after the study closes"))
    );
    app.state
        .store
        .set_status("rights", diaphane_server::store::StudyStatus::Closed)
        .await
        .unwrap();
    let closed = diaphane_server::store::parse_rfc3339(
        app.state
            .store
            .study("rights")
            .await
            .unwrap()
            .closed_at
            .as_deref()
            .unwrap(),
    )
    .unwrap();
    assert!((closed - unix_now()).abs() < 60);
    let day = 86_400;
    assert!(
        app.state
            .store
            .apply_retention(closed + 3 * day - 1)
            .await
            .unwrap()
            .is_empty(),
        "not yet at N − 1 days"
    );
    assert!(everything_stored(url).await.contains(&Canaries::new(1).agent));
    let done = app.state.store.apply_retention(closed + 3 * day).await.unwrap();
    assert_eq!(done, vec![("rights".to_string(), 4)]);
    let stored = everything_stored(url).await;
    for n in [1, 3, 6] {
        let c = Canaries::new(n);
        assert!(
            !stored.contains(&c.pid) && !stored.contains(&c.agent),
            "retention erased participant {n}'s ids"
        );
    }
    assert!(stored.contains(&Canaries::new(1).typed), "the answers stay");
    assert!(
        app.state
            .store
            .apply_retention(closed + 30 * day)
            .await
            .unwrap()
            .is_empty(),
        "a second run changes nothing"
    );
    let page = owner.get(&app, "/admin/studies/rights").await.text();
    assert!(page.contains("identifiers were erased at"), "{page}");
    // The answers are the same data as before retention.
    let after = csv_rows(
        &owner
            .get(&app, "/admin/studies/rights/trials.csv?sharing=1")
            .await
            .text(),
    );
    assert_eq!(after.len(), csv_rows(&shared).len());
}

both_backends!(
    participants_withdraw_are_erased_and_exports_are_fit_to_share_on_sqlite,
    participants_withdraw_are_erased_and_exports_are_fit_to_share_on_postgres,
    rights
);
