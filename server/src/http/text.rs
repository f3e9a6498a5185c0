//! Text from clients. NUL is refused in every text input, on both backends, before it
//! reaches the store: Postgres cannot store it (its error was a 500), SQLite would, and
//! no participant or experimenter means it. The address (path and query) is checked for
//! every request here; form fields in the dashboard's guard; JSON bodies by the
//! extractors' validation (`TrialPost::validate`), packages and recipes when parsed.

use axum::extract::Request;
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};

use super::ApiError;

/// Refuses `value` if it holds NUL, naming the field.
pub fn check_text(field: &str, value: &str) -> Result<(), ApiError> {
    if value.contains('\0') {
        return Err(ApiError::Invalid(format!("{field} must not contain the NUL character")));
    }
    Ok(())
}

/// The first field of a URL-encoded form whose name or value holds NUL.
pub fn nul_in_form(body: &[u8]) -> Option<String> {
    form_urlencoded::parse(body)
        .find(|(k, v)| k.contains('\0') || v.contains('\0'))
        .map(|(k, _)| k.replace('\0', "\u{fffd}"))
}

/// Middleware: 422 for a request whose path or query encodes NUL (`%00`; a raw NUL
/// byte never parses as an HTTP request).
pub async fn refuse_nul_in_address(req: Request, next: Next) -> Response {
    let encoded_nul = req.uri().path_and_query().is_some_and(|pq| pq.as_str().contains("%00"));
    if encoded_nul {
        return ApiError::Invalid("the address must not contain the NUL character (%00)".into()).into_response();
    }
    next.run(req).await
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nul_is_found_in_names_and_values_and_only_there() {
        assert_eq!(nul_in_form(b"a=1&title=x%00y"), Some("title".into()));
        assert_eq!(nul_in_form(b"a%00b=1"), Some("a\u{fffd}b".into()));
        assert_eq!(
            nul_in_form(b"title=%2500&b=0"),
            None,
            "an encoded '%00' is text, not NUL"
        );
        assert_eq!(nul_in_form(b""), None);
        assert!(check_text("the answer", "ab\0c").is_err());
        assert!(check_text("the answer", "abc").is_ok());
    }
}
