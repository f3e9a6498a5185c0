//! The study server's HTTP side: the router (built by one function, so tests drive it
//! in-process with `oneshot`), its state, and `serve` with its timeouts, connection caps
//! and graceful shutdown.

pub mod admin;
mod body;
pub(crate) mod error;
pub(crate) mod participant;
pub mod plans;
pub mod problems;
mod serve;
mod static_files;
pub mod text;

use std::collections::HashMap;
use std::net::SocketAddr;
use std::sync::{Arc, Mutex, PoisonError};

use axum::Router;
use axum::routing::{get, post};
use diaphane_renderer::ModelRoot;

pub use body::BodyDeadline;
pub use error::ApiError;
pub use participant::{RESUMES_PER_ADDRESS, RESUMES_PER_STUDY};
pub use serve::{
    BODY_READ_TIMEOUT, BODY_TOTAL_TIMEOUT, HEADER_READ_TIMEOUT, Limits, MAX_CONNECTIONS, MAX_CONNECTIONS_PER_CLIENT,
    MAX_IN_FLIGHT, MAX_IN_FLIGHT_PER_CLIENT, PerClient, SHUTDOWN_GRACE, WRITE_STALL_TIMEOUT, client_group, serve,
    serve_on,
};

use crate::store::Store;
use crate::worker::RenderWorker;

/// Largest request body (a trial is a few hundred bytes).
pub const MAX_BODY_BYTES: usize = 64 * 1024;

pub use diaphane_study::plan::Planned;

/// The value of the cookie `name` in a request.
pub fn cookie(headers: &axum::http::HeaderMap, name: &str) -> Option<String> {
    headers
        .get_all(axum::http::header::COOKIE)
        .iter()
        .filter_map(|v| v.to_str().ok())
        .flat_map(|v| v.split(';'))
        .filter_map(|kv| kv.trim().split_once('='))
        .find(|(k, _)| *k == name)
        .map(|(_, v)| v.to_string())
}

/// Whether cookies set in answer to this request are `Secure`: always with
/// `--secure-cookies`, and whenever a proxy says the request came over HTTPS.
pub fn secure_cookies(state: &AppState, headers: &axum::http::HeaderMap) -> bool {
    state.options.secure_cookies
        || headers
            .get("x-forwarded-proto")
            .and_then(|v| v.to_str().ok())
            .is_some_and(|v| v.eq_ignore_ascii_case("https"))
}

/// The client's address: the peer's, or behind a trusted proxy the one it forwarded —
/// the last `X-Forwarded-For` entry, which the proxy appended; when that one does not
/// parse, the peer's (an earlier entry is whatever the client wrote).
pub fn client_address(
    state: &AppState,
    headers: &axum::http::HeaderMap,
    extensions: &axum::http::Extensions,
) -> Option<std::net::IpAddr> {
    if state.options.trust_forwarded_for
        && let Some(ip) = headers
            .get_all("x-forwarded-for")
            .iter()
            .filter_map(|v| v.to_str().ok())
            .flat_map(|v| v.split(','))
            .next_back()
            .and_then(|a| a.trim().parse::<std::net::IpAddr>().ok())
    {
        return Some(ip);
    }
    extensions
        .get::<axum::extract::ConnectInfo<SocketAddr>>()
        .map(|c| c.0.ip())
}

/// How the server is deployed.
#[derive(Clone, Debug, Default)]
pub struct ServerOptions {
    /// Mark cookies `Secure` (the site is served over HTTPS, perhaps by a proxy).
    pub secure_cookies: bool,
    /// Take the client's address from the last `X-Forwarded-For` entry (set when the
    /// server is behind one reverse proxy that appends it; otherwise a client could
    /// claim any address).
    pub trust_forwarded_for: bool,
    /// Timeouts and caps of connections and requests.
    pub limits: Limits,
}

