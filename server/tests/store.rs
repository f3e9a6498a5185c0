//! The study store on both backends: migrations, import, export, refusals.

mod common;

use common::*;
use diaphane::store::{Backend, Store};

#[test]
fn migrations_of_both_backends_stay_in_step() {
    let names = |b: &str| {
        let mut v: Vec<String> = std::fs::read_dir(repo().join("migrations").join(b))
            .unwrap()
            .flatten()
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    };
    assert_eq!(names("sqlite"), names("postgres"));
    assert!(!names("sqlite").is_empty());
}

async fn round_trip(url: &str, backend: Backend) {
    let store = Store::open(url).await.unwrap();
    assert_eq!(store.backend(), backend);
    let package = small_package("bunny-check");
    store.import(&package).await.unwrap();
    // Export gives back the very bytes of study.json.
    let back = store.export("bunny-check").await.unwrap();
    assert_eq!(back.to_json_bytes(), package.to_json_bytes());
    // A second import of the same slug is refused and changes nothing.
    let e = store.import(&package).await.unwrap_err().to_string();
    assert!(e.contains("exists already"), "{e}");
    let list = store.list().await.unwrap();
    assert_eq!(list.len(), 1);
    assert_eq!(list[0].slug, "bunny-check");
    assert_eq!(list[0].status, "draft");
    assert_eq!(list[0].scenes as usize, package.scenes.len());
    let e = store.export("nope").await.unwrap_err().to_string();
    assert!(e.contains("no study"), "{e}");
    // Opening again (migrations already applied) keeps the data.
    store.close().await;
    let again = Store::open(url).await.unwrap();
    assert_eq!(again.list().await.unwrap().len(), 1);
    again.close().await;
}

#[tokio::test]
async fn import_and_export_round_trip_on_sqlite() {
    let tmp = tempfile::tempdir().unwrap();
    let url = format!("sqlite://{}/sub/studies.db", tmp.path().display());
    round_trip(&url, Backend::Sqlite).await;
}

#[tokio::test]
async fn import_and_export_round_trip_on_postgres() {
    let pg = TempPostgres::start();
    round_trip(&pg.url(), Backend::Postgres).await;
}

#[tokio::test]
async fn unsupported_urls_say_what_is_supported() {
    let e = Store::open("mysql://x").await.err().unwrap().to_string();
    assert!(e.contains("sqlite://") && e.contains("postgres://"), "{e}");
}
