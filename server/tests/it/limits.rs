//! The server's connection limits on a real socket, with clients that stall: headers
//! never finished, keep-alive connections left idle, bodies that stop halfway, one
//! client holding many requests, and one address opening many connections. The limits
//! are shortened (a second instead of ten) so that each wait is short; what is tested
//! is that the limit closes, refuses or answers as documented, and that another client
//! is served meanwhile. Source addresses 127.0.0.x are distinct clients on Linux's
//! loopback.

use std::net::{IpAddr, SocketAddr};
use std::time::Duration;

use diaphane_server::http::{Limits, ServerOptions};
use diaphane_testkit::*;
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::{TcpSocket, TcpStream};

/// Longer than any shortened limit below, so a wait that reaches it means the limit did
/// not act (it is not a measure of speed).
const PATIENCE: Duration = Duration::from_secs(15);

fn short_limits() -> Limits {
    Limits {
        header_read: Duration::from_secs(1),
        // Long enough that a loaded machine sets up its stalled requests well within it.
        body_read: Duration::from_secs(3),
        body_total: Duration::from_secs(6),
        in_flight: 8,
        in_flight_per_client: 4,
        connections: 64,
        connections_per_client: 6,
        shutdown_grace: Duration::from_secs(1),
        write_stall: Duration::from_secs(2),
    }
}

/// A server on 127.0.0.1:<free port> with `options`, stopped when the value drops.
struct Live {
    app: TestApp,
    addr: SocketAddr,
    _server: LiveServer,
    _db: tempfile::TempDir,
}

async fn live(options: ServerOptions) -> Live {
    let db = tempfile::tempdir().unwrap();
    let url = format!("sqlite://{}", db.path().join("test.db").display());
    let (app, server) = spawn_app(&url, 16, options).await;
    let package = small_package("limits");
    app.state.store.import(&package).await.unwrap();
    app.state
        .store
        .set_status("limits", diaphane_server::store::StudyStatus::Open)
        .await
        .unwrap();
    Live {
        app,
        addr: server.addr,
        _server: server,
        _db: db,
    }
}

/// A connection to `server` from the loopback address `source`.
async fn connect_from(source: &str, server: SocketAddr) -> TcpStream {
    let socket = TcpSocket::new_v4().unwrap();
    socket.bind(format!("{source}:0").parse().unwrap()).unwrap();
    socket.connect(server).await.unwrap()
}

/// Reads one response (head and `Content-Length` body); its status, or None when the
/// connection closed first.
async fn status(stream: &mut TcpStream) -> Option<u16> {
    let mut head = Vec::new();
    let mut byte = [0u8; 1];
    while !head.ends_with(b"\r\n\r\n") {
        match tokio::time::timeout(PATIENCE, stream.read(&mut byte)).await {
            Ok(Ok(1)) => head.push(byte[0]),
            Ok(_) => return None,
            Err(_) => panic!("no response in {PATIENCE:?}: {}", String::from_utf8_lossy(&head)),
        }
    }
    let head = String::from_utf8_lossy(&head).to_string();
    let code = head.split(' ').nth(1).and_then(|c| c.parse().ok());
    assert!(code.is_some(), "a status line: {head}");
    // The body too, so that the next response on the connection starts at its head.
    let length: usize = head
        .lines()
        .find_map(|l| {
            l.to_ascii_lowercase()
                .strip_prefix("content-length:")
                .map(|v| v.trim().to_string())
        })
        .and_then(|v| v.parse().ok())
        .unwrap_or(0);
    let mut body = vec![0u8; length];
    tokio::time::timeout(PATIENCE, stream.read_exact(&mut body))
        .await
        .expect("the body in time")
        .expect("the whole body");
    code
}

/// Reads until the server closes the connection; true when it did within [`PATIENCE`].
async fn closed(stream: &mut TcpStream) -> bool {
    let mut sink = [0u8; 4096];
    loop {
        match tokio::time::timeout(PATIENCE, stream.read(&mut sink)).await {
            Ok(Ok(0)) | Ok(Err(_)) => return true,
            Ok(Ok(_)) => continue,
            Err(_) => return false,
        }
    }
}

