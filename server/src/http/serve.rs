//! Serving the router on a TCP listener: HTTP/1.1 connections from hyper with every
//! timeout configured (axum's own `serve` has no timer, so a client that never finishes
//! its headers, or never sends its body, held a connection forever), a cap on the
//! connections of one client address, and graceful shutdown.
//!
//! What bounds what, and where (the figures are [`Limits::default`]):
//! - headers: hyper's `header_read_timeout`, which also runs while a keep-alive
//!   connection waits for its next request, so it bounds idle connections too;
//! - bodies: tower-http's `RequestBodyTimeoutLayer` in the router (no frame of the body
//!   for that long → 408);
//! - requests in flight: one global limit and one per client, in the router
//!   ([`super::router`]), so they hold for `oneshot` tests as for the socket;
//! - connections per client address: here, at accept (not behind a trusted proxy, whose
//!   own address every connection has; there the per-client request limit, keyed by the
//!   forwarded address, is what holds one client back).

use std::collections::HashMap;
use std::convert::Infallible;
use std::future::Future;
use std::net::{IpAddr, SocketAddr};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use axum::body::Body;
use axum::extract::ConnectInfo;
use axum::http::{Request, Response};
use hyper::body::Incoming;
use hyper_util::rt::{TokioIo, TokioTimer};
use hyper_util::service::TowerToHyperService;
use tower::ServiceExt;

use super::{ApiError, AppState, router};

/// Every limit of a connection and of the requests on it.
#[derive(Clone, Debug, PartialEq)]
pub struct Limits {
    /// From a connection's start, or from its last response, to the end of the next
    /// request's headers. The same timer closes keep-alive connections left idle.
    pub header_read: Duration,
    /// Longest wait for the next piece of a request body (408 after it).
    pub body_read: Duration,
    /// Requests handled at once, by the whole server; beyond it, 503 + Retry-After.
    pub in_flight: usize,
    /// Requests handled at once for one client address (the forwarded one behind a
    /// trusted proxy); beyond it, 503 + Retry-After.
    pub in_flight_per_client: usize,
    /// Open connections from one peer address (not applied behind a trusted proxy);
    /// beyond it, the connection gets one 503 and is closed.
    pub connections_per_client: usize,
    /// How long shutdown waits for requests in flight before it closes their connections.
    pub shutdown_grace: Duration,
}

/// hyper's header timeout; idle keep-alive connections are closed after it as well.
pub const HEADER_READ_TIMEOUT: Duration = Duration::from_secs(10);
/// The longest a client may pause in the middle of a request body.
pub const BODY_READ_TIMEOUT: Duration = Duration::from_secs(30);
/// Requests in flight at once, server-wide (each participant has one or two).
pub const MAX_IN_FLIGHT: usize = 1024;
/// Requests in flight at once from one client address: a lab of 60 machines behind one
/// NAT address stays below it, one client holding stalled requests cannot take more.
pub const MAX_IN_FLIGHT_PER_CLIENT: usize = 128;
/// Open connections from one peer address (browsers open at most six per site).
pub const MAX_CONNECTIONS_PER_CLIENT: usize = 256;
/// Graceful shutdown's wait for requests in flight.
pub const SHUTDOWN_GRACE: Duration = Duration::from_secs(30);

impl Default for Limits {
    fn default() -> Limits {
        Limits {
            header_read: HEADER_READ_TIMEOUT,
            body_read: BODY_READ_TIMEOUT,
            in_flight: MAX_IN_FLIGHT,
            in_flight_per_client: MAX_IN_FLIGHT_PER_CLIENT,
            connections_per_client: MAX_CONNECTIONS_PER_CLIENT,
            shutdown_grace: SHUTDOWN_GRACE,
        }
    }
}

/// Counts per client address, each held by a [`Held`] guard that gives it back on drop:
/// the connections of a peer at accept, and the requests in flight of a client.
#[derive(Clone, Default)]
pub struct PerClient(Arc<Mutex<HashMap<IpAddr, usize>>>);

/// One unit of a client's count, returned when dropped.
pub struct Held {
    counts: PerClient,
    ip: IpAddr,
}

impl PerClient {
    /// One more for `ip`, unless it already holds `cap`.
    pub fn enter(&self, ip: IpAddr, cap: usize) -> Option<Held> {
        let mut map = self.0.lock().expect("per-client counts poisoned");
        let n = map.entry(ip).or_default();
        if *n >= cap {
            return None;
        }
        *n += 1;
        Some(Held {
            counts: self.clone(),
            ip,
        })
    }

