//! Beyond one machine, as processes: a throwaway Postgres, two `diaphane serve --render
//! remote` web servers that render nothing, and two `diaphane worker` processes that
//! take the render jobs, with the stimuli in one shared store (the study database's, and
//! S3 against moto). Four participants take a study through both servers at once: the
//! demo on the database's store, the test kit's small study on S3. Checked:
//! every stimulus rendered exactly once across the workers (counted in the jobs table);
//! a worker killed with SIGKILL mid-job leaves its job to the other, and the participant
//! waiting for it gets the stimulus, no 5xx; a web server restarted with an empty disk
//! cache serves every stimulus from the store without a render.

use std::process::Command;
use std::sync::Arc;
use std::time::{Duration, Instant};

use axum::body::Bytes;
use axum::http::{Method, Request, StatusCode, header};
use diaphane_renderer::{ModelRoot, Scene, SceneSpec};
use diaphane_server::store::{JobState, Store, StudySettings, StudyStatus};
use diaphane_testkit::*;
use http_body_util::{BodyExt, Full};
use hyper_util::client::legacy::Client;
use hyper_util::client::legacy::connect::HttpConnector;
use hyper_util::rt::TokioExecutor;
use serde_json::{Value, json};

type Http = Client<HttpConnector, Full<Bytes>>;

fn http() -> Http {
    Client::builder(TokioExecutor::new()).build_http()
}

/// One request, answered within 90 s (a stimulus may wait for a worker's lease to
/// expire); the status and the body.
async fn call(c: &Http, method: Method, url: &str, body: Option<&Value>) -> (StatusCode, Bytes) {
    let req = Request::builder()
        .method(method)
        .uri(url)
        .header(header::CONTENT_TYPE, "application/json")
        .body(Full::new(Bytes::from(body.map(|b| b.to_string()).unwrap_or_default())))
        .unwrap();
    let response = tokio::time::timeout(Duration::from_secs(90), c.request(req))
        .await
        .unwrap_or_else(|_| panic!("{url}: no answer within 90 s"))
        .unwrap_or_else(|e| panic!("{url}: {e}"));
    let status = response.status();
    let body = response.into_body().collect().await.unwrap().to_bytes();
    (status, body)
}

async fn json_call(c: &Http, method: Method, url: &str, body: Option<&Value>) -> Value {
    let (s, b) = call(c, method, url, body).await;
    assert!(s.is_success(), "{url}: {s} {}", String::from_utf8_lossy(&b));
    if b.is_empty() {
        Value::Null
    } else {
        serde_json::from_slice(&b).unwrap()
    }
}

struct Topology {
    tmp: tempfile::TempDir,
    database: String,
    store: String,
    env: Vec<(String, String)>,
}

impl Topology {
    /// `diaphane COMMAND` named `name` on this topology's database and store, with a
    /// cache of its own, then `extra`.
    fn start(&self, command: &str, name: &str, extra: &[&str]) -> Process {
        let cache = self.tmp.path().join(name);
        let mut args: Vec<String> = [command, "--database", &self.database, "--stimulus-store", &self.store]
            .map(String::from)
            .to_vec();
        args.extend(["--cache".into(), cache.display().to_string()]);
        args.extend(["--model-root".into(), repo().display().to_string()]);
        args.extend(extra.iter().map(|a| a.to_string()));
        // Info: the tests read who took which render job from the logs.
        let mut env = vec![("RUST_LOG", "diaphane=info,diaphane_server=info")];
        env.extend(self.env.iter().map(|(k, v)| (k.as_str(), v.as_str())));
        let bin = std::path::Path::new(env!("CARGO_BIN_EXE_diaphane"));
        Process::start(bin, &args, &env, self.tmp.path().join(format!("{name}.log")))
    }

    /// `diaphane serve` named `name`, rendering through the workers, on `port` (0: one
    /// the kernel chooses as it binds); with the port it serves on.
    fn server(&self, name: &str, port: u16) -> (Process, u16) {
        let mut p = self.start(
            "serve",
            name,
            &["--addr", &format!("127.0.0.1:{port}"), "--render", "remote"],
        );
        let port = p.serving_on(Duration::from_secs(60)).unwrap().port();
        (p, port)
    }

    fn worker(&self, name: &str) -> Process {
        self.start("worker", name, &["--reference", "--id", name, "--lease-seconds", "3"])
    }
}

