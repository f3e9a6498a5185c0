//! No trial lost, none doubled, when the server dies: the real `diaphane serve` binary,
//! many simulated participants posting trials with the retrying outbox logic of the
//! browser (`web/static/main.js` and `outbox.js`: an idempotency key made once per
//! trial, the answer kept until the server acknowledges it, retried with backoff on any
//! failure), and the server killed with SIGKILL at random moments and restarted,
//! several times — on SQLite and on Postgres. Then: every trial acknowledged is stored
//! exactly once, every trial a client still held arrived after a restart, every
//! participant resumed and finished.
//! And two server processes on one Postgres database assign participants without a race.
//!
//! What is killed is the application server, not the database: a power loss is not
//! simulated (see docs/study-server.md on durability).

use std::collections::BTreeSet;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

use axum::body::Bytes;
use axum::http::{Method, Request, StatusCode, header};
use diaphane_server::store::Store;
use diaphane_testkit::*;
use http_body_util::{BodyExt, Full};
use hyper_util::client::legacy::Client;
use hyper_util::client::legacy::connect::HttpConnector;
use hyper_util::rt::TokioExecutor;
use serde_json::{Value, json};
use tokio::sync::Mutex;

type Http = Client<HttpConnector, Full<Bytes>>;

fn http() -> Http {
    Client::builder(TokioExecutor::new()).build_http()
}

/// One request with a deadline; any failure to get an answer is an `Err` (to retry).
async fn call(c: &Http, method: Method, url: &str, body: Option<&Value>) -> anyhow::Result<(StatusCode, String)> {
    let req = Request::builder()
        .method(method)
        .uri(url)
        .header(header::CONTENT_TYPE, "application/json")
        .body(Full::new(Bytes::from(body.map(|b| b.to_string()).unwrap_or_default())))?;
    let response = tokio::time::timeout(Duration::from_secs(5), c.request(req)).await??;
    let status = response.status();
    let body = tokio::time::timeout(Duration::from_secs(5), response.into_body().collect())
        .await??
        .to_bytes();
    Ok((status, String::from_utf8_lossy(&body).into_owned()))
}

/// The server binary, restartable on the port its first start was given; its log goes
/// to a file per start.
struct Server {
    process: Option<Process>,
    /// Chosen by the kernel at the first start (`--addr 127.0.0.1:0`), kept for restarts.
    port: Option<u16>,
    database: String,
    cache: std::path::PathBuf,
    starts: usize,
}

impl Server {
    fn new(database: &str, cache: &std::path::Path) -> Server {
        Server {
            process: None,
            port: None,
            database: database.to_string(),
            cache: cache.to_path_buf(),
            starts: 0,
        }
    }

    fn base(&self) -> String {
        format!("http://127.0.0.1:{}", self.port.expect("a server that has started"))
    }