pub struct AppState {
    pub store: Store,
    pub models: Arc<ModelRoot>,
    pub worker: RenderWorker,
    pub options: ServerOptions,
    /// Failed logins per address and per client, to slow down password guessing.
    pub logins: LoginLimiter,
    /// Problem reports of participants' pages per address and per study (the same
    /// fixed-window counter as logins).
    pub problems: LoginLimiter,
    /// Joins per client address and per study (the same fixed-window counter).
    pub joins: LoginLimiter,
    /// Resume-code attempts per client address and per study (the same counter): a code
    /// is short enough to type, so guessing is slowed as passwords are.
    pub resumes: LoginLimiter,
    /// New studies being verified, at most two at once, the rest queued with a page that
    /// shows their place ([`admin::uploads::Verifications`]).
    pub verifications: admin::uploads::Verifications,
    /// Studio sessions with a frame in flight, and their frame rate
    /// ([`admin::studio::StudioSessions`]).
    pub studio: admin::studio::StudioSessions,
    /// The studio's accuracy measurement, one at a time on the whole server.
    pub studio_measuring: Arc<tokio::sync::Semaphore>,
    /// Argon2 runs at once (each takes 19 MiB and tens of milliseconds of a core): a
    /// flood of logins waits here instead of filling the blocking pool.
    pub hashing: tokio::sync::Semaphore,
    /// Logins waiting for `hashing` (bounded too: beyond it, 503 + Retry-After).
    pub hashing_queue: tokio::sync::Semaphore,
    /// CSV downloads at once: each holds a database connection while the client reads.
    pub exports: Arc<tokio::sync::Semaphore>,
    /// Plans by (study, row, method): every participant of a cell has the same one,
    /// computed once ([`plans::PlanCache`]).
    pub plans: plans::PlanCache,
    /// Requests in flight per client address ([`Limits::in_flight_per_client`]).
    pub in_flight: PerClient,
    /// Device records left out since the start because they were malformed (each is
    /// logged, cut): a count that says whether some browser sends them.
    pub malformed_devices: std::sync::atomic::AtomicU64,
    /// Each study's duration estimate for its consent screen, kept for a minute: the
    /// estimate reads recent trials, and every page load shows it.
    pub estimates: std::sync::Mutex<std::collections::HashMap<i64, (i64, crate::consent::Estimate)>>,
}

impl AppState {
    /// The study's duration estimate, computed at most once a minute per study.
    pub async fn estimate(
        &self,
        study: &crate::store::Study,
    ) -> Result<crate::consent::Estimate, crate::store::StoreError> {
        let now = crate::store::unix_now();
        if let Some((at, e)) = self
            .estimates
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .get(&study.id)
            && now - at < 60
        {
            return Ok(e.clone());
        }
        let e = crate::consent::estimate(&self.store, study).await?;
        let mut kept = self.estimates.lock().unwrap_or_else(PoisonError::into_inner);
        if kept.len() > 10_000 {
            kept.clear();
        }
        kept.insert(study.id, (now, e.clone()));
        Ok(e)
    }

    pub fn new(store: Store, models: Arc<ModelRoot>, worker: RenderWorker) -> Arc<AppState> {
        AppState::with_options(store, models, worker, ServerOptions::default())
    }

    pub fn with_options(
        store: Store,
        models: Arc<ModelRoot>,
        worker: RenderWorker,
        options: ServerOptions,
    ) -> Arc<AppState> {
        Arc::new(AppState {
            store,
            models,
            worker,
            options,
            logins: LoginLimiter::default(),
            problems: LoginLimiter::default(),
            joins: LoginLimiter::default(),
            resumes: LoginLimiter::default(),
            verifications: admin::uploads::Verifications::default(),
            studio: admin::studio::StudioSessions::default(),
            studio_measuring: Arc::new(tokio::sync::Semaphore::new(1)),
            hashing: tokio::sync::Semaphore::new(4),
            hashing_queue: tokio::sync::Semaphore::new(64),
            exports: Arc::new(tokio::sync::Semaphore::new(2)),
            plans: plans::PlanCache::default(),
            in_flight: PerClient::default(),
            malformed_devices: std::sync::atomic::AtomicU64::new(0),
            estimates: Default::default(),
        })
    }
}