async fn get(stream: &mut TcpStream, path: &str, extra: &str) -> Option<u16> {
    let request = format!("GET {path} HTTP/1.1\r\nHost: test\r\n{extra}\r\n");
    stream.write_all(request.as_bytes()).await.unwrap();
    status(stream).await
}

/// Sends a trial post's headers and the start of its body, then nothing: the request
/// is in flight until the body timeout answers it.
async fn stalled_post(source: &str, server: SocketAddr, token: &str, extra: &str) -> TcpStream {
    let mut stream = connect_from(source, server).await;
    let request = format!(
        "POST /api/p/{token}/trials HTTP/1.1\r\nHost: test\r\nContent-Type: application/json\r\n\
         Content-Length: 400\r\n{extra}\r\n{{\"key\": "
    );
    stream.write_all(request.as_bytes()).await.unwrap();
    stream
}

async fn until_held(app: &TestApp, ip: &str, n: usize) {
    let ip: IpAddr = ip.parse().unwrap();
    let deadline = tokio::time::Instant::now() + PATIENCE;
    while app.state.in_flight.held(ip) < n {
        assert!(tokio::time::Instant::now() < deadline, "{ip} never held {n} requests");
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
}

fn options(limits: Limits, trust_forwarded_for: bool) -> ServerOptions {
    ServerOptions {
        limits,
        trust_forwarded_for,
        ..ServerOptions::default()
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn unfinished_headers_and_idle_connections_are_closed() {
    let server = live(options(short_limits(), false)).await;
    // Headers that never end.
    let mut unfinished = connect_from("127.0.0.1", server.addr).await;
    unfinished
        .write_all(b"GET /healthz HTTP/1.1\r\nHost: test\r\n")
        .await
        .unwrap();
    // A connection that says nothing at all.
    let mut silent = connect_from("127.0.0.1", server.addr).await;
    // A keep-alive connection that was answered once and then left idle.
    let mut idle = connect_from("127.0.0.1", server.addr).await;
    assert_eq!(get(&mut idle, "/healthz", "").await, Some(200));
    for (what, stream) in [
        ("unfinished headers", &mut unfinished),
        ("silent", &mut silent),
        ("idle", &mut idle),
    ] {
        assert!(
            closed(stream).await,
            "the {what} connection is closed by the header timeout"
        );
    }
    // The server is still there for the next client.
    let mut next = connect_from("127.0.0.1", server.addr).await;
    assert_eq!(get(&mut next, "/healthz", "").await, Some(200));
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn a_stalled_body_is_answered_408_and_frees_its_place() {
    let server = live(options(short_limits(), false)).await;
    let token = server.app.registered("limits", "").await;
    let mut stalled = stalled_post("127.0.0.1", server.addr, &token, "").await;
    until_held(&server.app, "127.0.0.1", 1).await;
    assert_eq!(status(&mut stalled).await, Some(408));
    until_held(&server.app, "127.0.0.1", 0).await;
    // The dashboard's login (a route without the dashboard's guard) answers the same.
    let mut login = connect_from("127.0.0.1", server.addr).await;
    login
        .write_all(
            b"POST /admin/login HTTP/1.1\r\nHost: test\r\nContent-Type: application/x-www-form-urlencoded\r\n\
              Content-Length: 100\r\n\r\nemail=a",
        )
        .await
        .unwrap();
    assert_eq!(status(&mut login).await, Some(408));
    // Nothing was stored from the half body.
    let progress = server.app.get(&format!("/api/p/{token}")).await.json();
    assert_eq!(progress["answered"], serde_json::json!([]), "{progress}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn one_client_cannot_take_the_requests_of_everyone() {
    let limits = short_limits();
    let server = live(options(limits.clone(), false)).await;
    let token = server.app.registered("limits", "").await;
    // The attacker fills its own share.
    let mut attacker = Vec::new();
    for _ in 0..limits.in_flight_per_client {
        attacker.push(stalled_post("127.0.0.1", server.addr, &token, "").await);
    }
    until_held(&server.app, "127.0.0.1", limits.in_flight_per_client).await;
    // One more of its requests is refused at once; another client is served.
    let mut more = connect_from("127.0.0.1", server.addr).await;
    assert_eq!(get(&mut more, "/healthz", "").await, Some(503));
    let mut victim = connect_from("127.0.0.2", server.addr).await;
    assert_eq!(get(&mut victim, "/healthz", "").await, Some(200));

    // Two clients together reach the global limit: a third is refused until the body
    // timeout frees their places.
    for _ in 0..limits.in_flight - limits.in_flight_per_client {
        attacker.push(stalled_post("127.0.0.2", server.addr, &token, "").await);
    }
    until_held(&server.app, "127.0.0.2", limits.in_flight - limits.in_flight_per_client).await;
    let mut third = connect_from("127.0.0.3", server.addr).await;
    assert_eq!(get(&mut third, "/healthz", "").await, Some(503));
    for stream in &mut attacker {
        assert_eq!(status(stream).await, Some(408));
    }
    until_held(&server.app, "127.0.0.1", 0).await;
    until_held(&server.app, "127.0.0.2", 0).await;
    let mut fourth = connect_from("127.0.0.3", server.addr).await;
    assert_eq!(get(&mut fourth, "/healthz", "").await, Some(200));
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn one_address_cannot_open_unbounded_connections() {
    let limits = Limits {
        header_read: Duration::from_secs(3),
        ..short_limits()
    };
    let server = live(options(limits.clone(), false)).await;
    let mut open = Vec::new();
    for _ in 0..limits.connections_per_client {
        open.push(connect_from("127.0.0.4", server.addr).await);
    }
    // The next one gets one 503 and is closed.
    let mut over = connect_from("127.0.0.4", server.addr).await;
    assert_eq!(get(&mut over, "/healthz", "").await, Some(503));
    assert!(closed(&mut over).await, "the connection over the cap is closed");
    // Another address is not affected.
    let mut other = connect_from("127.0.0.5", server.addr).await;
    assert_eq!(get(&mut other, "/healthz", "").await, Some(200));
    // When the silent ones time out, the address may connect again.
    for stream in &mut open {
        assert!(closed(stream).await);
    }
    // (The server forgets a connection just after closing it: a moment's retry.)
    let deadline = tokio::time::Instant::now() + PATIENCE;
    loop {
        let mut again = connect_from("127.0.0.4", server.addr).await;
        match get(&mut again, "/healthz", "").await {
            Some(200) => break,
            other => assert!(tokio::time::Instant::now() < deadline, "still refused: {other:?}"),
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn the_server_caps_its_connections_over_all_addresses() {
    let limits = Limits {
        header_read: Duration::from_secs(3),
        connections: 4,
        ..short_limits()
    };
    let server = live(options(limits.clone(), false)).await;
    let mut open = Vec::new();
    for i in 0..limits.connections {
        open.push(connect_from(&format!("127.0.1.{}", i + 1), server.addr).await);
    }
    let mut over = connect_from("127.0.1.200", server.addr).await;
    assert_eq!(get(&mut over, "/healthz", "").await, Some(503));
    assert!(closed(&mut over).await);
    // One of them is served meanwhile.
    assert_eq!(get(&mut open[0], "/healthz", "").await, Some(200));
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn a_body_that_trickles_is_cut_at_its_deadline() {
    let limits = Limits {
        body_read: Duration::from_secs(2),
        body_total: Duration::from_secs(3),
        ..short_limits()
    };
    let server = live(options(limits, false)).await;
    let token = server.app.registered("limits", "").await;
    let mut stream = stalled_post("127.0.0.1", server.addr, &token, "").await;
    // A byte every half second: never a pause the per-frame timeout sees.
    let answer = tokio::time::timeout(PATIENCE, async {
        let mut byte = [0u8; 1];
        loop {
            tokio::select! {
                read = stream.read(&mut byte) => break read.map(|n| (n, byte[0])),
                _ = tokio::time::sleep(Duration::from_millis(500)) => {
                    if stream.write_all(b" ").await.is_err() {
                        break Ok((0, 0));
                    }
                }
            }
        }
    })
    .await
    .expect("the server answers before the client gives up");
    // The answer's first byte arrived; the rest is a 408.
    let (n, first) = answer.unwrap();
    assert_eq!((n, first), (1, b'H'));
    let mut rest = [0u8; 11];
    stream.read_exact(&mut rest).await.unwrap();
    assert_eq!(&rest, b"TTP/1.1 408");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn behind_a_trusted_proxy_the_forwarded_address_is_the_client() {
    let limits = Limits {
        connections_per_client: 2,
        in_flight_per_client: 2,
        ..short_limits()
    };
    let server = live(options(limits.clone(), true)).await;
    let token = server.app.registered("limits", "").await;
    // Every connection comes from the proxy's address: no cap on its connections.
    let mut proxy = Vec::new();
    for _ in 0..limits.connections_per_client + 2 {
        let mut stream = connect_from("127.0.0.1", server.addr).await;
        assert_eq!(
            get(&mut stream, "/healthz", "X-Forwarded-For: 10.0.0.9\r\n").await,
            Some(200)
        );
        proxy.push(stream);
    }
    // One forwarded client fills its share of requests; it is refused, another is not.
    let mut stalled = Vec::new();
    for _ in 0..limits.in_flight_per_client {
        stalled.push(stalled_post("127.0.0.1", server.addr, &token, "X-Forwarded-For: 10.0.0.1\r\n").await);
    }
    until_held(&server.app, "10.0.0.1", limits.in_flight_per_client).await;
    assert_eq!(server.app.state.in_flight.held("127.0.0.1".parse().unwrap()), 0);
    let mut same = connect_from("127.0.0.1", server.addr).await;
    assert_eq!(
        get(&mut same, "/healthz", "X-Forwarded-For: 10.0.0.1\r\n").await,
        Some(503)
    );
    let mut other = connect_from("127.0.0.1", server.addr).await;
    assert_eq!(
        get(&mut other, "/healthz", "X-Forwarded-For: 10.0.0.2\r\n").await,
        Some(200)
    );
    for stream in &mut stalled {
        assert_eq!(status(stream).await, Some(408));
    }
}

/// A client that pipelines requests and never reads their answers is cut off once it has
/// read nothing for `write_stall`, and its connection closed: hyper alone would keep
/// writing into a full socket for ever. Another client is served meanwhile.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_client_that_never_reads_is_cut_off() {
    let limits = short_limits();
    let server = live(options(limits.clone(), false)).await;
    let socket = TcpSocket::new_v4().unwrap();
    socket.set_recv_buffer_size(4096).unwrap();
    socket.bind("127.0.0.9:0".parse().unwrap()).unwrap();
    let stream = socket.connect(server.addr).await.unwrap();
    let (mut reader, mut writer) = stream.into_split();
    // 2,000 GETs of the page's main script, pipelined: tens of MB of answers.
    let requests = "GET /static/main.js HTTP/1.1\r\nHost: test\r\n\r\n".repeat(2000);
    tokio::spawn(async move {
        let _ = writer.write_all(requests.as_bytes()).await;
        // Kept open: the client neither reads nor leaves.
        tokio::time::sleep(PATIENCE * 2).await;
        drop(writer);
    });
    tokio::time::sleep(limits.write_stall + Duration::from_secs(2)).await;
    let mut other = connect_from("127.0.0.10", server.addr).await;
    assert_eq!(
        get(&mut other, "/healthz", "").await,
        Some(200),
        "another client is served"
    );
    // What was written before the stall is still there to read, then the end.
    let mut sink = vec![0u8; 64 * 1024];
    let mut read = 0usize;
    let ended = loop {
        match tokio::time::timeout(PATIENCE, reader.read(&mut sink)).await {
            Ok(Ok(0)) | Ok(Err(_)) => break true,
            Ok(Ok(n)) => read += n,
            Err(_) => break false,
        }
    };
    assert!(ended, "the connection was not closed");
    let script = include_str!("../../../web/static/main.js").len();
    assert!(
        read < 2000 * script / 2,
        "cut off after {read} bytes, not served in full"
    );
}
