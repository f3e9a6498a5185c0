//! `diaphane bench ingest`: how fast the server stores trials, against how fast its
//! database can insert them at all.
//!
//! A benchmark, not a test. For each concurrency level it registers enough fresh
//! participants of a study (through the store, so that setting up does not count),
//! serves the real router on a local port, and lets `wrk` (a real load generator, the
//! Debian package) post every participant's trials, one new trial per request, with as
//! many connections as simulated participants. The database's *ceiling* is the same
//! number of concurrent tasks running only the trial insert, through the same pool at
//! the same durability (SQLite: WAL, `synchronous = FULL`; Postgres: its defaults,
//! `synchronous_commit = on`). Stored trials are counted in the database, so a request
//! that stored nothing cannot inflate the rate; a benchmark participant first fetches its
//! progress, as the page does, so that the plan of its cell is computed before its trials.

use std::path::Path;
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use serde::Serialize;

use axum::body::Body;
use axum::http::Request;
use diaphane_generator::StudyPackage;
use diaphane_renderer::EngineChoice;
use diaphane_renderer::accuracy::median;
use diaphane_server::store::{BatchStats, Join, NewTrial, Store, StudyStatus, TrialScores};
use diaphane_study::Part;
use tower::ServiceExt;

#[derive(Clone, Debug, Serialize)]
pub struct IngestCase {
    pub backend: String,
    pub concurrency: usize,
    /// Trials acknowledged per second through HTTP (each checked stored in the database).
    pub http_trials_per_s: f64,
    pub http_p50_ms: f64,
    pub http_p99_ms: f64,
    /// Requests that were not answered 200 (each one is an error of the benchmark).
    pub http_failed: u64,
    /// Runs the figures are medians of.
    pub repeats: usize,
    /// Plain inserts per second with the same concurrency, pool and durability.
    pub ceiling_per_s: f64,
    pub ceiling_p50_ms: f64,
    pub ceiling_p99_ms: f64,
    /// The trial writer's group commits during the HTTP run: mean trials per
    /// transaction, the largest, and the mean and longest time from a batch's first
    /// statement to its commit.
    pub batch_mean_trials: f64,
    pub batch_largest: f64,
    pub commit_mean_ms: f64,
    pub commit_max_ms: f64,
}

/// An open-loop run: `participants` each posting a trial every `interval_s`, on a
/// schedule that does not wait for the answers (so a slow answer cannot hold back the
/// next post: the latency of a late post counts from when it was due, as wrk2 counts
/// it).
#[derive(Clone, Debug, Serialize)]
pub struct OpenLoopCase {
    pub backend: String,
    pub participants: usize,
    pub interval_s: f64,
    pub seconds: f64,
    /// Posts per second the schedule asks for.
    pub offered_per_s: f64,
    pub posts: u64,
    /// Answered 200 with `stored: true`.
    pub acknowledged: u64,
    /// New trials in the database after the run.
    pub stored: u64,
    pub failed: u64,
    pub p50_ms: f64,
    pub p99_ms: f64,
    pub max_ms: f64,
    /// Posts that started later than due by more than 10 ms (the load generator, not
    /// the server, fell behind; their latency still counts from when they were due).
    pub late_starts: u64,
    pub batch_mean_trials: f64,
    pub batch_largest: f64,
    pub commit_mean_ms: f64,
    pub commit_max_ms: f64,
}

/// One participant's trials as `wrk` posts them: the request path and its JSON body.
fn trial_lines(token: &str, planned: &[diaphane_study::plan::PlannedTrial], n: &mut usize) -> Vec<String> {
    planned
        .iter()
        .map(|t| {
            // Any well-formed answer of the trial's part; scoring does not care.
            let response = match t.part {
                Part::Shape => serde_json::json!({"normal": [0.0, 0.6, 0.8]}),
                Part::Depth => serde_json::json!({"choice": "left"}),
                Part::Text => serde_json::json!({"text": "abc"}),
            };
            *n += 1;
            let body = serde_json::json!({
                "idempotency_key": format!("bench-{n:012}-{token}"),
                "trial_key": t.key,
                "time_ms": 1500.0,
                "response": response,
            });
            format!("/api/p/{token}/trials {body}")
        })
        .collect()
}

