//! The repository, its models, small generated packages, and right answers to their
//! trials.

use std::path::PathBuf;

use diaphane_generator::{Side, StudyPackage};
use serde_json::{Value, json};

pub fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// Generates the catalogue's models that are not committed (hiv-protease), so that a
/// test binary never depends on another having run first.
pub fn ensure_models() {
    static DONE: std::sync::Once = std::sync::Once::new();
    DONE.call_once(|| {
        diaphane_renderer::modelgen::Catalogue::load(&repo().join("models/catalogue.json"))
            .unwrap()
            .ensure_generated(&repo().join("models"))
            .unwrap();
    });
}

/// The correct response to a planned trial, from the package's truth.
pub fn right_answer(package: &StudyPackage, key: &str) -> Value {
    let mut parts = key.splitn(3, ':');
    let (part, id) = (parts.next().unwrap(), parts.next().unwrap());
    match part {
        "shape" => {
            let i: usize = parts.next().unwrap().parse().unwrap();
            let s = package.scenes.iter().find(|s| s.id == id).unwrap();
            json!({ "normal": s.truth.gauges[i].normal })
        }
        "depth" => {
            let s = package.scenes.iter().find(|s| s.id == id).unwrap();
            json!({ "choice": if s.closer == Some(Side::Left) { "left" } else { "right" } })
        }
        _ => {
            let t = package.text_trials.iter().find(|t| t.id == id).unwrap();
            // Case and surrounding spaces are forgiven.
            json!({ "text": format!("  {}  ", t.text.to_uppercase()) })
        }
    }
}

/// A well-formed answer for a trial of `part` (`shape`, `depth`, `text`), right or not:
/// what tests post when only the answer's shape matters.
pub fn some_answer(part: &str) -> Value {
    match part {
        "shape" => json!({"normal": [0.0, 0.0, 1.0]}),
        "depth" => json!({"choice": "left"}),
        _ => json!({"text": "word"}),
    }
}

/// The URL sqlx's Any driver opens a test database at (SQLite's file exists already).
pub fn any_url(url: &str) -> String {
    if url.starts_with("sqlite:") {
        format!("{url}?mode=rw")
    } else {
        url.to_string()
    }
}

pub fn trial(key: &str, n: usize, response: Value) -> Value {
    json!({ "idempotency_key": format!("k{n:04}-0123456789abcdef"), "trial_key": key, "time_ms": 1500.0 + n as f64, "response": response })
}

/// A depth trial as the store takes it: idempotency key `key`, trial key `depth:{scene}`,
/// no scores (what the store's own tests insert directly).
pub fn depth_trial(key: &str, scene: &str) -> diaphane_server::store::NewTrial {
    diaphane_server::store::NewTrial {
        idempotency_key: key.into(),
        trial_key: format!("depth:{scene}"),
        part: "depth".into(),
        scene_id: scene.into(),
        model: "bunny".into(),
        method: "classic".into(),
        practice: false,
        response: "{}".into(),
        time_ms: 1.0,
        scores: Default::default(),
        stimulus_hash: "ab".repeat(32),
        renderer_version: "0".into(),
        position: 1,
        gauge_start_deg: None,
        attention_check: false,
        signals: Default::default(),
    }
}

/// A small package of the bunny: one view, three gauges, one label pair.
pub fn small_package(slug: &str) -> diaphane_generator::StudyPackage {
    let recipe = diaphane_generator::Recipe::from_json(
        &serde_json::json!({
            "slug": slug, "models": ["models/bunny.obj"], "views": 1, "gauges": 3,
            "label_pairs": 1, "seed": 3, "size": [256, 256]
        })
        .to_string(),
    )
    .unwrap();
    diaphane_generator::generate(&recipe, &diaphane_renderer::ModelRoot::new(repo())).unwrap()
}

/// The records of a CSV text, the header row first, each a row of fields: a panic on a
/// malformed file, which is the test's finding.
pub fn csv_rows(text: &str) -> Vec<Vec<String>> {
    let mut r = csv::ReaderBuilder::new()
        .has_headers(false)
        .from_reader(text.as_bytes());
    r.records()
        .map(|x| x.unwrap().iter().map(String::from).collect())
        .collect()
}

/// The trials a participant's progress (`GET /api/p/{token}`) lists, in session order.
pub fn trials_of(progress: &Value) -> &[Value] {
    progress["trials"]
        .as_array()
        .map(Vec::as_slice)
        .unwrap_or_else(|| panic!("a progress answer lists its trials: {progress}"))
}
