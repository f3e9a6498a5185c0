//! A study server in-process, driven through its router with `oneshot` (axum's
//! `examples/testing`): one harness for the participant, dashboard and fuzz tests.

use std::sync::Arc;

use axum::body::Body;
use axum::http::{HeaderMap, Request, StatusCode, header};
use diaphane_renderer::{EngineChoice, ModelRoot};
use diaphane_server::http::{AppState, ServerOptions, router};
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

    /// The status with the body as JSON, for a `let (status, body) = …`.
    pub fn status_and_json(&self) -> (StatusCode, Value) {
        (self.status, self.json())
    }
}

impl TestApp {
    /// A server on the database at `url` with a render queue of `queue` jobs.
    pub async fn at(url: &str, queue: usize) -> TestApp {
        TestApp::with_options(url, queue, ServerOptions::default()).await
    }

    /// [`TestApp::at`], deployed as `options` say (limits, proxy, cookies).
    pub async fn with_options(url: &str, queue: usize, options: ServerOptions) -> TestApp {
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
            state: AppState::with_options(store, models, worker, options),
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

    /// A JSON post from the client address `from` (what the per-address limits count).
    pub async fn post_json_from(&self, uri: &str, body: &Value, from: [u8; 4]) -> Reply {
        let mut req = Request::post(uri)
            .header(header::CONTENT_TYPE, "application/json")
            .body(Body::from(body.to_string()))
            .expect("a request");
        req.extensions_mut()
            .insert(axum::extract::ConnectInfo(std::net::SocketAddr::from((from, 40_000))));
        self.send(req).await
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

impl TestApp {
    /// An experimenter account whose password is `"{email} password"`.
    pub async fn account(&self, email: &str, admin: bool) {
        let hash = diaphane_server::auth::hash_password(&format!("{email} password")).expect("a password hashes");
        self.state
            .store
            .create_experimenter(email, &hash, admin)
            .await
            .expect("the account is created");
    }

    /// Logs `email` in as a browser would (the login page's cookie and token, then the
    /// form), checking the cookies' attributes; the browser holds the session and the
    /// CSRF token of its pages.
    pub async fn login(&self, email: &str) -> Browser {
        let page = self.get("/admin/login").await;
        assert_eq!(page.status, StatusCode::OK);
        let login_cookie = set_cookie(&page.headers, "diaphane_login").expect("a login cookie");
        assert!(login_cookie.contains("HttpOnly") && login_cookie.contains("SameSite=Strict"));
        let anonymous = Browser {
            cookie: login_cookie.split(';').next().unwrap_or_default().to_string(),
            csrf: String::new(),
        };
        let r = anonymous
            .post_raw(
                self,
                "/admin/login",
                &[
                    ("csrf", &hidden(&page.text(), "csrf")),
                    ("email", &email.to_uppercase()),
                    ("password", &format!("{email} password")),
                    ("next", "/admin"),
                ],
            )
            .await;
        assert_eq!(r.status, StatusCode::SEE_OTHER, "{}", r.text());
        let session = set_cookie(&r.headers, "diaphane_admin").expect("a session cookie");
        assert!(session.contains("HttpOnly") && session.contains("SameSite=Strict") && session.contains("Path=/admin"));
        let mut b = Browser {
            cookie: session.split(';').next().unwrap_or_default().to_string(),
            csrf: String::new(),
        };
        let home = b.get(self, "/admin").await;
        assert_eq!(home.status, StatusCode::OK, "{}", home.text());
        b.csrf = hidden(&home.text(), "csrf");
        b
    }
}

impl TestApp {
    /// A participant through the study link `/s/{slug}?{query}` as the page joins: the
    /// GET shows the consent screen and creates nobody, "I agree" posts the link's ids
    /// (`POST /api/s/{slug}/join`). Their token (consented, not registered).
    pub async fn joined(&self, slug: &str, query: &str) -> String {
        let page = self.get(&format!("/s/{slug}?{query}")).await;
        assert_eq!(page.status, StatusCode::OK, "{}", page.text());
        if let Some(token) = try_token_of(&page.text()) {
            // Resumed by the link's panel id.
            return token;
        }
        let r = self.post_json(&format!("/api/s/{slug}/join"), &link_ids(query)).await;
        assert_eq!(r.status, StatusCode::OK, "{}", r.text());
        r.json()["token"].as_str().expect("a token").to_string()
    }

    /// A participant through the study link `/s/{slug}?{query}`, consented and
    /// registered: their token.
    pub async fn registered(&self, slug: &str, query: &str) -> String {
        let token = self.joined(slug, query).await;
        let r = self
            .post_json(
                &format!("/api/p/{token}/register"),
                &serde_json::json!({"age": 30, "gender": "female"}),
            )
            .await;
        assert_eq!(r.status, StatusCode::NO_CONTENT, "{}", r.text());
        token
    }
}

/// The participant's token in the study page.
pub fn token_of(html: &str) -> String {
    try_token_of(html).expect("the page carries a participant's token")
}

/// The participant's token in the study page, if it carries one (a page for someone
/// who has not agreed yet carries none).
pub fn try_token_of(html: &str) -> Option<String> {
    let at = html.find("data-token=\"")? + 12;
    let token = html[at..].split('"').next()?;
    (token.len() == 32 && token.bytes().all(|b| b.is_ascii_hexdigit())).then(|| token.to_string())
}

/// A study link's query (`PROLIFIC_PID=…&pid=…`) as the page posts it with the consent.
pub fn link_ids(query: &str) -> Value {
    Value::Object(
        form_urlencoded::parse(query.as_bytes())
            .map(|(k, v)| (k.into_owned(), Value::String(v.into_owned())))
            .collect(),
    )
}

/// The value of the hidden form field `name` in a page.
pub fn hidden(html: &str, name: &str) -> String {
    let marker = format!("name=\"{name}\" value=\"");
    let at = html
        .find(&marker)
        .unwrap_or_else(|| panic!("no {name} field in {html}"))
        + marker.len();
    html[at..].split('"').next().unwrap_or_default().to_string()
}

/// The `Set-Cookie` header that sets `name`.
pub fn set_cookie(headers: &HeaderMap, name: &str) -> Option<String> {
    headers
        .get_all(header::SET_COOKIE)
        .iter()
        .filter_map(|v| v.to_str().ok())
        .find(|v| v.starts_with(&format!("{name}=")))
        .map(str::to_string)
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

    /// A multipart upload of one file (`field`, named `filename`) with the session's
    /// CSRF token, as the dashboard's upload form sends it.
    pub async fn upload(&self, app: &TestApp, uri: &str, field: &str, filename: &str, file: &[u8]) -> Reply {
        app.send(self.upload_request(uri, field, filename, file)).await
    }

    /// The request [`Browser::upload`] sends.
    pub fn upload_request(&self, uri: &str, field: &str, filename: &str, file: &[u8]) -> Request<Body> {
        let boundary = "diaphane-test-boundary-7d1f";
        let mut body = format!(
            "--{boundary}\r\nContent-Disposition: form-data; name=\"csrf\"\r\n\r\n{}\r\n--{boundary}\r\n\
             Content-Disposition: form-data; name=\"{field}\"; filename=\"{filename}\"\r\n\
             Content-Type: application/json\r\n\r\n",
            self.csrf
        )
        .into_bytes();
        body.extend_from_slice(file);
        body.extend_from_slice(format!("\r\n--{boundary}--\r\n").as_bytes());
        Request::post(uri)
            .header(header::COOKIE, &self.cookie)
            .header(
                header::CONTENT_TYPE,
                format!("multipart/form-data; boundary={boundary}"),
            )
            .body(Body::from(body))
            .expect("a request")
    }

    /// The bytes of the multipart body around a file of `file_len` bytes
    /// ([`Browser::upload_request`]'s overhead), to size an upload exactly.
    pub fn upload_overhead(&self, field: &str, filename: &str) -> usize {
        let r = self.upload_request("/", field, filename, b"");
        let (_, body) = r.into_parts();
        http_body::Body::size_hint(&body).exact().expect("a full body") as usize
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

    /// A JSON post (the studio's) with the session's CSRF token as its `csrf` member.
    pub async fn post_json(&self, app: &TestApp, uri: &str, body: &Value) -> Reply {
        let mut body = body.clone();
        body["csrf"] = Value::String(self.csrf.clone());
        let mut r = Request::post(uri).header(header::CONTENT_TYPE, "application/json");
        if !self.cookie.is_empty() {
            r = r.header(header::COOKIE, &self.cookie);
        }
        app.send(r.body(Body::from(body.to_string())).expect("a request")).await
    }
}