/// The `wrk` script: each thread takes every `threads`-th line, interleaved across
/// participants, so that the requests in flight belong to different participants.
const WRK_SCRIPT: &str = r#"
local threads = {}
local counter = 0
function setup(thread)
  thread:set("id", counter)
  counter = counter + 1
  table.insert(threads, thread)
end
function init(args)
  requests = {}
  wrapped = 0
  local n = 0
  for line in io.lines(args[1]) do
    if n % tonumber(args[2]) == id then
      local path, body = line:match("^(%S+) (.*)$")
      requests[#requests + 1] = wrk.format("POST", path, {["Content-Type"] = "application/json"}, body)
    end
    n = n + 1
  end
  i = 0
end
function request()
  i = i + 1
  if i > #requests then
    i = 1
    wrapped = 1
  end
  return requests[i]
end
function done(summary, latency, requests)
  local wrapped = 0
  for _, t in ipairs(threads) do
    wrapped = wrapped + t:get("wrapped")
  end
  io.write(string.format('DIAPHANE {"requests": %d, "duration_us": %d, "p50_us": %d, "p99_us": %d, "status_errors": %d, "socket_errors": %d, "wrapped": %d}\n',
    summary.requests, summary.duration, latency:percentile(50), latency:percentile(99),
    summary.errors.status, summary.errors.connect + summary.errors.read + summary.errors.write + summary.errors.timeout, wrapped))
end
"#;

#[derive(serde::Deserialize)]
struct WrkResult {
    requests: u64,
    duration_us: u64,
    p50_us: u64,
    p99_us: u64,
    status_errors: u64,
    socket_errors: u64,
    wrapped: u64,
}

async fn trial_count(store: &Store) -> Result<i64> {
    Ok(store.trials_stored().await?)
}

fn percentile(sorted: &[f64], p: f64) -> f64 {
    if sorted.is_empty() {
        return 0.0;
    }
    let i = ((p / 100.0) * (sorted.len() - 1) as f64).round() as usize;
    sorted[i.min(sorted.len() - 1)]
}

/// `concurrency` tasks inserting trials of `participant_id` for `seconds`.
async fn ceiling(
    store: &Store,
    participant_id: i64,
    concurrency: usize,
    seconds: f64,
    run: usize,
) -> Result<(f64, f64, f64)> {
    let store = Arc::new(store.clone());
    let until = Instant::now() + Duration::from_secs_f64(seconds);
    let start = Instant::now();
    let mut tasks = Vec::new();
    for task in 0..concurrency {
        let store = store.clone();
        tasks.push(tokio::spawn(async move {
            let mut latencies = Vec::new();
            let mut n = 0usize;
            while Instant::now() < until {
                let t = NewTrial {
                    idempotency_key: format!("ceiling-{run}-{task}-{n:09}"),
                    trial_key: format!("ceiling:{run}:{task}:{n}"),
                    part: "shape".into(),
                    scene_id: "ceiling".into(),
                    model: "models/bunny.obj".into(),
                    method: "classic".into(),
                    practice: false,
                    response: r#"{"normal":[0.0,0.6,0.8]}"#.into(),
                    time_ms: 1500.0,
                    scores: TrialScores {
                        angle_error_deg: Some(10.0),
                        tilt_error_deg: Some(5.0),
                        slant_error_deg: Some(5.0),
                        ..TrialScores::default()
                    },
                    stimulus_hash: "0".repeat(64),
                    renderer_version: diaphane_renderer::VERSION.into(),
                    position: 1,
                    gauge_start_deg: None,
                    attention_check: false,
                    signals: Default::default(),
                };
                let s = Instant::now();
                if !store.record_trial(participant_id, &t).await?.created {
                    bail!("a ceiling insert stored nothing");
                }
                latencies.push(s.elapsed().as_secs_f64() * 1e3);
                n += 1;
            }
            Ok::<_, anyhow::Error>(latencies)
        }));
    }
    let mut all = Vec::new();
    for t in tasks {
        all.extend(t.await??);
    }
    let elapsed = start.elapsed().as_secs_f64();
    all.sort_by(f64::total_cmp);
    Ok((
        all.len() as f64 / elapsed,
        percentile(&all, 50.0),
        percentile(&all, 99.0),
    ))
}

/// The server's state over `store` as the benchmarks serve it: the reference renderer,
/// and the per-client cap on requests in flight lifted to the server-wide cap (which
/// still applies), because every simulated participant connects from 127.0.0.1.
pub(crate) fn app_state(
    store: &Store,
    models: Arc<diaphane_renderer::ModelRoot>,
    scratch: &Path,
) -> Result<Arc<diaphane_server::http::AppState>> {
    let worker = diaphane_server::worker::RenderWorker::start(
        models.clone(),
        scratch.join("cache"),
        1,
        EngineChoice::Reference,
    )?;
    let limits = diaphane_server::http::Limits::default();
    let options = diaphane_server::http::ServerOptions {
        limits: diaphane_server::http::Limits {
            in_flight_per_client: limits.in_flight,
            ..limits
        },
        ..Default::default()
    };
    Ok(diaphane_server::http::AppState::with_options(
        store.clone(),
        models,
        worker,
        options,
    ))
}

/// What a benchmark run needs: the store, the real router served on a local port, and a
/// supply of registered participants.
struct Rig<'a> {
    store: Store,
    backend: String,
    addr: std::net::SocketAddr,
    app_state: Arc<diaphane_server::http::AppState>,
    package: &'a StudyPackage,
    plans: std::collections::HashMap<(i64, i64), Vec<diaphane_study::plan::PlannedTrial>>,
    /// Trials posted so far, numbering the idempotency keys.
    counter: usize,
    server: tokio::task::JoinHandle<std::io::Result<()>>,
}

