//! `diaphane bench soak`: many participants at human pace against a running server, for
//! minutes, as a long study session would load it. A benchmark (`scripts/soak.sh` runs
//! it against the release server on SQLite and on Postgres), not a test.
//!
//! Each simulated participant does what the study page does: opens the study link,
//! consents, registers, fetches its plan, and then for every trial fetches the stimulus
//! (again after Retry-After while it renders), thinks for a uniformly random 2–5 s and
//! posts an answer, retrying a 5xx, 408, 429 or a broken connection with the same
//! idempotency key, as the page's outbox does. A participant who is done finishes and a
//! new one takes its place until the time is up. Each has its own loopback source
//! address (127.0.x.y), as participants have their own, so the server's per-client caps
//! see what they would see in a real session.
//!
//! What it reports: trials acknowledged (a 200) against trials stored (counted in the
//! database afterwards: every acknowledged trial must be there, once), latency of trial
//! posts and of all requests, every status class, and the server process's peak RSS and
//! open file descriptors (sampled from /proc each second).

use std::collections::{BTreeMap, HashSet};
use std::net::{IpAddr, Ipv4Addr};
use std::sync::{Arc, Mutex, PoisonError};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use http_body_util::{BodyExt, Full};
use hyper::body::Bytes;
use hyper_util::client::legacy::Client;
use hyper_util::client::legacy::connect::HttpConnector;
use hyper_util::rt::TokioExecutor;
use serde::Serialize;
use serde_json::{Value, json};

use diaphane_renderer::accuracy::median;

/// What to run.
#[derive(Clone, Debug)]
pub struct SoakOptions {
    /// The server, e.g. `http://127.0.0.1:8080`.
    pub url: String,
    pub study: String,
    /// Participants at once.
    pub participants: usize,
    pub duration: Duration,
    /// A participant's think time per trial is uniform in this range.
    pub pace: (Duration, Duration),
    /// The server's process, for its peak RSS and open file descriptors.
    pub server_pid: Option<u32>,
    /// The server's database, to count the stored trials afterwards.
    pub database: Option<String>,
    /// Where to write the time of every acknowledgement (Unix seconds, one a line), for
    /// a timeline of the run (scripts/bench-restart.sh reads it around a restart).
    pub ack_log: Option<std::path::PathBuf>,
}

#[derive(Clone, Debug, Default, Serialize)]
pub struct SoakReport {
    pub participants_at_once: usize,
    pub seconds: f64,
    pub participants_started: u64,
    pub participants_finished: u64,
    /// Trial posts answered 200 (distinct idempotency keys).
    pub trials_acknowledged: u64,
    /// Trials in the database afterwards (`None` without `--database`).
    pub trials_stored: Option<u64>,
    /// Acknowledged trials per second over the run.
    pub trials_per_s: f64,
    pub trial_post_p50_ms: f64,
    pub trial_post_p99_ms: f64,
    pub trial_post_max_ms: f64,
    pub all_requests: u64,
    pub all_p50_ms: f64,
    pub all_p99_ms: f64,
    /// Responses by status code (and "connection" for a request that got none).
    pub statuses: BTreeMap<String, u64>,
    /// 5xx responses other than 503 with Retry-After (which is back-pressure the page
    /// waits out: a stimulus still rendering, or a limit reached).
    pub server_errors: u64,
    pub busy_503: u64,
    pub peak_rss_mib: Option<f64>,
    pub peak_open_fds: Option<u64>,
}

#[derive(Default)]
struct Tally {
    started: u64,
    finished: u64,
    acknowledged: HashSet<String>,
    /// When each trial was acknowledged, Unix seconds.
    acked_at: Vec<f64>,
    post_ms: Vec<f64>,
    all_ms: Vec<f64>,
    statuses: BTreeMap<String, u64>,
    server_errors: u64,
    busy: u64,
}

type Http = Client<HttpConnector, Full<Bytes>>;

