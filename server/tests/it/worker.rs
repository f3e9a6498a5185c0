//! Render worker faults: a scene that cannot render fails only its own requests, a
//! scene beyond the server's limits is refused with the reason, and a worker thread
//! that dies is started again by the next request.

use std::sync::Arc;

use diaphane_renderer::EngineChoice as Engine;
use diaphane_renderer::{ModelRoot, Scene, SceneSpec};
use diaphane_server::worker::{FrameEncoding, RenderWorker, StimulusError};
use diaphane_testkit::*;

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
    let manifest: serde_json::Value =
        serde_json::from_slice(&std::fs::read(worker.cached_path(&hash).with_extension("json")).unwrap()).unwrap();
    assert_eq!(manifest["renderer"]["strategy"], "cpu-reference");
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

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn each_stimulus_has_a_manifest_saying_how_it_was_rendered() {
    ensure_models();
    let tmp = tempfile::tempdir().unwrap();
    let models = Arc::new(ModelRoot::new(repo()));
    let engine = Engine::Gpu(diaphane_renderer::AdapterChoice::from_env());
    let worker = RenderWorker::start(models.clone(), tmp.path().to_path_buf(), 4, engine).unwrap();
    let manifest = |hash: &str| -> serde_json::Value {
        let path = worker.cached_path(hash).with_extension("json");
        serde_json::from_slice(&std::fs::read(&path).unwrap()).unwrap()
    };
    // `auto`: the worker tries fragment lists first where the adapter has them
    // (lavapipe does), depth peeling with the reason otherwise.
    let auto = spec(GOOD);
    let hash = Scene::resolve(auto.clone(), &models).unwrap().content_hash;
    worker.get(&hash, &auto).await.unwrap();
    let m = manifest(&hash);
    assert_eq!(m["scene_hash"], hash.as_str());
    assert_eq!(m["layer_stats"]["budget"], 4);
    assert!(m["render_ms"].as_f64().unwrap() > 0.0 && m["encode_ms"].as_f64().unwrap() > 0.0);
    // (Read from the manifest: a second renderer in this process would be a second
    // Vulkan device, which lavapipe does not always survive at exit.)
    if m["renderer"]["strategy"] == "gpu-fragment-list" {
        // A classic scene takes the one-pass path: nothing to choose, nothing measured.
        assert_eq!(m["renderer"]["path"], "one-pass", "{m}");
        assert!(m["renderer"].get("strategy_note").is_none(), "{m}");
        // A scene with edges needs each layer as an image. Unmeasured, its kind gets
        // fragment lists and says so; no request ever measures depth peeling.
        let view = |yaw: u32| {
            spec(&format!(
                r#"{{"model": "models/bunny.obj", "size": [64, 64], "layers": {{"max": 4}}, "edges": {{}}, "camera": {{"yaw_deg": {yaw}}}}}"#
            ))
        };
        let notes = |worker: &RenderWorker, yaws: &[u32]| {
            let (worker, yaws) = (worker.clone(), yaws.to_vec());
            let models = models.clone();
            async move {
                let mut notes = Vec::new();
                for yaw in yaws {
                    let s = view(yaw);
                    let h = Scene::resolve(s.clone(), &models).unwrap().content_hash;
                    worker.get(&h, &s).await.unwrap();
                    let path = worker.cached_path(&h).with_extension("json");
                    let m: serde_json::Value = serde_json::from_slice(&std::fs::read(&path).unwrap()).unwrap();
                    assert_eq!(m["renderer"]["path"], "per-layer", "{m}");
                    assert!(m["renderer"]["path_reason"].as_str().unwrap().contains("edges"), "{m}");
                    notes.push((
                        m["renderer"]["strategy"].as_str().unwrap().to_string(),
                        m["renderer"]["strategy_note"].as_str().unwrap().to_string(),
                    ));
                }
                notes
            }
        };
        for (strategy, note) in notes(&worker, &[10, 20, 30]).await {
            assert_eq!(strategy, "gpu-fragment-list");
            assert!(note.starts_with("not measured"), "{note}");
        }
        // Calibration (what `study prerender` runs) measures the kind once…
        let choice = worker
            .calibrate(&view(40))
            .await
            .unwrap()
            .expect("a per-layer kind to measure");
        assert!(choice.peeling_ms > 0.0 && choice.lists_ms.unwrap() > 0.0, "{choice:?}");
        assert_eq!(
            worker.calibrate(&view(50)).await.unwrap(),
            None,
            "measured once per kind"
        );
        assert_eq!(
            worker.calibrate(&auto).await.unwrap(),
            None,
            "one-pass kinds need no choice"
        );
        // … and from then on the cheaper one is used, and the manifest says both times.
        for (strategy, note) in notes(&worker, &[60, 70]).await {
            assert!(note.starts_with("measured cheaper"), "{note}");
            let cheaper = if strategy == "gpu-fragment-list" {
                "fragment lists"
            } else {
                "depth peeling"
            };
            assert!(note.contains(&format!("cheaper: {cheaper}")), "{note}");
        }
        // A choice the store kept (a restarted server loads them) is used as measured:
        // here one that says depth peeling for another size.
        let mut kept = choice.clone();
        kept.key.width = 48;
        kept.key.height = 48;
        kept.strategy = diaphane_renderer::spec::LayerStrategy::DepthPeeling;
        kept.peeling_ms = 0.5;
        worker.remember_strategies([kept]);
        let small = spec(r#"{"model": "models/bunny.obj", "size": [48, 48], "layers": {"max": 4}, "edges": {}}"#);
        let h = Scene::resolve(small.clone(), &models).unwrap().content_hash;
        worker.get(&h, &small).await.unwrap();
        let m = manifest(&h);
        assert_eq!(m["renderer"]["strategy"], "gpu-depth-peeling", "{m}");
        assert!(
            m["renderer"]["strategy_note"]
                .as_str()
                .unwrap()
                .starts_with("measured cheaper: depth peeling 0.5 ms"),
            "{m}"
        );
    } else {
        assert_eq!(m["renderer"]["strategy"], "gpu-depth-peeling", "{m}");
        assert!(
            m["renderer"]["strategy_note"]
                .as_str()
                .unwrap()
                .contains("primitive_index")
        );
    }
    // Asked for explicitly, peeling is used, and the same image comes out.
    let peeled =
        spec(r#"{"model": "models/bunny.obj", "size": [64, 64], "layers": {"max": 4, "strategy": "depth-peeling"}}"#);
    let peeled_hash = Scene::resolve(peeled.clone(), &models).unwrap().content_hash;
    assert_ne!(peeled_hash, hash, "the spec differs, so does its hash");
    worker.get(&peeled_hash, &peeled).await.unwrap();
    assert_eq!(manifest(&peeled_hash)["renderer"]["strategy"], "gpu-depth-peeling");
    assert_eq!(manifest(&peeled_hash)["layer_stats"], m["layer_stats"]);
}

/// Participants first, with no timing: while a studio job runs (held here), a burst of
/// studio frames queues, and then a participant's stimulus. Once the running job ends,
/// the participant's stimulus is the next job the worker takes; the frames follow. A
/// frame is the stimulus of its spec, byte for byte.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_participants_stimulus_waits_for_at_most_the_running_studio_job() {
    use diaphane_server::worker::{Lane, STUDIO_QUEUE};
    ensure_models();
    let tmp = tempfile::tempdir().unwrap();
    let models = Arc::new(ModelRoot::new(repo()));
    let worker = RenderWorker::start(models.clone(), tmp.path().to_path_buf(), 4, Engine::Reference).unwrap();
    let until = async |what: &str, ok: &dyn Fn() -> bool| {
        let deadline = std::time::Instant::now() + std::time::Duration::from_secs(60);
        while !ok() {
            assert!(std::time::Instant::now() < deadline, "never: {what}");
            tokio::time::sleep(std::time::Duration::from_millis(5)).await;
        }
    };
    let go_on = worker.hold_studio().await.unwrap();
    until("the held job is taken", &|| {
        worker.waiting() == (0, 0) && !worker.recent_jobs().is_empty()
    })
    .await;
    // A burst of studio frames, as many as the lane takes; one more is shed.
    let frame_spec = |i: usize| {
        spec(&format!(
            r#"{{"model": "models/bunny.obj", "size": [{}, 48], "layers": {{"max": 4}}}}"#,
            40 + i
        ))
    };
    let frames: Vec<_> = (0..STUDIO_QUEUE)
        .map(|i| {
            let (w, s) = (worker.clone(), frame_spec(i));
            tokio::spawn(async move { w.frame(&s, FrameEncoding::INTERACTIVE).await })
        })
        .collect();
    until("the frames are queued", &|| worker.waiting() == (0, STUDIO_QUEUE)).await;
    assert!(matches!(
        worker.frame(&frame_spec(99), FrameEncoding::INTERACTIVE).await,
        Err(StimulusError::Busy)
    ));
    // Then a participant's stimulus.
    let good = spec(GOOD);
    let hash = Scene::resolve(good.clone(), &models).unwrap().content_hash;
    let participant = {
        let (w, s, h) = (worker.clone(), good.clone(), hash.clone());
        tokio::spawn(async move { w.get(&h, &s).await })
    };
    until("the stimulus is queued", &|| worker.waiting() == (1, STUDIO_QUEUE)).await;
    go_on.send(()).unwrap();
    let png = participant.await.unwrap().unwrap();
    let mut rendered = Vec::new();
    for f in frames {
        rendered.push(f.await.unwrap().unwrap());
    }
    let order = worker.recent_jobs();
    assert_eq!(order[0], (Lane::Studio, "hold"));
    assert_eq!(order[1], (Lane::Participant, "render"), "{order:?}");
    assert!(order[2..].iter().all(|j| *j == (Lane::Studio, "frame")), "{order:?}");
    assert_eq!(order.len(), 2 + STUDIO_QUEUE);
    // A frame of the stimulus's spec is that stimulus.
    let same = worker.frame(&good, FrameEncoding::Png).await.unwrap();
    assert_eq!(same.bytes, *png, "byte-identical to the stimulus");
    assert_eq!(same.manifest.scene_hash, hash);
    // Interactive frames are lossy previews: JPEGs of the same render.
    assert!(rendered.iter().all(|f| f.bytes.starts_with(&[0xFF, 0xD8])));
    let preview = worker.frame(&good, FrameEncoding::INTERACTIVE).await.unwrap();
    assert!(preview.bytes.starts_with(&[0xFF, 0xD8]));
    assert_eq!(preview.manifest.scene_hash, hash, "the same render, encoded otherwise");
}