impl<'a> Rig<'a> {
    async fn start(
        database: &str,
        package: &'a StudyPackage,
        models: Arc<diaphane_renderer::ModelRoot>,
        scratch: &Path,
    ) -> Result<Rig<'a>> {
        let store = Store::open(database).await?;
        let backend = format!("{:?}", store.backend()).to_lowercase();
        store.import(package).await.context("importing the benchmark's study")?;
        store.set_status(&package.slug, StudyStatus::Open).await?;
        let state = app_state(&store, models, scratch)?;
        let app_state = state.clone();
        let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await?;
        let addr = listener.local_addr()?;
        let server = tokio::spawn(async move {
            axum::serve(
                listener,
                diaphane_server::http::router(state).into_make_service_with_connect_info::<std::net::SocketAddr>(),
            )
            .await
        });
        Ok(Rig {
            store,
            backend,
            addr,
            app_state,
            package,
            plans: Default::default(),
            counter: 0,
            server,
        })
    }

    /// Registers fresh participants until there are at least `participants` of them
    /// holding at least `trials` trials between them: each one's trials as `wrk` posts
    /// them ("PATH BODY" lines).
    async fn participants(&mut self, participants: usize, trials: usize) -> Result<Vec<Vec<String>>> {
        let mut lines: Vec<Vec<String>> = Vec::new();
        let mut total = 0;
        while total < trials || lines.len() < participants {
            let joined = self.store.join(&self.package.slug, &join()).await?;
            let p = joined.participant();
            self.store.consent(p.id).await?;
            self.store.register(p.id, 30, "prefer-not-to-say").await?;
            let planned = match self.plans.get(&(p.row, p.method)) {
                Some(v) => v,
                None => {
                    let v = diaphane_study::plan::plan(self.package, p.row as usize, p.method as usize)?;
                    self.plans.entry((p.row, p.method)).or_insert(v)
                }
            };
            // What the page does first (GET /api/p/{token}), which also computes the
            // cell's plan; a participant never posts a trial before it.
            let progress = diaphane_server::http::router(self.app_state.clone())
                .oneshot(Request::get(format!("/api/p/{}", p.token)).body(Body::empty())?)
                .await?;
            if !progress.status().is_success() {
                bail!("progress of a benchmark participant: {}", progress.status());
            }
            let l = trial_lines(&p.token, planned, &mut self.counter);
            total += l.len();
            lines.push(l);
        }
        Ok(lines)
    }
}