/// One participant's HTTP client: its own source address and keep-alive connections.
struct Browser {
    http: Http,
    base: String,
    tally: Arc<Mutex<Tally>>,
}

struct Answer {
    status: u16,
    retry_after: Option<u64>,
    body: Bytes,
}

impl Browser {
    fn new(base: &str, source: IpAddr, tally: Arc<Mutex<Tally>>) -> Browser {
        let mut connector = HttpConnector::new();
        connector.set_local_address(Some(source));
        connector.set_nodelay(true);
        let http = Client::builder(TokioExecutor::new())
            // Below the server's 10 s header timeout, so a pooled connection is not
            // reused just as the server closes it.
            .pool_idle_timeout(Duration::from_secs(8))
            .build(connector);
        Browser {
            http,
            base: base.trim_end_matches('/').to_string(),
            tally,
        }
    }

    async fn send(&self, method: &str, path: &str, body: Option<&Value>) -> Option<Answer> {
        let mut request = hyper::Request::builder()
            .method(method)
            .uri(format!("{}{path}", self.base));
        if body.is_some() {
            request = request.header("content-type", "application/json");
        }
        let bytes = body.map(|b| b.to_string()).unwrap_or_default();
        let request = request.body(Full::new(Bytes::from(bytes))).ok()?;
        let started = Instant::now();
        let answered = async {
            let response = self.http.request(request).await.ok()?;
            let status = response.status().as_u16();
            let retry_after = response
                .headers()
                .get("retry-after")
                .and_then(|v| v.to_str().ok())
                .and_then(|v| v.parse().ok());
            let body = response.into_body().collect().await.ok()?.to_bytes();
            Some(Answer {
                status,
                retry_after,
                body,
            })
        }
        .await;
        let ms = started.elapsed().as_secs_f64() * 1000.0;
        let mut t = self.tally.lock().unwrap_or_else(PoisonError::into_inner);
        t.all_ms.push(ms);
        let key = answered
            .as_ref()
            .map_or("connection".to_string(), |a| a.status.to_string());
        *t.statuses.entry(key).or_default() += 1;
        if let Some(a) = &answered {
            if a.status == 503 && a.retry_after.is_some() {
                t.busy += 1;
            } else if a.status >= 500 {
                t.server_errors += 1;
            }
        }
        if method == "POST" && path.ends_with("/trials") {
            t.post_ms.push(ms);
        }
        answered
    }

    /// Sends until the answer is one that no retry changes (as the page's `retrying`).
    async fn until_final(&self, method: &str, path: &str, body: Option<&Value>, deadline: Instant) -> Option<Answer> {
        let mut wait = Duration::from_millis(500);
        loop {
            match self.send(method, path, body).await {
                Some(a) if !(a.status >= 500 || a.status == 408 || a.status == 429) => return Some(a),
                other => {
                    if Instant::now() + wait > deadline + Duration::from_secs(30) {
                        return None;
                    }
                    let after = other.and_then(|a| a.retry_after).map(Duration::from_secs);
                    tokio::time::sleep(after.unwrap_or(wait).max(wait)).await;
                    wait = (wait * 2).min(Duration::from_secs(8));
                }
            }
        }
    }
}

/// A valid answer of a trial's part (right or wrong does not matter to the server's load).
fn answer(part: &str, rng: &mut Rng) -> Value {
    match part {
        "shape" => {
            let (x, y) = (rng.unit() * 0.6 - 0.3, rng.unit() * 0.6 - 0.3);
            json!({"normal": [x, y, (1.0 - x * x - y * y).sqrt()]})
        }
        "depth" => json!({"choice": if rng.unit() < 0.5 { "left" } else { "right" }}),
        _ => json!({"text": "abc"}),
    }
}