    /// What `ip` holds now.
    pub fn held(&self, ip: IpAddr) -> usize {
        self.0
            .lock()
            .expect("per-client counts poisoned")
            .get(&ip)
            .copied()
            .unwrap_or(0)
    }
}

impl Drop for Held {
    fn drop(&mut self) {
        let mut map = self.counts.0.lock().expect("per-client counts poisoned");
        if let Some(n) = map.get_mut(&self.ip) {
            *n -= 1;
            if *n == 0 {
                map.remove(&self.ip);
            }
        }
    }
}

/// Serves until SIGTERM or ctrl-c, then stops accepting and lets requests in flight
/// finish.
pub async fn serve(addr: SocketAddr, state: Arc<AppState>) -> std::io::Result<()> {
    let listener = tokio::net::TcpListener::bind(addr).await?;
    tracing::info!("serving on http://{}", listener.local_addr()?);
    serve_on(listener, state, shutdown_signal()).await?;
    tracing::info!("stopped");
    Ok(())
}

/// Serves connections from `listener` until `shutdown` completes; then waits up to
/// [`Limits::shutdown_grace`] for the requests in flight.
pub async fn serve_on(
    listener: tokio::net::TcpListener,
    state: Arc<AppState>,
    shutdown: impl Future<Output = ()>,
) -> std::io::Result<()> {
    let limits = state.options.limits.clone();
    let behind_proxy = state.options.trust_forwarded_for;
    let app = router(state);
    let connections = PerClient::default();
    let graceful = hyper_util::server::graceful::GracefulShutdown::new();
    let mut http = hyper::server::conn::http1::Builder::new();
    http.timer(TokioTimer::new()).header_read_timeout(limits.header_read);
    let http = Arc::new(http);
    let mut shutdown = std::pin::pin!(shutdown);
    loop {
        let (stream, peer) = tokio::select! {
            accepted = listener.accept() => match accepted {
                Ok(a) => a,
                Err(e) => {
                    // Out of file descriptors, or a connection reset before it was
                    // accepted: wait a moment rather than spin, and go on.
                    tracing::warn!("accept: {e}");
                    tokio::time::sleep(Duration::from_millis(50)).await;
                    continue;
                }
            },
            _ = &mut shutdown => break,
        };
        let _ = stream.set_nodelay(true);
        let held = if behind_proxy {
            None
        } else {
            match connections.enter(peer.ip(), limits.connections_per_client) {
                Some(h) => Some(h),
                None => {
                    tokio::spawn(refuse(http.clone(), stream, limits.connections_per_client));
                    continue;
                }
            }
        };
        let app = app.clone();
        let service = tower::service_fn(move |req: Request<Incoming>| {
            let mut req = req.map(Body::new);
            req.extensions_mut().insert(ConnectInfo(peer));
            app.clone().oneshot(req)
        });
        let connection = graceful.watch(http.serve_connection(TokioIo::new(stream), TowerToHyperService::new(service)));
        tokio::spawn(async move {
            if let Err(e) = connection.await {
                tracing::debug!("connection from {peer}: {e}");
            }
            drop(held);
        });
    }
    drop(listener);
    tokio::select! {
        _ = graceful.shutdown() => {}
        _ = tokio::time::sleep(limits.shutdown_grace) => {
            tracing::warn!("requests still in flight after {:?}; closing their connections", limits.shutdown_grace);
        }
    }
    Ok(())
}

/// One answer on a connection over the per-client cap: 503 with Retry-After, then close.
async fn refuse(http: Arc<hyper::server::conn::http1::Builder>, stream: tokio::net::TcpStream, cap: usize) {
    let service = hyper::service::service_fn(move |_req: Request<Incoming>| async move {
        use axum::response::IntoResponse;
        let mut r: Response<Body> = ApiError::Busy(1).into_response();
        r.headers_mut().insert(
            axum::http::header::CONNECTION,
            axum::http::HeaderValue::from_static("close"),
        );
        tracing::debug!("a client over {cap} connections was refused one");
        Ok::<_, Infallible>(r)
    });
    let _ = http.serve_connection(TokioIo::new(stream), service).await;
}

async fn shutdown_signal() {
    let ctrl_c = async {
        let _ = tokio::signal::ctrl_c().await;
    };
    #[cfg(unix)]
    let terminate = async {
        if let Ok(mut s) = tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            s.recv().await;
        }
    };
    #[cfg(not(unix))]
    let terminate = std::future::pending::<()>();
    tokio::select! {
        _ = ctrl_c => {},
        _ = terminate => {},
    }
    tracing::info!("shutting down");
}