async fn until_healthy(c: &Http, base: &str, p: &Process) {
    let deadline = Instant::now() + Duration::from_secs(60);
    loop {
        let req = Request::get(format!("{base}/healthz"))
            .body(Full::new(Bytes::new()))
            .unwrap();
        if let Ok(Ok(r)) = tokio::time::timeout(Duration::from_secs(2), c.request(req)).await
            && r.status() == StatusCode::OK
        {
            return;
        }
        assert!(Instant::now() < deadline, "{base} did not come up: {}", p.log_text());
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}

/// One participant, joined at `bases[n % 2]`, every stimulus fetched from the two
/// servers in turn, every trial answered; the stimuli's paths.
async fn participant(bases: [String; 2], n: usize, package: Arc<diaphane_generator::StudyPackage>) -> Vec<String> {
    let c = http();
    let base = &bases[n % 2];
    let slug = &package.slug;
    let joined = json_call(
        &c,
        Method::POST,
        &format!("{base}/api/s/{slug}/join"),
        Some(&json!({"pid": format!("scale-{n}")})),
    )
    .await;
    let token = joined["token"].as_str().unwrap().to_string();
    let api = |p: &str| format!("{base}/api/p/{token}{p}");
    json_call(&c, Method::POST, &api("/consent"), Some(&json!({}))).await;
    let (s, _) = call(
        &c,
        Method::POST,
        &api("/register"),
        Some(&json!({"age": 30, "gender": "other"})),
    )
    .await;
    assert!(s.is_success() || s == StatusCode::CONFLICT, "{s}");
    let progress = json_call(&c, Method::GET, &api(""), None).await;
    let mut paths = Vec::new();
    for (i, t) in trials_of(&progress).iter().enumerate() {
        let path = t["stimulus"].as_str().unwrap().to_string();
        let (s, png) = call(&c, Method::GET, &format!("{}{path}", bases[(n + i) % 2]), None).await;
        assert_eq!(s, StatusCode::OK, "{path}: {}", String::from_utf8_lossy(&png));
        assert!(png.starts_with(b"\x89PNG"), "{path}");
        paths.push(path);
        let key = t["key"].as_str().unwrap();
        let mut body = trial(key, i, right_answer(&package, key));
        body["idempotency_key"] = json!(format!("scale-{n:03}-{i:03}-0123456789abcdef"));
        json_call(&c, Method::POST, &api("/trials"), Some(&body)).await;
    }
    json_call(&c, Method::POST, &api("/finish"), Some(&json!({}))).await;
    paths
}

/// (done jobs, renders summed over the jobs, jobs in any other state).
async fn job_counts(db: &Store) -> (i64, i64, i64) {
    let (states, renders) = db.render_job_counts().await.unwrap();
    let done = states.iter().find(|(s, _)| s == "done").map_or(0, |(_, n)| *n);
    let other = states.iter().filter(|(s, _)| s != "done").map(|(_, n)| n).sum();
    (done, renders, other)
}

/// The demo study (the thesis's four proteins × four methods at 512²), as committed.
fn demo() -> diaphane_generator::StudyPackage {
    diaphane_generator::StudyPackage::from_json(
        &std::fs::read_to_string(repo().join("studies/demo/study.json")).unwrap(),
    )
    .unwrap()
}

async fn scale_out(store: &str, env: Vec<(String, String)>, package: diaphane_generator::StudyPackage) {
    ensure_models();
    let pg = TempPostgres::start();
    let db = Store::open(&pg.url()).await.unwrap();
    let slug = package.slug.clone();
    db.import(&package).await.unwrap();
    db.set_status(&slug, StudyStatus::Open).await.unwrap();
    db.update_settings(
        &slug,
        &StudySettings {
            joins_per_address: Some(10_000),
            ..Default::default()
        },
    )
    .await
    .unwrap();
    let package = Arc::new(db.export(&slug).await.unwrap());
    let top = Topology {
        tmp: tempfile::tempdir().unwrap(),
        database: pg.url(),
        store: store.to_string(),
        env,
    };
    let c = http();
    let (mut a, port_a) = top.server("a", 0);
    let (b, port_b) = top.server("b", 0);
    let ports = [port_a, port_b];
    let bases = ports.map(|p| format!("http://127.0.0.1:{p}"));
    until_healthy(&c, &bases[0], &a).await;
    until_healthy(&c, &bases[1], &b).await;
    let (mut w1, w2) = (top.worker("w1"), top.worker("w2"));

    // Four participants at once, through both servers.
    let runs: Vec<_> = (0..4)
        .map(|n| tokio::spawn(participant(bases.clone(), n, package.clone())))
        .collect();
    let mut distinct = std::collections::BTreeSet::new();
    for r in runs {
        distinct.extend(r.await.unwrap());
    }
    let (done, renders, other) = job_counts(&db).await;
    assert_eq!(other, 0, "every job is done");
    assert_eq!(done as usize, distinct.len(), "one job per distinct stimulus");
    assert_eq!(renders, done, "each stimulus rendered exactly once across the workers");
    for w in [&w1, &w2] {
        assert!(!w.log_text().contains("panicked"), "{}", w.log_text());
    }
    for s in [&a, &b] {
        assert!(
            !s.log_text().contains("render worker on"),
            "a remote server started a renderer: {}",
            s.log_text()
        );
    }

    // `study prerender --through-jobs` fans the rest of the study out to both workers:
    // every stimulus of every cell ends in the store, each rendered once.
    let every = diaphane_study::plan::every_stimulus(&package, &ModelRoot::new(repo())).unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_diaphane"))
        .args([
            "study",
            "prerender",
            &slug,
            "--through-jobs",
            "--database",
            &top.database,
        ])
        .args(["--stimulus-store", &top.store, "--model-root", repo().to_str().unwrap()])
        .envs(top.env.iter().map(|(k, v)| (k.as_str(), v.as_str())))
        .output()
        .unwrap();
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{out}{}", String::from_utf8_lossy(&o.stderr));
    assert!(
        out.contains(&format!("{} stimuli of {slug:?} ready", every.len())),
        "{out}"
    );
    let (done, renders, other) = job_counts(&db).await;
    assert_eq!((done as usize, renders, other), (every.len(), done, 0), "{out}");
    let rendered_by = |w: &Process| w.log_text().matches("render job taken").count();
    assert!(rendered_by(&w1) > 0 && rendered_by(&w2) > 0, "both workers took jobs");
    assert_eq!(rendered_by(&w1) + rendered_by(&w2), every.len());

    // SIGKILL a worker mid-job: a stimulus big enough to take a while on the CPU, asked
    // for by a participant through server b, while only w1 takes jobs.
    drop(w2);
    let models = ModelRoot::new(repo());
    let big =
        SceneSpec::from_json(r#"{"model": "models/bunny.obj", "size": [1024, 1024], "layers": {"max": 16}}"#).unwrap();
    let hash = Scene::resolve(big.clone(), &models).unwrap().content_hash;
    db.remember_stimulus(&hash, &big).await.unwrap();
    let waiting = {
        let url = format!("{}/stimuli/{hash}.png", bases[1]);
        tokio::spawn(async move { call(&http(), Method::GET, &url, None).await })
    };
    let deadline = Instant::now() + Duration::from_secs(60);
    while db.render_state(&hash).await.unwrap() != Some(JobState::Running) {
        assert!(Instant::now() < deadline, "w1 never took the job: {}", w1.log_text());
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    w1.kill();
    let w3 = top.worker("w3");
    let (s, png) = waiting.await.unwrap();
    assert_eq!(s, StatusCode::OK, "{}", String::from_utf8_lossy(&png));
    assert!(png.starts_with(b"\x89PNG"));
    let (done_after, renders_after, other) = job_counts(&db).await;
    assert_eq!((done_after, other), (done + 1, 0));
    assert_eq!(
        renders_after,
        renders + 1,
        "the killed worker stored nothing; w3 rendered it once"
    );
    assert!(w3.log_text().contains("attempt=2"), "{}", w3.log_text());

    // Server a restarted cold (its disk cache gone): every stimulus from the store, and
    // no job, no render.
    a.kill();
    std::fs::remove_dir_all(top.tmp.path().join("a")).unwrap();
    let (a, _) = top.server("a", ports[0]);
    until_healthy(&c, &bases[0], &a).await;
    for path in &distinct {
        let (s, png) = call(&c, Method::GET, &format!("{}{path}", bases[0]), None).await;
        assert_eq!(s, StatusCode::OK, "{path}");
        assert!(png.starts_with(b"\x89PNG"));
    }
    assert_eq!(job_counts(&db).await, (done_after, renders_after, 0));
    drop((a, b, w3));
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn two_servers_and_two_workers_share_the_postgres_store() {
    scale_out("postgres", Vec::new(), demo()).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn two_servers_and_two_workers_share_an_s3_store() {
    let s3 = TempS3::start();
    // The same topology and checks; the test kit's small study rather than the demo's 88
    // stimuli again, to keep CI's time (the demo's rendering takes about a minute on 2
    // cores, and what differs here is only where the PNGs live).
    scale_out(&format!("s3://{}/stimuli", s3.bucket), s3.env(), small_package("scale")).await;
}
