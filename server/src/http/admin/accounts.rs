//! Logging in and out, and (administrators) the accounts of experimenters.

use std::sync::Arc;

use askama::Template;
use axum::Extension;
use axum::extract::{Form, Query, State};
use axum::http::{HeaderMap, HeaderValue, StatusCode, header};
use axum::response::Response;
use serde::Deserialize;

use super::{Access, HtmlError, LOGIN_COOKIE, PageResult, SESSION_COOKIE, cookie, html, safe_next, see_other};
use crate::auth;
use crate::http::{ApiError, AppState, client_address, secure_cookies};
use crate::store::{Experimenter, unix_now};

#[derive(Template)]
#[template(path = "admin/login.html")]
struct LoginPage<'a> {
    csrf: &'a str,
    next: &'a str,
    error: Option<&'a str>,
    email: &'a str,
}

#[derive(Deserialize)]
pub struct NextQuery {
    next: Option<String>,
}

fn cookie_header(secure: bool, name: &str, value: &str, path: &str, max_age: i64) -> Option<HeaderValue> {
    let secure = if secure { "; Secure" } else { "" };
    HeaderValue::from_str(&format!(
        "{name}={value}; Path={path}; Max-Age={max_age}; HttpOnly; SameSite=Strict{secure}"
    ))
    .ok()
}

/// The login form, with a fresh double-submit token in a cookie and in the form.
fn login_form(secure: bool, status: StatusCode, next: &str, error: Option<&str>, email: &str) -> PageResult {
    let token = auth::new_token();
    let mut r = html(LoginPage {
        csrf: &token,
        next,
        error,
        email,
    })?;
    *r.status_mut() = status;
    if let Some(v) = cookie_header(secure, LOGIN_COOKIE, &token, "/admin/login", 3600) {
        r.headers_mut().append(header::SET_COOKIE, v);
    }
    Ok(r)
}

pub async fn login_page(
    State(state): State<Arc<AppState>>,
    headers: HeaderMap,
    Query(q): Query<NextQuery>,
) -> PageResult {
    login_form(
        secure_cookies(&state, &headers),
        StatusCode::OK,
        &safe_next(q.next.as_deref()),
        None,
        "",
    )
}

/// A turn at Argon2: at most 4 at once, at most 64 waiting (then 503 + Retry-After).
async fn hashing_permit(state: &AppState) -> Result<tokio::sync::SemaphorePermit<'_>, HtmlError> {
    let _place = state
        .hashing_queue
        .try_acquire()
        .map_err(|_| HtmlError(ApiError::Busy(2)))?;
    state
        .hashing
        .acquire()
        .await
        .map_err(|e| HtmlError(ApiError::Internal(e.to_string())))
}

#[derive(Deserialize)]
pub struct LoginForm {
    email: String,
    password: String,
    csrf: String,
    next: Option<String>,
}

