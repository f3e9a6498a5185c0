//! The experimenters' dashboard: server-rendered pages that work without JavaScript.
//!
//! Every route is declared once in [`routes`] with what it needs ([`Need`]); the router
//! is built from that table and each route gets the guard of its need, so no route can
//! be added without one (and the tests walk the same table). The guard finds the login
//! session from its cookie, the study from `{slug}` and the experimenter's role on it,
//! checks the CSRF token of every state-changing request, and hands the handler an
//! [`Access`]. Anonymous: GET → 303 to the login page, anything else → 401. Wrong role
//! → 403.

mod accounts;
mod downloads;
mod models;
mod pilots;
mod quality;
mod results;
mod rights;
mod studies;
pub mod studio;
pub mod uploads;

use std::sync::Arc;

use askama::Template;
use axum::Router;
use axum::body::{Body, Bytes};
use axum::extract::{FromRequestParts, Request, State};
use axum::http::{HeaderMap, HeaderValue, Method, StatusCode, header};
use axum::middleware::Next;
use axum::response::{Html, IntoResponse, Redirect, Response};
use axum::routing::{MethodRouter, get, post};

pub use super::cookie;
use super::{ApiError, AppState};
use crate::store::{Role, Session, StoreError, Study, unix_now};

/// The session cookie (scoped to the dashboard's paths).
pub const SESSION_COOKIE: &str = "diaphane_admin";
/// The login form's double-submit token (a login form has no session to bind to).
pub const LOGIN_COOKIE: &str = "diaphane_login";

/// Largest form body; a study package upload may be larger.
pub const FORM_LIMIT: usize = 256 * 1024;
pub const UPLOAD_LIMIT: usize = 32 * 1024 * 1024;

/// What a route requires of whoever calls it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Need {
    /// The login page itself.
    Anyone,
    /// Any logged-in experimenter.
    Login,
    /// An administrator.
    Admin,
    /// A role on the study in the path (administrators count as owners).
    Member,
    Owner,
}

/// One row of the dashboard's route table.
#[derive(Clone, Debug)]
pub struct AdminRoute {
    pub method: Method,
    pub path: &'static str,
    pub need: Need,
    pub body_limit: usize,
    /// The handler reads the body itself, as it arrives, and checks its CSRF token
    /// (the model upload: up to 64 MiB streamed to a file, never held whole).
    pub streamed: bool,
}

/// What a route's request body may be, declared beside it in the route table.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BodyKind {
    /// A form or a JSON object, read whole: at most [`FORM_LIMIT`].
    Form,
    /// A study package, read whole: at most [`UPLOAD_LIMIT`].
    Package,
    /// A model file, read by the handler as it arrives and written to a file (never held
    /// whole): at most the model limit and a form's worth of fields.
    Streamed,
}

impl BodyKind {
    pub fn limit(self) -> usize {
        match self {
            BodyKind::Form => FORM_LIMIT,
            BodyKind::Package => UPLOAD_LIMIT,
            BodyKind::Streamed => crate::models::MAX_MODEL_BYTES as usize + FORM_LIMIT,
        }
    }
}

/// A route whose body is a form ([`BodyKind::Form`]).
fn route(
    method: Method,
    path: &'static str,
    need: Need,
    handler: MethodRouter<Arc<AppState>>,
) -> (AdminRoute, MethodRouter<Arc<AppState>>) {
    route_with(method, path, need, BodyKind::Form, handler)
}

fn route_with(
    method: Method,
    path: &'static str,
    need: Need,
    body: BodyKind,
    handler: MethodRouter<Arc<AppState>>,
) -> (AdminRoute, MethodRouter<Arc<AppState>>) {
    (
        AdminRoute {
            method,
            path,
            need,
            body_limit: body.limit(),
            streamed: body == BodyKind::Streamed,
        },
        handler,
    )
}

