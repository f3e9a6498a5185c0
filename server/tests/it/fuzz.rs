//! Robustness of what the server reads from strangers and analysts (proptest-driven
//! fuzzing): trial posts through the real router — mutated from valid shape, depth and
//! text answers — get a 2xx or a 4xx with a reason, never a 5xx or a panic; CSV given to
//! `analyze` is read or refused with the line, and what is read gives a report without
//! NaN. CI runs 256 cases each (seconds); longer:
//! `PROPTEST_CASES=100000 cargo test --release -p diaphane-server --test it fuzz::`.

use axum::body::Body;
use axum::http::{Request, StatusCode, header};
use diaphane_server::store::StudyStatus;
use diaphane_testkit::fuzz::{mutate, within};
use diaphane_testkit::*;

use proptest::prelude::*;
use proptest::test_runner::{Config, TestRunner};
use serde_json::Value;

async fn send(app: &TestApp, req: Request<Body>) -> (StatusCode, String) {
    let r = app.send(req).await;
    (r.status, r.text())
}

fn json_post(uri: &str, body: Vec<u8>) -> Request<Body> {
    Request::post(uri)
        .header(header::CONTENT_TYPE, "application/json")
        .body(Body::from(body))
        .unwrap()
}

both_backends!(sync: trial_posts_get_an_answer_never_a_server_error);

fn trial_posts_get_an_answer_never_a_server_error(url: &str) {
    ensure_models();
    let rt = tokio::runtime::Runtime::new().unwrap();
    let (state, token, seeds) = rt.block_on(async {
        let state = TestApp::at(url, 4).await;
        let package = small_package("fuzz");
        state.state.store.import(&package).await.unwrap();
        state.state.store.set_status("fuzz", StudyStatus::Open).await.unwrap();
        let token = state.joined("fuzz", "").await;
        let (s, _) = send(
            &state,
            json_post(
                &format!("/api/p/{token}/register"),
                br#"{"age": 30, "gender": "other"}"#.to_vec(),
            ),
        )
        .await;
        assert_eq!(s, StatusCode::NO_CONTENT);
        let (_, progress) = send(
            &state,
            Request::get(format!("/api/p/{token}")).body(Body::empty()).unwrap(),
        )
        .await;
        let progress: Value = serde_json::from_str(&progress).unwrap();
        // A valid post per part, to mutate.
        let seeds: Vec<Vec<u8>> = trials_of(&progress)
            .iter()
            .enumerate()
            .map(|(n, t)| {
                let key = t["key"].as_str().unwrap();
                trial(key, n, right_answer(&package, key)).to_string().into_bytes()
            })
            .collect();
        (state, token, seeds)
    });
    let mut runner = TestRunner::new(Config::default());
    let strategy = (
        any::<prop::sample::Index>(),
        prop::collection::vec((any::<u64>(), any::<u64>()), 0..10),
    );
    runner
        .run(&strategy, |(seed, choices)| {
            let body = mutate(&seeds[seed.index(seeds.len())], &choices);
            let answered = rt.block_on(async {
                tokio::time::timeout(
                    std::time::Duration::from_secs(10),
                    send(&state, json_post(&format!("/api/p/{token}/trials"), body.clone())),
                )
                .await
            });
            prop_assert!(answered.is_ok(), "no answer within 10 s");
            let (status, text) = answered.unwrap();
            prop_assert!(
                status == StatusCode::OK || status.is_client_error(),
                "{status} for {}: {text}",
                String::from_utf8_lossy(&body)
            );
            if status.is_client_error() {
                let reason: Value = serde_json::from_str(&text).unwrap_or(Value::Null);
                prop_assert!(
                    reason["error"].as_str().is_some_and(|e| !e.is_empty()),
                    "a reason: {text}"
                );
            }
            Ok(())
        })
        .unwrap();
}

const CSV: &str = "study,participant,method,model,part,practice,excluded,time_ms,angle_error_deg,tilt_error_deg,depth_error,text_error,response\r\n\
s,1,classic,bunny,shape,0,0,1000.5,10.25,-3,,,\"{\"\"normal\"\":[0,0,1]}\"\r\n\
s,2,ghosting,adk,shape,0,0,2000,20,,,,\"{}\"\r\n\
s,1,classic,bunny,depth,0,0,1500,,,1,,\"{\"\"choice\"\":\"\"left\"\"}\"\r\n\
s,2,ghosting,adk,text,1,0,900,,,,0,\"{\"\"text\"\":\"\"a,b\"\"}\"\r\n\
s,3,ghosting,adk,shape,0,1,100,90,,,,\"{}\"\r\n";

proptest! {
    #[test]
    fn csv_for_analyze_is_read_or_refused_with_the_line(
        choices in prop::collection::vec((any::<u64>(), any::<u64>()), 0..10),
        by_model in any::<bool>(),
    ) {
        let input = mutate(CSV.as_bytes(), &choices);
        let read = within(std::time::Duration::from_secs(10), move || diaphane_study::analysis::read_csv(input.as_slice(), by_model));
        prop_assert!(read.is_some(), "the CSV reader hung");
        match read.unwrap() {
            Ok(data) => {
                // Every number of the report is finite (serde_json would write NaN as
                // null and hide it, so the fields are read directly).
                let r = data.report(&Default::default()).unwrap();
                let finite = |x: &Option<f64>| x.is_none_or(|v| v.is_finite());
                for s in &r.summaries {
                    prop_assert!([s.estimate, s.sd, s.ci_low, s.ci_high].iter().all(finite), "{s:?}");
                    prop_assert!(s.estimate.is_some() || s.note.is_some(), "{s:?}");
                }
                for c in &r.comparisons {
                    prop_assert!([c.estimate, c.ci_low, c.ci_high, c.p, c.p_holm, c.hedges_g].iter().all(finite), "{c:?}");
                    prop_assert!(c.p.is_some() || c.note.is_some(), "{c:?}");
                }
                for o in &r.omnibus {
                    prop_assert!([o.statistic, o.df1, o.df2, o.p].iter().all(finite), "{o:?}");
                }
            }
            Err(e) => prop_assert!(!e.to_string().is_empty()),
        }
    }
}

