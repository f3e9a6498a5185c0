//! A study server on a TCP port of its own, through the production accept loop
//! (`serve_on`): what browser, connection-limit and slow-client tests talk to. It can
//! be stopped (every connection dropped at once, as a crash would) and started again on
//! the same port.

use std::sync::Arc;
use std::time::{Duration, Instant};

use diaphane_server::http::{AppState, serve_on};

use crate::app::TestApp;

pub struct LiveServer {
    pub state: Arc<AppState>,
    pub addr: std::net::SocketAddr,
    task: Option<tokio::task::JoinHandle<()>>,
}

impl LiveServer {
    /// Serves `state` on a free loopback port.
    pub async fn start(state: Arc<AppState>) -> LiveServer {
        let listener = tokio::net::TcpListener::bind("127.0.0.1:0")
            .await
            .expect("a loopback port");
        let addr = listener.local_addr().expect("a bound address");
        let mut server = LiveServer {
            state,
            addr,
            task: None,
        };
        server.serve(listener);
        server
    }

    fn serve(&mut self, listener: tokio::net::TcpListener) {
        let state = self.state.clone();
        self.task = Some(tokio::spawn(async move {
            serve_on(listener, state, std::future::pending())
                .await
                .expect("the accept loop runs");
        }));
    }

    /// `http://127.0.0.1:PORT`.
    pub fn base(&self) -> String {
        format!("http://{}", self.addr)
    }

    /// Drops the listener and every open connection (the accept loop's tasks go with it).
    pub async fn stop(&mut self) {
        if let Some(t) = self.task.take() {
            t.abort();
            let _ = t.await;
        }
    }

    /// Serves again on the same port, once the system has let it go (10 s at most).
    pub async fn restart(&mut self) {
        let deadline = Instant::now() + Duration::from_secs(10);
        let listener = loop {
            match tokio::net::TcpListener::bind(self.addr).await {
                Ok(l) => break l,
                Err(e) => {
                    assert!(Instant::now() < deadline, "the port did not come free: {e}");
                    tokio::time::sleep(Duration::from_millis(50)).await;
                }
            }
        };
        self.serve(listener);
    }
}

impl Drop for LiveServer {
    fn drop(&mut self) {
        if let Some(t) = self.task.take() {
            t.abort();
        }
    }
}

/// A study server on the database at `url` (either backend; the CPU reference renders)
/// and on a port of its own: the in-process app, to set up and inspect, and its live
/// server, to connect to.
pub async fn spawn_app(
    url: &str,
    queue: usize,
    options: diaphane_server::http::ServerOptions,
) -> (TestApp, LiveServer) {
    let app = TestApp::with_options(url, queue, options).await;
    let server = LiveServer::start(app.state.clone()).await;
    (app, server)
}