/// Every dashboard route, with its need and handler.
fn routes() -> Vec<(AdminRoute, MethodRouter<Arc<AppState>>)> {
    use Need::*;
    let (g, p) = (Method::GET, Method::POST);
    vec![
        route(g.clone(), "/admin/login", Anyone, get(accounts::login_page)),
        route(p.clone(), "/admin/login", Anyone, post(accounts::login)),
        route(p.clone(), "/admin/logout", Login, post(accounts::logout)),
        route(g.clone(), "/admin", Login, get(studies::list)),
        route_with(
            p.clone(),
            "/admin/studies",
            Login,
            BodyKind::Package,
            post(studies::upload),
        ),
        route(p.clone(), "/admin/studies/generate", Login, post(studies::generate)),
        route(g.clone(), "/admin/uploads/{id}", Login, get(uploads::job)),
        route(g.clone(), "/admin/studio", Login, get(studio::page)),
        route(p.clone(), "/admin/studio/frame", Login, post(studio::frame)),
        route(p.clone(), "/admin/studio/methods", Login, post(studio::save)),
        route(p.clone(), "/admin/studio/accuracy", Login, post(studio::accuracy)),
        route(p.clone(), "/admin/studio/pick", Login, post(studio::pick)),
        route(p.clone(), "/admin/studio/export", Login, post(studio::export)),
        route(g.clone(), "/admin/studio/meshes", Login, get(studio::meshes)),
        route(g.clone(), "/admin/studio/methods/{id}", Login, get(studio::saved)),
        route(
            g.clone(),
            "/admin/studio/methods/{id}/thumbnail.png",
            Login,
            get(studies::saved_thumbnail),
        ),
        route(
            g.clone(),
            "/admin/methods/preset/{name}/thumbnail.png",
            Login,
            get(studies::preset_thumbnail),
        ),
        route(
            p.clone(),
            "/admin/studio/methods/{id}/share",
            Login,
            post(studio::share),
        ),
        route(
            p.clone(),
            "/admin/studio/methods/{id}/unshare",
            Login,
            post(studio::unshare),
        ),
        route(p.clone(), "/admin/studio/states", Login, post(studio::save_state)),
        route(g.clone(), "/admin/studio/states/{id}", Login, get(studio::state_of)),
        route(g.clone(), "/admin/models", Login, get(models::page)),
        route_with(
            p.clone(),
            "/admin/models",
            Login,
            BodyKind::Streamed,
            post(models::upload),
        ),
        route(p.clone(), "/admin/models/{id}/delete", Login, post(models::delete)),
        route(
            g.clone(),
            "/admin/models/{id}/thumbnail.png",
            Login,
            get(models::thumbnail),
        ),
        route(g.clone(), "/admin/accounts", Admin, get(accounts::accounts_page)),
        route(p.clone(), "/admin/accounts", Admin, post(accounts::create_account)),
        route(g.clone(), "/admin/studies/{slug}", Member, get(studies::overview)),
        route(
            p.clone(),
            "/admin/studies/{slug}/settings",
            Owner,
            post(studies::settings),
        ),
        route(
            g.clone(),
            "/admin/studies/{slug}/status",
            Owner,
            get(studies::confirm_status),
        ),
        route(p.clone(), "/admin/studies/{slug}/status", Owner, post(studies::status)),
        route(
            g.clone(),
            "/admin/studies/{slug}/delete",
            Owner,
            get(studies::confirm_delete),
        ),
        route(p.clone(), "/admin/studies/{slug}/delete", Owner, post(studies::delete)),
        route(p.clone(), "/admin/studies/{slug}/pilot", Owner, post(pilots::start)),
        route(g.clone(), "/admin/studies/{slug}/erase", Owner, get(rights::page)),
        route(p.clone(), "/admin/studies/{slug}/erase", Owner, post(rights::erase)),
        route(
            g.clone(),
            "/admin/studies/{slug}/consents",
            Member,
            get(rights::consents),
        ),
        route(
            p.clone(),
            "/admin/studies/{slug}/participants/{id}/delete-pilot",
            Owner,
            post(pilots::delete),
        ),
        route(
            p.clone(),
            "/admin/studies/{slug}/members",
            Owner,
            post(studies::members),
        ),
        route(
            p.clone(),
            "/admin/studies/{slug}/participants/{id}/exclusion",
            Owner,
            post(studies::exclusion),
        ),
        route(
            g.clone(),
            "/admin/studies/{slug}/previews",
            Member,
            get(studies::previews),
        ),
        route(
            g.clone(),
            "/admin/studies/{slug}/preview/{scene}/{method}",
            Member,
            get(studies::preview_image),
        ),
        route(
            g.clone(),
            "/admin/studies/{slug}/preview/{scene}/{method}/budgets",
            Member,
            get(studies::preview_budgets),
        ),
        route(g.clone(), "/admin/studies/{slug}/results", Member, get(results::page)),
        route(g.clone(), "/admin/studies/{slug}/quality", Member, get(quality::page)),
        route(
            p.clone(),
            "/admin/studies/{slug}/quality/rules",
            Owner,
            post(quality::save_rules),
        ),
        route(
            p.clone(),
            "/admin/studies/{slug}/quality/apply",
            Owner,
            post(quality::apply),
        ),
        route(
            g.clone(),
            "/admin/studies/{slug}/analysis.json",
            Member,
            get(results::json),
        ),
        route(
            g.clone(),
            "/admin/studies/{slug}/plots/{part}/{file}",
            Member,
            get(results::plot),
        ),
        route(
            g.clone(),
            "/admin/studies/{slug}/trials.csv",
            Member,
            get(downloads::trials_csv),
        ),
        route(
            g.clone(),
            "/admin/studies/{slug}/participants.csv",
            Member,
            get(downloads::participants_csv),
        ),
        route(
            g.clone(),
            "/admin/studies/{slug}/codebook.csv",
            Member,
            get(downloads::codebook_csv),
        ),
        route(g, "/admin/studies/{slug}/codebook", Member, get(downloads::codebook)),
    ]
}

