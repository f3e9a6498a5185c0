//! One error type for every handler, turned into a response in one place (after
//! realworld-axum-sqlx's `http/error.rs`): a status, a JSON body `{"error": "…"}` that
//! says what is wrong, and a log line for the server's own failures.

use axum::Json;
use axum::http::{HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};

use crate::store::StoreError;
use crate::worker::StimulusError;

#[derive(Debug, thiserror::Error)]
pub enum ApiError {
    #[error("{0}")]
    NotFound(String),
    /// Not logged in (dashboard).
    #[error("{0}")]
    Unauthorized(String),
    /// Logged in, without the role this needs.
    #[error("{0}")]
    Forbidden(String),
    /// The participant has finished; starting again is not allowed.
    #[error("{0}")]
    Gone(String),
    #[error("{0}")]
    Invalid(String),
    #[error("{0}")]
    Conflict(String),
    /// A refusal the participant's page tells apart from others of its status, by its
    /// code (`full`, `closed`, `stale-consent`, `withdrawn`): the page says it in the
    /// study's language, so it cannot go by the English message.
    #[error("{2}")]
    Refused(StatusCode, &'static str, String),
    #[error("{0}")]
    TooLarge(String),
    #[error("{0}")]
    MethodNotAllowed(String),
    /// The request itself could not be read (a broken body, bad framing).
    #[error("{0}")]
    BadRequest(String),
    /// The client stopped sending its request (a body read timed out).
    #[error("{0}")]
    TimedOut(String),
    /// Too much to do right now: try again after the given seconds.
    #[error("the server is busy; try again in {0} s")]
    Busy(u32),
    /// This stimulus could not be rendered (the log says why): try again later.
    #[error("this stimulus could not be rendered; try again in {0} s (the server's log says why)")]
    Unavailable(u32),
    /// Too many attempts (logins): try again after the given seconds.
    #[error("too many attempts; try again in {0} s")]
    TooManyAttempts(u32),
    /// Shed for its rate or size (a studio frame): try again after the given seconds;
    /// the message says what the bound is.
    #[error("{1}")]
    Shed(u32, String),
    #[error("internal error: {0}")]
    Internal(String),
    /// An internal error already logged, by its public message (with its reference):
    /// answered again later (a queued job's outcome) without logging it twice.
    #[error("{0}")]
    Reported(String),
}

impl From<StoreError> for ApiError {
    fn from(e: StoreError) -> Self {
        match e {
            StoreError::NotFound(m) => ApiError::NotFound(m),
            StoreError::NotOpen(m) => ApiError::Refused(StatusCode::NOT_FOUND, "closed", m),
            StoreError::Finished(m) => ApiError::Gone(m),
            StoreError::Withdrawn(m) => ApiError::Refused(StatusCode::GONE, "withdrawn", m),
            StoreError::Invalid(m) => ApiError::Invalid(m),
            StoreError::Conflict(m) => ApiError::Conflict(m),
            StoreError::Full(m) => ApiError::Refused(StatusCode::CONFLICT, "full", m),
            e @ StoreError::AlreadyExists(_) => ApiError::Conflict(e.to_string()),
            e @ StoreError::Package(_) => ApiError::Invalid(e.to_string()),
            // Every connection busy for the pool's whole timeout: overloaded, not broken.
            StoreError::Database(sqlx::Error::PoolTimedOut) => ApiError::Busy(5),
            e @ (StoreError::Corrupt(_)
            | StoreError::Database(_)
            | StoreError::Config(_)
            | StoreError::Open { .. }
            | StoreError::Migrate(_)) => ApiError::Internal(e.to_string()),
        }
    }
}

impl From<crate::package::PackageError> for ApiError {
    fn from(e: crate::package::PackageError) -> Self {
        use crate::package::PackageError as P;
        match e {
            // The server's own files or renderer.
            e @ (P::Io { .. } | P::Write(_) | P::Render { .. }) => ApiError::Internal(e.to_string()),
            e => ApiError::Invalid(e.to_string()),
        }
    }
}

impl From<StimulusError> for ApiError {
    fn from(e: StimulusError) -> Self {
        match e {
            StimulusError::Busy => ApiError::Busy(2),
            // Not for now: for as long as the server runs so (no Retry-After).
            StimulusError::NoRenderer => ApiError::Refused(
                StatusCode::SERVICE_UNAVAILABLE,
                "no-renderer",
                "this server renders nothing (serve --render remote): the studio and layer-budget measurements need a server run with --render local or both".into(),
            ),
            // The reason (which may name files on the server) goes to the log; the client
            // hears that this stimulus is unavailable for now.
            StimulusError::Failed(m) => {
                tracing::warn!(
                    "stimulus unavailable: {}",
                    crate::store::cut(&m, crate::store::MAX_LOGGED_CHARS)
                );
                ApiError::Unavailable(10)
            }
        }
    }
}

impl From<axum::extract::rejection::JsonRejection> for ApiError {
    fn from(e: axum::extract::rejection::JsonRejection) -> Self {
        if e.status() == StatusCode::PAYLOAD_TOO_LARGE {
            ApiError::TooLarge(format!(
                "the request body is larger than {} bytes",
                super::MAX_BODY_BYTES
            ))
        } else if timed_out(&e) {
            body_timed_out()
        } else {
            ApiError::Invalid(e.body_text())
        }
    }
}

/// Whether an error of type `E` is among `e`'s sources (itself included).
fn caused_by<E: std::error::Error + 'static>(e: &(dyn std::error::Error + 'static)) -> bool {
    std::iter::successors(Some(e), |s| s.source()).any(|s| s.is::<E>())
}