/// xorshift64*: the think times and answers need no cryptographic randomness.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
    fn unit(&mut self) -> f64 {
        (self.next() >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// The participant's token from the answer to `POST /api/s/{slug}/join`.
fn token_in(body: &[u8]) -> Option<String> {
    let v: Value = serde_json::from_slice(body).ok()?;
    v["token"].as_str().map(str::to_string)
}

/// One simulated participant after another, from one source address, until `deadline`.
async fn participant_slot(slot: usize, browser: Browser, study: String, pace: (Duration, Duration), deadline: Instant) {
    let mut rng = Rng(0x9E37_79B9_7F4A_7C15 ^ ((slot as u64 + 1) << 17));
    let mut generation = 0;
    // Participants do not all arrive in the same second.
    tokio::time::sleep(pace.1.mul_f64(rng.unit())).await;
    while Instant::now() < deadline {
        generation += 1;
        let Some(start) = browser
            .until_final(
                "GET",
                &format!("/s/{study}?pid=soak-{slot}-{generation}"),
                None,
                deadline,
            )
            .await
        else {
            return;
        };
        // The page creates nobody: the participant exists once they agree.
        let Some(joined) = browser
            .until_final(
                "POST",
                &format!("/api/s/{study}/join"),
                Some(&json!({"pid": format!("soak-{slot}-{generation}")})),
                deadline,
            )
            .await
        else {
            return;
        };
        let Some(token) = token_in(&joined.body) else {
            tracing::warn!(
                "slot {slot}: no token after agreeing ({} after {})",
                joined.status,
                start.status
            );
            return;
        };
        browser.tally.lock().unwrap_or_else(PoisonError::into_inner).started += 1;
        let api = format!("/api/p/{token}");
        browser
            .until_final("POST", &format!("{api}/consent"), Some(&Value::Null), deadline)
            .await;
        let who = json!({"age": 20 + slot % 50, "gender": "other"});
        browser
            .until_final("POST", &format!("{api}/register"), Some(&who), deadline)
            .await;
        let Some(progress) = browser.until_final("GET", &api, None, deadline).await else {
            return;
        };
        let progress: Value = serde_json::from_slice(&progress.body).unwrap_or(Value::Null);
        let trials = progress["trials"].as_array().cloned().unwrap_or_default();
        let mut complete = true;
        for (n, trial) in trials.iter().enumerate() {
            if Instant::now() >= deadline {
                complete = false;
                break;
            }
            let stimulus = trial["stimulus"].as_str().unwrap_or_default();
            browser.until_final("GET", stimulus, None, deadline).await;
            let think = pace.0 + (pace.1 - pace.0).mul_f64(rng.unit());
            tokio::time::sleep(think).await;
            let key = format!("soak-{slot}-{generation}-{n}-{:016x}", rng.next());
            let post = json!({
                "idempotency_key": key,
                "trial_key": trial["key"],
                "time_ms": think.as_secs_f64() * 1000.0,
                "response": answer(trial["part"].as_str().unwrap_or_default(), &mut rng),
            });
            match browser
                .until_final("POST", &format!("{api}/trials"), Some(&post), deadline)
                .await
            {
                Some(a) if a.status == 200 => {
                    let at = std::time::SystemTime::now()
                        .duration_since(std::time::UNIX_EPOCH)
                        .map_or(0.0, |d| d.as_secs_f64());
                    let mut t = browser.tally.lock().unwrap_or_else(PoisonError::into_inner);
                    t.acknowledged.insert(key);
                    t.acked_at.push(at);
                }
                Some(a) => tracing::warn!(
                    "slot {slot}: trial refused {}: {}",
                    a.status,
                    String::from_utf8_lossy(&a.body)
                ),
                None => complete = false,
            }
        }
        if complete
            && let Some(a) = browser
                .until_final("POST", &format!("{api}/finish"), None, deadline)
                .await
            && a.status == 200
        {
            browser.tally.lock().unwrap_or_else(PoisonError::into_inner).finished += 1;
        }
    }
}

/// Peak RSS (the kernel's high-water mark) and open file descriptors of a process.
fn process_sample(pid: u32) -> Option<(f64, u64)> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let hwm_kib: f64 = status
        .lines()
        .find(|l| l.starts_with("VmHWM:"))?
        .split_whitespace()
        .nth(1)?
        .parse()
        .ok()?;
    let fds = std::fs::read_dir(format!("/proc/{pid}/fd")).ok()?.count() as u64;
    Some((hwm_kib / 1024.0, fds))
}

/// The source address of participant `slot`: 127.0.0.0/8 minus .0.0.x and .x.x.0/255.
fn source_of(slot: usize) -> IpAddr {
    let n = slot as u32;
    IpAddr::V4(Ipv4Addr::new(
        127,
        1 + (n / 250 / 250 % 250) as u8,
        1 + (n / 250 % 250) as u8,
        1 + (n % 250) as u8,
    ))
}

fn percentile(xs: &mut [f64], q: f64) -> f64 {
    if xs.is_empty() {
        return 0.0;
    }
    xs.sort_by(f64::total_cmp);
    let at = ((xs.len() as f64 - 1.0) * q).round() as usize;
    xs[at.min(xs.len() - 1)]
}

pub async fn soak(options: &SoakOptions) -> Result<SoakReport> {
    if options.participants == 0 {
        bail!("--participants: give at least 1");
    }
    if options.pace.0 > options.pace.1 {
        bail!("--pace: the shortest think time is longer than the longest");
    }
    let tally = Arc::new(Mutex::new(Tally::default()));
    let probe = Browser::new(&options.url, IpAddr::V4(Ipv4Addr::LOCALHOST), tally.clone());
    let health = probe.send("GET", "/healthz", None).await;
    if health.is_none_or(|a| a.status != 200) {
        bail!("no server answers {}/healthz", options.url);
    }
    *tally.lock().unwrap_or_else(PoisonError::into_inner) = Tally::default();
    let started = Instant::now();
    let deadline = started + options.duration;
    let peak = Arc::new(Mutex::new((None::<f64>, None::<u64>)));
    let sampler = options.server_pid.map(|pid| {
        let peak = peak.clone();
        tokio::spawn(async move {
            loop {
                if let Some((rss, fds)) = process_sample(pid) {
                    let mut p = peak.lock().unwrap_or_else(PoisonError::into_inner);
                    p.0 = Some(p.0.map_or(rss, |r: f64| r.max(rss)));
                    p.1 = Some(p.1.map_or(fds, |f: u64| f.max(fds)));
                }
                tokio::time::sleep(Duration::from_secs(1)).await;
            }
        })
    });
    let slots: Vec<_> = (0..options.participants)
        .map(|slot| {
            let browser = Browser::new(&options.url, source_of(slot), tally.clone());
            tokio::spawn(participant_slot(
                slot,
                browser,
                options.study.clone(),
                options.pace,
                deadline,
            ))
        })
        .collect();
    for s in slots {
        s.await.context("a simulated participant panicked")?;
    }
    let seconds = started.elapsed().as_secs_f64();
    if let Some(s) = sampler {
        s.abort();
    }
    let trials_stored = match &options.database {
        Some(url) => {
            let store = diaphane_server::store::Store::open(url).await?;
            Some(store.export_trials(&options.study, &mut std::io::sink()).await?)
        }
        None => None,
    };
    let mut t = std::mem::take(&mut *tally.lock().unwrap_or_else(PoisonError::into_inner));
    if let Some(path) = &options.ack_log {
        let lines: String = t.acked_at.iter().map(|a| format!("{a:.3}\n")).collect();
        std::fs::write(path, lines).with_context(|| format!("writing {}", path.display()))?;
    }
    let (rss, fds) = *peak.lock().unwrap_or_else(PoisonError::into_inner);
    let acknowledged = t.acknowledged.len() as u64;
    Ok(SoakReport {
        participants_at_once: options.participants,
        seconds,
        participants_started: t.started,
        participants_finished: t.finished,
        trials_acknowledged: acknowledged,
        trials_stored,
        trials_per_s: acknowledged as f64 / seconds,
        trial_post_p50_ms: median(t.post_ms.clone()),
        trial_post_p99_ms: percentile(&mut t.post_ms, 0.99),
        trial_post_max_ms: percentile(&mut t.post_ms, 1.0),
        all_requests: t.all_ms.len() as u64,
        all_p50_ms: median(t.all_ms.clone()),
        all_p99_ms: percentile(&mut t.all_ms, 0.99),
        statuses: t.statuses,
        server_errors: t.server_errors,
        busy_503: t.busy,
        peak_rss_mib: rss,
        peak_open_fds: fds,
    })
}

/// The report as a markdown table row (with its header), for docs/benchmarks.md.
pub fn markdown(backend: &str, r: &SoakReport) -> String {
    let opt = |x: Option<f64>| x.map_or("–".into(), |v| format!("{v:.0}"));
    let statuses = r
        .statuses
        .iter()
        .map(|(k, v)| format!("{k}: {v}"))
        .collect::<Vec<_>>()
        .join(", ");
    format!(
        "| backend | participants at once | minutes | started / finished | trials acked / stored | trials/s | trial post p50 / p99 / max ms | all requests p50 / p99 ms | 5xx (besides 503 + Retry-After) | 503 + Retry-After | peak RSS MiB | peak open fds |\n\
         |---|---|---|---|---|---|---|---|---|---|---|---|\n\
         | {backend} | {} | {:.1} | {} / {} | {} / {} | {:.1} | {:.1} / {:.1} / {:.0} | {:.1} / {:.1} | {} | {} | {} | {} |\n\nStatuses: {statuses}.",
        r.participants_at_once,
        r.seconds / 60.0,
        r.participants_started,
        r.participants_finished,
        r.trials_acknowledged,
        r.trials_stored.map_or("–".into(), |s| s.to_string()),
        r.trials_per_s,
        r.trial_post_p50_ms,
        r.trial_post_p99_ms,
        r.trial_post_max_ms,
        r.all_p50_ms,
        r.all_p99_ms,
        r.server_errors,
        r.busy_503,
        opt(r.peak_rss_mib),
        r.peak_open_fds.map_or("–".into(), |f| f.to_string()),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_slot_has_its_own_loopback_address() {
        let addresses: HashSet<IpAddr> = (0..100_000).map(source_of).collect();
        assert_eq!(addresses.len(), 100_000);
        assert!(addresses.iter().all(|a| match a {
            IpAddr::V4(v) => v.octets()[0] == 127 && v.octets()[1..].iter().all(|&o| o != 0 && o != 255),
            IpAddr::V6(_) => false,
        }));
    }

    #[test]
    fn percentiles_at_their_edges() {
        assert_eq!(percentile(&mut [], 0.99), 0.0);
        assert_eq!(percentile(&mut [3.0], 0.99), 3.0);
        let mut xs: Vec<f64> = (1..=100).map(f64::from).collect();
        assert_eq!(percentile(&mut xs, 1.0), 100.0);
        assert_eq!(percentile(&mut xs, 0.0), 1.0);
        assert_eq!(percentile(&mut xs, 0.99), 99.0);
    }

    #[test]
    fn answers_are_valid_for_every_part() {
        let mut rng = Rng(7);
        for _ in 0..1000 {
            let n = answer("shape", &mut rng)["normal"].clone();
            let v: Vec<f64> = n.as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect();
            assert!((v.iter().map(|x| x * x).sum::<f64>() - 1.0).abs() < 1e-9, "{v:?}");
        }
        assert!(answer("depth", &mut rng)["choice"].is_string());
        assert_eq!(
            token_in(br#"{"token": "0123456789abcdef0123456789abcdef"}"#).as_deref(),
            Some("0123456789abcdef0123456789abcdef")
        );
        assert!(token_in(b"<main>").is_none());
    }
}