/// The route table as data (for the tests that walk it).
pub fn route_table() -> Vec<AdminRoute> {
    routes().into_iter().map(|(r, _)| r).collect()
}

/// The dashboard's routes, each behind the guard of its need.
pub fn router(state: Arc<AppState>) -> Router<Arc<AppState>> {
    let mut router = Router::new();
    for (r, handler) in routes() {
        let guarded = handler
            .route_layer(axum::middleware::from_fn_with_state(state.clone(), {
                let r = r.clone();
                move |s: State<Arc<AppState>>, req: Request, next: Next| guard(s, r.clone(), req, next)
            }))
            .layer(axum::extract::DefaultBodyLimit::max(r.body_limit));
        let path = r.path;
        router = router.route(path, guarded);
    }
    router
}

/// Who is calling, and their standing on the study in the path (if any).
#[derive(Clone)]
pub struct Access {
    pub session: Session,
    pub study: Option<Study>,
    /// Administrators are owners of every study.
    pub role: Option<Role>,
}

impl Access {
    /// The study of the path (routes with `{slug}` always have one).
    pub fn study(&self) -> Result<&Study, HtmlError> {
        self.study
            .as_ref()
            .ok_or_else(|| HtmlError(ApiError::Internal("a study route without a study".into())))
    }

    pub fn is_owner(&self) -> bool {
        self.role == Some(Role::Owner)
    }
}

/// The live session of a request's cookie, if any.
pub async fn current_session(state: &AppState, headers: &HeaderMap) -> Result<Option<Session>, StoreError> {
    let Some(token) = cookie(headers, SESSION_COOKIE) else {
        return Ok(None);
    };
    if !crate::store::is_token(&token) {
        return Ok(None);
    }
    state.store.session(&crate::auth::token_hash(&token), unix_now()).await
}

async fn guard(State(state): State<Arc<AppState>>, route: AdminRoute, req: Request, next: Next) -> Response {
    match check(&state, route, req).await {
        Ok(req) => next.run(req).await,
        Err(response) => response,
    }
}