    async fn start(&mut self) {
        let addr = format!("127.0.0.1:{}", self.port.unwrap_or(0));
        let cache = self.cache.display().to_string();
        let root = repo().display().to_string();
        let args = [
            "serve",
            "--addr",
            &addr,
            "--database",
            &self.database,
            "--reference",
            "--cache",
            &cache,
            "--model-root",
            &root,
        ];
        let mut process = Process::start(
            std::path::Path::new(env!("CARGO_BIN_EXE_diaphane")),
            &args,
            &[],
            self.log(self.starts),
        );
        self.starts += 1;
        let bound = process.serving_on(Duration::from_secs(60)).unwrap();
        self.port = Some(bound.port());
        self.process = Some(process);
        let c = http();
        let deadline = Instant::now() + Duration::from_secs(60);
        loop {
            if let Ok((StatusCode::OK, _)) = call(&c, Method::GET, &format!("{}/healthz", self.base()), None).await {
                return;
            }
            assert!(Instant::now() < deadline, "the server did not come up");
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
    }

    fn log(&self, n: usize) -> std::path::PathBuf {
        self.cache.with_extension(format!("server-{n}.log"))
    }

    /// Every log line of every start that says the server panicked.
    fn panics(&self) -> Vec<String> {
        (0..self.starts)
            .flat_map(|n| {
                std::fs::read_to_string(self.log(n))
                    .unwrap_or_default()
                    .lines()
                    .map(str::to_string)
                    .collect::<Vec<_>>()
            })
            .filter(|l| l.contains("panicked"))
            .collect()
    }

    /// SIGKILL: no shutdown, no flushing, nothing the process can do about it.
    fn kill(&mut self) {
        if let Some(mut p) = self.process.take() {
            p.kill();
        }
    }
}

use diaphane_testkit::fuzz::Lcg;

#[derive(Default)]
struct Tally {
    /// Trial posts that had to be sent again (the server was down or went down).
    retried_trials: AtomicU64,
    /// Trial posts the server answered as already stored: the commit had happened, the
    /// answer was lost with the process.
    replayed: AtomicU64,
    acknowledged: Mutex<Vec<(String, String)>>,
}

/// Sends until there is an answer to act on, backing off like the page's outbox
/// (`net.js`: a failure to connect, 408, 429 and 503 are retried). Any other 5xx is a
/// bug in the server, and fails the test.
async fn until_answered(
    c: &Http,
    method: Method,
    url: &str,
    body: Option<&Value>,
    tally: &Tally,
) -> (StatusCode, String) {
    let mut wait = 25u64;
    let deadline = Instant::now() + Duration::from_secs(120);
    loop {
        match call(c, method.clone(), url, body).await {
            Ok((s, b))
                if !s.is_server_error() && s != StatusCode::REQUEST_TIMEOUT && s != StatusCode::TOO_MANY_REQUESTS =>
            {
                return (s, b);
            }
            Ok((s, b)) if s.is_server_error() && s != StatusCode::SERVICE_UNAVAILABLE => {
                panic!("{url}: the server failed: {s} {b}")
            }
            _ => {
                if url.ends_with("/trials") {
                    tally.retried_trials.fetch_add(1, Ordering::Relaxed);
                }
                assert!(Instant::now() < deadline, "{url} never answered");
                tokio::time::sleep(Duration::from_millis(wait)).await;
                wait = (wait * 2).min(400);
            }
        }
    }
}

/// One participant, start to finish, through whatever crashes happen meanwhile.
async fn participant(
    base: String,
    slug: &'static str,
    n: usize,
    package: Arc<diaphane_generator::StudyPackage>,
    tally: Arc<Tally>,
) -> (String, usize) {
    let c = http();
    let mut rng = Lcg(n as u64 + 1);
    tokio::time::sleep(Duration::from_millis(rng.next(400))).await;
    let (s, page) = until_answered(&c, Method::GET, &format!("{base}/s/{slug}?pid=crash-{n}"), None, &tally).await;
    assert_eq!(s, StatusCode::OK, "{page}");
    // The page creates nobody; agreeing does (and again, after a restart, resumes).
    let (s, joined) = until_answered(
        &c,
        Method::POST,
        &format!("{base}/api/s/{slug}/join"),
        Some(&json!({"pid": format!("crash-{n}")})),
        &tally,
    )
    .await;
    assert_eq!(s, StatusCode::OK, "{joined}");
    let token = serde_json::from_str::<Value>(&joined).unwrap()["token"]
        .as_str()
        .unwrap()
        .to_string();
    let api = |p: &str| format!("{base}/api/p/{token}{p}");
    let (s, _) = until_answered(&c, Method::POST, &api("/consent"), Some(&json!({})), &tally).await;
    assert_eq!(s, StatusCode::NO_CONTENT);
    let (s, b) = until_answered(
        &c,
        Method::POST,
        &api("/register"),
        Some(&json!({"age": 25, "gender": "other"})),
        &tally,
    )
    .await;
    assert!(s == StatusCode::NO_CONTENT || s == StatusCode::CONFLICT, "{s} {b}");
    let (_, progress) = until_answered(&c, Method::GET, &api(""), None, &tally).await;
    let progress: Value = serde_json::from_str(&progress).unwrap();
    let trials = trials_of(&progress).to_vec();
    for (i, t) in trials.iter().enumerate() {
        let key = t["key"].as_str().unwrap();
        // The outbox: the key is made once, the same body is sent until acknowledged.
        let mut body = trial(key, i, right_answer(&package, key));
        let idempotency = format!("crash-{n:03}-{i:03}-0123456789abcdef");
        body["idempotency_key"] = json!(idempotency);
        let (s, ack) = until_answered(&c, Method::POST, &api("/trials"), Some(&body), &tally).await;
        assert_eq!(s, StatusCode::OK, "{ack}");
        let ack: Value = serde_json::from_str(&ack).unwrap();
        if ack["stored"] == false {
            tally.replayed.fetch_add(1, Ordering::Relaxed);
        }
        tally.acknowledged.lock().await.push((token.clone(), key.to_string()));
        tokio::time::sleep(Duration::from_millis(80 + rng.next(120))).await;
    }
    let (s, b) = until_answered(&c, Method::POST, &api("/finish"), Some(&json!({})), &tally).await;
    assert_eq!(s, StatusCode::OK, "{b}");
    // Resumed: the server knows every answer the client holds acknowledged.
    let (_, progress) = until_answered(&c, Method::GET, &api(""), None, &tally).await;
    let progress: Value = serde_json::from_str(&progress).unwrap();
    assert_eq!(progress["state"], "finished");
    (token, trials.len())
}

async fn no_trial_is_lost_or_doubled_when_the_server_is_killed(url: &str) {
    ensure_models();
    let tmp = tempfile::tempdir().unwrap();
    let store = Store::open(url).await.unwrap();
    let package = small_package("crash");
    store.import(&package).await.unwrap();
    store
        .set_status("crash", diaphane_server::store::StudyStatus::Open)
        .await
        .unwrap();
    let package = Arc::new(store.export("crash").await.unwrap());
    let mut server = Server::new(url, &tmp.path().join("stimuli"));
    server.start().await;

    const PARTICIPANTS: usize = 16;
    let tally = Arc::new(Tally::default());
    let clients: Vec<_> = (0..PARTICIPANTS)
        .map(|n| tokio::spawn(participant(server.base(), "crash", n, package.clone(), tally.clone())))
        .collect();
    let planned_total = PARTICIPANTS * diaphane_study::plan::plan(&package, 0, 0).unwrap().len();
    let mut rng = Lcg(2018);
    let (mut kills, mut kills_mid_study) = (0, 0);
    let c = http();
    while kills < 6 && !clients.iter().all(|c| c.is_finished()) {
        tokio::time::sleep(Duration::from_millis(100 + rng.next(250))).await;
        let acked_before: Vec<(String, String)> = tally.acknowledged.lock().await.clone();
        server.kill();
        kills += 1;
        // A kill counts when the participants were part-way: some trials stored, not all.
        if !acked_before.is_empty() && acked_before.len() < planned_total {
            kills_mid_study += 1;
        }
        tokio::time::sleep(Duration::from_millis(rng.next(200))).await;
        server.start().await;
        // Resuming: after the restart the server knows every trial it acknowledged.
        let tokens: BTreeSet<&String> = acked_before.iter().map(|(t, _)| t).collect();
        for token in tokens {
            let (_, progress) = until_answered(
                &c,
                Method::GET,
                &format!("{}/api/p/{token}", server.base()),
                None,
                &tally,
            )
            .await;
            let progress: Value = serde_json::from_str(&progress).unwrap();
            let answered: BTreeSet<&str> = progress["answered"]
                .as_array()
                .unwrap()
                .iter()
                .map(|k| k.as_str().unwrap())
                .collect();
            for (_, key) in acked_before.iter().filter(|(t, _)| t == token) {
                assert!(
                    answered.contains(key.as_str()),
                    "{key} was acknowledged before the kill and is gone"
                );
            }
        }
    }
    let mut planned = 0;
    let mut tokens = Vec::new();
    for c in clients {
        let (token, n) = c.await.expect("a participant got through");
        planned += n;
        tokens.push(token);
    }
    assert!(
        kills_mid_study >= 3,
        "the server died {kills_mid_study} times (of {kills}) while participants were part-way"
    );
    assert!(
        tally.retried_trials.load(Ordering::Relaxed) > 0,
        "trial posts had to be sent again"
    );
    assert_eq!(server.panics(), Vec::<String>::new(), "the server never panicked");

    // Every acknowledged trial stored exactly once; nothing else stored.
    let acknowledged = tally.acknowledged.lock().await.clone();
    assert_eq!(acknowledged.len(), planned);
    let mut total = 0;
    for token in &tokens {
        let p = store.participant(token, 0).await.unwrap();
        assert_eq!(p.state, diaphane_server::store::ParticipantState::Finished);
        let stored = store.answered(p.id).await.unwrap();
        let unique: BTreeSet<&String> = stored.iter().collect();
        assert_eq!(unique.len(), stored.len(), "no trial twice");
        let mine: BTreeSet<&String> = acknowledged
            .iter()
            .filter(|(t, _)| t == token)
            .map(|(_, k)| k)
            .collect();
        assert_eq!(unique, mine, "exactly the acknowledged trials");
        total += stored.len();
    }
    assert_eq!(total, planned);
    // One participant per panel id: a join retried across a crash did not make two.
    assert_eq!(
        store
            .cell_counts("crash", diaphane_server::store::unix_now())
            .await
            .unwrap()
            .iter()
            .flatten()
            .sum::<i64>(),
        PARTICIPANTS as i64
    );
    eprintln!(
        "{kills} kills ({kills_mid_study} part-way), {} trial posts sent again, {} answered as already stored, {planned} trials",
        tally.retried_trials.load(Ordering::Relaxed),
        tally.replayed.load(Ordering::Relaxed)
    );
    store.close().await;
}

both_backends!(no_trial_is_lost_or_doubled_when_the_server_is_killed);

/// Two server processes on one Postgres database: joins through both at once still fill
/// the Latin-square cells evenly, and one panel id is one participant whichever server
/// it reaches.
#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn two_servers_on_one_postgres_assign_without_a_race() {
    ensure_models();
    let pg = TempPostgres::start();
    let tmp = tempfile::tempdir().unwrap();
    let store = Store::open(&pg.url()).await.unwrap();
    let mut package = small_package("shared");
    package.methods = vec![
        diaphane_renderer::spec::Method::Classic.into(),
        diaphane_renderer::spec::Method::Ghosting.into(),
        diaphane_renderer::spec::Method::Opaque.into(),
    ];
    store.import(&package).await.unwrap();
    store
        .set_status("shared", diaphane_server::store::StudyStatus::Open)
        .await
        .unwrap();
    // Every simulated participant here comes from 127.0.0.1: the study raises its joins
    // per address, as a lab behind one NAT address would.
    store
        .update_settings(
            "shared",
            &diaphane_server::store::StudySettings {
                joins_per_address: Some(10_000),
                ..Default::default()
            },
        )
        .await
        .unwrap();
    let mut a = Server::new(&pg.url(), &tmp.path().join("a"));
    let mut b = Server::new(&pg.url(), &tmp.path().join("b"));
    a.start().await;
    b.start().await;
    let bases = [a.base(), b.base()];
    let tally = Arc::new(Tally::default());
    const JOINS: usize = 60;
    let joins: Vec<_> = (0..JOINS)
        .map(|i| {
            // Each panel id arrives twice, once at each server, at the same moment, from
            // one browser (its join key: a panel id alone resumes nobody).
            let urls: Vec<String> = bases.iter().map(|base| format!("{base}/api/s/shared/join")).collect();
            let tally = tally.clone();
            tokio::spawn(async move {
                let c = http();
                let body = json!({ "pid": format!("twin-{i}"), "join_key": format!("twin-browser-{i:08}") });
                let (x, y) = tokio::join!(
                    until_answered(&c, Method::POST, &urls[0], Some(&body), &tally),
                    until_answered(&c, Method::POST, &urls[1], Some(&body), &tally)
                );
                let token = |answer: &str| {
                    serde_json::from_str::<Value>(answer).unwrap()["token"]
                        .as_str()
                        .unwrap()
                        .to_string()
                };
                assert_eq!((x.0, y.0), (StatusCode::OK, StatusCode::OK));
                (token(&x.1), token(&y.1))
            })
        })
        .collect();
    let mut tokens = BTreeSet::new();
    for j in joins {
        let (x, y) = j.await.unwrap();
        assert_eq!(x, y, "one panel id, one participant, whichever server");
        tokens.insert(x);
    }
    assert_eq!(tokens.len(), JOINS);
    let counts = store
        .cell_counts("shared", diaphane_server::store::unix_now())
        .await
        .unwrap();
    let cells: Vec<i64> = counts.iter().flatten().copied().collect();
    assert_eq!(cells.iter().sum::<i64>(), JOINS as i64);
    let (lo, hi) = (cells.iter().min().unwrap(), cells.iter().max().unwrap());
    assert!(hi - lo <= 1, "cells within one of each other: {counts:?}");
    store.close().await;
}
