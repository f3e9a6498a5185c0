//! A study server in-process, driven through its router with `oneshot` (axum's
//! `examples/testing`): one harness for the participant, dashboard and fuzz tests.

use std::sync::Arc;

use axum::body::Body;
use axum::http::{HeaderMap, Request, StatusCode, header};
use diaphane_renderer::{EngineChoice, ModelRoot};
use diaphane_server::http::{AppState, router};
use diaphane_server::store::Store;
use diaphane_server::worker::RenderWorker;
use http_body_util::BodyExt;
use serde_json::Value;
use tower::ServiceExt;

use crate::packages::{ensure_models, repo};

/// The app state of a server on the database at `url`, rendering on the CPU reference
/// into a cache of its own.
pub struct TestApp {
    pub state: Arc<AppState>,
    pub url: String,
    _cache: tempfile::TempDir,
}

/// A response, read whole.
pub struct Reply {
    pub status: StatusCode,
    pub headers: HeaderMap,
    pub bytes: Vec<u8>,
}

impl Reply {
    pub fn text(&self) -> String {
        String::from_utf8_lossy(&self.bytes).into_owned()
    }

    /// The body as JSON; `null` when it is not JSON.
    pub fn json(&self) -> Value {
        serde_json::from_slice(&self.bytes).unwrap_or(Value::Null)
    }
}

impl TestApp {
    /// A server on the database at `url` with a render queue of `queue` jobs.
    pub async fn at(url: &str, queue: usize) -> TestApp {
        ensure_models();
        let store = Store::open(url).await.expect("the test database opens");
        let cache = tempfile::tempdir().expect("a temporary directory");
        let models = Arc::new(ModelRoot::new(repo()));
        let worker = RenderWorker::start(
            models.clone(),
            cache.path().to_path_buf(),
            queue,
            EngineChoice::Reference,
        )
        .expect("the render worker starts");
        TestApp {
            state: AppState::new(store, models, worker),
            url: url.to_string(),
            _cache: cache,
        }
    }

    pub async fn send(&self, req: Request<Body>) -> Reply {
        let r = router(self.state.clone())
            .oneshot(req)
            .await
            .expect("the router answers");
        let (parts, body) = r.into_parts();
        Reply {
            status: parts.status,
            headers: parts.headers,
            bytes: body.collect().await.expect("the body is read").to_bytes().to_vec(),
        }
    }

    pub async fn get(&self, uri: &str) -> Reply {
        self.send(Request::get(uri).body(Body::empty()).expect("a request"))
            .await
    }

    pub async fn post_json(&self, uri: &str, body: &Value) -> Reply {
        self.post_bytes(uri, body.to_string().into_bytes()).await
    }

    /// A JSON post of any bytes (the fuzz tests mutate valid bodies).
    pub async fn post_bytes(&self, uri: &str, body: Vec<u8>) -> Reply {
        self.send(
            Request::post(uri)
                .header(header::CONTENT_TYPE, "application/json")
                .body(Body::from(body))
                .expect("a request"),
        )
        .await
    }
}

/// Percent-encodes a form field (`application/x-www-form-urlencoded`).
pub fn form_encode(fields: &[(&str, &str)]) -> String {
    fields
        .iter()
        .map(|(k, v)| {
            format!(
                "{}={}",
                diaphane_server::http::admin::percent_encode(k),
                diaphane_server::http::admin::percent_encode(v)
            )
        })
        .collect::<Vec<_>>()
        .join("&")
}

/// A browser of the dashboard: its session cookie and the CSRF token its pages carry.
#[derive(Clone, Default)]
pub struct Browser {
    pub cookie: String,
    pub csrf: String,
}

impl Browser {
    pub async fn get(&self, app: &TestApp, uri: &str) -> Reply {
        let mut r = Request::get(uri);
        if !self.cookie.is_empty() {
            r = r.header(header::COOKIE, &self.cookie);
        }
        app.send(r.body(Body::empty()).expect("a request")).await
    }

    /// A form post with the session's CSRF token added.
    pub async fn post(&self, app: &TestApp, uri: &str, fields: &[(&str, &str)]) -> Reply {
        let mut all: Vec<(&str, &str)> = vec![("csrf", self.csrf.as_str())];
        all.extend_from_slice(fields);
        self.post_raw(app, uri, &all).await
    }

    /// A form post of exactly `fields`.
    pub async fn post_raw(&self, app: &TestApp, uri: &str, fields: &[(&str, &str)]) -> Reply {
        let mut r = Request::post(uri).header(header::CONTENT_TYPE, "application/x-www-form-urlencoded");
        if !self.cookie.is_empty() {
            r = r.header(header::COOKIE, &self.cookie);
        }
        app.send(r.body(Body::from(form_encode(fields))).expect("a request"))
            .await
    }
}