both_backends!(sync: text_inputs_are_refused_or_exported_inert);

/// Strings made of what breaks text handling: NUL (Postgres refuses it in TEXT), the
/// characters a spreadsheet starts a formula with, quotes and separators of CSV, the
/// quote prefix itself, and ordinary and non-ASCII letters between them.
fn nasty_text() -> impl Strategy<Value = String> {
    let piece = prop_oneof![
        Just("\0".to_string()),
        Just("=".to_string()),
        Just("+".to_string()),
        Just("-".to_string()),
        Just("@".to_string()),
        Just("\t".to_string()),
        Just("\r".to_string()),
        Just("\n".to_string()),
        Just("'".to_string()),
        Just("\"".to_string()),
        Just(",".to_string()),
        Just("=HYPERLINK(\"http://x.example\")".to_string()),
        "[a-zA-Z0-9 é日]{0,6}",
    ];
    prop::collection::vec(piece, 1..6).prop_map(|pieces| pieces.concat())
}

/// A panel id, a typed answer and an idempotency key made of [`nasty_text`], through
/// the real router: every one is stored or refused with a 4xx (422 when it holds NUL),
/// never a 5xx; and in the CSV exports no text cell can start a formula, while the
/// stored value comes back by removing the one quote and `analyze` reads the file.
fn text_inputs_are_refused_or_exported_inert(url: &str) {
    use diaphane_study::analysis::{FORMULA_STARTS, unprotect_cell};
    let rt = tokio::runtime::Runtime::new().unwrap();
    let (app, package) = rt.block_on(async {
        let app = TestApp::at(url, 4).await;
        let package = small_package("fuzztext");
        app.state.store.import(&package).await.unwrap();
        app.state.store.set_status("fuzztext", StudyStatus::Open).await.unwrap();
        (app, package)
    });
    let text_key = package
        .text_trials
        .iter()
        .find(|t| !t.practice)
        .map(|t| format!("text:{}", t.id))
        .expect("a text trial");
    // Typed answers and keys are fuzzed on one participant with an ordinary panel id, so
    // that an id the link refuses cannot hide them.
    let typist = rt.block_on(app.registered("fuzztext", "pid=typist"));
    let accepted_ids = std::cell::RefCell::new(std::collections::HashSet::from(["typist".to_string()]));
    let never_a_server_error = |what: &str, s: &str, status: StatusCode, text: &str| -> Result<(), TestCaseError> {
        prop_assert!(!status.is_server_error(), "{what} {s:?}: {status} {text}");
        if s.contains('\0') {
            prop_assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY, "{} {:?}: {}", what, s, text);
        }
        Ok(())
    };
    let case = std::cell::Cell::new(0usize);
    let mut runner = TestRunner::new(Config::default());
    runner
        .run(&nasty_text(), |s| {
            case.set(case.get() + 1);
            rt.block_on(async {
                let typed = trial(&text_key, case.get(), serde_json::json!({ "text": s }));
                let r = app.post_json(&format!("/api/p/{typist}/trials"), &typed).await;
                never_a_server_error("typed text", &s, r.status, &r.text())?;
                let mut keyed = trial(&text_key, case.get(), serde_json::json!({ "text": "x" }));
                keyed["idempotency_key"] = Value::String(format!("{s}-0123456789abcdef"));
                let r = app.post_json(&format!("/api/p/{typist}/trials"), &keyed).await;
                never_a_server_error("idempotency key", &s, r.status, &r.text())?;
                let pid = diaphane_server::http::admin::percent_encode(&s);
                let page = app.get(&format!("/s/fuzztext?pid={pid}")).await;
                never_a_server_error("panel id", &s, page.status, &page.text())?;
                // The GET creates nobody; agreeing with that id does.
                let r = app
                    .post_json("/api/s/fuzztext/join", &serde_json::json!({ "pid": s }))
                    .await;
                never_a_server_error("panel id joining", &s, r.status, &r.text())?;
                if r.status == StatusCode::OK {
                    prop_assert_eq!(page.status, StatusCode::OK, "{:?} joins but its link fails", s);
                    accepted_ids.borrow_mut().insert(s.clone());
                }
                Ok(())
            })
        })
        .unwrap();
    let (participants, trials) = rt.block_on(async {
        let mut participants = Vec::new();
        app.state
            .store
            .export_participants("fuzztext", &mut participants)
            .await
            .unwrap();
        let mut trials = Vec::new();
        app.state.store.export_trials("fuzztext", &mut trials).await.unwrap();
        (participants, trials)
    });
    for csv in [&participants, &trials] {
        let mut reader = csv::Reader::from_reader(csv.as_slice());
        let headers = reader.headers().unwrap().clone();
        for row in reader.records() {
            let row = row.unwrap();
            for (column, cell) in headers.iter().zip(row.iter()) {
                if !diaphane_server::export::is_numeric_column(column) {
                    assert!(!cell.starts_with(FORMULA_STARTS), "{column}: {cell:?}");
                }
                if column == "external_id" && !cell.is_empty() {
                    let stored = unprotect_cell(cell);
                    assert!(
                        accepted_ids.borrow().contains(stored),
                        "{cell:?} is one that was accepted"
                    );
                }
            }
        }
    }
    diaphane_study::analysis::read_csv(trials.as_slice(), false).expect("analyze reads the export");
}
