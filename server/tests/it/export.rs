//! trials.csv and participants.csv on both backends: the columns, one row per trial,
//! empty where a value does not apply, and RFC 4180 quoting that reads back exactly.

use diaphane_server::export::{ExportOptions, PARTICIPANT_COLUMNS, TRIAL_COLUMNS, WriteSink, names_of};
use diaphane_server::store::{Join, NewTrial, Store, TrialScores};
use diaphane_testkit::*;

/// A strict RFC 4180 reader (CRLF line ends, quotes doubled inside quoted fields).
fn parse(text: &str) -> Vec<Vec<String>> {
    let mut rows = Vec::new();
    let mut row = Vec::new();
    let mut field = String::new();
    let mut chars = text.chars().peekable();
    let mut quoted = false;
    while let Some(c) = chars.next() {
        if quoted {
            match c {
                '"' if chars.peek() == Some(&'"') => {
                    chars.next();
                    field.push('"');
                }
                '"' => quoted = false,
                _ => field.push(c),
            }
        } else {
            match c {
                '"' if field.is_empty() => quoted = true,
                ',' => row.push(std::mem::take(&mut field)),
                '\r' => {
                    assert_eq!(chars.next(), Some('\n'), "CRLF line ends");
                    row.push(std::mem::take(&mut field));
                    rows.push(std::mem::take(&mut row));
                }
                '"' => panic!("a quote inside an unquoted field"),
                _ => field.push(c),
            }
        }
    }
    assert!(row.is_empty() && field.is_empty(), "the file ends with a line end");
    rows
}