/// The writer's batches between two snapshots, as the four figures a case reports.
fn batch_figures(before: &BatchStats, after: &BatchStats) -> (f64, f64, f64, f64) {
    let d = after.since(before);
    (d.mean_size(), d.largest as f64, d.mean_commit_ms(), d.commit_ms_max)
}

/// Runs the benchmark against `database` (which must be empty of the study's slug).
pub async fn bench_ingest(
    database: &str,
    package: &StudyPackage,
    models: Arc<diaphane_renderer::ModelRoot>,
    levels: &[usize],
    seconds: f64,
    repeat: usize,
    scratch: &Path,
) -> Result<Vec<IngestCase>> {
    let wrk = which("wrk").context("`wrk` is not installed (Debian: apt-get install wrk)")?;
    let mut rig = Rig::start(database, package, models, scratch).await?;
    let store = rig.store.clone();
    let backend = rig.backend.clone();
    let addr = rig.addr;
    let script = scratch.join("ingest.lua");
    std::fs::write(&script, WRK_SCRIPT)?;
    let mut cases: Vec<IngestCase> = Vec::new();
    // The ceiling first: with it, how many trials the HTTP run may store is guessed, so
    // that enough participants can be registered for it (group commit stores several
    // times the ceiling: at least 12 times it, and 1.5 times the fastest previous run,
    // and at least one participant per connection). Each level
    // `repeat` times, the ceiling and the HTTP run alternating, so that a drift of the
    // disk's fsync time (large on a VM) affects both alike; medians are reported.
    let runs = levels.iter().flat_map(|&c| std::iter::repeat_n(c, repeat.max(1)));
    for (run, concurrency) in runs.enumerate() {
        let (ceiling_rate, ceiling_p50, ceiling_p99) = {
            let joined = store.join(&package.slug, &join()).await?;
            ceiling(&store, joined.participant().id, concurrency, seconds, run).await?
        };
        // The level's own previous run is the best guess; another level's is next best
        // (a ceiling under heavy contention says little about a group commit's rate).
        let previous = |same: bool| {
            cases
                .iter()
                .filter(|c| (c.concurrency == concurrency) == same)
                .map(|c| c.http_trials_per_s)
                .reduce(f64::max)
        };
        let expected = previous(true)
            .or(previous(false))
            .map_or(0.0, |r| r * 1.5)
            .max(ceiling_rate * 12.0);
        let lines = rig.participants(concurrency, (expected * seconds) as usize).await?;
        // Interleave: participant 0's first trial, participant 1's first, …
        let longest = lines.iter().map(Vec::len).max().unwrap_or(0);
        let mut data = String::new();
        for k in 0..longest {
            for l in &lines {
                if let Some(line) = l.get(k) {
                    data.push_str(line);
                    data.push('\n');
                }
            }
        }
        let data_path = scratch.join(format!("ingest-{run}.txt"));
        std::fs::write(&data_path, data)?;
        let threads = concurrency.clamp(1, 2);
        let before = trial_count(&store).await?;
        let batches_before = store.batch_stats();
        let mut command = std::process::Command::new(&wrk);
        command.args([
            "-t",
            &threads.to_string(),
            "-c",
            &concurrency.to_string(),
            "-d",
            &format!("{}s", seconds.ceil() as u64),
            "--timeout",
            "30s",
            "-s",
            script.to_str().context("scratch path is not UTF-8")?,
            &format!("http://{addr}"),
            "--",
            data_path.to_str().context("scratch path is not UTF-8")?,
            &threads.to_string(),
        ]);
        // wrk blocks; the server keeps running on the runtime's other threads.
        let out = tokio::task::spawn_blocking(move || command.output()).await??;
        let stdout = String::from_utf8_lossy(&out.stdout);
        let Some(json) = stdout.lines().find_map(|l| l.strip_prefix("DIAPHANE ")) else {
            bail!(
                "wrk gave no summary: {stdout}\n{}",
                String::from_utf8_lossy(&out.stderr)
            );
        };
        let w: WrkResult = serde_json::from_str(json).with_context(|| format!("wrk summary {json}"))?;
        let stored = trial_count(&store).await? - before;
        if w.wrapped > 0 {
            bail!(
                "wrk ran out of fresh trials at concurrency {concurrency} ({} requests, {} of them failed, {} trials prepared); raise the margin",
                w.requests,
                w.status_errors + w.socket_errors,
                lines.iter().map(Vec::len).sum::<usize>()
            );
        }
        let (batch_mean_trials, batch_largest, commit_mean_ms, commit_max_ms) =
            batch_figures(&batches_before, &store.batch_stats());
        let failed = w.status_errors + w.socket_errors;
        let answered = w.requests.saturating_sub(failed);
        // Every request answered 200 stored a new trial (requests still in flight when
        // wrk stopped may have stored one more each).
        if (stored as u64) < answered {
            bail!("{answered} trials were acknowledged but only {stored} stored");
        }
        let duration = w.duration_us as f64 / 1e6;
        tracing::info!(
            "{backend} × {concurrency}: {} requests, {stored} stored, {failed} failed",
            w.requests
        );
        let case = IngestCase {
            backend: backend.clone(),
            concurrency,
            http_trials_per_s: answered as f64 / duration,
            http_p50_ms: w.p50_us as f64 / 1e3,
            http_p99_ms: w.p99_us as f64 / 1e3,
            http_failed: failed,
            repeats: 1,
            ceiling_per_s: ceiling_rate,
            ceiling_p50_ms: ceiling_p50,
            ceiling_p99_ms: ceiling_p99,
            batch_mean_trials,
            batch_largest,
            commit_mean_ms,
            commit_max_ms,
        };
        eprintln!(
            "{} × {}: {:.0} trials/s over HTTP (p50 {:.1} ms, p99 {:.1} ms), ceiling {:.0}/s; {:.1} trials per commit",
            case.backend,
            concurrency,
            case.http_trials_per_s,
            case.http_p50_ms,
            case.http_p99_ms,
            case.ceiling_per_s,
            case.batch_mean_trials
        );
        cases.push(case);
    }
    rig.server.abort();
    Ok(levels.iter().map(|&c| medians(&cases, c)).collect())
}

