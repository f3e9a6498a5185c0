//! The stimulus store every process shares (`--stimulus-store`): the same contract on
//! each backend (file, the study database on Postgres, S3 against a real S3-protocol
//! server, moto, started here), and render workers of two "processes", each with its own
//! disk cache, that render each stimulus once between them.

use std::sync::Arc;

use diaphane_renderer::EngineChoice as Engine;
use diaphane_renderer::{ModelRoot, Scene, SceneSpec};
use diaphane_server::store::Store;
use diaphane_server::worker::{RenderWorker, StimulusStore, StimulusStoreError};
use diaphane_testkit::*;

/// A PNG as small as a PNG is: signature, IHDR, IDAT, IEND (what the store checks is the
/// frame, not the pixels).
fn tiny_png(seed: u8) -> Vec<u8> {
    let mut out = std::io::Cursor::new(Vec::new());
    image::RgbaImage::from_pixel(1, 1, image::Rgba([seed, 0, 0, 255]))
        .write_to(&mut out, image::ImageFormat::Png)
        .unwrap();
    out.into_inner()
}

fn hash(c: char) -> String {
    c.to_string().repeat(64)
}

/// What every backend must do.
async fn the_contract(store: &StimulusStore) {
    let (a, b) = (hash('a'), hash('b'));
    assert_eq!(store.get(&a).await.unwrap(), None);
    assert!(
        store.put(&a, &tiny_png(1), br#"{"n": 1}"#).await.unwrap(),
        "the first write writes"
    );
    // Written once: the second writer of the same hash writes nothing, and the first
    // bytes stay.
    assert!(!store.put(&a, &tiny_png(2), br#"{"n": 2}"#).await.unwrap());
    assert_eq!(store.get(&a).await.unwrap().unwrap().as_ref(), tiny_png(1).as_slice());
    assert_eq!(store.manifest(&a).await.unwrap().unwrap(), br#"{"n": 1}"#);
    assert!(store.put(&b, &tiny_png(3), b"{}").await.unwrap());
    let listed = store.list().await.unwrap();
    assert_eq!(
        listed.iter().map(|s| s.hash.as_str()).collect::<Vec<_>>(),
        [a.as_str(), b.as_str()]
    );
    assert_eq!(listed[0].bytes, tiny_png(1).len() as u64);
    store.delete(&a).await.unwrap();
    store.delete(&a).await.unwrap(); // deleting what is gone is no error
    assert_eq!(store.get(&a).await.unwrap(), None);
    assert_eq!(store.list().await.unwrap().len(), 1);
    // A hash is 64 hex digits, never a path or a key of the caller's making.
    for bad in ["../../etc/passwd", "ABC", &"A".repeat(64), ""] {
        assert!(
            matches!(store.get(bad).await, Err(StimulusStoreError::BadHash(_))),
            "{bad}"
        );
        assert!(matches!(
            store.put(bad, &tiny_png(1), b"{}").await,
            Err(StimulusStoreError::BadHash(_))
        ));
    }
    // What is not a whole PNG is refused, not kept.
    let mut torn = tiny_png(4);
    torn.truncate(torn.len() - 3);
    assert!(store.put(&hash('c'), &torn, b"{}").await.is_err());
    assert_eq!(store.get(&hash('c')).await.unwrap(), None);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_file_store_keeps_each_stimulus_once() {
    let tmp = tempfile::tempdir().unwrap();
    let db = Store::open(&format!("sqlite://{}", tmp.path().join("db.sqlite").display()))
        .await
        .unwrap();
    let store = StimulusStore::open(&format!("file://{}", tmp.path().join("stimuli").display()), &db).unwrap();
    the_contract(&store).await;
    // A torn file left by a crash reads as absent, and the next write replaces it.
    let c = hash('c');
    let mut torn = tiny_png(5);
    torn.truncate(10);
    std::fs::write(tmp.path().join("stimuli").join(format!("{c}.png")), &torn).unwrap();
    assert_eq!(store.get(&c).await.unwrap(), None);
    assert!(store.put(&c, &tiny_png(5), b"{}").await.unwrap());
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_postgres_store_is_the_study_database() {
    let pg = TempPostgres::start();
    let db = Store::open(&pg.url()).await.unwrap();
    let store = StimulusStore::open("postgres", &db).unwrap();
    the_contract(&store).await;
    // SQLite keeps the file store: asking for the database's is a clear error.
    let tmp = tempfile::tempdir().unwrap();
    let sqlite = Store::open(&format!("sqlite://{}", tmp.path().join("db.sqlite").display()))
        .await
        .unwrap();
    let e = StimulusStore::open("postgres", &sqlite).err().unwrap();
    assert!(e.to_string().contains("SQLite"), "{e}");
    for bad in ["ftp://x", "file://", "s3://", "postgres://host/db"] {
        assert!(StimulusStore::open(bad, &sqlite).is_err(), "{bad}");
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_s3_store_works_against_an_s3_server() {
    let s3 = TempS3::start();
    let tmp = tempfile::tempdir().unwrap();
    let db = Store::open(&format!("sqlite://{}", tmp.path().join("db.sqlite").display()))
        .await
        .unwrap();
    let url = format!("s3://{}/stimuli/v1", s3.bucket);
    let store = StimulusStore::open_with(&url, &db, &s3.config()).unwrap();
    the_contract(&store).await;
    // Under the prefix, beside the manifest.
    let other = StimulusStore::open_with(&format!("s3://{}/elsewhere", s3.bucket), &db, &s3.config()).unwrap();
    assert!(other.list().await.unwrap().is_empty());
    // A bucket that does not exist is an error with the store's name, not a miss.
    let missing = StimulusStore::open_with("s3://no-such-bucket", &db, &s3.config()).unwrap();
    let e = missing.put(&hash('d'), &tiny_png(1), b"{}").await.unwrap_err();
    assert!(e.to_string().contains("s3://no-such-bucket"), "{e}");
}

const SPEC: &str = r#"{"model": "models/bunny.obj", "size": [64, 64], "layers": {"max": 4}}"#;

/// Two render workers, as two server processes would have them: a disk cache each, one
/// store between them. The first renders; the second finds it in the store and renders
/// nothing, and a third started cold (an empty cache: a restarted or a new instance)
/// serves it from the store as well.
async fn two_processes_render_once(store: StimulusStore) {
    ensure_models();
    let tmp = tempfile::tempdir().unwrap();
    let models = Arc::new(ModelRoot::new(repo()));
    let start = |cache: &str| {
        RenderWorker::start_with_store(
            models.clone(),
            tmp.path().join(cache),
            Some(store.clone()),
            4,
            Engine::Reference,
        )
        .unwrap()
    };
    let (a, b) = (start("a"), start("b"));
    let spec = SceneSpec::from_json(SPEC).unwrap();
    let hash = Scene::resolve(spec.clone(), &models).unwrap().content_hash;
    let png = a.get(&hash, &spec).await.unwrap();
    assert_eq!((a.renders(), a.fetched()), (1, 0));
    assert_eq!(store.get(&hash).await.unwrap().unwrap().as_ref(), png.as_slice());
    let manifest: serde_json::Value = serde_json::from_slice(&store.manifest(&hash).await.unwrap().unwrap()).unwrap();
    assert_eq!(manifest["renderer"]["strategy"], "cpu-reference");
    assert_eq!(b.get(&hash, &spec).await.unwrap(), png);
    assert_eq!((b.renders(), b.fetched()), (0, 1));
    // Now in b's disk cache too, with its manifest: the next read needs no store.
    assert!(tmp.path().join("b").join(format!("{hash}.png")).exists());
    assert!(tmp.path().join("b").join(format!("{hash}.json")).exists());
    let cold = start("cold");
    // The fast path (no spec, no database lookup) finds it in the store.
    assert_eq!(cold.cached(&hash).await.unwrap().as_ref(), png.as_slice());
    assert!(cold.is_kept(&hash).await);
    assert_eq!(cold.renders(), 0);
    drop((a, b, cold));
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn workers_share_a_file_store() {
    let tmp = tempfile::tempdir().unwrap();
    two_processes_render_once(StimulusStore::File(tmp.path().join("shared"))).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn workers_share_the_postgres_store() {
    let pg = TempPostgres::start();
    let db = Store::open(&pg.url()).await.unwrap();
    two_processes_render_once(StimulusStore::open("postgres", &db).unwrap()).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn workers_share_the_s3_store() {
    let s3 = TempS3::start();
    let tmp = tempfile::tempdir().unwrap();
    let db = Store::open(&format!("sqlite://{}", tmp.path().join("db.sqlite").display()))
        .await
        .unwrap();
    let store = StimulusStore::open_with(&format!("s3://{}/stimuli", s3.bucket), &db, &s3.config()).unwrap();
    two_processes_render_once(store).await;
}

/// `stimuli gc`: what no study's plan shows is reported, and deleted only when asked;
/// what a study (of any status) shows is kept.
async fn gc_keeps_what_studies_show(url: &str) {
    ensure_models();
    let db = Store::open(url).await.unwrap();
    let package = small_package("gc-study");
    db.import(&package).await.unwrap();
    let models = Arc::new(ModelRoot::new(repo()));
    let shown = diaphane_study::plan::every_stimulus(&package, &models).unwrap();
    assert!(shown.len() >= 2, "{}", shown.len());
    let tmp = tempfile::tempdir().unwrap();
    let stimuli = StimulusStore::File(tmp.path().join("stimuli"));
    for (h, _) in &shown[..2] {
        stimuli.put(h, &tiny_png(1), b"{}").await.unwrap();
    }
    for c in ['1', '2', '3'] {
        stimuli.put(&hash(c), &tiny_png(9), b"{}").await.unwrap();
    }
    let survey = diaphane_server::worker::gc::survey(&db, &stimuli, models.clone())
        .await
        .unwrap();
    assert_eq!((survey.kept, survey.studies), (2, 1));
    assert_eq!(
        survey.unreferenced.iter().map(|s| s.hash.clone()).collect::<Vec<_>>(),
        [hash('1'), hash('2'), hash('3')]
    );
    assert_eq!(survey.unreferenced_bytes(), 3 * tiny_png(9).len() as u64);
    // A survey deletes nothing.
    assert_eq!(stimuli.list().await.unwrap().len(), 5);
    assert_eq!(
        diaphane_server::worker::gc::collect(&stimuli, &survey).await.unwrap(),
        3
    );
    let left: Vec<String> = stimuli.list().await.unwrap().into_iter().map(|s| s.hash).collect();
    let mut expected: Vec<String> = shown[..2].iter().map(|(h, _)| h.clone()).collect();
    expected.sort();
    assert_eq!(left, expected);
    // A study whose plan cannot be computed (its model gone) stops the collection.
    let empty = Arc::new(ModelRoot::new(tmp.path()));
    let e = diaphane_server::worker::gc::survey(&db, &stimuli, empty)
        .await
        .unwrap_err();
    assert!(
        e.to_string().contains("gc-study") && e.to_string().contains("nothing was deleted"),
        "{e}"
    );
}

both_backends!(gc_on_sqlite, gc_on_postgres, gc_keeps_what_studies_show);