/// Login attempts in a fixed window per key: an address from one client (5), an address
/// from anywhere (100: distributed guessing, without letting a stranger lock the owner
/// out with five tries), and a client (100). Unknown addresses count like known ones, so
/// the limit tells nothing about which accounts exist. An attempt is counted before its
/// password is checked, so a burst of simultaneous tries cannot slip past the limit.
/// Keys are hashed (bounded size); beyond [`LoginLimiter::MAX_KEYS`] the expired windows
/// go, then the oldest half.
#[derive(Default)]
pub struct LoginLimiter {
    attempts: Mutex<HashMap<String, (u32, i64)>>,
}

impl LoginLimiter {
    pub const MAX_FAILURES: u32 = 5;
    pub const WINDOW_S: i64 = 15 * 60;
    pub const MAX_KEYS: usize = 100_000;

    /// The keys of one login: (key, limit).
    pub fn keys(email: &str, client: Option<std::net::IpAddr>) -> Vec<(String, u32)> {
        let email = blake3::hash(email.trim().to_lowercase().as_bytes()).to_hex()[..32].to_string();
        let mut keys = vec![(format!("e:{email}"), 100)];
        if let Some(ip) = client {
            // IPv6 clients by their /64: one host has many addresses.
            let ip = match client_group(ip) {
                v6 @ std::net::IpAddr::V6(_) => format!("{v6}/64"),
                v4 => v4.to_string(),
            };
            keys.push((format!("i:{ip}"), 100));
            keys.push((format!("ei:{email}:{ip}"), Self::MAX_FAILURES));
        } else {
            keys.push((format!("ei:{email}:-"), Self::MAX_FAILURES));
        }
        keys
    }

    /// Counts an attempt; `Err(seconds to wait)` when a key is over its limit (the
    /// attempt is then not counted).
    pub fn attempt(&self, keys: &[(String, u32)], now: i64) -> Result<(), u32> {
        let mut map = self.attempts.lock().unwrap_or_else(PoisonError::into_inner);
        let mut wait = None;
        for (k, limit) in keys {
            if let Some(&(n, start)) = map.get(k)
                && now - start < Self::WINDOW_S
                && n >= *limit
            {
                wait = wait.max(Some((Self::WINDOW_S - (now - start)).max(1) as u32));
            }
        }
        if let Some(w) = wait {
            return Err(w);
        }
        if map.len() + keys.len() > Self::MAX_KEYS {
            map.retain(|_, &mut (_, start)| now - start < Self::WINDOW_S);
            if map.len() + keys.len() > Self::MAX_KEYS {
                let mut starts: Vec<i64> = map.values().map(|v| v.1).collect();
                starts.sort_unstable();
                let median = starts[starts.len() / 2];
                map.retain(|_, &mut (_, start)| start > median);
            }
        }
        for (k, _) in keys {
            let e = map.entry(k.clone()).or_insert((0, now));
            if now - e.1 >= Self::WINDOW_S {
                *e = (0, now);
            }
            e.0 += 1;
        }
        Ok(())
    }

    /// A successful login clears the attempts of its address from its client.
    pub fn succeeded(&self, keys: &[(String, u32)]) {
        let mut map = self.attempts.lock().unwrap_or_else(PoisonError::into_inner);
        for (k, _) in keys.iter().filter(|(k, _)| k.starts_with("ei:")) {
            map.remove(k);
        }
    }
}

