//! Serving the router on a TCP listener: HTTP/1.1 connections from hyper with every
//! timeout configured (axum's own `serve` has no timer, so a client that never finishes
//! its headers, or never sends its body, held a connection forever), a cap on the
//! connections of one client address, and graceful shutdown.
//!
//! What bounds what, and where (the figures are [`Limits::default`]):
//! - headers: hyper's `header_read_timeout`, which also runs while a keep-alive
//!   connection waits for its next request, so it bounds idle connections too;
//! - bodies: tower-http's `RequestBodyTimeoutLayer` in the router (no frame of the body
//!   for that long → 408), and a deadline for the whole body ([`super::body`]), which a
//!   client trickling a byte at a time cannot stretch;
//! - requests in flight: one global limit and one per client, in the router
//!   ([`super::router`]), so they hold for `oneshot` tests as for the socket;
//! - connections: here, at accept, for the whole server and per client address (not
//!   behind a trusted proxy, whose own address every connection has; there the per-client
//!   request limit, keyed by the forwarded address, is what holds one client back).
//!
//! A "client address" is an IPv4 address or an IPv6 /64 ([`client_group`]): one IPv6
//! host is given a whole /64 and could otherwise pick a new address per connection.

use std::collections::HashMap;
use std::future::Future;
use std::net::{IpAddr, SocketAddr};
use std::sync::{Arc, Mutex, PoisonError};
use std::time::Duration;

use axum::body::Body;
use axum::extract::ConnectInfo;
use axum::http::Request;
use hyper::body::Incoming;
use hyper_util::rt::{TokioIo, TokioTimer};
use hyper_util::service::TowerToHyperService;
use tower::ServiceExt;

use super::{AppState, router};

/// Every limit of a connection and of the requests on it.
#[derive(Clone, Debug, PartialEq)]
pub struct Limits {
    /// From a connection's start, or from its last response, to the end of the next
    /// request's headers. The same timer closes keep-alive connections left idle.
    pub header_read: Duration,
    /// Longest wait for the next piece of a request body (408 after it).
    pub body_read: Duration,
    /// Longest time for a whole request body, from its headers (408 after it).
    pub body_total: Duration,
    /// Requests handled at once, by the whole server; beyond it, 503 + Retry-After.
    pub in_flight: usize,
    /// Requests handled at once for one client address (the forwarded one behind a
    /// trusted proxy); beyond it, 503 + Retry-After.
    pub in_flight_per_client: usize,
    /// Open connections, the whole server; beyond it, a new connection gets one 503 and
    /// is closed.
    pub connections: usize,
    /// Open connections from one peer address (not applied behind a trusted proxy);
    /// beyond it, the connection gets one 503 and is closed.
    pub connections_per_client: usize,
    /// How long shutdown waits for requests in flight before it closes their connections.
    pub shutdown_grace: Duration,
    /// How long a response may wait for its client to read a byte of it: a client that
    /// has not read for this long is cut off and its connection closed (hyper has no
    /// write timeout). A request waiting for its render writes nothing, so it is not
    /// affected; it keeps its own deadline.
    pub write_stall: Duration,
}

/// hyper's header timeout; idle keep-alive connections are closed after it as well.
pub const HEADER_READ_TIMEOUT: Duration = Duration::from_secs(10);
/// The longest a client may pause in the middle of a request body.
pub const BODY_READ_TIMEOUT: Duration = Duration::from_secs(30);
/// The longest a whole request body may take: a 32 MiB package upload at 2.2 Mbit/s (a
/// trial's body is a few hundred bytes).
pub const BODY_TOTAL_TIMEOUT: Duration = Duration::from_secs(120);
/// Open connections, server-wide (each takes a file descriptor; keep `ulimit -n` above
/// it).
pub const MAX_CONNECTIONS: usize = 10_000;
/// Requests in flight at once, server-wide (each participant has one or two).
pub const MAX_IN_FLIGHT: usize = 1024;
/// Requests in flight at once from one client address: a lab of 60 machines behind one
/// NAT address stays below it, one client holding stalled requests cannot take more.
pub const MAX_IN_FLIGHT_PER_CLIENT: usize = 128;
/// Open connections from one peer address (browsers open at most six per site).
pub const MAX_CONNECTIONS_PER_CLIENT: usize = 256;
/// Graceful shutdown's wait for requests in flight.
pub const SHUTDOWN_GRACE: Duration = Duration::from_secs(30);
/// The longest a response waits for a client that reads none of it.
pub const WRITE_STALL_TIMEOUT: Duration = Duration::from_secs(30);