/// pandas' `read_csv`, untouched, gives every column its type (server/tests/pandas_dtypes.py);
/// `shared`: the de-identified files.
fn pandas_reads(trials: &[u8], participants: &[u8], shared: bool) {
    let tmp = tempfile::tempdir().unwrap();
    let (t, p) = (tmp.path().join("trials.csv"), tmp.path().join("participants.csv"));
    std::fs::write(&t, trials).unwrap();
    std::fs::write(&p, participants).unwrap();
    // Debian's interpreter, where python3-pandas is installed (not a pyenv shim on PATH).
    let out = std::process::Command::new("/usr/bin/python3")
        .arg(repo().join("server/tests/pandas_dtypes.py"))
        .args([&t, &p])
        .args(shared.then_some("--shared"))
        .output()
        .expect("python3 runs (make test installs python3-pandas)");
    assert!(
        out.status.success(),
        "pandas: {}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}

async fn csv_exports(url: &str) {
    let store = Store::open(url).await.unwrap();
    let package = small_package("csv");
    store.import(&package).await.unwrap();
    store
        .set_status("csv", diaphane_server::store::StudyStatus::Open)
        .await
        .unwrap();
    let a = store
        .join(
            "csv",
            &Join {
                external_id: Some("P,1 \"quoted\"".into()),
                ..Join::at(10)
            },
        )
        .await
        .unwrap()
        .participant()
        .clone();
    store.consent(a.id).await.unwrap();
    store.register(a.id, 41, "other").await.unwrap();
    let b = store.join("csv", &Join::at(10)).await.unwrap().participant().clone();
    let awkward = "line one,\r\n\"two\" — ünïcode";
    let trials = [
        (
            "shape:bunny-v1-shape:0",
            "shape",
            TrialScores {
                angle_error_deg: Some(12.5),
                tilt_error_deg: None,
                slant_error_deg: Some(-3.25),
                ..TrialScores::default()
            },
            r#"{"normal":[0,0,1]}"#.to_string(),
        ),
        (
            "depth:bunny-v1-depth-1",
            "depth",
            TrialScores {
                depth_error: Some(1),
                ..TrialScores::default()
            },
            r#"{"choice":"left"}"#.into(),
        ),
        (
            "text:bunny-v1-shape-text",
            "text",
            TrialScores {
                text_error: Some(0),
                text_unreadable: Some(0),
                ..TrialScores::default()
            },
            serde_json::json!({ "text": awkward }).to_string(),
        ),
    ];
    for (i, (key, part, scores, response)) in trials.iter().enumerate() {
        store
            .record_trial(
                a.id,
                &NewTrial {
                    idempotency_key: format!("csv-key-0123456789-{i}"),
                    trial_key: key.to_string(),
                    part: part.to_string(),
                    scene_id: key.split(':').nth(1).unwrap().to_string(),
                    model: "bunny".into(),
                    method: "labels-over".into(),
                    practice: false,
                    response: response.clone(),
                    time_ms: 1000.5 + i as f64,
                    scores: *scores,
                    stimulus_hash: "ab".repeat(32),
                    renderer_version: "0.1.0".into(),
                    position: 3 * i as i64 + 1,
                    gauge_start_deg: (*part == "shape").then_some([33.5, -120.25]),
                    attention_check: false,
                    signals: Default::default(),
                },
            )
            .await
            .unwrap();
    }
    store.finish(a.id).await.unwrap();
    let mut out = Vec::new();
    assert_eq!(store.export_trials("csv", &mut out).await.unwrap(), 3);
    let rows = parse(std::str::from_utf8(&out).unwrap());
    let trial_columns = names_of(TRIAL_COLUMNS);
    assert_eq!(rows[0], trial_columns);
    assert_eq!(rows.len(), 4);
    let col = |name: &str| trial_columns.iter().position(|c| *c == name).unwrap();
    let shape = &rows[1];
    assert_eq!(shape[col("study")], "csv");
    assert_eq!(shape[col("external_id")], "P,1 \"quoted\"");
    assert_eq!(shape[col("method")], "labels-over");
    assert_eq!(shape[col("angle_error_deg")], "12.5");
    assert_eq!(shape[col("tilt_error_deg")], "", "undefined tilt is empty, not NaN");
    assert_eq!(shape[col("slant_error_deg")], "-3.25");
    assert_eq!(shape[col("abs_slant_error_deg")], "3.25");
    assert_eq!(shape[col("depth_error")], "");
    assert_eq!(shape[col("time_ms")], "1000.5");
    assert_eq!(shape[col("position")], "1");
    assert_eq!(shape[col("gauge_initial_slant_deg")], "33.5");
    assert_eq!(shape[col("gauge_initial_tilt_deg")], "-120.25");
    assert_eq!(shape[col("text_unreadable")], "");
    assert_eq!(rows[2][col("position")], "4");
    assert_eq!(rows[2][col("gauge_initial_slant_deg")], "", "not a gauge trial: empty");
    assert_eq!(rows[3][col("text_unreadable")], "0");
    assert_eq!(rows[2][col("depth_error")], "1");
    assert_eq!(rows[2][col("angle_error_deg")], "");
    let typed: serde_json::Value = serde_json::from_str(&rows[3][col("response")]).unwrap();
    assert_eq!(typed["text"], awkward, "quoting reads back exactly");

    let trials_csv = out;
    let mut out = Vec::new();
    assert_eq!(store.export_participants("csv", &mut out).await.unwrap(), 2);
    pandas_reads(&trials_csv, &out, false);
    // The files fit to share read as well: no panel id, seconds since consent.
    let shared = ExportOptions {
        deidentify: true,
        ..Default::default()
    };
    let (mut shared_trials, mut shared_people) = (Vec::new(), Vec::new());
    store
        .export_trials_to("csv", &mut WriteSink(&mut shared_trials), shared)
        .await
        .unwrap();
    store
        .export_participants_to("csv", &mut WriteSink(&mut shared_people), shared)
        .await
        .unwrap();
    pandas_reads(&shared_trials, &shared_people, true);
    let rows = parse(std::str::from_utf8(&out).unwrap());
    let participant_columns = names_of(PARTICIPANT_COLUMNS);
    assert_eq!(rows[0], participant_columns);
    let col = |name: &str| participant_columns.iter().position(|c| *c == name).unwrap();
    assert_eq!(rows[1][col("age")], "41");
    assert_eq!(rows[1][col("gender")], "other");
    assert_eq!(rows[1][col("row")], "1");
    assert_eq!(rows[2][col("participant")], b.id.to_string());
    assert_eq!(rows[2][col("age")], "", "not registered: empty");
    assert_eq!(rows[1][col("exclusion_reason")], "");
    assert_eq!(rows[1][col("kept_despite_rules")], "0");
    // Excluded and restored by an experimenter: exported as kept despite the rules.
    store.set_excluded(b.id, Some("looked away")).await.unwrap();
    store.set_excluded(b.id, None).await.unwrap();
    let mut again = Vec::new();
    store.export_participants("csv", &mut again).await.unwrap();
    let rows = parse(std::str::from_utf8(&again).unwrap());
    assert_eq!(
        (&rows[1][col("kept_despite_rules")], &rows[2][col("kept_despite_rules")]),
        (&"0".to_string(), &"1".to_string())
    );
    assert!(store.export_trials("nope", &mut Vec::new()).await.is_err());
    store.close().await;
}

both_backends!(csv_exports);