/// Every route: the participant side here, the dashboard's from its route table.
/// Layers that hold for every route (and for unmatched paths): security headers, NUL in
/// the address refused, the per-client and the global limit of requests in flight (one
/// semaphore shared by every route), panics caught, and each body's size and read
/// timeout.
pub fn router(state: Arc<AppState>) -> Router {
    let limits = state.options.limits.clone();
    Router::new()
        .merge(admin::router(state.clone()))
        .route("/healthz", get(participant::healthz))
        .route("/favicon.ico", get(static_files::favicon))
        .route("/s/{slug}", get(participant::start))
        .route("/api/s/{slug}", get(participant::welcome))
        .route("/api/s/{slug}/join", post(participant::join))
        .route("/api/s/{slug}/resume", post(participant::resume_with_code))
        .route("/api/s/{slug}/problems", post(problems::report))
        .route("/api/p/{token}", get(participant::progress))
        .route("/api/p/{token}/consent", post(participant::consent))
        .route("/api/p/{token}/register", post(participant::register))
        .route("/api/p/{token}/trials", post(participant::post_trial))
        .route("/api/p/{token}/finish", post(participant::finish))
        .route("/api/p/{token}/withdraw", post(problems::withdraw))
        .route("/stimuli/{file}", get(participant::stimulus))
        .route("/static/{file}", get(static_files::static_file))
        .fallback(participant::not_found)
        .method_not_allowed_fallback(participant::method_not_allowed)
        .layer(axum::extract::DefaultBodyLimit::max(MAX_BODY_BYTES))
        // No piece of a body for this long: 408 (a stalled client holds nothing longer).
        .layer(tower_http::timeout::RequestBodyTimeoutLayer::new(limits.body_read))
        // Nor may a whole body take longer than this, however it trickles.
        .layer(axum::middleware::from_fn_with_state(
            limits.body_total,
            body::with_deadline,
        ))
        // A handler that panics (a bug) answers 500 with the same JSON as other errors
        // instead of dropping the connection; the panic is logged.
        .layer(tower_http::catch_panic::CatchPanicLayer::custom(panicked))
        // At most `in_flight` requests at once over all routes together (a layer given
        // to `Router::layer` is applied to each route: the global limiter shares one
        // semaphore between them); beyond, 503 + Retry-After at once rather than a queue
        // that grows with the load.
        .layer(
            tower::ServiceBuilder::new()
                .layer(axum::error_handling::HandleErrorLayer::new(
                    |_: tower::BoxError| async {
                        use axum::response::IntoResponse;
                        ApiError::Busy(1).into_response()
                    },
                ))
                .load_shed()
                .layer(tower::limit::GlobalConcurrencyLimitLayer::new(limits.in_flight)),
        )
        .layer(axum::middleware::from_fn_with_state(state.clone(), per_client_limit))
        .layer(axum::middleware::from_fn(text::refuse_nul_in_address))
        .layer(axum::middleware::map_response(security_headers))
        .with_state(state)
}

/// At most [`Limits::in_flight_per_client`] requests of one client address at once, so
/// that one client's stalled requests cannot take the global limit from everyone else.
async fn per_client_limit(
    axum::extract::State(state): axum::extract::State<Arc<AppState>>,
    req: axum::extract::Request,
    next: axum::middleware::Next,
) -> axum::response::Response {
    use axum::response::IntoResponse;
    let Some(ip) = client_address(&state, req.headers(), req.extensions()) else {
        return next.run(req).await;
    };
    match state
        .in_flight
        .enter(client_group(ip), state.options.limits.in_flight_per_client)
    {
        Some(held) => {
            let response = next.run(req).await;
            drop(held);
            response
        }
        None => ApiError::Busy(1).into_response(),
    }
}

fn panicked(_: Box<dyn std::any::Any + Send + 'static>) -> axum::response::Response {
    use axum::response::IntoResponse;
    ApiError::Internal("a handler panicked".into()).into_response()
}

/// The content security policy of every page: scripts, styles, images and requests
/// from this origin only (no inline script or style, no framing, no plug-ins); stimuli
/// are shown from `blob:` URLs of fetched PNGs.
pub const CONTENT_SECURITY_POLICY: &str = "default-src 'self'; script-src 'self'; style-src 'self'; \
img-src 'self' blob:; connect-src 'self'; object-src 'none'; base-uri 'none'; form-action 'self'; frame-ancestors 'none'";

/// Headers every response carries (OWASP's secure headers): the CSP above, no MIME
/// sniffing, no framing, no referrer to other sites.
async fn security_headers(mut r: axum::response::Response) -> axum::response::Response {
    use axum::http::{HeaderValue, header};
    let h = r.headers_mut();
    h.insert(
        header::CONTENT_SECURITY_POLICY,
        HeaderValue::from_static(CONTENT_SECURITY_POLICY),
    );
    h.insert(header::X_CONTENT_TYPE_OPTIONS, HeaderValue::from_static("nosniff"));
    h.insert(header::X_FRAME_OPTIONS, HeaderValue::from_static("DENY"));
    h.insert(header::REFERRER_POLICY, HeaderValue::from_static("same-origin"));
    h.insert("cross-origin-opener-policy", HeaderValue::from_static("same-origin"));
    r
}
