//! Render worker faults: a scene that cannot render fails only its own requests, a
//! scene beyond the server's limits is refused with the reason, and a worker thread
//! that dies is started again by the next request.

mod common;

use std::sync::Arc;

use common::*;
use diaphane::worker::{Engine, RenderWorker, StimulusError};
use diaphane_renderer::{ModelRoot, Scene, SceneSpec};

fn spec(json: &str) -> SceneSpec {
    SceneSpec::from_json(json).unwrap()
}

const GOOD: &str = r#"{"model": "models/bunny.obj", "size": [64, 64], "layers": {"max": 4}}"#;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_failing_scene_fails_alone_and_a_dead_worker_comes_back() {
    ensure_models();
    let tmp = tempfile::tempdir().unwrap();
    let models = Arc::new(ModelRoot::new(repo()));
    let worker = RenderWorker::start(models.clone(), tmp.path().to_path_buf(), 4, Engine::Reference).unwrap();

    // A model that does not exist, and one that is not an OBJ: each fails with why.
    std::fs::write(tmp.path().join("broken.obj"), "v 0 0 0\nf 1 2 3\n").unwrap();
    let tmp_root = Arc::new(ModelRoot::new(tmp.path()));
    let broken_worker = RenderWorker::start(tmp_root, tmp.path().join("cache"), 4, Engine::Reference).unwrap();
    let missing = spec(r#"{"model": "models/none.obj", "size": [64, 64]}"#);
    let e = worker.get(&"1".repeat(64), &missing).await.unwrap_err();
    assert!(
        matches!(&e, StimulusError::Failed(m) if m.contains("none.obj")),
        "{e:?}"
    );
    let e = broken_worker
        .get(&"2".repeat(64), &spec(r#"{"model": "broken.obj", "size": [64, 64]}"#))
        .await
        .unwrap_err();
    assert!(
        matches!(&e, StimulusError::Failed(m) if m.contains("broken.obj:2") && m.contains("out of range")),
        "{e:?}"
    );

    // Beyond the server's limits: refused, not attempted.
    let huge = spec(r#"{"model": "models/bunny.obj", "size": [4096, 4096], "layers": {"max": 4}}"#);
    let e = worker.get(&"3".repeat(64), &huge).await.unwrap_err();
    assert!(matches!(&e, StimulusError::Failed(m) if m.contains("at most")), "{e:?}");
    let deep = spec(r#"{"model": "models/bunny.obj", "size": [64, 64], "layers": {"max": 200}}"#);
    assert!(worker.get(&"4".repeat(64), &deep).await.is_err());

    // The worker is still there for a good scene.
    let good = spec(GOOD);
    let hash = Scene::resolve(good.clone(), &models).unwrap().content_hash;
    let png = worker.get(&hash, &good).await.unwrap();
    assert!(png.starts_with(b"\x89PNG"));
    assert_eq!(worker.restarts(), 0);
    // Cached: served from memory after the first read, also once the file is gone.
    assert_eq!(worker.cached(&hash).await.as_deref(), Some(png.as_slice()));
    assert!(
        worker.cached(&"5".repeat(64)).await.is_none(),
        "nothing rendered under that hash"
    );

    // Its thread dies; the next request starts it again and is answered.
    worker.simulate_crash();
    std::fs::remove_file(worker.cached_path(&hash)).unwrap();
    tokio::time::sleep(std::time::Duration::from_millis(50)).await;
    let again = worker.get(&hash, &good).await.unwrap();
    assert_eq!(again, png);
    assert_eq!(worker.restarts(), 1);
    assert_eq!(worker.renders(), 2);
}
