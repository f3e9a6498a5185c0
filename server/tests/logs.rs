//! No log line carries more than about 1 KB of a client's input, however large the
//! request: every line the server writes while it is sent oversized device records,
//! problem reports and trial fields is read back. (Alone in this binary: it installs
//! the process's log subscriber.)

use std::sync::{Arc, Mutex};

use diaphane_server::store::{MAX_LOGGED_CHARS, StudyStatus};
use diaphane_testkit::*;
use serde_json::json;

#[derive(Clone, Default)]
struct Lines(Arc<Mutex<Vec<u8>>>);

impl std::io::Write for Lines {
    fn write(&mut self, b: &[u8]) -> std::io::Result<usize> {
        self.0.lock().unwrap().extend_from_slice(b);
        Ok(b.len())
    }
    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn log_lines_carry_at_most_about_a_kilobyte_of_client_input() {
    let lines = Lines::default();
    let writer = lines.clone();
    tracing_subscriber::fmt()
        .with_writer(move || writer.clone())
        .with_ansi(false)
        .with_max_level(tracing::Level::INFO)
        .init();
    let tmp = tempfile::tempdir().unwrap();
    let app = TestApp::at(&format!("sqlite://{}/l.db", tmp.path().display()), 4).await;
    app.state.store.import(&small_package("logs")).await.unwrap();
    app.state.store.set_status("logs", StudyStatus::Open).await.unwrap();
    let huge = "p".repeat(30_000);
    let device = json!({"screen_width": 390, "screen_height": 844, "viewport_width": 390, "viewport_height": 700,
                        "device_pixel_ratio": 3.0, "user_agent": huge, "pointer": huge});
    let r = app
        .post_json("/api/s/logs/join", &json!({"pid": "l1", "device": device}))
        .await;
    assert_eq!(r.status, 200, "{}", r.text());
    let token = r.json()["token"].as_str().unwrap().to_string();
    let r = app
        .post_json(
            "/api/s/logs/problems",
            &json!({"reference": "ref-123456", "kind": "error", "detail": "d".repeat(1_800),
                    "trial_key": "k".repeat(1_800), "token": token}),
        )
        .await;
    assert!(r.status.is_success(), "{}", r.text());
    let r = app
        .post_json(
            &format!("/api/p/{token}/withdraw"),
            &json!({"reference": "r".repeat(3_000), "keep": true}),
        )
        .await;
    assert!(r.status.is_success() || r.status.is_client_error(), "{}", r.text());

    let text = String::from_utf8(lines.0.lock().unwrap().clone()).unwrap();
    assert!(text.contains("device record left out"), "the record was logged: {text}");
    assert!(text.contains("more characters"), "and said how much was cut");
    for line in text.lines() {
        // The line's own words and fields, plus at most MAX_LOGGED_CHARS of input.
        assert!(
            line.len() <= MAX_LOGGED_CHARS + 600,
            "a log line of {} bytes: {}…",
            line.len(),
            &line[..200]
        );
    }
}