async fn check(state: &Arc<AppState>, route: AdminRoute, req: Request) -> Result<Request, Response> {
    if route.need == Need::Anyone {
        return Ok(req);
    }
    let session = current_session(state, req.headers())
        .await
        .map_err(|e| HtmlError::from(e).into_response())?;
    let Some(session) = session else {
        // HEAD answers as GET does (a link checker, a proxy's probe).
        return Err(if req.method() == Method::GET || req.method() == Method::HEAD {
            let next = req.uri().path_and_query().map(|p| p.as_str()).unwrap_or("/admin");
            Redirect::to(&format!("/admin/login?next={}", percent_encode(next))).into_response()
        } else {
            HtmlError(ApiError::Unauthorized("log in first".into())).into_response()
        });
    };
    let me = &session.experimenter;
    if route.need == Need::Admin && !me.is_admin {
        return Err(HtmlError(ApiError::Forbidden("only an administrator may do this".into())).into_response());
    }
    let (mut parts, body) = req.into_parts();
    let mut study = None;
    let mut role = None;
    if matches!(route.need, Need::Member | Need::Owner) {
        let params = axum::extract::RawPathParams::from_request_parts(&mut parts, state)
            .await
            .map_err(IntoResponse::into_response)?;
        let slug = params
            .iter()
            .find(|(k, _)| *k == "slug")
            .map(|(_, v)| v.to_string())
            .unwrap_or_default();
        let s = state
            .store
            .study(&slug)
            .await
            .map_err(|e| HtmlError::from(e).into_response())?;
        role = if me.is_admin {
            Some(Role::Owner)
        } else {
            state
                .store
                .role(s.id, me.id)
                .await
                .map_err(|e| HtmlError::from(e).into_response())?
        };
        let needed = if route.need == Need::Owner {
            Role::Owner
        } else {
            Role::Member
        };
        if role.is_none_or(|r| r < needed) {
            return Err(HtmlError(ApiError::Forbidden(format!(
                "you need to be {} of this study",
                if needed == Role::Owner { "an owner" } else { "a member" }
            )))
            .into_response());
        }
        study = Some(s);
    }
    // Every state-changing request carries the session's CSRF token in its form.
    let body = if route.streamed {
        // The handler checks the token of a multipart form before it reads the file;
        // anything else must carry it in its header.
        let multipart = parts
            .headers
            .get(header::CONTENT_TYPE)
            .and_then(|v| v.to_str().ok())
            .is_some_and(|t| t.starts_with("multipart/form-data"));
        let header_ok = parts
            .headers
            .get("x-csrf-token")
            .and_then(|v| v.to_str().ok())
            .is_some_and(|t| crate::auth::constant_time_eq(t, &session.csrf_token));
        if !multipart && !header_ok {
            return Err(HtmlError(ApiError::Forbidden(
                "the form's security token is missing or stale; reload the page and try again".into(),
            ))
            .into_response());
        }
        body
    } else if parts.method != Method::GET && parts.method != Method::HEAD {
        let bytes = axum::body::to_bytes(body, route.body_limit).await.map_err(|e| {
            let error = if crate::http::error::timed_out(&e) {
                crate::http::error::body_timed_out()
            } else if crate::http::error::over_length_limit(&e) {
                ApiError::TooLarge(format!("the request body is larger than {} bytes", route.body_limit))
            } else {
                // The connection broke, or the body's framing was wrong.
                ApiError::BadRequest(format!("the request body could not be read: {e}"))
            };
            HtmlError(error).into_response()
        })?;
        let content_type = parts
            .headers
            .get(header::CONTENT_TYPE)
            .and_then(|v| v.to_str().ok())
            .unwrap_or("")
            .to_string();
        let sent = csrf_field(&content_type, bytes.clone()).await;
        if !sent.is_some_and(|t| crate::auth::constant_time_eq(&t, &session.csrf_token)) {
            return Err(HtmlError(ApiError::Forbidden(
                "the form's security token is missing or stale; reload the page and try again".into(),
            ))
            .into_response());
        }
        if content_type.starts_with("application/x-www-form-urlencoded")
            && let Some(field) = crate::http::text::nul_in_form(&bytes)
        {
            return Err(HtmlError(ApiError::Invalid(format!(
                "the field {field:?} must not contain the NUL character"
            )))
            .into_response());
        }
        Body::from(bytes)
    } else {
        body
    };
    let mut req = Request::from_parts(parts, body);
    req.extensions_mut().insert(Access { session, study, role });
    Ok(req)
}

/// The `csrf` field of a URL-encoded or multipart form body, read from the body as
/// the route's own limit let it in (an extractor on a rebuilt request would apply
/// axum's default 2 MiB limit to an upload the route allows up to 32 MiB).
async fn csrf_field(content_type: &str, bytes: Bytes) -> Option<String> {
    if content_type.starts_with("application/x-www-form-urlencoded") {
        form_urlencoded::parse(&bytes)
            .find(|(k, _)| k == "csrf")
            .map(|(_, v)| v.into_owned())
    } else if content_type.starts_with("application/json") {
        // The studio's requests: the token is the object's `csrf` member.
        let v: serde_json::Value = serde_json::from_slice(&bytes).ok()?;
        v.get("csrf")?.as_str().map(str::to_string)
    } else if content_type.starts_with("multipart/form-data") {
        let boundary = multer::parse_boundary(content_type).ok()?;
        let stream = futures_util::stream::once(async move { Ok::<_, std::convert::Infallible>(bytes) });
        let mut form = multer::Multipart::new(stream, boundary);
        while let Ok(Some(field)) = form.next_field().await {
            if field.name() == Some("csrf") {
                return field.text().await.ok();
            }
        }
        None
    } else {
        None
    }
}