/// Whether reading a body failed because the client stopped sending it or took too long
/// (tower-http's body timeout or [`super::body::BodyDeadline`] among the error's sources).
pub fn timed_out(e: &(dyn std::error::Error + 'static)) -> bool {
    caused_by::<tower_http::timeout::TimeoutError>(e) || caused_by::<super::body::BodyDeadline>(e)
}

/// Whether reading a body failed because it was longer than the route's limit.
pub fn over_length_limit(e: &(dyn std::error::Error + 'static)) -> bool {
    caused_by::<http_body_util::LengthLimitError>(e)
}

pub fn body_timed_out() -> ApiError {
    ApiError::TimedOut("the request body stopped arriving; send it again".into())
}

impl ApiError {
    /// Seconds a client should wait before trying again, where that is the answer.
    pub fn retry_after(&self) -> Option<u32> {
        match self {
            ApiError::Busy(s) | ApiError::TooManyAttempts(s) | ApiError::Unavailable(s) | ApiError::Shed(s, _) => {
                Some(*s)
            }
            _ => None,
        }
    }

    /// The response status.
    pub fn status(&self) -> StatusCode {
        match self {
            ApiError::NotFound(_) => StatusCode::NOT_FOUND,
            ApiError::Unauthorized(_) => StatusCode::UNAUTHORIZED,
            ApiError::Forbidden(_) => StatusCode::FORBIDDEN,
            ApiError::Gone(_) => StatusCode::GONE,
            ApiError::Invalid(_) => StatusCode::UNPROCESSABLE_ENTITY,
            ApiError::Conflict(_) => StatusCode::CONFLICT,
            ApiError::Refused(status, ..) => *status,
            ApiError::TooLarge(_) => StatusCode::PAYLOAD_TOO_LARGE,
            ApiError::MethodNotAllowed(_) => StatusCode::METHOD_NOT_ALLOWED,
            ApiError::BadRequest(_) => StatusCode::BAD_REQUEST,
            ApiError::TimedOut(_) => StatusCode::REQUEST_TIMEOUT,
            ApiError::Busy(_) | ApiError::Unavailable(_) => StatusCode::SERVICE_UNAVAILABLE,
            ApiError::TooManyAttempts(_) | ApiError::Shed(..) => StatusCode::TOO_MANY_REQUESTS,
            ApiError::Internal(_) | ApiError::Reported(_) => StatusCode::INTERNAL_SERVER_ERROR,
        }
    }
}

impl ApiError {
    /// The machine-readable kind of the error, in every JSON error body beside the
    /// message: what the participant's page chooses its words by.
    pub fn code(&self) -> &'static str {
        match self {
            ApiError::NotFound(_) => "not-found",
            ApiError::Unauthorized(_) => "unauthorized",
            ApiError::Forbidden(_) => "forbidden",
            ApiError::Gone(_) => "gone",
            ApiError::Invalid(_) => "invalid",
            ApiError::Conflict(_) => "conflict",
            ApiError::Refused(_, code, _) => code,
            ApiError::TooLarge(_) => "too-large",
            ApiError::MethodNotAllowed(_) => "method-not-allowed",
            ApiError::BadRequest(_) => "bad-request",
            ApiError::TimedOut(_) => "timed-out",
            ApiError::Busy(_) => "busy",
            ApiError::Unavailable(_) => "unavailable",
            ApiError::TooManyAttempts(_) | ApiError::Shed(..) => "too-many-attempts",
            ApiError::Internal(_) | ApiError::Reported(_) => "internal",
        }
    }

    /// What the client is told. The server's own failures say only that they happened
    /// and where the log has them: a database's or a file's message is not the client's
    /// business and may describe the server.
    pub fn public_message(&self) -> String {
        match self {
            ApiError::Internal(detail) => {
                let reference =
                    &blake3::hash(format!("{detail}{:?}", std::time::SystemTime::now()).as_bytes()).to_hex()[..8];
                tracing::error!(
                    reference,
                    "{}",
                    crate::store::cut(detail, crate::store::MAX_LOGGED_CHARS)
                );
                format!("internal error (reference {reference}); the server's log has the details")
            }
            other => other.to_string(),
        }
    }
}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        let status = self.status();
        let mut response = (
            status,
            Json(serde_json::json!({ "error": self.public_message(), "code": self.code() })),
        )
            .into_response();
        if let Some(s) = self.retry_after() {
            response.headers_mut().insert(header::RETRY_AFTER, HeaderValue::from(s));
        }
        response
    }
}
