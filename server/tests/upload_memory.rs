//! A package too large to take is refused before it is parsed: a package of 15,000
//! scenes is refused by a pre-scan that keeps nothing, so the process's peak memory
//! grows by about the upload's own size (the body, read whole within the upload limit),
//! not by the several times it that parsing takes. Alone in this binary, so that the
//! peak-memory figure is its own.

use axum::http::StatusCode;
use diaphane_testkit::*;

/// Peak resident memory since the last [`reset_peak`], bytes (Linux).
fn peak_rss() -> u64 {
    let status = std::fs::read_to_string("/proc/self/status").unwrap();
    let kb: u64 = status
        .lines()
        .find(|l| l.starts_with("VmHWM:"))
        .and_then(|l| l.split_whitespace().nth(1))
        .and_then(|v| v.parse().ok())
        .unwrap();
    kb * 1024
}

fn reset_peak() {
    std::fs::write("/proc/self/clear_refs", "5").unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_package_of_15000_scenes_is_refused_before_it_is_parsed() {
    let tmp = tempfile::tempdir().unwrap();
    let app = TestApp::at(&format!("sqlite://{}/u.db", tmp.path().display()), 4).await;
    app.account("owner@example.org", false).await;
    let owner = app.login("owner@example.org").await;
    // A real package's scenes, repeated to 15,000 (the pre-scan only counts them),
    // written as text without building the whole JSON tree here: the test's own
    // allocations, freed, would otherwise be reused by the server's and hide them.
    let mut package = small_package("huge");
    let scenes: Vec<String> = package
        .scenes
        .iter()
        .map(|s| serde_json::to_string(s).unwrap())
        .collect();
    package.scenes.clear();
    let empty = String::from_utf8(package.to_json_bytes()).unwrap();
    let mut listed = String::new();
    for (i, s) in scenes.iter().cycle().take(15_000).enumerate() {
        if i > 0 {
            listed.push(',');
        }
        listed.push_str(s);
    }
    let at = empty
        .find("\"scenes\": []")
        .or_else(|| empty.find("\"scenes\":[]"))
        .expect("an empty scene list");
    let text = format!(
        "{}\"scenes\": [{listed}]{}",
        &empty[..at],
        &empty[at + empty[at..].find(']').unwrap() + 1..]
    );
    drop(listed);
    serde_json::from_str::<serde::de::IgnoredAny>(&text).expect("well-formed JSON");
    let text = text.into_bytes();
    assert!(text.len() > 8 << 20 && text.len() < 32 << 20, "{} bytes", text.len());
    let request = owner.upload_request("/admin/studies", "package", "study.json", &text);
    let size = text.len() as u64;
    drop(text);
    reset_peak();
    let before = peak_rss();
    let r = app.send(request).await;
    let grew = peak_rss().saturating_sub(before);
    assert_eq!(r.status, StatusCode::UNPROCESSABLE_ENTITY, "{}", r.text());
    assert!(r.text().contains("scenes: at most 1024"), "{}", r.text());
    assert!(app.state.store.study("huge").await.is_err());
    // The body is read whole (it is within the upload limit) and held once or twice;
    // parsing it would have built a JSON tree and then the structs, several times its
    // size (before: 606 → 940 MB for 30 MB).
    eprintln!("upload of {size} bytes: peak RSS grew by {grew} bytes");
    assert!(
        grew < 3 * size,
        "peak RSS grew by {grew} bytes for a {size}-byte upload"
    );
}