/// The median of each figure over the runs of one concurrency (failures summed).
fn medians(cases: &[IngestCase], concurrency: usize) -> IngestCase {
    let runs: Vec<&IngestCase> = cases.iter().filter(|c| c.concurrency == concurrency).collect();
    let m = |f: fn(&IngestCase) -> f64| median(runs.iter().map(|c| f(c)).collect());
    IngestCase {
        backend: runs[0].backend.clone(),
        concurrency,
        http_trials_per_s: m(|c| c.http_trials_per_s),
        http_p50_ms: m(|c| c.http_p50_ms),
        http_p99_ms: m(|c| c.http_p99_ms),
        http_failed: runs.iter().map(|c| c.http_failed).sum(),
        repeats: runs.len(),
        ceiling_per_s: m(|c| c.ceiling_per_s),
        ceiling_p50_ms: m(|c| c.ceiling_p50_ms),
        ceiling_p99_ms: m(|c| c.ceiling_p99_ms),
        batch_mean_trials: m(|c| c.batch_mean_trials),
        batch_largest: m(|c| c.batch_largest),
        commit_mean_ms: m(|c| c.commit_mean_ms),
        commit_max_ms: m(|c| c.commit_max_ms),
    }
}

pub(crate) fn join() -> Join {
    Join {
        now: diaphane_server::store::unix_now(),
        ..Join::default()
    }
}

fn which(program: &str) -> Option<std::path::PathBuf> {
    std::env::var_os("PATH")?
        .to_str()?
        .split(':')
        .map(|d| Path::new(d).join(program))
        .find(|p| p.is_file())
}