pub fn percent_encode(s: &str) -> String {
    s.bytes()
        .map(|b| match b {
            b'A'..=b'Z' | b'a'..=b'z' | b'0'..=b'9' | b'-' | b'_' | b'.' | b'~' | b'/' => (b as char).to_string(),
            _ => format!("%{b:02X}"),
        })
        .collect()
}

/// Where to go after logging in: only a dashboard path of this site (no open redirect).
pub fn safe_next(next: Option<&str>) -> String {
    match next {
        // Visible ASCII only: no line breaks for a header, no spaces, nothing encoded oddly.
        Some(n)
            if (n == "/admin" || n.starts_with("/admin/"))
                && !n.contains("//")
                && n.bytes().all(|b| (0x21..=0x7e).contains(&b) && b != b'\\') =>
        {
            n.into()
        }
        _ => "/admin".into(),
    }
}

#[derive(Template)]
#[template(path = "admin/message.html")]
struct MessagePage<'a> {
    title: &'a str,
    message: &'a str,
    status: u16,
}

/// An error as a dashboard page (the same statuses as the JSON API).
#[derive(Debug)]
pub struct HtmlError(pub ApiError);

impl From<ApiError> for HtmlError {
    fn from(e: ApiError) -> Self {
        HtmlError(e)
    }
}

impl From<StoreError> for HtmlError {
    fn from(e: StoreError) -> Self {
        HtmlError(e.into())
    }
}

impl IntoResponse for HtmlError {
    fn into_response(self) -> Response {
        let status = self.0.status();
        let title = match status {
            StatusCode::UNAUTHORIZED => "Please log in",
            StatusCode::FORBIDDEN => "Not allowed",
            StatusCode::NOT_FOUND => "Not found",
            s if s.is_server_error() => "Something went wrong",
            _ => "Cannot do that",
        };
        let message = self.0.public_message();
        let html = MessagePage {
            title,
            message: &message,
            status: status.as_u16(),
        }
        .render()
        .unwrap_or(message);
        let mut r = (status, Html(html)).into_response();
        r.headers_mut()
            .insert(header::CACHE_CONTROL, HeaderValue::from_static("no-store"));
        if let Some(s) = self.0.retry_after() {
            r.headers_mut().insert(header::RETRY_AFTER, HeaderValue::from(s));
        }
        r
    }
}

/// A rendered page, never cached (it shows private data).
pub fn html(t: impl Template) -> Result<Response, HtmlError> {
    let body = t
        .render()
        .map_err(|e| HtmlError(ApiError::Internal(format!("template: {e}"))))?;
    let mut r = Html(body).into_response();
    r.headers_mut()
        .insert(header::CACHE_CONTROL, HeaderValue::from_static("no-store"));
    Ok(r)
}

/// After a successful form: back to a page (303, so a reload does not post again).
pub fn see_other(to: &str) -> Response {
    Redirect::to(to).into_response()
}

pub type PageResult = Result<Response, HtmlError>;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn body_limits_are_what_the_route_table_declares() {
        let table = route_table();
        let post = |path: &str| {
            table
                .iter()
                .find(|r| r.method == Method::POST && r.path == path)
                .unwrap_or_else(|| panic!("POST {path}"))
                .clone()
        };
        assert_eq!(post("/admin/studies").body_limit, UPLOAD_LIMIT);
        assert!(!post("/admin/studies").streamed);
        let models = post("/admin/models");
        assert!(models.streamed && models.body_limit > crate::models::MAX_MODEL_BYTES as usize);
        // Every other route takes a form's worth at most.
        let others: Vec<_> = table
            .iter()
            .filter(|r| r.body_limit != FORM_LIMIT)
            .map(|r| r.path)
            .collect();
        assert_eq!(others, ["/admin/studies", "/admin/models"]);
        assert!(
            table
                .iter()
                .all(|r| r.streamed == (r.path == "/admin/models" && r.method == Method::POST))
        );
    }
}