impl Default for Limits {
    fn default() -> Limits {
        Limits {
            header_read: HEADER_READ_TIMEOUT,
            body_read: BODY_READ_TIMEOUT,
            body_total: BODY_TOTAL_TIMEOUT,
            in_flight: MAX_IN_FLIGHT,
            in_flight_per_client: MAX_IN_FLIGHT_PER_CLIENT,
            connections: MAX_CONNECTIONS,
            connections_per_client: MAX_CONNECTIONS_PER_CLIENT,
            shutdown_grace: SHUTDOWN_GRACE,
            write_stall: WRITE_STALL_TIMEOUT,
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
        let mut map = self.0.lock().unwrap_or_else(PoisonError::into_inner);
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
            .unwrap_or_else(PoisonError::into_inner)
            .get(&ip)
            .copied()
            .unwrap_or(0)
    }
}

impl Drop for Held {
    fn drop(&mut self) {
        let mut map = self.counts.0.lock().unwrap_or_else(PoisonError::into_inner);
        if let Some(n) = map.get_mut(&self.ip) {
            *n -= 1;
            if *n == 0 {
                map.remove(&self.ip);
            }
        }
    }
}

/// What the per-client limits count as one client: an IPv4 address, or an IPv6 /64 (an
/// IPv4 address mapped into IPv6 is the IPv4 address).
pub fn client_group(ip: IpAddr) -> IpAddr {
    match ip {
        IpAddr::V6(v6) => match v6.to_ipv4_mapped() {
            Some(v4) => IpAddr::V4(v4),
            None => {
                let s = v6.segments();
                IpAddr::V6(std::net::Ipv6Addr::new(s[0], s[1], s[2], s[3], 0, 0, 0, 0))
            }
        },
        v4 => v4,
    }
}

/// Retention ([`crate::store::Store::apply_retention`]) at start and once a day after.
/// Idempotent, and safe with several servers on one database (each study is claimed
/// in its transaction); a failure is logged and tried again the next day.
async fn apply_retention_daily(store: crate::store::Store) {
    const DAY: Duration = Duration::from_secs(86_400);
    loop {
        match store.apply_retention(crate::store::unix_now()).await {
            Ok(done) => {
                for (slug, n) in done {
                    tracing::info!(study = %slug, participants = n, "retention applied");
                }
            }
            Err(e) => tracing::warn!("retention: {e}"),
        }
        tokio::time::sleep(DAY).await;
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
    // In a set of its own, which aborts it when dropped: a serve_on that is itself
    // aborted (a test's crash) ends its retention loop too, not only a graceful stop.
    let mut background = tokio::task::JoinSet::new();
    background.spawn(apply_retention_daily(state.store.clone()));
    let app = router(state);
    let connections = PerClient::default();
    let open = Arc::new(tokio::sync::Semaphore::new(limits.connections));
    let graceful = hyper_util::server::graceful::GracefulShutdown::new();
    let mut http = hyper::server::conn::http1::Builder::new();
    http.timer(TokioTimer::new()).header_read_timeout(limits.header_read);
    let mut tasks = tokio::task::JoinSet::new();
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
        // Connections that ended are forgotten (their results are nothing).
        while tasks.try_join_next().is_some() {}
        let _ = stream.set_nodelay(true);
        let Ok(slot) = open.clone().try_acquire_owned() else {
            tasks.spawn(refuse(stream, "the server has too many connections"));
            continue;
        };
        let held = if behind_proxy {
            None
        } else {
            match connections.enter(client_group(peer.ip()), limits.connections_per_client) {
                Some(h) => Some(h),
                None => {
                    drop(slot);
                    tasks.spawn(refuse(stream, "too many connections from your address"));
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
        let stream = WriteStall::new(stream, limits.write_stall);
        let connection = graceful.watch(http.serve_connection(TokioIo::new(stream), TowerToHyperService::new(service)));
        tasks.spawn(async move {
            if let Err(e) = connection.await {
                tracing::debug!("connection from {peer}: {e}");
            }
            drop(held);
            drop(slot);
        });
    }
    drop(listener);
    background.abort_all();
    tokio::select! {
        _ = graceful.shutdown() => {}
        _ = tokio::time::sleep(limits.shutdown_grace) => {
            tracing::warn!("requests still in flight after {:?}; closing their connections", limits.shutdown_grace);
        }
    }
    tasks.abort_all();
    Ok(())
}

/// A connection whose writes fail once the client has read nothing for `limit`: every
/// write that cannot go on (the socket's buffer full, because the client does not read)
/// starts a timer, every write that goes on stops it, and a timer that runs out fails
/// the write with `TimedOut`, which ends the connection. Reads are untouched.
struct WriteStall<S> {
    inner: S,
    limit: Duration,
    stalled: Option<std::pin::Pin<Box<tokio::time::Sleep>>>,
}

impl<S> WriteStall<S> {
    fn new(inner: S, limit: Duration) -> WriteStall<S> {
        WriteStall {
            inner,
            limit,
            stalled: None,
        }
    }

    /// After a write's outcome: pending starts (or goes on with) the timer, which fails
    /// the write once it has run out; anything else stops it.
    fn judge<T>(
        &mut self,
        cx: &mut std::task::Context<'_>,
        outcome: std::task::Poll<std::io::Result<T>>,
    ) -> std::task::Poll<std::io::Result<T>> {
        use std::task::Poll;
        match outcome {
            Poll::Pending => {
                let limit = self.limit;
                let timer = self.stalled.get_or_insert_with(|| Box::pin(tokio::time::sleep(limit)));
                match timer.as_mut().poll(cx) {
                    Poll::Ready(()) => Poll::Ready(Err(std::io::Error::new(
                        std::io::ErrorKind::TimedOut,
                        format!("the client read nothing for {limit:?}"),
                    ))),
                    Poll::Pending => Poll::Pending,
                }
            }
            ready => {
                self.stalled = None;
                ready
            }
        }
    }
}

impl<S: tokio::io::AsyncRead + Unpin> tokio::io::AsyncRead for WriteStall<S> {
    fn poll_read(
        mut self: std::pin::Pin<&mut Self>,
        cx: &mut std::task::Context<'_>,
        buf: &mut tokio::io::ReadBuf<'_>,
    ) -> std::task::Poll<std::io::Result<()>> {
        std::pin::Pin::new(&mut self.inner).poll_read(cx, buf)
    }
}

impl<S: tokio::io::AsyncWrite + Unpin> tokio::io::AsyncWrite for WriteStall<S> {
    fn poll_write(
        mut self: std::pin::Pin<&mut Self>,
        cx: &mut std::task::Context<'_>,
        buf: &[u8],
    ) -> std::task::Poll<std::io::Result<usize>> {
        let outcome = std::pin::Pin::new(&mut self.inner).poll_write(cx, buf);
        self.judge(cx, outcome)
    }

    fn poll_write_vectored(
        mut self: std::pin::Pin<&mut Self>,
        cx: &mut std::task::Context<'_>,
        bufs: &[std::io::IoSlice<'_>],
    ) -> std::task::Poll<std::io::Result<usize>> {
        let outcome = std::pin::Pin::new(&mut self.inner).poll_write_vectored(cx, bufs);
        self.judge(cx, outcome)
    }

    fn is_write_vectored(&self) -> bool {
        self.inner.is_write_vectored()
    }

    fn poll_flush(
        mut self: std::pin::Pin<&mut Self>,
        cx: &mut std::task::Context<'_>,
    ) -> std::task::Poll<std::io::Result<()>> {
        let outcome = std::pin::Pin::new(&mut self.inner).poll_flush(cx);
        self.judge(cx, outcome)
    }

    fn poll_shutdown(
        mut self: std::pin::Pin<&mut Self>,
        cx: &mut std::task::Context<'_>,
    ) -> std::task::Poll<std::io::Result<()>> {
        std::pin::Pin::new(&mut self.inner).poll_shutdown(cx)
    }
}

/// The answer on a connection over a cap: 503 with Retry-After and `Connection: close`,
/// written at once (hyper is not involved, so the refused connection costs no header
/// wait); then what the client sent is read away for at most a second, so that closing
/// does not reset the connection before the client has read the answer.
async fn refuse(mut stream: tokio::net::TcpStream, why: &'static str) {
    use tokio::io::{AsyncReadExt, AsyncWriteExt};
    let body = format!("{{\"error\":\"{why}; try again in 1 s\"}}");
    let answer = format!(
        "HTTP/1.1 503 Service Unavailable\r\ncontent-type: application/json\r\nretry-after: 1\r\n\
         connection: close\r\ncontent-length: {}\r\n\r\n{body}",
        body.len()
    );
    tracing::debug!("a connection was refused: {why}");
    let _ = tokio::time::timeout(Duration::from_secs(1), async {
        stream.write_all(answer.as_bytes()).await?;
        stream.shutdown().await?;
        let mut sink = [0u8; 1024];
        while stream.read(&mut sink).await? > 0 {}
        Ok::<_, std::io::Error>(())
    })
    .await;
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_client_is_an_ipv4_address_or_an_ipv6_64() {
        let ip = |s: &str| s.parse::<IpAddr>().unwrap();
        assert_eq!(client_group(ip("192.0.2.7")), ip("192.0.2.7"));
        assert_eq!(client_group(ip("::ffff:192.0.2.7")), ip("192.0.2.7"));
        assert_eq!(
            client_group(ip("2001:db8:1:2:aaaa:bbbb:cccc:dddd")),
            ip("2001:db8:1:2::")
        );
        assert_eq!(
            client_group(ip("2001:db8:1:2::1")),
            client_group(ip("2001:db8:1:2:ffff::"))
        );
        assert_ne!(client_group(ip("2001:db8:1:2::1")), client_group(ip("2001:db8:1:3::1")));
        assert_eq!(client_group(ip("::1")), ip("::"));
    }

    #[test]
    fn counts_are_given_back_and_capped() {
        let counts = PerClient::default();
        let a = "192.0.2.1".parse().unwrap();
        let first = counts.enter(a, 2).unwrap();
        let second = counts.enter(a, 2).unwrap();
        assert!(counts.enter(a, 2).is_none());
        assert!(counts.enter("192.0.2.2".parse().unwrap(), 2).is_some());
        drop(first);
        assert_eq!(counts.held(a), 1);
        drop(second);
        assert_eq!(counts.held(a), 0);
        assert!(
            counts.0.lock().unwrap().is_empty(),
            "nothing is kept for a client without requests"
        );
        assert!(counts.enter(a, 0).is_none(), "a cap of 0 admits nothing");
    }
}