pub fn markdown(cases: &[IngestCase]) -> String {
    let mut s = String::from(
        "| database | concurrent participants | runs | trials/s (HTTP, stored) | p50 ms | p99 ms | failed | trials per commit | ceiling inserts/s | ceiling p50 ms | ceiling p99 ms | HTTP / ceiling |\n\
         |---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n",
    );
    for c in cases {
        s += &format!(
            "| {} | {} | {} | {:.0} | {:.1} | {:.1} | {} | {:.1} | {:.0} | {:.1} | {:.1} | {:.2}× |\n",
            c.backend,
            c.concurrency,
            c.repeats,
            c.http_trials_per_s,
            c.http_p50_ms,
            c.http_p99_ms,
            c.http_failed,
            c.batch_mean_trials,
            c.ceiling_per_s,
            c.ceiling_p50_ms,
            c.ceiling_p99_ms,
            c.http_trials_per_s / c.ceiling_per_s.max(f64::MIN_POSITIVE)
        );
    }
    s
}

/// `diaphane bench ingest --open-loop INTERVAL`: for each level, that many participants
/// each post one trial every `interval`, phases spread evenly over the interval, for
/// `seconds`. Each participant has its own keep-alive connection, opened (by fetching
/// its progress, as the page does) before the clock starts. A post's latency counts from
/// when it was due, not from when it was sent, so a server that falls behind cannot hide
/// it by slowing the load generator down (wrk2's correction of coordinated omission).
pub async fn bench_open_loop(
    database: &str,
    package: &StudyPackage,
    models: Arc<diaphane_renderer::ModelRoot>,
    levels: &[usize],
    interval: Duration,
    seconds: f64,
    scratch: &Path,
) -> Result<Vec<OpenLoopCase>> {
    use http_body_util::{BodyExt, Full};
    use hyper::body::Bytes;
    use hyper_util::client::legacy::Client;
    use hyper_util::rt::TokioExecutor;

    if interval.is_zero() {
        bail!("the open-loop interval must be positive");
    }
    let mut rig = Rig::start(database, package, models, scratch).await?;
    let posts_each = (seconds / interval.as_secs_f64()).floor() as usize;
    if posts_each == 0 {
        bail!("--seconds {seconds} is shorter than one interval ({interval:?}): no post would be due");
    }
    let mut cases = Vec::new();
    let plan_length = diaphane_study::plan::plan(package, 0, 0)?.len().max(1);
    for &participants in levels {
        // A participant's trials in order; one whose trials run out hands over to the
        // next fresh one (in the same slot, on the same connection).
        let per_slot_participants = posts_each.div_ceil(plan_length);
        let registered = rig.participants(participants * per_slot_participants, 0).await?;
        let mut slots: Vec<Vec<(String, String)>> = vec![Vec::new(); participants];
        for (i, lines) in registered.into_iter().enumerate() {
            slots[i % participants].extend(lines.into_iter().map(|l| {
                let (path, body) = l.split_once(' ').expect("a trial line is PATH BODY");
                (path.to_string(), body.to_string())
            }));
        }
        if let Some(short) = slots.iter().position(|s| s.len() < posts_each) {
            bail!("participant slot {short} has fewer than {posts_each} trials; shorten --seconds");
        }
        let before = trial_count(&rig.store).await?;
        let batches_before = rig.store.batch_stats();
        let base = format!("http://{}", rig.addr);
        // Open every connection first, then start the schedule for all at once.
        let mut clients = Vec::with_capacity(participants);
        for slot in &slots {
            let client: Client<_, Full<Bytes>> = Client::builder(TokioExecutor::new())
                .pool_max_idle_per_host(1)
                .build_http();
            let token = slot[0].0.trim_start_matches("/api/p/").trim_end_matches("/trials");
            let r = client
                .request(hyper::Request::get(format!("{base}/api/p/{token}")).body(Full::new(Bytes::new()))?)
                .await?;
            r.into_body().collect().await?;
            clients.push(client);
        }
        let start = tokio::time::Instant::now() + Duration::from_millis(200);
        let mut tasks = Vec::with_capacity(participants);
        for (i, (slot, client)) in slots.into_iter().zip(clients).enumerate() {
            let base = base.clone();
            let phase = interval.mul_f64(i as f64 / participants as f64);
            tasks.push(tokio::spawn(async move {
                let mut latencies = Vec::with_capacity(posts_each);
                let (mut acknowledged, mut failed, mut late) = (0u64, 0u64, 0u64);
                for (k, (path, body)) in slot.into_iter().take(posts_each).enumerate() {
                    let due = start + phase + interval * k as u32;
                    tokio::time::sleep_until(due).await;
                    if due.elapsed() > Duration::from_millis(10) {
                        late += 1;
                    }
                    let request = hyper::Request::post(format!("{base}{path}"))
                        .header("content-type", "application/json")
                        .body(Full::new(Bytes::from(body)))?;
                    let ok = match client.request(request).await {
                        Ok(r) => {
                            let status = r.status();
                            let bytes = r.into_body().collect().await?.to_bytes();
                            status.is_success() && bytes.windows(13).any(|w| w == b"\"stored\":true")
                        }
                        Err(_) => false,
                    };
                    latencies.push(due.elapsed().as_secs_f64() * 1e3);
                    if ok {
                        acknowledged += 1;
                    } else {
                        failed += 1;
                    }
                }
                Ok::<_, anyhow::Error>((latencies, acknowledged, failed, late))
            }));
        }
        let mut latencies = Vec::new();
        let (mut acknowledged, mut failed, mut late_starts) = (0, 0, 0);
        for t in tasks {
            let (l, a, f, late) = t.await??;
            latencies.extend(l);
            acknowledged += a;
            failed += f;
            late_starts += late;
        }
        latencies.sort_by(f64::total_cmp);
        let stored = (trial_count(&rig.store).await? - before) as u64;
        if stored != acknowledged {
            bail!("{acknowledged} trials were acknowledged as stored but {stored} are in the database");
        }
        let (batch_mean_trials, batch_largest, commit_mean_ms, commit_max_ms) =
            batch_figures(&batches_before, &rig.store.batch_stats());
        let case = OpenLoopCase {
            backend: rig.backend.clone(),
            participants,
            interval_s: interval.as_secs_f64(),
            seconds,
            offered_per_s: participants as f64 / interval.as_secs_f64(),
            posts: latencies.len() as u64,
            acknowledged,
            stored,
            failed,
            p50_ms: percentile(&latencies, 50.0),
            p99_ms: percentile(&latencies, 99.0),
            max_ms: latencies.last().copied().unwrap_or(0.0),
            late_starts,
            batch_mean_trials,
            batch_largest,
            commit_mean_ms,
            commit_max_ms,
        };
        eprintln!(
            "{} × {participants} every {:?}: {} posts, p50 {:.1} ms, p99 {:.1} ms, {:.1} trials per commit",
            case.backend, interval, case.posts, case.p50_ms, case.p99_ms, case.batch_mean_trials
        );
        cases.push(case);
    }
    rig.server.abort();
    Ok(cases)
}

pub fn open_loop_markdown(cases: &[OpenLoopCase]) -> String {
    let mut s = String::from(
        "| database | participants | one post every | offered trials/s | posts | stored | failed | p50 ms | p99 ms | max ms | trials per commit | commit mean / max ms |\n\
         |---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n",
    );
    for c in cases {
        s += &format!(
            "| {} | {} | {} s | {:.0} | {} | {} | {} | {:.1} | {:.1} | {:.1} | {:.1} | {:.1} / {:.1} |\n",
            c.backend,
            c.participants,
            c.interval_s,
            c.offered_per_s,
            c.posts,
            c.stored,
            c.failed,
            c.p50_ms,
            c.p99_ms,
            c.max_ms,
            c.batch_mean_trials,
            c.commit_mean_ms,
            c.commit_max_ms
        );
    }
    s
}