pub async fn login(
    State(state): State<Arc<AppState>>,
    extensions: axum::http::Extensions,
    headers: HeaderMap,
    form: Result<Form<LoginForm>, axum::extract::rejection::FormRejection>,
) -> PageResult {
    // The login route has no guard (there is no session yet), so its body's failures
    // are told apart here: a stalled body is 408 as everywhere else.
    let f = match form {
        Ok(Form(f)) => f,
        Err(e) if crate::http::error::timed_out(&e) => return Err(HtmlError(crate::http::error::body_timed_out())),
        Err(e) => return Ok(axum::response::IntoResponse::into_response(e)),
    };
    let next = safe_next(f.next.as_deref());
    let secure = secure_cookies(&state, &headers);
    // Login CSRF: the form must come from our own login page (its cookie matches).
    let same = cookie(&headers, LOGIN_COOKIE).is_some_and(|c| auth::constant_time_eq(&c, &f.csrf));
    if !same {
        return login_form(
            secure,
            StatusCode::FORBIDDEN,
            &next,
            Some("The form has expired; please try again."),
            &f.email,
        );
    }
    if f.email.contains('\0') || f.password.contains('\0') {
        return login_form(
            secure,
            StatusCode::UNPROCESSABLE_ENTITY,
            &next,
            Some("The e-mail address and the password must not contain the NUL character."),
            "",
        );
    }
    // Rate limits (per address and client, per address, per client), counted before the
    // password is checked.
    let keys = crate::http::LoginLimiter::keys(&f.email, client_address(&state, &headers, &extensions));
    let now = unix_now();
    if let Err(wait) = state.logins.attempt(&keys, now) {
        return Err(HtmlError(ApiError::TooManyAttempts(wait)));
    }
    let found = state.store.experimenter_credentials(&f.email).await?;
    let (who, hash) = match found {
        Some((e, h)) => (Some(e), Some(h)),
        None => (None, None),
    };
    let password = f.password;
    // Hashing is CPU work: off the async threads. An unknown address is checked
    // against a dummy hash, so both failures take as long and read the same.
    let ok = {
        let _permit = hashing_permit(&state).await?;
        tokio::task::spawn_blocking(move || auth::verify_password(&password, hash.as_deref()))
            .await
            .map_err(|e| HtmlError(ApiError::Internal(e.to_string())))?
    };
    let Some(who) = who.filter(|_| ok) else {
        return login_form(
            secure,
            StatusCode::UNAUTHORIZED,
            &next,
            Some("The e-mail address or the password is wrong."),
            &f.email,
        );
    };
    state.logins.succeeded(&keys);
    // A session this browser had before ends: each login starts a fresh one.
    if let Some(old) = cookie(&headers, SESSION_COOKIE) {
        state.store.delete_session(&auth::token_hash(&old), now).await?;
    }
    let token = auth::new_token();
    state
        .store
        .create_session(
            who.id,
            &auth::token_hash(&token),
            &auth::new_token(),
            unix_now() + auth::SESSION_SECONDS,
        )
        .await?;
    tracing::info!(experimenter = who.id, "logged in");
    let mut r = see_other(&next);
    if let Some(v) = cookie_header(secure, SESSION_COOKIE, &token, "/admin", auth::SESSION_SECONDS) {
        r.headers_mut().append(header::SET_COOKIE, v);
    }
    if let Some(v) = cookie_header(secure, LOGIN_COOKIE, "", "/admin/login", 0) {
        r.headers_mut().append(header::SET_COOKIE, v);
    }
    Ok(r)
}

pub async fn logout(State(state): State<Arc<AppState>>, headers: HeaderMap) -> PageResult {
    if let Some(token) = cookie(&headers, SESSION_COOKIE) {
        state
            .store
            .delete_session(&auth::token_hash(&token), unix_now())
            .await?;
    }
    let mut r = see_other("/admin/login");
    if let Some(v) = cookie_header(secure_cookies(&state, &headers), SESSION_COOKIE, "", "/admin", 0) {
        r.headers_mut().append(header::SET_COOKIE, v);
    }
    Ok(r)
}

#[derive(Template)]
#[template(path = "admin/accounts.html")]
struct AccountsPage<'a> {
    me: &'a Experimenter,
    csrf: &'a str,
    accounts: Vec<Experimenter>,
    /// A refused new account: the address and the administrator box as sent (never the
    /// password), and why.
    problem: Option<(String, bool, String)>,
}

pub async fn accounts_page(State(state): State<Arc<AppState>>, Extension(a): Extension<Access>) -> PageResult {
    html(AccountsPage {
        me: &a.session.experimenter,
        csrf: &a.session.csrf_token,
        accounts: state.store.experimenters().await?,
        problem: None,
    })
}

#[derive(Deserialize)]
pub struct NewAccount {
    email: String,
    password: String,
    admin: Option<String>,
}

pub async fn create_account(
    State(state): State<Arc<AppState>>,
    Extension(a): Extension<Access>,
    Form(f): Form<NewAccount>,
) -> Result<Response, HtmlError> {
    let (email, admin) = (f.email.clone(), f.admin.is_some());
    match new_account(&state, f).await {
        Ok(()) => Ok(see_other("/admin/accounts")),
        // The page again with the address kept and the reason at the form, in the
        // refusal's status (422, 409 for an address that has an account).
        Err(HtmlError(e @ (ApiError::Invalid(_) | ApiError::Conflict(_)))) => {
            let status = e.status();
            let mut r = html(AccountsPage {
                me: &a.session.experimenter,
                csrf: &a.session.csrf_token,
                accounts: state.store.experimenters().await?,
                problem: Some((email, admin, e.public_message())),
            })?;
            *r.status_mut() = status;
            Ok(r)
        }
        Err(e) => Err(e),
    }
}

async fn new_account(state: &AppState, f: NewAccount) -> Result<(), HtmlError> {
    let password = f.password;
    let _permit = hashing_permit(state).await?;
    let hash = tokio::task::spawn_blocking(move || auth::hash_password(&password))
        .await
        .map_err(|e| HtmlError(ApiError::Internal(e.to_string())))?
        .map_err(|m| HtmlError(ApiError::Invalid(m.to_string())))?;
    state
        .store
        .create_experimenter(&f.email, &hash, f.admin.is_some())
        .await?;
    Ok(())
}
